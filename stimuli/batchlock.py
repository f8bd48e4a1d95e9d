"""One batch per output folder: an exclusive lock on ``DIR/.synergy-batch.lock``.

The lock is a POSIX ``flock`` held for the whole batch; the operating system drops
it when the process ends however it ends (SIGKILL included), so a lock is never
stale: the file a killed batch leaves is taken over by the next. The file names the
holder's process id and start time, which the refusal message (and :func:`holder`)
repeats. The file is removed when the batch ends.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterator
from pathlib import Path

from synergy_core.errors import SynergyError

LOCK_NAME = ".synergy-batch.lock"


class BatchLockedError(SynergyError, RuntimeError):
    """Another batch is writing into the same folder."""


@contextlib.contextmanager
def batch_lock(out_dir: Path) -> Iterator[Path]:
    """Hold the folder's batch lock while the block runs.

    Raises
    ------
    BatchLockedError
        If another process holds it; the message names that process.
    """
    path = out_dir / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise BatchLockedError(
                f"{out_dir}: another batch is writing into this folder ({holder}); wait for it "
                "to finish or choose another --out"
            ) from None
        # the holder before us may have removed the file after we opened it: lock the new one
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime())
        os.pwrite(fd, f"pid {os.getpid()}, started {stamp}\n".encode(), 0)
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)


def holder(out_dir: Path) -> str | None:
    """Who holds the folder's batch lock now (``pid N, started ...``), or None.

    A lock file left by a process that is gone is not held (None).
    """
    try:
        fd = os.open(Path(out_dir) / LOCK_NAME, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)
