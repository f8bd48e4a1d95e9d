"""Frame timing of DESIGN.md 7, psychopy-free: refresh check, pacing, dropped frames.

With the measured refresh interval D and the onset flip t0, refresh k shows content
time k D, k = round((predicted flip - t0) / D); a flip more than 1.5 D after the previous
one has missed round(interval / D) - 1 refreshes ("dropped"), and the content then skips
ahead. Where the window has no vertical sync (Xvfb: flips return at once), the loop
paces its flips itself to the nominal interval, on the grid a synchronised display
would keep.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from synergy_core import SynergyError

#: A flip later than this many intervals after the previous one missed refreshes.
DROP_FACTOR = 1.5
#: Flips faster than this fraction of the nominal interval: the window has no vsync.
NO_VSYNC_FRACTION = 0.5


class DisplayError(SynergyError, RuntimeError):
    """The display cannot run the session (no display, wrong refresh rate)."""


@dataclass(frozen=True)
class RefreshCheck:
    """Result of the refresh measurement at session start.

    Attributes
    ----------
    measured_hz : float
        Median flip rate of the unpaced flips.
    expected_hz : float
        The monitor's setting (design ``[display] refresh_hz``).
    vsync : bool
        False when flips came faster than half the nominal interval (no vertical sync).
    """

    measured_hz: float
    expected_hz: float
    vsync: bool

    @property
    def interval_s(self) -> float:
        """The refresh interval D the session uses, seconds."""
        return 1.0 / (self.measured_hz if self.vsync else self.expected_hz)


def check_refresh(flip_times_s: np.ndarray, expected_hz: float, tolerance: float) -> RefreshCheck:
    """Judge unpaced flip times (seconds): vsync or not, and the rate against the setting.

    Raises
    ------
    DisplayError
        With vsync, when the measured rate differs from ``expected_hz`` by more than
        ``tolerance`` (a fraction).
    """
    intervals = np.diff(np.asarray(flip_times_s, float))
    measured = 1.0 / float(np.median(intervals))
    vsync = measured < expected_hz / NO_VSYNC_FRACTION
    if vsync and abs(measured - expected_hz) > tolerance * expected_hz:
        raise DisplayError(
            f"the display refreshes at {measured:.1f} Hz but [display] refresh_hz is "
            f"{expected_hz:g} Hz: set the monitor to {expected_hz:g} Hz or change refresh_hz"
        )
    return RefreshCheck(measured, expected_hz, vsync)


def missed_refreshes(interval_s: float, refresh_s: float) -> int:
    """Refreshes missed before a flip that came ``interval_s`` after the previous one."""
    if interval_s <= DROP_FACTOR * refresh_s:
        return 0
    return max(1, int(round(interval_s / refresh_s)) - 1)


def next_flip(now: float, last_flip: float, refresh_s: float,
              origin: float | None = None) -> float:  # fmt: skip
    """Predicted time of the next flip: the first refresh after both ``now`` and the last.

    With vsync the refreshes follow the last flip every ``refresh_s``; paced flips (no
    vsync) keep the fixed grid ``origin + n refresh_s``, as a display's refresh would,
    so that the time a flip takes does not add to every interval.
    """
    if origin is None:
        n = max(1, math.ceil((now - last_flip) / refresh_s - 1e-3))
        return last_flip + n * refresh_s
    earliest = max(now, last_flip + 0.5 * refresh_s)
    return origin + math.ceil((earliest - origin) / refresh_s) * refresh_s


def wait_until(t: float, clock) -> None:
    """Sleep, then spin, until ``clock() >= t`` (seconds)."""
    remaining = t - clock()
    if remaining > 0.002:
        time.sleep(remaining - 0.0015)
    while clock() < t:
        pass


def stimulus_stats(intervals_s: list[float | None], refresh_s: float) -> dict:
    """n_frames, n_dropped and the interval mean / max (ms) of a stimulus's flips.

    ``intervals_s`` holds, per stimulus flip, the time since the previous flip of the
    trial (the onset's: since the last fixation flip; None when there was none).
    """
    iv = np.asarray([i for i in intervals_s if i is not None], float)
    late = iv[iv > DROP_FACTOR * refresh_s]  # as missed_refreshes, vectorised
    return {
        "n_frames": len(intervals_s),
        "n_dropped": int(np.maximum(1, np.round(late / refresh_s) - 1).sum()),
        "frame_interval_ms_mean": float(iv.mean() * 1e3) if iv.size else None,
        "frame_interval_ms_max": float(iv.max() * 1e3) if iv.size else None,
    }
