"""One writer per session (and per dataset file): a POSIX ``flock`` on a small lock file.

The same pattern as :mod:`stimuli.batchlock`: the lock is held while the session is
written; the operating system drops it when the process ends however it ends (SIGKILL
included), so a lock file left by a dead process is stale and simply taken over. The file
names the holder's process id and start time, which the refusal repeats. It is removed
when its holder releases it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterator
from pathlib import Path

from synergy_core.errors import SynergyError


class SessionLockedError(SynergyError, RuntimeError):
    """Another process is writing the same session (the message names its pid)."""


def _holder(fd: int) -> str:
    return os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"


class FileLock:
    """An exclusive ``flock`` on ``path``, taken with :meth:`acquire`, dropped by :meth:`release`.

    Parameters
    ----------
    path : Path
        The lock file (created when acquired, removed when released).
    what : str
        What is locked, for the refusal, e.g. ``"session sub-01 ses-1 task naturalness"``.
    wait_s : float
        How long :meth:`acquire` waits for another holder (0: refuse at once). Short
        read-modify-write sections (``participants.tsv``) wait; sessions do not.
    """

    def __init__(self, path: Path, what: str, wait_s: float = 0.0):
        self.path = Path(path)
        self.what = what
        self.wait_s = wait_s
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _refuse(self, holder: str):
        raise SessionLockedError(
            f"{self.path}: {self.what} is being written by another process ({holder}); "
            "wait for it to end (a lock of a process that died is taken over)"
        )

    def check(self) -> None:
        """Refuse now if a live process holds the lock; create nothing (no folder, no file)."""
        if self.held or not self.path.exists():
            return
        try:
            fd = os.open(self.path, os.O_RDWR)
        except FileNotFoundError:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            self._refuse(holder)
        os.close(fd)  # closing drops the probe's lock

    def acquire(self) -> None:
        """Take the lock (a stale one of a dead process is taken over)."""
        if self.held:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        deadline = time.monotonic() + self.wait_s
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                if time.monotonic() < deadline:
                    time.sleep(0.02)
                    continue
                self._refuse(holder)
            # the holder before us may have removed the file after we opened it: lock the new one
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime())
        os.pwrite(fd, f"pid {os.getpid()}, started {stamp}\n".encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Remove the lock file and drop the lock (nothing when not held)."""
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self._fd)
        self._fd = None

    def __del__(self):  # a Session dropped without closing still frees its lock
        with contextlib.suppress(Exception):
            self.release()

    @contextlib.contextmanager
    def held_for(self) -> Iterator[FileLock]:
        """Hold the lock while the block runs."""
        self.acquire()
        try:
            yield self
        finally:
            self.release()
