"""Compiled pair work of the navigation dynamics (numba; DESIGN.md 5, eqs. 5.9-5.11).

The neighbour search and the repellers of every unordered pair of avatars within
the cut-off, in one pass each, without the temporary arrays per pair that the
array form needs. :mod:`synergy_core.crowd.navigation` holds the definitions;
``tests/test_navigation_kernels.py`` checks these kernels against them.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def unordered_pairs(pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Unordered pairs (a, b) of points (N, 2) closer than ``radius`` (each pair once),
    and the smallest distance between the points of a pair (``inf`` without pairs).

    Points are sorted into square cells of side ``radius`` (cell keys row by row),
    and each point is compared with the points after it in its own and the eight
    surrounding cells, found by binary search in the sorted keys: O(N log N + pairs).
    """
    n = pos.shape[0]
    cx = np.empty(n, np.int64)
    cz = np.empty(n, np.int64)
    for p in range(n):
        cx[p] = np.int64(np.floor(pos[p, 0] / radius))
        cz[p] = np.int64(np.floor(pos[p, 1] / radius))
    zmin = cz.min() - 1
    width = cz.max() - zmin + 2
    keys = (cx - cx.min() + 1) * width + (cz - zmin)
    order = np.argsort(keys, kind="mergesort")
    sk = keys[order]
    sp = np.empty((n, 2))
    for q in range(n):
        sp[q, 0] = pos[order[q], 0]
        sp[q, 1] = pos[order[q], 1]
    ranges = np.empty((n, 3, 2), np.int64)  # candidates of point p: 3 runs of sorted points
    total = 0
    for p in range(n):
        for row in range(3):
            k = sk[p] + (row - 1) * width
            lo = max(np.searchsorted(sk, k - 1), p + 1)
            hi = np.searchsorted(sk, k + 1, side="right")
            ranges[p, row, 0] = lo
            ranges[p, row, 1] = hi
            total += max(hi - lo, 0)
    a = np.empty(total, np.int64)
    b = np.empty(total, np.int64)
    r2 = radius * radius
    nearest = np.inf
    m = 0
    for p in range(n):
        x, z = sp[p, 0], sp[p, 1]
        for row in range(3):
            for q in range(ranges[p, row, 0], ranges[p, row, 1]):
                dx = sp[q, 0] - x
                dz = sp[q, 1] - z
                d2 = dx * dx + dz * dz
                if d2 <= r2:
                    a[m] = order[p]
                    b[m] = order[q]
                    m += 1
                    nearest = min(nearest, d2)
    return a[:m], b[:m], np.sqrt(nearest)


@nb.njit(cache=True)
def nearest_pair_distance(pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between the points of the pairs (a, b), ``inf`` without pairs."""
    best = np.inf
    for e in range(a.shape[0]):
        dx = pos[b[e], 0] - pos[a[e], 0]
        dz = pos[b[e], 1] - pos[a[e], 1]
        best = min(best, dx * dx + dz * dz)
    return np.sqrt(best)


@nb.njit(cache=True, inline="always")
def _repeller(cos_psi, sin_psi, vx, vz, inv_norm, inv_2w2, distance_term):
    """Eq. 5.9 for an obstacle in floor direction (vx, vz), ``inv_norm = 1 / |(vx, vz)|``.

    ``psi = phi - pass_bias``; the offset ``delta = wrap(bearing + pass_bias - phi)``
    has ``cos(delta) = (vx cos psi - vz sin psi) / norm`` and ``sin(delta) = -(vz cos
    psi + vx sin psi) / norm``, so the cut at ``|delta| >= pi / 2`` is ``cos(delta) <=
    0`` and delta itself is ``atan(sin / cos)``. ``inv_2w2 = 1 / (2 w^2)`` for the
    angular width w, ``distance_term = d^2 / (2 s_d^2)``.
    """
    c = vx * cos_psi - vz * sin_psi
    if c <= 0.0:
        return 0.0
    s = -vz * cos_psi - vx * sin_psi
    delta = np.arctan(s / c)
    return -(s * inv_norm) * np.exp(-(delta * delta) * inv_2w2 - distance_term)


@nb.njit(cache=True)
def heading_terms(
    phi, pos, vel, a, b, sigma_phi, sigma_d, avoid_range, predict_range, pass_bias,
    body_radius, avoid, predict,
):
    """Sums over neighbours of h_avoid (5.9) and h_pcoll (5.11) per avatar, both (N,).

    Same definitions as :func:`~synergy_core.crowd.navigation.avoid_avatars` and
    :func:`~synergy_core.crowd.navigation.predict_collisions`; ``avoid`` and
    ``predict`` switch the two terms on. Pairs farther apart than ``predict_range``
    (a neighbour list's spare pairs) are skipped. Distances are compared squared, so
    square roots and divisions are taken only where a term needs them.
    """
    n = phi.shape[0]
    h_avoid = np.zeros(n)
    h_pred = np.zeros(n)
    cos_psi = np.cos(phi - pass_bias)
    sin_psi = np.sin(phi - pass_bias)
    inv = 1.0 / (2.0 * sigma_d * sigma_d)
    inv_2w2_pred = 1.0 / (2.0 * sigma_phi * sigma_phi)
    avoid2 = avoid_range * avoid_range
    predict2 = predict_range * predict_range
    for e in range(a.shape[0]):
        i, j = a[e], b[e]
        dx = pos[j, 0] - pos[i, 0]
        dz = pos[j, 1] - pos[i, 1]
        d2 = dx * dx + dz * dz
        if d2 > predict2:  # a neighbour list's pair beyond the cut-off
            continue
        if avoid and d2 <= avoid2:
            dist = np.sqrt(d2)
            # angular half-width of two body radii at this distance, added to s_phi
            w = sigma_phi + np.arcsin(min(max(2.0 * body_radius / max(dist, 1e-9), 0.0), 1.0))
            inv_2w2 = 1.0 / (2.0 * w * w)
            term = d2 * inv
            inv_d = 1.0 / dist
            h_avoid[i] += _repeller(cos_psi[i], sin_psi[i], dx, dz, inv_d, inv_2w2, term)
            h_avoid[j] += _repeller(cos_psi[j], sin_psi[j], -dx, -dz, inv_d, inv_2w2, term)
        if not predict:
            continue
        vx = vel[j, 0] - vel[i, 0]
        vz = vel[j, 1] - vel[i, 1]
        vd = vx * dx + vz * dz
        vv = vx * vx + vz * vz
        if vd < 0 and vv > 1e-12:  # approaching: closest approach after tau
            tau = -vd / vv
            mx = dx + vx * tau
            mz = dz + vz * tau
            miss2 = mx * mx + mz * mz
            if miss2 <= predict2:
                term = miss2 * inv
                ax = dx + vel[j, 0] * tau
                az = dz + vel[j, 1] * tau
                inv_n = 1.0 / np.sqrt(ax * ax + az * az)
                h_pred[i] += _repeller(cos_psi[i], sin_psi[i], ax, az, inv_n, inv_2w2_pred, term)
                bx = vel[i, 0] * tau - dx
                bz = vel[i, 1] * tau - dz
                inv_n = 1.0 / np.sqrt(bx * bx + bz * bz)
                h_pred[j] += _repeller(cos_psi[j], sin_psi[j], bx, bz, inv_n, inv_2w2_pred, term)
    return h_avoid, h_pred


@nb.njit(cache=True)
def lane_clearance_min(heading, pos, a, b, radius, lane_half_width):
    """Per avatar (N,), the smallest forward distance to another avatar in its walking
    lane among the pairs closer than ``radius`` (``inf`` if none); as
    :func:`~synergy_core.crowd.navigation.lane_clearance` over both orders of each pair."""
    n = heading.shape[0]
    clear = np.full(n, np.inf)
    ex = np.cos(heading)
    ez = -np.sin(heading)
    r2 = radius * radius
    for e in range(a.shape[0]):
        i, j = a[e], b[e]
        dx = pos[j, 0] - pos[i, 0]
        dz = pos[j, 1] - pos[i, 1]
        if dx * dx + dz * dz > r2:
            continue
        ahead = dx * ex[i] + dz * ez[i]
        if ahead > 0 and abs(dx * ez[i] - dz * ex[i]) < lane_half_width and ahead < clear[i]:
            clear[i] = ahead
        ahead = -dx * ex[j] - dz * ez[j]
        if ahead > 0 and abs(dx * ez[j] - dz * ex[j]) < lane_half_width and ahead < clear[j]:
            clear[j] = ahead
    return clear
