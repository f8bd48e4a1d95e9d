"""A private X server (Xvfb) for sessions and tests without a display.

``virtual_display()`` starts ``Xvfb`` on a free display number (``-displayfd``: the
server reports the number when it is ready) and points ``DISPLAY`` at it. A session's
own server (``persistent=False``) ends when its last client (this process's window)
disconnects, so it never dies under an open window (Xlib would abort the process);
a persistent one (tests: the windows live in child processes) is stopped on exit. Xvfb
has no vertical sync; the frame loop then paces its flips itself (``experiments.timing``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator

from experiments.timing import DisplayError

SCREEN = "1920x1080x24"


@contextlib.contextmanager
def virtual_display(screen: str = SCREEN, persistent: bool = False,
                    timeout_s: float = 20.0) -> Iterator[str]:  # fmt: skip
    """Run an Xvfb server for the block; yield its DISPLAY (``":N"``).

    Parameters
    ----------
    screen : str
        ``WIDTHxHEIGHTxDEPTH``.
    persistent : bool
        Keep the server across clients and stop it on exit (no window of this process
        may be open then); else it ends with its last client.

    Raises
    ------
    DisplayError
        When ``Xvfb`` is not installed or does not start.
    """
    exe = shutil.which("Xvfb")
    if exe is None:
        raise DisplayError(
            "no display (DISPLAY is not set) and no Xvfb to start one: run on a machine with "
            "a display, or install Xvfb (apt-get install xvfb)"
        )
    read, write = os.pipe()
    proc = subprocess.Popen(
        [exe, "-displayfd", str(write), "-screen", "0", screen, "+extension", "GLX",
         "-nolisten", "tcp", "-noreset" if persistent else "-terminate"],  # fmt: skip
        pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    os.close(write)
    _realtime(proc.pid)
    try:
        import select

        ready, _, _ = select.select([read], [], [], timeout_s)
        number = os.read(read, 64).decode().strip() if ready else ""
        if not number:
            raise DisplayError(f"Xvfb did not start within {timeout_s:g} s")
        display = f":{number}"
        old = os.environ.get("DISPLAY")
        os.environ["DISPLAY"] = display
        try:
            yield display
        finally:
            if old is None:
                os.environ.pop("DISPLAY", None)
            else:
                os.environ["DISPLAY"] = old
    finally:
        os.close(read)
        _stop(proc, display if "display" in locals() else None, persistent)


def _realtime(pid: int) -> None:
    """Give the server the round-robin real-time priority the session takes itself
    (``psychopy.core.rush``), where permitted: each flip waits for the server."""
    policy = os.SCHED_RR
    try:
        os.sched_setscheduler(pid, policy, os.sched_param(os.sched_get_priority_min(policy)))
    except PermissionError:
        pass  # an ordinary user: the server keeps its normal priority


def _stop(proc: subprocess.Popen, display: str | None, persistent: bool) -> None:
    """Stop a persistent server; let a session's server end with its last client."""
    poke = shutil.which("xdotool")
    if persistent or display is None or poke is None:
        proc.terminate()
        proc.wait(timeout=10)
        return
    # a client that connects and leaves: the server ends now if nobody else is connected
    subprocess.run([poke, "getdisplaygeometry"], env=dict(os.environ, DISPLAY=display),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)  # fmt: skip


def display_or_xvfb() -> contextlib.AbstractContextManager:
    """The current display when ``DISPLAY`` is set, else a private Xvfb."""
    if os.environ.get("DISPLAY"):
        return contextlib.nullcontext(os.environ["DISPLAY"])
    return virtual_display()
