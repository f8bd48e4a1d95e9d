"""Progress of long work on the terminal: done / total, elapsed time and an estimate."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO, TypeVar

#: Least time between two progress lines, seconds (the default of :class:`Progress`).
EVERY_S = 2.0

T = TypeVar("T")


class Progress:
    """A ``progress(done, total)`` callback that prints at most once per ``every_s``.

    Parameters
    ----------
    what : str
        What is counted, e.g. ``"simulation steps"``.
    stream : file, optional
        Where to print (default standard error).
    every_s : float, optional
        Least time between two lines, seconds (default :data:`EVERY_S`).
    """

    def __init__(
        self, what: str, stream: TextIO | None = None, every_s: float | None = None
    ) -> None:
        self.what = what
        self.stream = sys.stderr if stream is None else stream
        self.every_s = EVERY_S if every_s is None else every_s
        self.start = time.monotonic()
        self.last = self.start

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if now - self.last < self.every_s or done <= 0:
            return
        self.last = now
        elapsed = now - self.start
        left = elapsed * (total - done) / done
        print(f"{self.what}: {done} of {total} ({100.0 * done / total:.0f} %), "
              f"{_clock(elapsed)} elapsed, about {_clock(left)} left",
              file=self.stream, flush=True)  # fmt: skip


def counted(items: Iterable[T], total: int, progress: Progress) -> Iterator[T]:
    """Yield ``items`` unchanged, calling ``progress(done, total)`` after each one.

    Closing the returned generator closes ``items`` too (a renderer's frame generator
    releases its context then).
    """
    try:
        for done, item in enumerate(items, 1):
            yield item
            progress(done, total)
    finally:
        close = getattr(items, "close", None)
        if close is not None:
            close()


def _clock(seconds: float) -> str:
    """``1 h 02 min``, ``3 min 05 s`` or ``12 s``."""
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    if s >= 60:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s} s"
