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
    the navigation sees are the generator's foot-planted ones. A group's style change
    near another group (``near_style``, 5.6) is a gait transition of
    :attr:`STYLE_CHANGE_S` with hysteresis (:meth:`_style_weights`); an avatar off the
    straight walk turns by pivoting alone.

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
        #: Whether each avatar is changing to (or in) its group's near style, and the
        #: blend weight of that style (:meth:`_style_weights`).
        self.near_style_on = np.zeros(self.n, bool)
        self.near_style_weight = np.zeros(self.n)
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

    #: Weight away from the straight walk over which the turning morph fades out: an
    #: avatar further into a style change (a group's ``near_style``) walks the two-style
    #: blend of that change and turns by pivoting only (the model has turning walks of
    #: the straight walk alone). The blend then jumps by at most this weight.
    STYLE_CHANGE_FADE = 0.02

    #: Duration of a style change (a gait transition), seconds: the generator's blend of
    #: two gaits such as walking and running is no gait (the straight/run blends at
    #: weights 0.2 to 0.9 of the quick model cover 0.05 to 1.5 m/s and turn by 5 to 28
    #: deg/s), so a synthesised walker changes style as a transition, not by lingering
    #: at the distance weight of 5.6.
    STYLE_CHANGE_S = 1.0
    #: Distance weights (5.6) at which a style change starts (above) and reverses
    #: (below): hysteresis, so that a neighbour at the morph distance does not hold the
    #: walker between two gaits.
    STYLE_CHANGE_ON, STYLE_CHANGE_OFF = 0.5, 0.1

    def _style_weights(self) -> np.ndarray:
        """Base styles and the style changes near other groups as gait transitions.

        A group's distance morph (:class:`~synergy_core.crowd.events.StyleMorph`, 5.6)
        switches an avatar to its near style when its weight rises above
        :attr:`STYLE_CHANGE_ON` and back when it falls below :attr:`STYLE_CHANGE_OFF`;
        the blend weight follows the switch at the rate ``1 / STYLE_CHANGE_S``. Turning
        is not a style weight here (:meth:`_set_morphs`).
        """
        w = self.base_weights.copy()
        step = self.dt / self.STYLE_CHANGE_S
        for m in self.morphs:
            eta = m.eta(self.positions, self.groups)
            near = self.near_style_on[m.avatars]
            near = np.where(near, eta > self.STYLE_CHANGE_OFF, eta > self.STYLE_CHANGE_ON)
            self.near_style_on[m.avatars] = near
            blend = self.near_style_weight[m.avatars]
            blend = np.clip(blend + np.clip(near - blend, -step, step), 0.0, 1.0)
            self.near_style_weight[m.avatars] = blend
            target = np.zeros(w.shape[1])
            target[m.target] = 1.0
            w[m.avatars] = (1 - blend)[:, None] * w[m.avatars] + blend[:, None] * target
        return w

    def _style_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The generator's style pair of each avatar and its share of the turning morph.

        Returns
        -------
        a, b : ndarray of int, shape (N,)
            The avatar's base style and the other style of its current mix (the crowd's
            weights after the distance morphs, 5.6; at most two styles are mixed).
        eta : ndarray, shape (N,)
            Weight of ``b``.
        share : ndarray, shape (N,)
            1 on the pure straight walk, falling linearly to 0 at a weight of
            :attr:`STYLE_CHANGE_FADE` on other styles; scales the turning morph.
        """
        w = self.weights
        rows = np.arange(self.n)
        a = np.argmax(self.base_weights, axis=1)
        rest = np.where(np.arange(w.shape[1]) == a[:, None], -np.inf, w)
        b = np.argmax(rest, axis=1)
        eta = np.clip(w[rows, b], 0.0, 1.0)
        straight = w[:, self.generator.model.style_index(self.turning_styles[0])]
        fade = self.STYLE_CHANGE_FADE
        share = np.clip((straight - (1.0 - fade)) / fade, 0.0, 1.0)
        return a, b, eta, share

    def _set_morphs(self, eta_turn: np.ndarray, left: np.ndarray) -> np.ndarray:
        """Give every avatar its generator morph; returns the turning morph weight used.

        Avatars on the straight walk morph towards the turning walk of their side with
        ``eta_turn`` times their share (:meth:`_style_pairs`); the others blend their
        style change.
        """
        gen, styles = self.generator, self.generator.model.styles
        a, b, eta, share = self._style_pairs()
        eta_turn = eta_turn * share
        straight, turn_left, turn_right = self.turning_styles
        turning = share > 0
        for side, target in ((left, turn_left), (~left, turn_right)):
            chosen = turning & side
            if chosen.any():
                gen.set_morph(straight, target, eta_turn[chosen], avatars=chosen)
        changing = ~turning
        if changing.any():
            pairs = np.unique(np.stack([a[changing], b[changing]], axis=1), axis=0)
            for sa, sb in pairs:  # a few style pairs, not a loop over avatars
                chosen = changing & (a == sa) & (b == sb)
                gen.set_morph(styles[sa], styles[sb], eta[chosen], avatars=chosen)
        return eta_turn

    def step(self) -> None:
        """Advance every avatar by ``dt``: pacemakers, then the generators."""
        gen = self.generator
        pairs = self._begin_step()
        self.navigator.step(self.positions, self.velocities, self.dt, 2 * np.pi / self.omega, pairs)
        rate = self.navigator.turn_rate
        left = rate > 0
        (rate_l, speed_l), (rate_r, speed_r) = self.turn_curves
        eta = np.clip(np.abs(rate) / np.where(left, rate_l[-1], -rate_r[-1]), 0.0, 1.0)
        eta = self._set_morphs(eta, left)
        walked = np.where(
            left, np.interp(eta, MORPH_ETAS, rate_l), np.interp(eta, MORPH_ETAS, rate_r)
        )
        speed = np.where(
            left, np.interp(eta, MORPH_ETAS, speed_l), np.interp(eta, MORPH_ETAS, speed_r)
        )
        # the rest of the asked turn: the body pivots about its stance foot
        gen.planter.heading = gen.planter.heading + (rate - walked * gen.speed) * self.dt
        style_omega = 2 * np.pi * (self.weights @ (1.0 / self.period_s))
        gen.set_speed(np.clip(self.omega / style_omega, self.MIN_SPEED_FACTOR, MAX_SPEED_FACTOR))
        # strides: the straight walk's speed on curves too (a style change walks its own
        # blend's speed), times the navigation's speed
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
