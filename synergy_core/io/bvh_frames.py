"""Compiled parts of the BVH reader (numba): the ``MOTION`` block and the Euler rotations.

:func:`parse_frames` reads each value as a decimal ``m * 10^e`` with an integer mantissa
below 2^53 and ``|e| <= 22``; then ``m * 10^e`` (or ``m / 10^-e``) is one correctly
rounded operation on two exact doubles, so the result is the double ``strtod`` gives
(Clinger's fast path). Anything else (more digits, a far exponent, ``nan``, a stray byte,
a line with the wrong number of values, the wrong number of lines) returns ``ok = False``,
and :func:`synergy_core.io.bvh.read_bvh` reads the block with its checked text reader,
which names the line at fault.

:func:`euler_rotations` takes, frame by frame, the sines and cosines of all the frame's
rotation channels in one loop that the compiler vectorises (:func:`sincos_degrees`),
then multiplies each joint's axis rotations out in registers. The angle is reduced in
degrees, ``x = 90 q + r`` with ``|r| <= 45`` (exact in floating point, as Julia's
``sind``/``cosd`` do), and ``r`` in radians goes through fdlibm's kernel polynomials for
sine and cosine on [-pi/4, pi/4] (``k_sin.c``, ``k_cos.c``, as musl's ``__sin`` and
``__cos``; error below 1 ulp there). The values differ from ``np.sin(np.deg2rad(x))``
by at most a few 1e-16 (libm's result carries the rounding of ``deg2rad`` of a large
angle; the reduction in degrees has none), and multiples of 90 degrees give exact
zeros and ones. libm's scalar ``sin`` and ``cos`` took about 6 of the 7.5 ms that the long
take's rotations took.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_POW10 = np.array([10.0**k for k in range(23)])  # all exact doubles
_MAX_MANTISSA = 2**53
_MAX_DIGITS = 18  # a mantissa of 18 digits fits int64; the 2^53 bound is checked after

# fdlibm k_sin.c / k_cos.c: sin(t) ~ t + S1 t^3 + ... and cos(t) ~ 1 - t^2/2 + C1 t^4 + ...
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@nb.njit(cache=True)
def parse_frames(buf: np.ndarray, frames: int, n_channels: int) -> tuple[np.ndarray, bool]:
    """Values (frames, n_channels) of the frame lines in ``buf`` (uint8), and whether the
    fast exact parse succeeded (blank lines are skipped)."""
    out = np.empty((frames, n_channels))
    flat = out.reshape(-1)
    pow10 = _POW10
    n = buf.shape[0]
    row = col = i = 0
    while True:
        while i < n:  # separators (space and control bytes); a newline ends a frame line
            c = buf[i]
            if c > 32:
                break
            if c == 10 and col:
                if col != n_channels:
                    return out, False
                row += 1
                col = 0
            i += 1
        if i >= n:
            break
        if row >= frames or col >= n_channels:
            return out, False
        c = buf[i]
        negative = c == 45  # '-'
        i += np.int64(negative or c == 43)  # '+'
        mantissa = n_digits = 0
        dot = -1  # digits before the '.'
        while i < n:
            d = np.int64(buf[i]) - 48
            if 0 <= d <= 9:
                mantissa = mantissa * 10 + d
                n_digits += 1
            elif d == -2 and dot < 0:  # '.'
                dot = n_digits
            else:
                break
            i += 1
        if n_digits == 0 or n_digits > _MAX_DIGITS:
            return out, False
        exp10 = dot - n_digits if dot >= 0 else 0
        if i < n and buf[i] > 32:  # only an exponent may follow
            if buf[i] != 101 and buf[i] != 69:  # 'e', 'E'
                return out, False
            i += 1
            sign = 1
            if i < n and (buf[i] == 45 or buf[i] == 43):
                sign = -1 if buf[i] == 45 else 1
                i += 1
            e = 0
            start = i
            while i < n and 48 <= buf[i] <= 57 and e < 1000:
                e = e * 10 + (np.int64(buf[i]) - 48)
                i += 1
            if i == start or (i < n and buf[i] > 32):
                return out, False
            exp10 += sign * e
        if mantissa >= _MAX_MANTISSA or exp10 < -22 or exp10 > 22:
            return out, False
        value = float(mantissa)
        value = value * pow10[exp10] if exp10 >= 0 else value / pow10[-exp10]
        flat[row * n_channels + col] = -value if negative else value
        col += 1
    if col:
        if col != n_channels:
            return out, False
        row += 1
    return out, row == frames


@nb.njit(cache=True, fastmath={"contract"})
def sincos_degrees(degrees: np.ndarray, sin: np.ndarray, cos: np.ndarray) -> None:
    """Sine and cosine of ``degrees`` (N,) into ``sin`` and ``cos`` (N,)."""
    for n in range(degrees.shape[0]):
        x = degrees[n]
        q = np.rint(x * (1.0 / 90.0))  # quadrant; |r| <= 45 (+ a rounding)
        t = (x - 90.0 * q) * (np.pi / 180.0)  # x - 90 q is exact
        z = t * t
        w = z * z
        r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
        s = t + z * t * (_S1 + z * r)
        r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
        h = 0.5 * z
        w = 1.0 - h
        c = w + (((1.0 - w) - h) + z * r)
        quadrant = np.int64(q)
        odd = (quadrant & 1) == 1  # sin(90 + r) = cos r, cos(90 + r) = -sin r, ...
        s, c = (c, s) if odd else (s, c)
        sin[n] = -s if quadrant & 2 else s
        cos[n] = -c if (quadrant + 1) & 2 else c


@nb.njit(cache=True)
def euler_rotations(values: np.ndarray, columns: np.ndarray, axes: np.ndarray,
                    starts: np.ndarray, joints: np.ndarray, limit: float,
                    rotations: np.ndarray) -> int:  # fmt: skip
    """Write the intrinsic Euler rotations of ``joints`` into ``rotations`` (F, J, 3, 3).

    ``values`` (F, C) holds the channels in degrees. Joint ``joints[q]`` turns about
    the axes ``axes[starts[q]:starts[q + 1]]`` (0 x, 1 y, 2 z) in order, by the angles
    in those ``columns`` of ``values``, as
    :func:`synergy_core.body.rotations.euler_to_matrix`: each axis rotation changes
    two columns of the product so far (``R @ R_x`` changes the y and z columns).

    Returns
    -------
    int
        ``-1``, or the first frame with an angle that is not within +-``limit``
        (its rotations are not to be used).
    """
    n_angles = columns.shape[0]
    angles, sin, cos = np.empty(n_angles), np.empty(n_angles), np.empty(n_angles)
    for f in range(values.shape[0]):
        within = True
        for n in range(n_angles):
            angles[n] = values[f, columns[n]]
            within &= abs(angles[n]) <= limit  # (False for NaN)
        if not within:
            return f
        sincos_degrees(angles, sin, cos)  # one frame's angles: vectorised
        for q in range(joints.shape[0]):
            r00 = r11 = r22 = 1.0
            r01 = r02 = r10 = r12 = r20 = r21 = 0.0
            for n in range(starts[q], starts[q + 1]):
                s, c = sin[n], cos[n]
                if axes[n] == 0:  # columns y, z
                    r01, r02 = c * r01 + s * r02, c * r02 - s * r01
                    r11, r12 = c * r11 + s * r12, c * r12 - s * r11
                    r21, r22 = c * r21 + s * r22, c * r22 - s * r21
                elif axes[n] == 1:  # columns z, x
                    r02, r00 = c * r02 + s * r00, c * r00 - s * r02
                    r12, r10 = c * r12 + s * r10, c * r10 - s * r12
                    r22, r20 = c * r22 + s * r20, c * r20 - s * r22
                else:  # columns x, y
                    r00, r01 = c * r00 + s * r01, c * r01 - s * r00
                    r10, r11 = c * r10 + s * r11, c * r11 - s * r10
                    r20, r21 = c * r20 + s * r21, c * r21 - s * r20
            out = rotations[f, joints[q]]
            out[0, 0], out[0, 1], out[0, 2] = r00, r01, r02
            out[1, 0], out[1, 1], out[1, 2] = r10, r11, r12
            out[2, 0], out[2, 1], out[2, 2] = r20, r21, r22
    return -1
