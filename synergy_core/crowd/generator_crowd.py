"""A crowd whose bodies are online-synthesised walkers (DESIGN.md 3-6).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from synergy_core.body.skeleton import Skeleton
from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.navigation import (
    turn_morph,
    wrap_angle,
)
from synergy_core.synthesis.generator import MAX_SPEED_FACTOR


class GeneratorCrowd(Crowd):
    """A crowd of online-synthesised walkers (:class:`~synergy_core.synthesis.OnlineGenerator`).

    The generator owns each avatar's oscillators (Van der Pol, 4.2) and its body:
    the mapped synergies give the joint angles (4.6, 4.7) and foot planting moves the
    root (5.1.2). The crowd couples the first oscillators (the coupling term's
    acceleration component enters ``generator.step(coupling=...)``, the velocity
    coupling of 4.9 between avatars), steers by morphing each avatar between the
    straight and the left or right turning walk in proportion to the turning rate
    the navigation asks for (DESIGN.md 3), and sets the gait frequency
    (``set_speed``) from the lane speed control, perturbations and following. The
    heading and position the navigation sees are the generator's foot-planted ones.

    Parameters
    ----------
    generator : OnlineGenerator
        Built with the avatars' start positions, headings, styles and phases.
    straight, turn_left, turn_right : str
        Model styles of the turning morph. The turning rate of the pure turning walk
        is measured once (:meth:`_calibrate_turning`) and becomes the navigation's
        ``max_turn_rate``: the rate that gives eta = 1 (DESIGN.md 3).
    **kwargs
        As :class:`Crowd` (``style_weights`` over the model's styles, ``period_s``
        the model's periods); ``body`` is not used.
    """

    #: Smallest gait-frequency factor: a blocked avatar marks time rather than stopping.
    MIN_SPEED_FACTOR = 0.2
    #: ``zeta / omega0`` of the mapping :func:`synergy_core.crowd.scenario.build` gives crowd
    #: generators. The coupling between avatars damps the out-of-phase part of the
    #: first oscillators' motion, so the amplitude drops while they synchronise and
    #: returns to the cycle at a rate ~ zeta a / 2. With the mapping's default 0.1 it
    #: returns 3 times more slowly than with 0.3: on three all-to-all walkers (k = 1)
    #: the mean scaled radius stays near 0.5-0.7 for seconds, the strides shrink
    #: (3.4-4.8 m walked in 10 s against 9 m alone) and the turning morph, calibrated
    #: on the full cycle, steers too weakly. 0.3 keeps it at 0.8-0.9 (5.3-8.1 m).
    ZETA_RATIO = 0.3

    def __init__(self, generator, straight: str, turn_left: str, turn_right: str, **kwargs):
        kwargs.update(oscillator="vdp", body=None, turning=False)
        super().__init__(**kwargs)
        self.generator = generator
        self.turning_styles = (straight, turn_left, turn_right)
        self.state = generator.phase_state.copy()
        self.positions = generator.planter.translation[:, [0, 2]].copy()
        self.navigator.heading = generator.planter.heading.copy()
        self.navigator.nav_heading = self.navigator.heading.copy()
        self.angles = generator.angles.copy()
        self.joint_positions = generator.positions(generator.joint_angles())
        rate = self._calibrate_turning()
        self.navigator.params = replace(self.navigator.params, max_turn_rate=rate)

    def _fastest_rate(self) -> float:
        return self._coupling_rate()  # the generator checks its oscillators' own rate

    def phases(self) -> np.ndarray:
        """Phases (N,) of the generators' first oscillators, radians."""
        y, v = self.state[:, 0], self.state[:, 1]
        return np.arctan2(-v / self.generator.omega0, y)

    def step(self) -> None:
        """Advance every avatar by ``dt`` through its generator."""
        gen = self.generator
        pairs = self._begin_step()
        self.state = gen.phase_state.copy()
        coupling = self.coupling_term()[:, 1]
        self.navigator.step(self.positions, self.velocities, self.dt, 2 * np.pi / self.omega, pairs)
        eta, left = turn_morph(self.navigator.turn_rate, self.navigator.params.max_turn_rate)
        straight, turn_left, turn_right = self.turning_styles
        if left.any():
            gen.set_morph(straight, turn_left, eta[left], avatars=left)
        if (~left).any():
            gen.set_morph(straight, turn_right, eta[~left], avatars=~left)
        style_omega = 2 * np.pi * (self.weights @ (1.0 / self.period_s))
        factor = self.navigator.speed_scale(self.positions, pairs) * self.omega / style_omega
        f = self.following
        if f is not None and f.control == "stride":
            factor[f.followers] *= f.coupling.omega(self.gap) / f.coupling.omega0
        gen.set_speed(np.clip(factor, self.MIN_SPEED_FACTOR, MAX_SPEED_FACTOR))
        self.angles, self.joint_positions = gen.step(coupling=coupling)
        new = gen.planter.translation[:, [0, 2]].copy()
        self.velocities = (new - self.positions) / self.dt
        self.positions = new
        self.navigator.heading = wrap_angle(gen.planter.heading)
        self.state = gen.phase_state.copy()
        self._end_step()

    def oscillator_params(self) -> dict:
        omega0 = float(np.median(self.generator.omega0))
        m = self.generator.mapping
        return {"zeta": m.zeta_ratio * omega0, "a": m.a, "omega0": omega0}

    def _calibrate_turning(self) -> float:
        """Turning rate of the full turning walk, rad/s: two gait cycles of the pure
        left and right turns from the current state, which is then restored."""
        gen = self.generator
        saved = gen.state_dict()
        straight, left, right = self.turning_styles
        rates = []
        for style in (left, right):
            gen.set_morph(straight, style, 1.0)
            h0 = gen.planter.heading.copy()
            steps = int(round(2 * float(np.max(self.period_s)) / self.dt))
            for _ in range(steps):
                gen.step()
            rates.append(np.abs(gen.planter.heading - h0).mean() / (steps * self.dt))
            gen.load_state_dict(saved)
        gen.set_morph(straight, straight, 0.0)
        return float(min(rates))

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
