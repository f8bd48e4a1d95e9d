"""Worker processes that stop when asked, clean up, and never outlive their parent.

- :class:`WorkerPool` runs tasks in spawned processes. On an interruption
  (:meth:`WorkerPool.stop`) queued tasks are cancelled and running workers get SIGTERM,
  which in a worker raises :class:`SystemExit` where it is, so every ``finally`` and
  ``except BaseException`` clean-up (temporary files, the ffmpeg child) runs; a worker
  that has not exited after a grace period is killed.
- Workers ignore SIGINT: a Ctrl-C reaches the whole process group, and the parent,
  not each worker, decides what to keep.
- Each worker asks the kernel for SIGTERM when its parent dies
  (``prctl(PR_SET_PDEATHSIG)``, Linux) and checks its parent twice a second, so a
  SIGKILLed batch leaves no worker running.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable

#: Seconds a worker has, after SIGTERM, to clean up before it is killed.
GRACE_S = 5.0
#: Seconds between two checks, in a worker, that its parent is still alive.
WATCH_S = 0.5
_PR_SET_PDEATHSIG = 1


#: Whether this worker is running a task (only then is there something to clean up).
_busy = False


def _raise_exit(signum: int, frame) -> None:
    if not _busy:  # idle, between tasks: nothing to clean up, and the way out through
        os._exit(128 + signum)  # multiprocessing's exit handlers can block on its pipes
    # the SystemExit may land in a __del__ (e.g. a renderer's), where Python ignores it:
    # no report of that, and a deadline after which the worker ends regardless
    sys.unraisablehook = lambda unraisable: None
    deadline = threading.Timer(GRACE_S, os._exit, (128 + signum,))
    deadline.daemon = True
    deadline.start()
    raise SystemExit(128 + signum)


def _die_with_parent(parent_pid: int) -> None:
    """Ask for SIGTERM when the parent dies, and watch for it too; exit now if it has.

    ``prctl`` takes unsigned long arguments: they are passed as such (a plain int leaves
    the upper half of the register undefined, and the kernel may refuse the call). The
    kernel's signal may land on any thread and leave an idle worker blocked in the read
    of its next task, so the watch thread also ends the worker itself: at once when idle,
    after the task's clean-up (at most :data:`GRACE_S`) when busy.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        zero = ctypes.c_ulong(0)
        libc.prctl(ctypes.c_int(_PR_SET_PDEATHSIG), ctypes.c_ulong(signal.SIGTERM), zero, zero,
                   zero)  # fmt: skip
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(128 + signal.SIGTERM)

    main = threading.main_thread().ident

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(WATCH_S)
        if _busy:  # let the task clean up (SystemExit in the main thread), for a while
            signal.pthread_kill(main, signal.SIGTERM)
            time.sleep(GRACE_S)
        os._exit(128 + signal.SIGTERM)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def worker_init(parent_pid: int) -> None:
    """Initializer of every worker process (signals as described in the module text)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _raise_exit)
    _die_with_parent(parent_pid)


def _call(fn: Callable, *args):
    """Run one task; a SIGTERM during it ends the worker once clean-up has run."""
    global _busy
    _busy = True
    try:
        return fn(*args)
    except SystemExit as stop:
        os._exit(stop.code if isinstance(stop.code, int) else 1)
    finally:
        _busy = False


class WorkerPool:
    """A process pool whose workers can be stopped within seconds.

    Parameters
    ----------
    jobs : int
        Number of worker processes.
    """

    def __init__(self, jobs: int) -> None:
        ctx = multiprocessing.get_context("spawn")  # no OpenGL state is inherited by fork
        self._pool = cf.ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=worker_init, initargs=(os.getpid(),)
        )

    def submit(self, fn: Callable, *args) -> cf.Future:
        """Run ``fn(*args)`` in a worker."""
        return self._pool.submit(_call, fn, *args)

    def stop(self, grace_s: float = GRACE_S) -> None:
        """Cancel queued tasks, SIGTERM running workers, kill those left after ``grace_s``."""
        # the executor's own process table (as Python 3.14's terminate_workers uses it)
        processes = list((self._pool._processes or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + grace_s
        for p in processes:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self._pool.shutdown(wait=True)
        else:
            self.stop()
