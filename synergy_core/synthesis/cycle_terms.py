"""What the online generator precomputes from a model: per-cycle terms and fast kinematics.

:class:`HeadingFrameKinematics` is forward kinematics (DESIGN.md 1) in the walker's heading
frame for many avatars at once; :func:`gait_cycle_terms` gives the non-periodic source term
of each gait style over one cycle, read online at the first oscillator's phase.
"""

from __future__ import annotations

import numpy as np

from synergy_core.body.rotations import rodrigues
from synergy_core.demixing.shifts import mix
from synergy_core.dynamics.mapping import TWO_PI, SynergyMapping
from synergy_core.dynamics.primitives import (
    limit_cycle,
)


class HeadingFrameKinematics:
    """Forward kinematics of many avatars per step, root at the origin.

    The same recursion as :func:`synergy_core.body.kinematics.forward_kinematics`
    (``p_j = p_parent + G_parent o_j``, ``G_j = G_parent R_j``), specialised for the
    generator: only rotating joints get matrices, and joints without children need
    no world rotation. ``kernels="compiled"``: :meth:`positions_from_dofs` as one
    compiled loop over the avatars (:func:`~synergy_core.synthesis.kernels.heading_frame_fk`).
    """

    def __init__(self, skeleton, dof_flat: np.ndarray | None = None, kernels: str = "array"):
        self.skeleton = skeleton
        self.kernels = kernels
        self.rotating = skeleton.rotating
        has_child = np.zeros(skeleton.n_joints, bool)
        has_child[skeleton.parents[1:]] = True
        self._needs_global = has_child
        self._row = np.full(skeleton.n_joints, -1)
        self._row[self.rotating] = np.arange(len(self.rotating))
        if dof_flat is not None:  # DOF d -> (axis, row of its joint among rotating joints)
            joint, axis = np.divmod(np.asarray(dof_flat), 3)
            self._dof_axis, self._dof_row = axis, self._row[joint]

    def positions(self, angles: np.ndarray) -> np.ndarray:
        """Joint positions (N, J, 3), metres, from rotation vectors (N, J, 3)."""
        a = np.ascontiguousarray(np.moveaxis(angles[:, self.rotating], (0, 1, 2), (2, 1, 0)))
        return self._chain(rodrigues(a[0], a[1], a[2]))

    def positions_from_dofs(self, dofs: np.ndarray) -> np.ndarray:
        """Joint positions (N, J, 3) from DOF angles (N, D) (``dof_flat`` given)."""
        if self.kernels == "compiled":
            from synergy_core.synthesis.kernels import heading_frame_fk

            sk = self.skeleton
            return heading_frame_fk(
                np.ascontiguousarray(dofs, dtype=float), self._dof_axis, self._dof_row,
                self._row, sk.parents, sk.offsets, self._needs_global,
            )
        comp = np.zeros((3, len(self.rotating), dofs.shape[0]))
        comp[self._dof_axis, self._dof_row] = dofs.T
        return self._chain(rodrigues(comp[0], comp[1], comp[2]))

    def _chain(self, local: np.ndarray) -> np.ndarray:
        """Positions (N, J, 3) from local rotations of the rotating joints (J_rot, N, 3, 3)."""
        sk = self.skeleton
        J, N, row = sk.n_joints, local.shape[1], self._row
        # joint-major layout: every per-joint slice is contiguous
        glob: list[np.ndarray | None] = [None] * J
        pos = np.empty((J, N, 3))
        glob[0] = local[row[0]]
        pos[0] = sk.offsets[0]
        for j in range(1, J):
            p = sk.parents[j]
            np.add(pos[p], glob[p] @ sk.offsets[j], out=pos[j])
            if self._needs_global[j]:
                glob[j] = glob[p] @ local[row[j]]
        return pos.swapaxes(0, 1)


def gait_cycle_terms(model, mapping: SynergyMapping) -> tuple[np.ndarray, tuple]:
    """Each style's non-periodic-source term over its cycle, and phase -> cycle time.

    ``r_s(t) = sum_o w_so s_o(t - tau_so)`` (linear shifts, as fitted) for the
    non-periodic sources o. It is not periodic (``r(T) != r(0)``), so a linear ramp
    over the cycle removes the jump between the last and the first sample (the
    online cycle repeats). Read online at the phase of the first oscillator: the
    scaled limit cycle's polar angle is mapped to the time of the cycle sample at
    that angle, which undoes the oscillator's non-uniform angular speed.

    Returns
    -------
    terms : ndarray, shape (S, T + 1, D)
        Radians; sample T repeats sample 0. Zeros without non-periodic sources.
    phase_time : tuple of ndarray
        ``(angles, times)`` for ``np.interp``: polar angle (rad, 0 .. 2 pi) -> cycle
        time in samples (0 .. T).
    """
    T, S, D = model.T, len(model.styles), len(model.dof_labels)
    O = np.flatnonzero(~np.asarray(model.periodic, bool))
    terms = np.zeros((S, T + 1, D))
    if len(O):
        for s in range(S):
            r = mix(
                model.sources[O], model.weights[s][:, O], model.delays[s][:, O], model.periodic[O]
            )
            r = r.T  # (T, D)
            jump = 2.0 * r[-1] - r[-2] - r[0]  # extrapolated r(T) minus r(0)
            r = r - np.arange(T)[:, None] / T * jump
            terms[s, :T], terms[s, T] = r, r[0]
    cycle = limit_cycle(mapping.zeta_ratio, mapping.a, 1.0, T)
    z = mapping.scaled_state(cycle, 1.0)
    angles = np.unwrap(np.arctan2(z[:, 1], z[:, 0]))
    angles = angles - angles[0]  # sample 0 (the maximum of y) sits at angle 0
    return terms, (np.append(angles, TWO_PI), np.arange(T + 1.0))


def _fine_cycle(mapping: SynergyMapping, n: int = 1024) -> np.ndarray:
    """Limit cycle at omega0 = 1, (n, 2), for starting states at a given phase."""
    return limit_cycle(mapping.zeta_ratio, mapping.a, 1.0, n)
