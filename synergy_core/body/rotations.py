"""Rotation conversions, vectorised over any leading axes.

Conventions
-----------
- Rotation matrices act on column vectors: ``p_world = R @ p_local``.
- Quaternions are scalar-first ``(w, x, y, z)``.
- Rotation vectors (axis-angle) are ``theta * axis`` with ``theta`` in radians
  (DESIGN.md 1, thesis 4.1.2.2). Euler angles appear only when reading or writing
  BVH files, never as a representation for learning (gimbal lock).
"""

from __future__ import annotations

import numpy as np

_AXES = {"X": 0, "Y": 1, "Z": 2}


def axis_angle_matrix(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about a coordinate axis.

    Parameters
    ----------
    axis : {"X", "Y", "Z"}
    angle : ndarray, shape (...)
        Angles in radians.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i = _AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (the BVH convention) to rotation matrices.

    ``order="ZXY"`` with angles ``(a, b, c)`` gives ``Rz(a) @ Rx(b) @ Ry(c)``.

    Parameters
    ----------
    angles : ndarray, shape (..., k)
        Angles in radians, one column per letter of ``order``.
    order : str
        Axis letters, e.g. ``"ZXY"``; 1 to 3 letters.
    """
    angles = np.asarray(angles, dtype=float)
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for n, axis in enumerate(order):
        # out @ axis_angle_matrix(axis, a) changes two columns only (j, k after the axis)
        i = _AXES[axis]
        j, k = (i + 1) % 3, (i + 2) % 3
        c, s = np.cos(angles[..., n, None]), np.sin(angles[..., n, None])
        col_j, col_k = out[..., :, j], out[..., :, k]
        out[..., :, j], out[..., :, k] = c * col_j + s * col_k, c * col_k - s * col_j
    return out


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix` for a 3-letter order of distinct axes.

    Returns angles in radians, shape (..., 3); the middle angle lies in
    [-pi/2, pi/2] (Tait-Bryan).
    """
    i, j, k = (_AXES[a] for a in order)
    if len({i, j, k}) != 3:
        raise ValueError(f"Euler order {order!r} must use three distinct axes")
    # sign of the permutation (i, j, k): +1 for cyclic orders
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    R = np.asarray(R, dtype=float)
    b = np.arcsin(np.clip(sign * R[..., i, k], -1.0, 1.0))
    a = np.arctan2(-sign * R[..., j, k], R[..., k, k])
    c = np.arctan2(-sign * R[..., i, j], R[..., i, i])
    # near gimbal lock, put the whole rotation into the first angle
    lock = np.abs(np.cos(b)) < 1e-9
    if np.any(lock):
        a = np.where(lock, np.arctan2(sign * R[..., k, j], R[..., j, j]), a)
        c = np.where(lock, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(w, x, y, z)``, shape (..., 4), to matrices (..., 3, 3).

    The quaternion is normalised first.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    """Rotation vectors, shape (..., 3), to matrices (..., 3, 3) (Rodrigues).

    ``R = I + a K + b K^2`` with ``K`` the skew matrix of ``v``, ``theta = |v|``,
    ``a = sin(theta)/theta``, ``b = (1 - cos(theta))/theta^2`` (Taylor series below
    1e-4 rad, accurate to machine precision everywhere).
    """
    v = np.asarray(v, dtype=float)
    return rodrigues(v[..., 0], v[..., 1], v[..., 2])


def rodrigues(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """:func:`rotvec_to_matrix` from the three components, each of shape (...).

    Written out per matrix entry (``K^2 = v v^T - theta^2 I``): several times faster
    than stacking skew matrices, which matters for the many small rotations of a
    crowd, and it accepts component arrays in any memory layout.
    """
    t2 = x * x + y * y + z * z
    small = t2 < 1e-8
    t = np.sqrt(np.where(small, 1.0, t2))
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(t)) / (t * t))
    out = np.empty(np.shape(x) + (3, 3))
    d = 1.0 - b * t2
    bx, by, bz = b * x, b * y, b * z
    ax, ay, az = a * x, a * y, a * z
    out[..., 0, 0] = d + bx * x
    out[..., 1, 1] = d + by * y
    out[..., 2, 2] = d + bz * z
    bxy, bxz, byz = bx * y, bx * z, by * z
    out[..., 0, 1] = bxy - az
    out[..., 1, 0] = bxy + az
    out[..., 0, 2] = bxz + ay
    out[..., 2, 0] = bxz - ay
    out[..., 1, 2] = byz - ax
    out[..., 2, 1] = byz + ax
    return out


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to rotation vectors (..., 3), angle in [0, pi].

    Goes through the quaternion (Shepperd's method), which is accurate near 0
    and near pi.
    """
    q = matrix_to_quat(R)
    # w >= 0 so that the angle lies in [0, pi]
    q = np.where(q[..., :1] < 0, -q, q)
    w = q[..., 0]
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1)
    theta = 2 * np.arctan2(s, w)
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), theta / np.where(small, 1.0, s))
    return xyz * scale[..., None]


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to unit quaternions ``(w, x, y, z)``."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    # candidate 4*q_i^2 for each component; pick the largest for stability
    cand = np.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    r21_12, r02_20, r10_01 = (
        R[..., 2, 1] - R[..., 1, 2],
        R[..., 0, 2] - R[..., 2, 0],
        R[..., 1, 0] - R[..., 0, 1],
    )
    r21p12, r02p20, r10p01 = (
        R[..., 2, 1] + R[..., 1, 2],
        R[..., 0, 2] + R[..., 2, 0],
        R[..., 1, 0] + R[..., 0, 1],
    )
    rows = [
        np.stack([cand[..., 0], r21_12, r02_20, r10_01], -1),
        np.stack([r21_12, cand[..., 1], r10p01, r02p20], -1),
        np.stack([r02_20, r10p01, cand[..., 2], r21p12], -1),
        np.stack([r10_01, r02p20, r21p12, cand[..., 3]], -1),
    ]
    for n in range(4):
        sel = best == n
        if np.any(sel):
            q[sel] = rows[n][sel] / (2 * np.sqrt(cand[..., n][sel]))[..., None]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def unwrap_rotvec(v: np.ndarray, axis: int = 0) -> np.ndarray:
    """Make rotation-vector tracks continuous over time (DESIGN.md 1).

    A rotation vector ``v`` and ``v + 2*pi*k*v/|v|`` (integer k) describe the same
    rotation. Frame by frame, pick the equivalent vector closest to the previous
    frame's choice, so that joint-angle curves have no sign or length flips.

    Parameters
    ----------
    v : ndarray, shape (..., 3)
        Rotation vectors; time runs along ``axis``.
    axis : int
        The time axis (must not be the last one).
    """
    v = np.moveaxis(np.array(v, dtype=float), axis, 0)
    out = v.copy()
    for t in range(1, v.shape[0]):
        cur = v[t]
        theta = np.linalg.norm(cur, axis=-1, keepdims=True)
        unit = np.where(theta > 1e-12, cur / np.where(theta > 1e-12, theta, 1.0), 0.0)
        # the equivalent vectors are (theta + 2*pi*k) * unit: choose k that minimises the
        # distance to the previous frame; the best k is near the projection.
        proj = np.sum(out[t - 1] * unit, axis=-1, keepdims=True)
        k0 = np.round((proj - theta) / (2 * np.pi))
        best = cur
        best_d = np.full(theta.shape, np.inf)
        for dk in (-1.0, 0.0, 1.0):
            cand = (theta + 2 * np.pi * (k0 + dk)) * unit
            d = np.sum((cand - out[t - 1]) ** 2, axis=-1, keepdims=True)
            best = np.where(d < best_d, cand, best)
            best_d = np.minimum(d, best_d)
        out[t] = best
    return np.moveaxis(out, 0, axis)
