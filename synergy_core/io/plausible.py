"""Physically impossible motion data, found on reading: the frame, refused or repaired.

Motion capture of people never has a point more than :data:`MAX_EXTENT_M` from the
origin, a point (or the root) moving faster than :data:`MAX_SPEED_M_S`, a joint angle
channel beyond :data:`MAX_ANGLE_DEG`, or a non-finite value (marker gaps, NaN in C3D
files, excepted). Such frames come from a corrupt or truncated file or a broken export;
left in, one of them blanks a whole rendered video (the camera frames it) or adds a
spurious gait cycle. :func:`check_positions` refuses them naming the first frame, or,
with ``repair=True``, replaces them by linear interpolation between the nearest good
frames and reports which frames it replaced (:class:`RepairedDataWarning`). Inside
:func:`repairing` (the commands' ``--repair``) every reader repairs as if given
``repair=True``.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from contextvars import ContextVar

import numpy as np

from synergy_core.errors import DataFormatError

#: Largest distance of any point from the origin, metres.
MAX_EXTENT_M = 1.0e4
#: Largest speed of any point between two frames, metres per second.
MAX_SPEED_M_S = 1000.0
#: Largest absolute value of a rotation channel, degrees (exporters write -360..360).
MAX_ANGLE_DEG = 1.0e4


class RepairedDataWarning(UserWarning):
    """Impossible frames were replaced by interpolation; the message lists them."""


_REPAIR: ContextVar[bool] = ContextVar("synergy_repair", default=False)


@contextlib.contextmanager
def repairing(enabled: bool = True) -> Iterator[None]:
    """Within the block, readers repair impossible frames instead of refusing them.

    The same as passing ``repair=True`` to each reader (:func:`check_positions`) the
    block calls, however deep; the commands' ``--repair`` option.
    """
    token = _REPAIR.set(enabled)
    try:
        yield
    finally:
        _REPAIR.reset(token)


def repair_asked(repair: bool = False) -> bool:
    """Whether a reader given ``repair`` repairs: asked directly or inside :func:`repairing`."""
    return repair or _REPAIR.get()


def check_angles(
    source: str,
    degrees: np.ndarray,
    fps: float,
    columns: np.ndarray | None = None,
    repair: bool = False,
) -> np.ndarray:
    """Refuse (or repair) non-finite or absurd rotation channels, shape (F, C), naming the frame.

    ``columns`` (C,) gives each channel's column in the file's frame lines. With
    ``repair`` (or inside :func:`repairing`) each bad value is replaced by linear
    interpolation between the channel's nearest good frames, with a
    :class:`RepairedDataWarning` listing the frames.

    Returns
    -------
    ndarray, shape (F, C)
        ``degrees``, repaired if asked.

    Raises
    ------
    DataFormatError
    """
    bad = ~(np.abs(degrees) <= MAX_ANGLE_DEG)  # NaN and inf compare False: one pass
    if not bad.any():
        return degrees
    repair = repair_asked(repair)
    f, c = np.argwhere(bad)[0]
    if not repair or bad.all(axis=0).any():  # a channel bad in every frame: nothing to keep
        column = c if columns is None else int(columns[c])
        raise DataFormatError(
            f"{source}: frame {f} (t = {f / fps:.3f} s): rotation channel in column {column} "
            f"is {float(degrees[f, c])!r} degrees; accepted: finite, |angle| <= "
            f"{MAX_ANGLE_DEG:g}. Fix the file, or read it with --repair (repair=True in "
            "Python) to interpolate it"
        )
    fixed = degrees.copy()
    frames = np.arange(degrees.shape[0])
    for col in np.flatnonzero(bad.any(axis=0)):
        out = bad[:, col]
        fixed[out, col] = np.interp(frames[out], frames[~out], degrees[~out, col])
    _warn_repaired(source, np.flatnonzero(bad.any(axis=1)), "rotation")
    return fixed


def _warn_repaired(source: str, frames: np.ndarray, what: str = "") -> None:
    shown = ", ".join(map(str, frames[:10])) + (" ..." if len(frames) > 10 else "")
    kind = f" {what}" if what else ""
    warnings.warn(
        f"{source}: {len(frames)} impossible{kind} frame(s) replaced by interpolation: {shown}",
        RepairedDataWarning,
        stacklevel=4,
    )


def impossible_frames(positions: np.ndarray, fps: float, gaps: bool = False) -> np.ndarray:
    """Frames of ``positions`` (F, ..., 3), metres, that no human motion can produce.

    A frame is impossible if a value is non-finite (NaN allowed where ``gaps``), a point
    is beyond :data:`MAX_EXTENT_M`, or a point moved faster than :data:`MAX_SPEED_M_S`
    since the last possible frame (so a single spike marks one frame, not two).

    Returns
    -------
    ndarray of bool, shape (F,)
    """
    F = positions.shape[0]
    pts = positions.reshape(F, -1, 3)
    finite = np.isfinite(pts)
    bad_value = ~(finite | np.isnan(pts)) if gaps else ~finite
    with np.errstate(invalid="ignore"):
        far = np.abs(np.where(finite, pts, 0.0)).max(axis=(1, 2)) > MAX_EXTENT_M
    bad = bad_value.any(axis=(1, 2)) | far
    if F > 1 and not bad.any():  # every frame possible so far: last is always f - 1
        step = np.fmax.reduce(np.abs(np.diff(pts, axis=0)).reshape(F - 1, -1), axis=1)
        if np.all(np.nan_to_num(step, nan=0.0) <= MAX_SPEED_M_S * 1 / fps):
            return bad  # (the frame loop below gives the same where a speed is exceeded)
    last = None
    for f in range(F):
        if bad[f]:
            continue
        if last is not None:
            step = np.abs(pts[f] - pts[last])
            with np.errstate(invalid="ignore"):
                moved = np.nanmax(step) if np.isfinite(step).any() else 0.0
            if moved > MAX_SPEED_M_S * (f - last) / fps:
                bad[f] = True
                continue
        last = f
    return bad


def check_positions(
    source: str,
    positions: np.ndarray,
    fps: float,
    what: str = "a point",
    gaps: bool = False,
    repair: bool = False,
) -> np.ndarray:
    """Refuse (or repair) impossible frames of ``positions`` (F, ..., 3), metres.

    Parameters
    ----------
    source : str
        File name for the message.
    positions : ndarray, shape (F, ..., 3)
    fps : float
        Frame rate, Hz.
    what : str
        What the points are, for the message (``"the root"``, ``"a marker"``).
    gaps : bool
        NaN marks a gap (C3D), not an error.
    repair : bool
        Replace impossible frames by linear interpolation and warn, instead of raising
        (also inside :func:`repairing`).

    Returns
    -------
    ndarray
        ``positions``, repaired if asked.

    Raises
    ------
    DataFormatError
        Naming the first impossible frame and what is wrong with it.
    """
    bad = impossible_frames(positions, fps, gaps)
    if not bad.any():
        return positions
    repair = repair_asked(repair)
    frames = np.flatnonzero(bad)
    if not repair or bad.all():
        f = frames[0]
        all_pts = positions.reshape(positions.shape[0], -1, 3)
        pts, prev = all_pts[f], all_pts[f - 1] if f > 0 else np.zeros_like(all_pts[f])
        with np.errstate(invalid="ignore"):
            score = np.abs(pts - prev).max(axis=1)
        score[np.isinf(pts).any(axis=1)] = np.inf
        score[np.isnan(score)] = -1.0 if gaps else np.inf
        value = pts[int(np.argmax(score))]
        shown = [round(float(v), 3) for v in value]  # (numpy's round overflows at 1e308)
        raise DataFormatError(
            f"{source}: frame {f} (t = {f / fps:.3f} s): {what} at {shown} "
            f"m is physically impossible (non-finite, beyond {MAX_EXTENT_M:g} m, or faster "
            f"than {MAX_SPEED_M_S:g} m/s); {len(frames)} such frame(s). Fix the file, or read "
            "it with --repair (repair=True in Python) to interpolate them"
        )
    good = np.flatnonzero(~bad)
    flat = positions.reshape(positions.shape[0], -1).copy()
    for col in range(flat.shape[1]):
        flat[frames, col] = np.interp(frames, good, flat[good, col])
    _warn_repaired(source, frames)
    return flat.reshape(positions.shape)
