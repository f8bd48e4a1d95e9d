"""A crowd whose bodies are online-synthesised walkers (DESIGN.md 3-6, thesis 6.1).

Each avatar's gait is paced by an Andronov-Hopf oscillator (2.16), the oscillator
the thesis's contraction analysis and its crowd examples are stated for; the
avatars are coupled diffusively through its whole state,

    x_i' = f_Hopf(x_i; omega_i) + k sum_j A_ij (x_j - x_i) + alpha b_i (x_0 - x_i),

so the contraction report of the scenario (Hopf, ``sup lambda_max(J_s) = 1``) is the
bound of the simulated coupling. The body follows the pacemaker's state, not only its
phase: the generator's first Van der Pol oscillator is put at the pacemaker's radius
times the limit-cycle point at its phase (:meth:`OnlineGenerator.step`, ``pacemaker``),
its other oscillators follow through the velocity coupling inside the avatar (4.9),
and the learned mapping turns the states into joint angles (4.6, 4.7). On the limit
cycle (r = 1) an avatar is the uncoupled synthesised walker; a coupling that deforms
the limit cycles (thesis example 3, k < 0) distorts the joint trajectories and the
strides.
"""

from __future__ import annotations

import numpy as np

from synergy_core.body.skeleton import Skeleton
from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.navigation import wrap_angle
from synergy_core.dynamics.integrate import rk4_step
from synergy_core.synthesis.generator import MAX_SPEED_FACTOR
from synergy_core.synthesis.heading import MORPH_ETAS, turning_curve


class GeneratorCrowd(Crowd):
    """A crowd of online-synthesised walkers (:class:`~synergy_core.synthesis.OnlineGenerator`).

    The crowd integrates the avatars' Hopf pacemakers with their couplings
    (:meth:`Crowd.first_oscillator_rhs`) at the frequencies every crowd gives its
    first oscillators (style, perturbations, frequency following, zones: the phase
    dynamics do not depend on the body), and steers by morphing each avatar between
    the straight and the left or right turning walk in proportion to the turning
    rate the navigation asks for (DESIGN.md 3). The generators' oscillators run at the
    pacemaker's frequency (``set_speed``); the navigation's speed control (lanes,
    arrival) and stride following scale the strides of the foot planting
    (:attr:`BallisticFootPlanter.stride`), not the cadence. The heading and position
    the navigation sees are the generator's foot-planted ones.

    Parameters
    ----------
    generator : OnlineGenerator
        Built with the avatars' start positions, headings, styles and phases.
    straight, turn_left, turn_right : str
        Model styles of the turning morph: eta = |asked rate| / the pure turning walk's
        rate on that side (DESIGN.md 3). The rate a morph weight walks is not linear in
        it (:func:`~synergy_core.synthesis.heading.turning_curve`, :attr:`turn_curves`);
        the rest of the asked rate turns the body about its stance foot, so the heading
        follows the navigation.
    **kwargs
        As :class:`Crowd` (``style_weights`` over the model's styles, ``period_s``
        the model's periods); ``body`` is not used.
    """

    #: Smallest gait-frequency factor of the generators' oscillators (a follower that
    #: must fall back, or walks backwards, keeps its oscillators running forwards).
    MIN_SPEED_FACTOR = 0.2

    def __init__(self, generator, straight: str, turn_left: str, turn_right: str, **kwargs):
        kwargs.update(oscillator="hopf", body=None, turning=False)
        super().__init__(**kwargs)
        self.generator = generator
        self.turning_styles = (straight, turn_left, turn_right)
        generator.osc[:, 0] = generator.first_oscillator_state(self.state)
        self.positions = generator.planter.translation[:, [0, 2]].copy()
        self.navigator.heading = generator.planter.heading.copy()
        self.navigator.nav_heading = self.navigator.heading.copy()
        self.angles = generator.angles.copy()
        self.joint_positions = generator.positions(generator.joint_angles())
        args = (type(generator), generator.model, generator.mapping, generator.dt, generator.k)
        args += (straight,)
        self.turn_curves = (turning_curve(*args, turn_left), turning_curve(*args, turn_right))

    def step(self) -> None:
        """Advance every avatar by ``dt``: pacemakers, then the generators."""
        gen = self.generator
        pairs = self._begin_step()
        self.navigator.step(self.positions, self.velocities, self.dt, 2 * np.pi / self.omega, pairs)
        rate = self.navigator.turn_rate
        left = rate > 0
        (rate_l, speed_l), (rate_r, speed_r) = self.turn_curves
        eta = np.clip(np.abs(rate) / np.where(left, rate_l[-1], -rate_r[-1]), 0.0, 1.0)
        walked = np.where(
            left, np.interp(eta, MORPH_ETAS, rate_l), np.interp(eta, MORPH_ETAS, rate_r)
        )
        speed = np.where(
            left, np.interp(eta, MORPH_ETAS, speed_l), np.interp(eta, MORPH_ETAS, speed_r)
        )
        # the rest of the asked turn: the body pivots about its stance foot
        gen.planter.heading = gen.planter.heading + (rate - walked * gen.speed) * self.dt
        straight, turn_left, turn_right = self.turning_styles
        if left.any():
            gen.set_morph(straight, turn_left, eta[left], avatars=left)
        if (~left).any():
            gen.set_morph(straight, turn_right, eta[~left], avatars=~left)
        style_omega = 2 * np.pi * (self.weights @ (1.0 / self.period_s))
        gen.set_speed(np.clip(self.omega / style_omega, self.MIN_SPEED_FACTOR, MAX_SPEED_FACTOR))
        # strides: the straight walk's speed on curves too, times the navigation's speed
        stride = self.navigator.speed_scale(self.positions, pairs) * speed_l[0] / speed
        f = self.following
        if f is not None and f.control == "stride":
            stride[f.followers] *= f.coupling.omega(self.gap) / f.coupling.omega0
        gen.planter.stride = np.clip(stride, 0.0, MAX_SPEED_FACTOR)
        self.state = rk4_step(self.first_oscillator_rhs, self.state, self.dt)
        self.angles, self.joint_positions = gen.step(pacemaker=self.state)
        new = gen.planter.translation[:, [0, 2]].copy()
        self.velocities = (new - self.positions) / self.dt
        self.positions = new
        self.navigator.heading = wrap_angle(gen.planter.heading)
        self._end_step()

    @property
    def skeleton(self) -> Skeleton:
        return self.generator.skeleton

    @property
    def dof_labels(self) -> list[str]:
        return list(self.generator.model.dof_labels)

    def frame(self) -> dict[str, np.ndarray]:
        out = super().frame()
        out["angles"] = self.angles.astype(np.float32)
        out["positions"] = self.joint_positions.astype(np.float32)
        return out
