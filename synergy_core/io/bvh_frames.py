"""Compiled parse of a BVH ``MOTION`` block (numba), exact or not at all.

Each value is read as a decimal ``m * 10^e`` with an integer mantissa below 2^53 and
``|e| <= 22``; then ``m * 10^e`` (or ``m / 10^-e``) is one correctly rounded operation
on two exact doubles, so the result is the double ``strtod`` gives (Clinger's fast
path). Anything else (more digits, a far exponent, ``nan``, a stray byte, a line with
the wrong number of values, the wrong number of lines) returns ``ok = False``, and
:func:`synergy_core.io.bvh.read_bvh` reads the block with its checked text reader,
which names the line at fault.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_POW10 = np.array([10.0**k for k in range(23)])  # all exact doubles
_MAX_MANTISSA = 2**53


@nb.njit(cache=True)
def parse_frames(buf: np.ndarray, frames: int, n_channels: int) -> tuple[np.ndarray, bool]:
    """Values (frames, n_channels) of the frame lines in ``buf`` (uint8), and whether the
    fast exact parse succeeded (blank lines are skipped)."""
    out = np.empty((frames, n_channels))
    pow10 = _POW10
    n = buf.shape[0]
    row = col = 0
    i = 0
    while i < n:
        c = buf[i]
        if c == 10:  # newline: a frame line ends
            if col:
                if col != n_channels:
                    return out, False
                row += 1
                col = 0
            i += 1
            continue
        if c <= 32:
            i += 1
            continue
        if row >= frames or col >= n_channels:
            return out, False
        negative = c == 45  # '-'
        if c == 45 or c == 43:
            i += 1
        mantissa = 0
        digits = exp10 = 0
        seen = False
        while i < n and 48 <= buf[i] <= 57:
            if digits or buf[i] != 48:
                digits += 1
                mantissa = mantissa * 10 + (buf[i] - 48)
            seen = True
            i += 1
            if digits > 17:
                return out, False
        if i < n and buf[i] == 46:  # '.'
            i += 1
            while i < n and 48 <= buf[i] <= 57:
                if digits or buf[i] != 48:
                    digits += 1
                    mantissa = mantissa * 10 + (buf[i] - 48)
                exp10 -= 1
                seen = True
                i += 1
                if digits > 17:
                    return out, False
        if not seen:
            return out, False
        if i < n and (buf[i] == 101 or buf[i] == 69):  # exponent
            i += 1
            sign = 1
            if i < n and (buf[i] == 45 or buf[i] == 43):
                sign = -1 if buf[i] == 45 else 1
                i += 1
            e = 0
            start = i
            while i < n and 48 <= buf[i] <= 57 and e < 1000:
                e = e * 10 + (buf[i] - 48)
                i += 1
            if i == start:
                return out, False
            exp10 += sign * e
        if i < n and buf[i] > 32:  # the value must end at a separator
            return out, False
        if mantissa >= _MAX_MANTISSA or exp10 < -22 or exp10 > 22:
            return out, False
        value = float(mantissa)
        value = value * pow10[exp10] if exp10 >= 0 else value / pow10[-exp10]
        out[row, col] = -value if negative else value
        col += 1
    if col:
        if col != n_channels:
            return out, False
        row += 1
    return out, row == frames


@nb.njit(cache=True)
def euler_rotations(values: np.ndarray, joints: np.ndarray, cols: np.ndarray, axes: np.ndarray,
                    rotations: np.ndarray) -> None:
    """Write the intrinsic Euler rotations of ``joints`` into ``rotations`` (F, J, 3, 3).

    ``values`` (F, C) holds the channels in degrees; joint ``joints[q]`` takes its angles
    from columns ``cols[q]`` about the axes ``axes`` (0 x, 1 y, 2 z) in order, as
    :func:`synergy_core.body.rotations.euler_to_matrix`: each axis rotation changes two
    columns of the product so far.
    """
    F = values.shape[0]
    to_rad = np.pi / 180.0
    for f in range(F):
        for q in range(joints.shape[0]):
            r = rotations[f, joints[q]]
            for a in range(3):
                for b in range(3):
                    r[a, b] = 1.0 if a == b else 0.0
            for n in range(axes.shape[0]):
                i = axes[n]
                j, k = (i + 1) % 3, (i + 2) % 3
                angle = values[f, cols[q, n]] * to_rad
                c, s = np.cos(angle), np.sin(angle)
                for a in range(3):
                    rj, rk = r[a, j], r[a, k]
                    r[a, j] = c * rj + s * rk
                    r[a, k] = c * rk - s * rj
