"""Online synthesis: dynamic primitives -> sources -> joint angles -> positions.

Every step of :class:`OnlineGenerator` advances all avatars at once (DESIGN.md 3):

1. the Van der Pol oscillators of every avatar (one per periodic source, 4.2), with
   velocity coupling inside each avatar (4.9), dynamic noise (4.8) and an external
   coupling term on the first oscillator (crowds, DESIGN.md 6), by one RK4 step;
   the logistic point attractor of the one-shot movement (4.3);
2. the learned mapping ``s_j(t - tau_ij) ~= f_j(H_ij y_j)`` (4.6, 4.7) and the
   mixture ``x_i = m_i + sum_j w_ij f_j(H_ij y_j)`` (4.1) with the avatar's (possibly
   morphing) style parameters (5.4) -> joint angles (N, D);
3. forward kinematics in the heading frame and foot-planted propagation
   (DESIGN.md 4) -> world joint positions (N, J, 3).
"""

from __future__ import annotations

import numpy as np

from synergy_core.body.anatomy import find_joint
from synergy_core.dynamics.integrate import check_step, rk4_step
from synergy_core.dynamics.mapping import TWO_PI, SynergyMapping, delay_angles
from synergy_core.dynamics.primitives import (
    point_attractor,
    van_der_pol,
    van_der_pol_rate,
)
from synergy_core.errors import SynthesisError
from synergy_core.synthesis.cycle_terms import HeadingFrameKinematics, _fine_cycle, gait_cycle_terms
from synergy_core.synthesis.flight import BallisticFootPlanter
from synergy_core.synthesis.generator_state import GeneratorState
from synergy_core.synthesis.heading import heading_bias
from synergy_core.synthesis.morphing import blend_styles
from synergy_core.synthesis.propagation import rotate_y

#: Default one-shot joints: at least this share of the largest joint's weight energy.
ONE_SHOT_SHARE = 0.25
#: Fastest speed-up over a style's natural gait frequency that the step check allows for.
MAX_SPEED_FACTOR = 3.0


def dof_index(dof_labels: list[str], skeleton) -> np.ndarray:
    """Flat index into a (J, 3) rotation-vector array for each DOF label ``"joint.x|y|z"``."""
    out = np.empty(len(dof_labels), dtype=np.intp)
    for n, label in enumerate(dof_labels):
        joint, _, axis = label.rpartition(".")
        if axis not in ("x", "y", "z") or joint not in skeleton.names:
            raise SynthesisError(
                f"DOF label {label!r} is not 'joint.x|y|z' of a joint of the model's skeleton"
            )
        out[n] = skeleton.index(joint) * 3 + "xyz".index(axis)
    return out


class OnlineGenerator(GeneratorState):
    """Real-time synthesis of N avatars from a learned SynergyModel.

    Parameters
    ----------
    model : SynergyModel
        Sources, style parameters, DOF labels and skeleton.
    n_avatars : int
    styles : str or sequence of str
        Starting gait style of every avatar (one name, or one per avatar).
    dt : float
        Fixed step, seconds (e.g. 1/120).
    k : float
        Velocity-coupling gain between an avatar's oscillators (4.9), 1/s.
    mapping : SynergyMapping, optional
        A fitted mapping for ``model``; fitted here when not given.
    evaluator : {"table", "exact"}
        Evaluate the mapping by the polar table (fast) or the support vectors.
    phase : ndarray, shape (N,), optional
        Starting phase of each avatar, in cycles [0, 1).
    positions, headings : ndarray, optional
        Start positions ``(N, 2)`` (x, z metres) and headings ``(N,)`` (radians).
    kernels : {"compiled", "array"}
        Oscillators, table mapping and mixture, forward kinematics and foot planting
        as compiled loops over the avatars (:mod:`~synergy_core.synthesis.kernels`), or
        as array operations; both give the same angles and positions (to rounding).
    one_shot_joints : sequence of str, optional
        Joints whose DOFs (and their descendants') take the one-shot movement. Default:
        chosen per triggered style from its weights on the one-shot source: the arm
        or leg (found by joint-name rules) with the largest weight energy; on rigs
        without named limbs, the joints (not the root) holding at least
        ``ONE_SHOT_SHARE`` of the largest joint's weight energy.
    correct_heading : bool
        Remove each style's synthesis heading drift so that it turns at its recorded
        rate (labelled turning styles) or walks straight (other labelled gait styles);
        see :mod:`synergy_core.synthesis.heading`.

    Notes
    -----
    The root is propagated by foot planting with a ballistic flight phase when no
    foot is on the floor (:class:`~synergy_core.synthesis.flight.BallisticFootPlanter`).
    """

    def __init__(
        self,
        model,
        n_avatars: int,
        styles,
        dt: float,
        *,
        k: float = 2.0,
        mapping: SynergyMapping | None = None,
        evaluator: str = "table",
        phase: np.ndarray | None = None,
        positions: np.ndarray | None = None,
        headings: np.ndarray | None = None,
        one_shot_joints=None,
        kernels: str = "compiled",
        correct_heading: bool = True,
    ):
        if kernels not in ("compiled", "array"):
            raise SynthesisError(f"kernels must be 'compiled' or 'array', got {kernels!r}")
        self.kernels = kernels
        if int(n_avatars) < 1:
            raise SynthesisError(f"n_avatars must be at least 1, got {n_avatars}")
        if evaluator not in ("table", "exact"):
            raise SynthesisError(f"evaluator must be 'table' or 'exact', got {evaluator!r}")
        self.model = model
        self.n_avatars = N = int(n_avatars)
        self.dt = float(dt)
        self.k = float(k)
        self.evaluator = evaluator
        self.mapping = (
            mapping if mapping is not None else SynergyMapping().fit(model.sources, model.periodic)
        )
        self.P = self.mapping.periodic_index_
        self.O = self.mapping.one_shot_index_
        if len(self.P) == 0:
            raise SynthesisError("the model has no periodic source to drive walking")
        self.skeleton = model.skeleton
        self._dof_flat = dof_index(list(model.dof_labels), self.skeleton)
        self._dt_check()
        # oscillators start on the limit cycle, at the given phase
        self._cycle_fine = _fine_cycle(self.mapping)
        self._gait_term, self._phase_time = gait_cycle_terms(model, self.mapping)
        self._style_a = np.zeros(N, dtype=np.intp)
        self._style_b = np.zeros(N, dtype=np.intp)
        self._eta = np.zeros(N)
        self.time = 0.0
        self.osc = np.zeros((N, len(self.P), 2))
        self._omega0 = np.ones(N)
        self._speed = np.ones(N)
        style_idx = self._style_indices(styles)
        self._set_params(style_idx, style_idx, np.zeros(N), rescale=False)
        p0 = np.zeros(N) if phase is None else np.mod(np.asarray(phase, float), 1.0)
        if p0.shape != (N,):
            raise SynthesisError(f"phase must have one value per avatar ({N}), got {p0.shape}")
        self.osc[:] = self._cycle_state(p0)[:, None, :]
        # one-shot point attractor: at rest in 0
        self.attractor = np.zeros(N)
        self._u = np.full(N, -1.0)
        self._pulse = np.zeros(N)
        self._one_shot_mask = None if one_shot_joints is None else self._joint_mask(one_shot_joints)
        D, n_o = len(model.dof_labels), len(self.O)
        self._one_shot_weights = np.zeros((N, D, n_o))  # masked w_io of the triggered style
        self._one_shot_shift = np.zeros((N, D, n_o))
        self._one_shot_rest = np.zeros((N, D, n_o))  # f_o at rest, subtracted: no jump
        self.planter = BallisticFootPlanter(
            self.skeleton, N, positions, headings, kernels=kernels, dt=self.dt
        )
        self._turn_bias = (
            heading_bias(type(self), model, self.mapping, self.dt, self.k)
            if correct_heading
            else np.zeros(len(model.styles))
        )
        self._kinematics = HeadingFrameKinematics(self.skeleton, self._dof_flat, kernels)
        self.angles = np.zeros((N, len(model.dof_labels)))

    # -- set-up helpers -----------------------------------------------------------------
    def _dt_check(self) -> None:
        mu, a = self.mapping.zeta_ratio, self.mapping.a
        omega_max = (
            MAX_SPEED_FACTOR * self.mapping.cycle_period_ / float(np.min(self.model.period_s))
        )
        rate = van_der_pol_rate(mu * omega_max, a, omega_max, self.k, len(self.P))
        check_step(self.dt, rate)

    def _style_indices(self, styles) -> np.ndarray:
        N = self.n_avatars
        names = [styles] * N if isinstance(styles, str) else list(styles)
        if len(names) != N:
            raise SynthesisError(f"give one style or one per avatar ({N}), got {len(names)}")
        try:
            return np.array([self.model.style_index(s) for s in names], dtype=np.intp)
        except (KeyError, ValueError) as err:
            raise SynthesisError(
                f"unknown style ({err}); the model's styles are {', '.join(self.model.styles)}"
            ) from None

    def _joint_mask(self, joints) -> np.ndarray:
        """DOF mask (D,) of the named joints and their descendants."""
        chosen = np.zeros(self.skeleton.n_joints, bool)
        for name in joints:
            try:
                chosen[self.skeleton.index(name)] = True
            except KeyError as err:
                raise SynthesisError(f"one-shot joint: {err.args[0]}") from None
        return self._descendant_mask(chosen)

    def _descendant_mask(self, chosen: np.ndarray) -> np.ndarray:
        parents = self.skeleton.parents
        for j in range(1, self.skeleton.n_joints):  # parents precede children
            chosen[j] |= chosen[parents[j]]
        return chosen[self._dof_flat // 3].astype(float)

    def one_shot_mask(self, style: str) -> np.ndarray:
        """DOFs (mask (D,) of 0/1) that take the one-shot movement of ``style``."""
        if self._one_shot_mask is not None:
            return self._one_shot_mask
        w = self.model.weights[self.model.style_index(style)][:, self.O]
        energy = np.zeros(self.skeleton.n_joints)
        np.add.at(energy, self._dof_flat // 3, np.sum(w * w, axis=1))
        limbs = self._limbs()
        if limbs:  # the arm or leg that carries most of the movement, with its subtree
            best = max(limbs, key=lambda subtree: energy[subtree].sum())
            return self._descendant_mask(best.copy())
        energy[0] = 0.0  # no limbs found by name: every strongly weighted joint but the root
        return self._descendant_mask(energy >= ONE_SHOT_SHARE * energy.max())

    def _limbs(self) -> list[np.ndarray]:
        """Subtrees (joint masks) of the arms (shoulder) and legs (hip) found by name."""
        out = []
        for part in ("shoulder", "hip"):
            for side in ("left", "right"):
                j = find_joint(self.skeleton, part, side)
                if j is not None:
                    chosen = np.zeros(self.skeleton.n_joints, bool)
                    chosen[j] = True
                    for k in range(j + 1, self.skeleton.n_joints):
                        chosen[k] |= chosen[self.skeleton.parents[k]]
                    out.append(chosen)
        return out

    def _cycle_state(self, phase: np.ndarray) -> np.ndarray:
        """Limit-cycle state (y, y') at phase (N,) cycles, for the current omega0."""
        n = len(self._cycle_fine)
        u = phase * n
        i = np.floor(u).astype(np.intp) % n
        f = (u - np.floor(u))[:, None]
        s = (1 - f) * self._cycle_fine[i] + f * self._cycle_fine[(i + 1) % n]
        return s * np.stack((np.ones_like(self._omega0), self._omega0), axis=-1)

    def _avatars(self, avatars) -> np.ndarray:
        if avatars is None:
            return np.arange(self.n_avatars)
        idx = np.atleast_1d(np.asarray(avatars))
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_avatars):
            raise SynthesisError(f"avatar index out of range 0..{self.n_avatars - 1}")
        return idx.astype(np.intp)

    # -- style, morphing and speed -----------------------------------------------------
    def _set_params(self, a, b, eta, rescale: bool = True, avatars=None) -> None:
        idx = np.arange(self.n_avatars) if avatars is None else avatars
        p = blend_styles(self.model, a, b, eta)
        self._style_a[idx], self._style_b[idx], self._eta[idx] = a, b, eta
        if avatars is None:
            self.means, self._frequency = p.means, p.frequency
            self.weights = np.ascontiguousarray(p.weights[:, :, self.P])
            self.phi = delay_angles(p.delays[:, :, self.P], self.model.T)
            self._phi_cells = self.mapping.table_phases(self.phi)
        else:
            self.means[idx], self.weights[idx] = p.means, p.weights[:, :, self.P]
            self._frequency[idx] = p.frequency
            self.phi[idx] = delay_angles(p.delays[:, :, self.P], self.model.T)
            self._phi_cells[idx] = self.mapping.table_phases(self.phi[idx])
        self._update_omega(idx, rescale)

    def _update_omega(self, idx: np.ndarray, rescale: bool) -> None:
        # omega0 = P1 * f: P1 is the period at omega0 = 1 for the fixed zeta / omega0 (5.5)
        new = self.mapping.cycle_period_ * self._frequency[idx] * self._speed[idx]
        if rescale:  # keep the scaled phase-plane point (y, y'/omega0): no jump in the angles
            self.osc[idx, :, 1] *= (new / self._omega0[idx])[:, None]
        self._omega0[idx] = new

    def set_style(self, style: str, avatars=None) -> None:
        """Switch avatars to a style at once (no morph)."""
        self.set_morph(style, style, 0.0, avatars)

    def set_morph(self, style_a: str, style_b: str, eta, avatars=None) -> None:
        """Blend two styles with morph weight ``eta`` in [0, 1] (5.4, 5.5).

        Means, weights, corrected delays and the gait frequency are interpolated; call
        it every frame with a time-varying eta for a continuous morph.
        """
        idx = self._avatars(avatars)
        n = len(idx)
        a = np.full(n, self.model.style_index(style_a), np.intp)
        b = np.full(n, self.model.style_index(style_b), np.intp)
        eta = np.broadcast_to(np.asarray(eta, float), (n,))
        self._set_params(a, b, eta, avatars=idx)

    def set_speed(self, factor, avatars=None) -> None:
        """Scale the gait frequency of avatars by ``factor`` (through omega0, 5.5)."""
        idx = self._avatars(avatars)
        factor = np.broadcast_to(np.asarray(factor, float), (len(idx),))
        if np.any(factor <= 0) or np.any(factor > MAX_SPEED_FACTOR):
            raise SynthesisError(
                f"speed factor must be in (0, {MAX_SPEED_FACTOR}], "
                f"got {factor.min()}..{factor.max()}"
            )
        self._speed[idx] = factor
        self._update_omega(idx, rescale=True)

    @property
    def speed(self) -> np.ndarray:
        """Gait-frequency factor of each avatar (:meth:`set_speed`), shape (N,)."""
        return self._speed

    @property
    def omega0(self) -> np.ndarray:
        """Eigenfrequency of each avatar's oscillators, rad/s, shape (N,)."""
        return self._omega0

    # -- one-shot movements ------------------------------------------------------------
    def trigger(self, style: str, avatars=None) -> None:
        """Start a one-shot movement (e.g. a punch) at any moment of the gait cycle.

        The attractor's rate ``u`` flips sign (towards 1 from rest, back towards 0 from
        a completed movement) and a pulse of one step moves the state off the now
        unstable fixed point to ``margin`` (thesis 4.3.4). The movement lasts the
        style's trial duration (``period_s``) and is added to the walking on the DOFs
        of ``one_shot_joints``.
        """
        if len(self.O) == 0:
            raise SynthesisError("the model has no one-shot (non-periodic) source to trigger")
        idx = self._avatars(avatars)
        s = self.model.style_index(style)
        m = self.mapping
        w = self.model.weights[s][:, self.O] * self.one_shot_mask(style)[:, None]
        self._one_shot_weights[idx] = w
        shift = np.broadcast_to(
            m.one_shot_shift(self.model.delays[s][:, self.O]), (len(idx),) + w.shape
        )
        self._one_shot_shift[idx] = shift
        rest = np.full((len(idx), len(self.O)), -1.0)
        self._one_shot_rest[idx] = self._one_shot_eval(rest, shift)
        rate = 2.0 * self.mapping.logit_max_ / float(self.model.period_s[s])
        up = self.attractor[idx] < 0.5
        self._u[idx] = np.where(up, rate, -rate)
        margin = self.mapping.one_shot_margin
        target = np.where(up, margin, 1.0 - margin)
        self._pulse[idx] = (target - self.attractor[idx]) / self.dt

    # -- state ---------------------------------------------------------------------------
    @property
    def phase_state(self) -> np.ndarray:
        """State ``(y, y')`` of every avatar's first oscillator, shape (N, 2) (a view)."""
        return self.osc[:, 0, :]

    # -- the step --------------------------------------------------------------------------
    def first_oscillator_state(self, pacemaker: np.ndarray) -> np.ndarray:
        """First-oscillator state ``(y, y')`` (N, 2) that follows a pacemaker's state.

        The limit-cycle point at the pacemaker's phase (its polar angle as a fraction of
        the cycle, 0 at the maximum of y), scaled by the pacemaker's radius: on its
        limit cycle (r = 1) the avatar walks as the uncoupled generator does, a
        deformed pacemaker cycle deforms the first oscillator's cycle the same way.

        Parameters
        ----------
        pacemaker : ndarray, shape (N, 2)
            States of Andronov-Hopf oscillators (2.16), limit cycle the unit circle.
        """
        radius = np.hypot(pacemaker[:, 0], pacemaker[:, 1])
        phase = np.mod(np.arctan2(pacemaker[:, 1], pacemaker[:, 0]) / TWO_PI, 1.0)
        return radius[:, None] * self._cycle_state(phase)

    def step(
        self,
        coupling: np.ndarray | None = None,
        noise: np.ndarray | None = None,
        pacemaker: np.ndarray | None = None,
    ):
        """Advance every avatar by ``dt``.

        Parameters
        ----------
        coupling : ndarray, shape (N,), optional
            External term added to the acceleration of each avatar's first oscillator,
            rad/s^2.
        noise : ndarray, shape (N, n_periodic), optional
            Dynamic noise upsilon added to the oscillators' accelerations (4.8).
        pacemaker : ndarray, shape (N, 2), optional
            State of each avatar's pacemaker (a crowd's Hopf oscillator) at the end of
            the step; the first oscillator is set to follow it
            (:meth:`first_oscillator_state`) and the others follow the first through
            the velocity coupling (4.9).

        Returns
        -------
        angles : ndarray, shape (N, D)
            Joint DOF angles, radians (root orientation relative to the heading).
        positions : ndarray, shape (N, J, 3)
            World joint positions, metres.
        """
        force = None
        if noise is not None:
            force = np.array(noise, dtype=float)
        if coupling is not None:
            force = np.zeros(self.osc.shape[:2]) if force is None else force
            force[:, 0] += coupling
        if self.kernels == "compiled":
            from synergy_core.synthesis.kernels import vdp_rk4

            force = np.zeros(self.osc.shape[:2]) if force is None else force
            m = self.mapping
            self.osc = vdp_rk4(self.osc, self.dt, m.zeta_ratio, m.a, self._omega0, self.k, force)
        else:
            omega = self._omega0[:, None]
            zeta = self.mapping.zeta_ratio * omega
            self.osc = rk4_step(
                van_der_pol, self.osc, self.dt, zeta, self.mapping.a, omega, self.k, force
            )
        if pacemaker is not None:
            self.osc[:, 0] = self.first_oscillator_state(pacemaker)
        bias = self._turn_bias[self._style_a]
        bias = bias + self._eta * (self._turn_bias[self._style_b] - bias)
        self.planter.heading = self.planter.heading + bias * self._speed * self.dt
        if len(self.O):
            y = rk4_step(point_attractor, self.attractor, self.dt, self._u, self._pulse)
            self.attractor = np.clip(y, 0.0, 1.0)
            self._pulse[:] = 0.0
        self.time += self.dt
        self.angles = self.joint_angles()
        return self.angles, self.positions(self.angles)

    def _gait_cycle_term(self, z0: np.ndarray) -> np.ndarray:
        """The gait styles' non-periodic-source term at the first oscillator's phase, (N, D)."""
        theta = np.arctan2(z0[:, 1], z0[:, 0])
        t = np.interp(np.mod(theta, TWO_PI), *self._phase_time)  # cycle time, samples
        i = np.minimum(t.astype(np.intp), self.model.T - 1)
        f = (t - i)[:, None]
        R = self._gait_term
        ra = R[self._style_a, i] + f * (R[self._style_a, i + 1] - R[self._style_a, i])
        rb = R[self._style_b, i] + f * (R[self._style_b, i + 1] - R[self._style_b, i])
        return ra + self._eta[:, None] * (rb - ra)

    def _one_shot_eval(self, ell: np.ndarray, shift: np.ndarray) -> np.ndarray:
        if self.evaluator == "table":
            return self.mapping.one_shot_table(ell, shift)
        return self.mapping.one_shot_exact(ell, shift)

    def joint_angles(self) -> np.ndarray:
        """Mixture 4.1 with the mapped primitive states, radians, shape (N, D).

        ``x_i = m_i + sum_j w_ij f_j(H_ij y_j)`` over the periodic sources with the
        (morphed) gait style, plus, on the one-shot DOFs, the triggered style's
        ``w_io (f_o(l - shift_io) - f_o(rest))`` (zero until a trigger and after the
        movement returns). A model fitted on gait and one-shot trials together also
        gives the gait styles weights on the non-periodic source; that term of the
        gait cycle (:func:`gait_cycle_terms`) is read at the phase of the first
        oscillator.
        """
        m = self.mapping
        z = m.scaled_state(self.osc, self._omega0[:, None])
        if self.evaluator == "table" and self.kernels == "compiled":
            x = self._compiled_mixture()
        else:
            if self.evaluator == "table":
                f = m.periodic_table_cells(z, self._phi_cells)
            else:
                f = m.periodic_exact(z, self.phi)
            x = self.means + np.einsum("ndj,ndj->nd", self.weights, f)
        if len(self.O):
            x += self._gait_cycle_term(z[:, 0])
            ell = np.broadcast_to(m.logit(self.attractor)[:, None], (self.n_avatars, len(self.O)))
            delta = self._one_shot_eval(ell, self._one_shot_shift) - self._one_shot_rest
            x += np.einsum("ndj,ndj->nd", self._one_shot_weights, delta)
        return x

    def _compiled_mixture(self) -> np.ndarray:
        from synergy_core.synthesis.kernels import periodic_mixture

        m = self.mapping
        r0, r1 = m.r_range
        return periodic_mixture(
            self.osc, self._omega0, m.sigma_[0, 0], m.sigma_[1, 1], self._phi_cells,
            m._flat_table, m.n_r, float(r0), float(r1), m.n_theta, m._row_stride,
            self.means, self.weights,
        )

    def positions(self, angles: np.ndarray) -> np.ndarray:
        """Forward kinematics in the heading frame, then foot-planted propagation."""
        return self.planter.step(self._kinematics.positions_from_dofs(angles))

    @property
    def root_positions(self) -> np.ndarray:
        """Root translation of each avatar as a Motion stores it, shape (N, 3), metres.

        ``world = R_y(heading) local + X`` with the root offset ``o``: ``X + R_y o - o``.
        """
        o = self.skeleton.offsets[0]
        ro = rotate_y(np.broadcast_to(o, (self.n_avatars, 1, 3)), self.planter.heading)[:, 0]
        return self.planter.translation + ro - o
