"""Compiled steps of the online synthesis (numba; DESIGN.md 3, 4).

One loop over the avatars per stage, with the same arithmetic as the array code it
replaces (``kernels="array"`` of :class:`~synergy_core.synthesis.generator.OnlineGenerator`
and :class:`~synergy_core.synthesis.propagation.FootPlanter`);
``tests/test_synthesis_kernels.py`` checks that both give the same angles and positions
to 1e-9:

- :func:`vdp_rk4`: one RK4 step of every avatar's Van der Pol oscillators (4.2, 4.8, 4.9);
- :func:`periodic_mixture`: the mixture 4.1 with the polar-table mapping 4.6, 4.7;
- :func:`heading_frame_fk`: forward kinematics in the heading frame (Rodrigues' formula);
- :func:`planter_step`: foot-planted propagation (thesis 5.1.2).
"""

from __future__ import annotations

import numba as nb
import numpy as np

PI = np.pi
TWO_PI = 2 * np.pi


@nb.njit(cache=True)
def periodic_mixture(osc, omega0, s00, s11, phi_cells, flat, n_r, r0, r1, n_t, stride,
                     means, weights):
    """``x_i = m_i + sum_j w_ij f_j(H_ij y_j)`` by the polar table, (N, D) radians.

    The arithmetic of :meth:`SynergyMapping.periodic_table_cells` (bilinear in radius
    and polar angle; the rotation by phi_ij a shift of the angle) for every avatar,
    DOF and periodic source, summed with the weights without an (N, D, P) array.
    ``s00, s11``: the diagonal of Sigma; ``flat``, ``stride``: the two-turn table.
    """
    N, D, n_p = phi_cells.shape
    out = np.empty((N, D))
    rscale = (n_r - 1) / (r1 - r0)
    tscale = n_t / TWO_PI
    vmax = n_r - 1 - 1e-9
    base = np.empty(n_p)
    fv = np.empty(n_p)
    for n in range(N):
        for j in range(n_p):
            z0 = osc[n, j, 0] * s00
            z1 = osc[n, j, 1] * (s11 / omega0[n])
            v = (np.hypot(z0, z1) - r0) * rscale
            v = min(max(v, 0.0), vmax)
            h = np.floor(v)
            fv[j] = v - h
            b = (j * n_r + h) * stride
            base[j] = b + (np.arctan2(z1, z0) + PI) * tscale
        for d in range(D):
            acc = 0.0
            for j in range(n_p):
                u = base[j] + phi_cells[n, d, j]
                cell = np.floor(u)
                fu = u - cell
                lo = np.int64(cell)
                f_lo = flat[lo]
                f_lo += (flat[lo + 1] - f_lo) * fu
                hi = lo + stride
                f_hi = flat[hi]
                f_hi += (flat[hi + 1] - f_hi) * fu
                f_lo += (f_hi - f_lo) * fv[j]
                acc += weights[n, d, j] * f_lo
            out[n, d] = means[n, d] + acc
    return out


@nb.njit(cache=True)
def heading_frame_fk(dofs, dof_axis, dof_row, row, parents, offsets, needs_global):
    """Joint positions (N, J, 3) in the heading frame from DOF angles (N, D).

    ``p_j = p_parent + G_parent o_j``, ``G_j = G_parent R_j`` with ``R_j`` from the
    rotation vector by Rodrigues' formula (:func:`synergy_core.body.rotations.rodrigues`);
    ``row``: row of each joint among the rotating joints (-1: none), ``dof_axis``,
    ``dof_row``: where each DOF goes.
    """
    N, D = dofs.shape
    J = parents.shape[0]
    n_rot = 0
    for j in range(J):
        if row[j] >= 0:
            n_rot += 1
    pos = np.empty((N, J, 3))
    comp = np.zeros((n_rot, 3))
    local = np.empty((n_rot, 3, 3))
    glob = np.empty((J, 3, 3))
    for n in range(N):
        comp[:] = 0.0
        for d in range(D):
            comp[dof_row[d], dof_axis[d]] = dofs[n, d]
        for r in range(n_rot):
            x, y, z = comp[r, 0], comp[r, 1], comp[r, 2]
            t2 = x * x + y * y + z * z
            if t2 < 1e-8:
                a = 1.0 - t2 / 6.0
                b = 0.5 - t2 / 24.0
            else:
                t = np.sqrt(t2)
                a = np.sin(t) / t
                b = (1.0 - np.cos(t)) / (t * t)
            dd = 1.0 - b * t2
            bx, by, bz = b * x, b * y, b * z
            ax, ay, az = a * x, a * y, a * z
            local[r, 0, 0] = dd + bx * x
            local[r, 1, 1] = dd + by * y
            local[r, 2, 2] = dd + bz * z
            bxy, bxz, byz = bx * y, bx * z, by * z
            local[r, 0, 1] = bxy - az
            local[r, 1, 0] = bxy + az
            local[r, 0, 2] = bxz + ay
            local[r, 2, 0] = bxz - ay
            local[r, 1, 2] = byz - ax
            local[r, 2, 1] = byz + ax
        glob[0] = local[row[0]]
        for c in range(3):
            pos[n, 0, c] = offsets[0, c]
        for j in range(1, J):
            p = parents[j]
            for c in range(3):
                pos[n, j, c] = pos[n, p, c] + (glob[p, c, 0] * offsets[j, 0]
                                               + glob[p, c, 1] * offsets[j, 1]
                                               + glob[p, c, 2] * offsets[j, 2])
            if needs_global[j]:
                lr = local[row[j]]
                for c in range(3):
                    for e in range(3):
                        glob[j, c, e] = (glob[p, c, 0] * lr[0, e] + glob[p, c, 1] * lr[1, e]
                                         + glob[p, c, 2] * lr[2, e])
    return pos


@nb.njit(cache=True)
def vdp_rk4(osc, dt, zeta_ratio, a, omega0, k, force):
    """One RK4 step of ``y'' + zeta (y^2 - a) y' + omega0^2 y = k sum_m (y_m' - y_l') + force``.

    Parameters
    ----------
    osc : ndarray, shape (N, P, 2)
        ``(y, y')`` of the P oscillators of each avatar.
    dt : float
        Seconds.
    zeta_ratio, a, k : float
        ``zeta / omega0``, the amplitude parameter and the velocity coupling (1/s).
    omega0 : ndarray, shape (N,)
        rad/s.
    force : ndarray, shape (N, P)
        External acceleration (noise, crowd coupling), rad/s^2.

    Returns
    -------
    ndarray, shape (N, P, 2)
    """
    N, P, _ = osc.shape
    out = np.empty_like(osc)
    y0 = np.empty(P)
    v0 = np.empty(P)
    ky = np.empty((4, P))
    kv = np.empty((4, P))
    ys = np.empty(P)
    vs = np.empty(P)
    for n in range(N):
        om = omega0[n]
        zeta = zeta_ratio * om
        om2 = om * om
        for p in range(P):
            y0[p] = osc[n, p, 0]
            v0[p] = osc[n, p, 1]
            ys[p] = y0[p]
            vs[p] = v0[p]
        for stage in range(4):
            vsum = 0.0
            for p in range(P):
                vsum += vs[p]
            for p in range(P):
                y, v = ys[p], vs[p]
                acc = -zeta * (y * y - a) * v - om2 * y
                if k != 0.0:
                    acc = acc + k * (vsum - P * v)
                acc = acc + force[n, p]
                ky[stage, p] = v
                kv[stage, p] = acc
            if stage < 3:
                h = 0.5 * dt if stage < 2 else dt
                for p in range(P):
                    ys[p] = y0[p] + h * ky[stage, p]
                    vs[p] = v0[p] + h * kv[stage, p]
        for p in range(P):
            out[n, p, 0] = y0[p] + (dt / 6.0) * (ky[0, p] + 2.0 * (ky[1, p] + ky[2, p]) + ky[3, p])
            out[n, p, 1] = v0[p] + (dt / 6.0) * (kv[0, p] + 2.0 * (kv[1, p] + kv[2, p]) + kv[3, p])
    return out


@nb.njit(cache=True)
def planter_step(local, feet, flat_slope, started, heading, translation, stance, anchor_world,
                 anchor_point, foot_yaw_prev, flat_prev):
    """One step of :meth:`FootPlanter.step` for every avatar; the state arrays (heading,
    translation, stance, anchor_world, anchor_point, foot_yaw_prev, flat_prev) are
    updated in place. Returns the world joint positions (N, J, 3)."""
    N, J, _ = local.shape
    world = np.empty_like(local)
    pts = np.empty((2, 2, 3))
    fy = np.empty(2)
    fl = np.empty(2, np.bool_)
    for n in range(N):
        lowest_y = np.inf
        for f in range(2):
            for e in range(2):
                for c in range(3):
                    pts[f, e, c] = local[n, feet[f, e], c]
                if pts[f, e, 1] < lowest_y:
                    lowest_y = pts[f, e, 1]
            hx = pts[f, 1, 0] - pts[f, 0, 0]
            hy = pts[f, 1, 1] - pts[f, 0, 1]
            hz = pts[f, 1, 2] - pts[f, 0, 2]
            fy[f] = np.arctan2(-hz, hx)
            fl[f] = abs(hy) < flat_slope * np.sqrt(hx * hx + hy * hy + hz * hz)
        if started:
            s = stance[n]
            if flat_prev[n] and fl[s]:
                x = fy[s] - foot_yaw_prev[n]
                heading[n] = heading[n] - np.arctan2(np.sin(x), np.cos(x))
            c = np.cos(heading[n])
            sn = np.sin(heading[n])
            ap = anchor_point[n]
            lx, lz = pts[s, ap, 0], pts[s, ap, 2]
            translation[n, 0] = anchor_world[n, 0] - (c * lx + sn * lz)
            translation[n, 2] = anchor_world[n, 2] - (-sn * lx + c * lz)
        translation[n, 1] = -lowest_y
        c = np.cos(heading[n])
        sn = np.sin(heading[n])
        tx, ty, tz = translation[n, 0], translation[n, 1], translation[n, 2]
        for j in range(J):
            x, y, z = local[n, j, 0], local[n, j, 1], local[n, j, 2]
            world[n, j, 0] = (c * x + sn * z) + tx
            world[n, j, 1] = y + ty
            world[n, j, 2] = (-sn * x + c * z) + tz
        best_f, best_e, best_h = 0, 0, np.inf
        for f in range(2):
            e = 0 if pts[f, 0, 1] <= pts[f, 1, 1] else 1
            if pts[f, e, 1] < best_h:
                best_h = pts[f, e, 1]
                best_f, best_e = f, e
        stance[n] = best_f
        anchor_point[n] = best_e
        jw = feet[best_f, best_e]
        for c3 in range(3):
            anchor_world[n, c3] = world[n, jw, c3]
        foot_yaw_prev[n] = fy[best_f]
        flat_prev[n] = fl[best_f]
    return world
