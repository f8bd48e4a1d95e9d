"""Compiled pair work of the navigation dynamics (numba; DESIGN.md 5, eqs. 5.9-5.11).

The neighbour search and the repellers of every unordered pair of avatars within
the cut-off, in one pass each over blocks of pairs, without the temporary arrays per
pair that the array form needs; the repellers' transcendental functions are numpy's
vectorised ones. :mod:`synergy_core.crowd.navigation` holds the definitions;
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
def pairs_within(pos: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float):
    """The pairs (a, b) whose points (N, 2) are at most ``radius`` apart, in order."""
    keep = np.empty(a.shape[0], np.bool_)
    r2 = radius * radius
    for e in range(a.shape[0]):
        dx = pos[b[e], 0] - pos[a[e], 0]
        dz = pos[b[e], 1] - pos[a[e], 1]
        keep[e] = dx * dx + dz * dz <= r2
    return a[keep], b[keep]


@nb.njit(cache=True)
def nearest_pair_distance(pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between the points of the pairs (a, b), ``inf`` without pairs."""
    best = np.inf
    for e in range(a.shape[0]):
        dx = pos[b[e], 0] - pos[a[e], 0]
        dz = pos[b[e], 1] - pos[a[e], 1]
        best = min(best, dx * dx + dz * dz)
    return np.sqrt(best)


#: Pairs per block of :func:`heading_terms`: the block's obstacle arrays (at most two
#: per pair, six arrays) stay in the core's cache between the compiled pass and numpy's.
BLOCK = 16384


@nb.njit(cache=True, inline="always")
def _ahead(slot, step, t, cos_psi, sin_psi, vx, vz, inv_norm, half, d2, out):
    """Record eq. 5.9's repeller of avatar ``t`` for an obstacle in floor direction
    (vx, vz), ``inv_norm = 1 / |(vx, vz)|``, if it is ahead; the next free slot.

    ``psi = phi - pass_bias``; the offset ``delta = wrap(bearing + pass_bias - phi)``
    has ``cos(delta) = c / norm``, ``c = vx cos psi - vz sin psi``, and ``sin(delta) =
    s / norm``, ``s = -(vz cos psi + vx sin psi)``: the cut at ``|delta| >= pi / 2`` is
    ``c <= 0``, and otherwise ``delta = atan(s / c)``. ``out`` holds, per obstacle, the
    avatar, ``s / c``, the amplitude ``-s / norm``, the sine of the angular half-width
    (``half``) and the squared distance ``d2``.
    """
    c = vx * cos_psi - vz * sin_psi
    if c <= 0.0:
        return slot
    s = -vz * cos_psi - vx * sin_psi
    who, ratio, amp, width, dist2 = out
    who[slot] = t
    ratio[slot] = s / c
    amp[slot] = -s * inv_norm
    width[slot] = half
    dist2[slot] = d2
    return slot + step


@nb.njit(cache=True)
def obstacles(cos_psi, sin_psi, pos, vel, a, b, e0, e1, avoid_range, predict_range,
              body_radius, avoid, predict, out):  # fmt: skip
    """The repellers ahead of the pairs ``e0 <= e < e1``: those of h_avoid (5.9, pairs
    within ``avoid_range``) from slot 0 up, those of h_pcoll (5.11, approaching pairs
    whose closest approach misses by at most ``predict_range``) from the last slot down.

    Returns the number of h_avoid slots and the first h_pcoll slot. Pairs farther
    apart than ``predict_range`` (a neighbour list's spare pairs) are skipped.
    """
    avoid2 = avoid_range * avoid_range
    predict2 = predict_range * predict_range
    na = 0
    np_ = out[0].shape[0] - 1
    for e in range(e0, e1):
        i, j = a[e], b[e]
        dx = pos[j, 0] - pos[i, 0]
        dz = pos[j, 1] - pos[i, 1]
        d2 = dx * dx + dz * dz
        if d2 > predict2:
            continue
        if avoid and d2 <= avoid2:
            inv_d = 1.0 / np.sqrt(d2)
            # sine of the angular half-width of two body radii at this distance
            half = min(max(2.0 * body_radius * inv_d, 0.0), 1.0)
            na = _ahead(na, 1, i, cos_psi[i], sin_psi[i], dx, dz, inv_d, half, d2, out)
            na = _ahead(na, 1, j, cos_psi[j], sin_psi[j], -dx, -dz, inv_d, half, d2, out)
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
                ax = dx + vel[j, 0] * tau  # j's predicted position, seen from i now
                az = dz + vel[j, 1] * tau
                inv_n = 1.0 / np.sqrt(ax * ax + az * az)
                np_ = _ahead(np_, -1, i, cos_psi[i], sin_psi[i], ax, az, inv_n, 0.0, miss2, out)
                bx = vel[i, 0] * tau - dx  # i's predicted position, seen from j now
                bz = vel[i, 1] * tau - dz
                inv_n = 1.0 / np.sqrt(bx * bx + bz * bz)
                np_ = _ahead(np_, -1, j, cos_psi[j], sin_psi[j], bx, bz, inv_n, 0.0, miss2, out)
    return na, np_ + 1


@nb.njit(cache=True)
def _scatter(h, who, value):
    """``h[who[k]] += value[k]`` for every k (repeated avatars add up)."""
    for k in range(who.shape[0]):
        h[who[k]] += value[k]


def _add_repellers(h, obstacle, sigma_phi, inv_2sd2, widened, work, value):
    """Add each recorded obstacle's ``-(s / norm) exp(-delta^2 / (2 w^2) - d^2 / (2
    s_d^2))`` to its avatar's sum ``h``; ``w = s_phi + asin(half)`` if ``widened`` else
    ``s_phi``. numpy's vectorised arctan, arcsin and exp, in the given buffers."""
    who, ratio, amp, half, dist2 = obstacle
    np.arctan(ratio, out=value)
    np.multiply(value, value, out=value)  # delta^2
    if widened:
        np.arcsin(half, out=work)
        work += sigma_phi
        np.multiply(work, work, out=work)
        work *= 2.0
        np.divide(value, work, out=value)
    else:
        value *= 1.0 / (2.0 * sigma_phi * sigma_phi)
    np.multiply(dist2, inv_2sd2, out=work)
    value += work
    np.negative(value, out=value)
    np.exp(value, out=value)
    value *= amp
    _scatter(h, who, value)


def heading_terms(
    phi, pos, vel, a, b, sigma_phi, sigma_d, avoid_range, predict_range, pass_bias,
    body_radius, avoid, predict,
):  # fmt: skip
    """Sums over neighbours of h_avoid (5.9) and h_pcoll (5.11) per avatar, both (N,).

    Same definitions as :func:`~synergy_core.crowd.navigation.avoid_avatars` and
    :func:`~synergy_core.crowd.navigation.predict_collisions`; ``avoid`` and
    ``predict`` switch the two terms on. The pairs are taken in blocks of
    :data:`BLOCK`: a compiled pass records the repellers ahead (:func:`obstacles`),
    then numpy evaluates them with its vectorised arctan, arcsin and exp (about five
    times faster than one libm call per pair) and they are summed per avatar.
    """
    n = phi.shape[0]
    h_avoid, h_pred = np.zeros(n), np.zeros(n)
    cos_psi, sin_psi = np.cos(phi - pass_bias), np.sin(phi - pass_bias)
    m = 2 * min(BLOCK, a.shape[0])
    out = (np.empty(m, np.int64), np.empty(m), np.empty(m), np.empty(m), np.empty(m))
    work, value = np.empty(m), np.empty(m)
    inv_2sd2 = 1.0 / (2.0 * sigma_d * sigma_d)
    for e0 in range(0, a.shape[0], BLOCK):
        na, first = obstacles(cos_psi, sin_psi, pos, vel, a, b, e0, min(e0 + BLOCK, a.shape[0]),
                              float(avoid_range), float(predict_range), float(body_radius),
                              bool(avoid), bool(predict), out)  # fmt: skip
        avoided = tuple(x[:na] for x in out)
        _add_repellers(h_avoid, avoided, sigma_phi, inv_2sd2, True, work[:na], value[:na])
        predicted = tuple(x[first:] for x in out)
        _add_repellers(h_pred, predicted, sigma_phi, inv_2sd2, False, work[first:], value[first:])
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
