"""Crowds of coupled, navigating walkers (thesis 5.2, 6; DESIGN.md 3, 5, 6).

Every avatar carries a first (lowest-frequency) oscillator whose phase sets its
gait phase. The oscillators of a group are coupled diffusively through
:class:`synergy_core.dynamics.coupling.CouplingGraph` (a leader avatar or an external
:class:`~synergy_core.dynamics.coupling.PeriodicDrive` one way, with gain alpha):

    x_i' = f(x_i; omega_i) + k sum_j A_ij (x_j - x_i) + alpha b_i (x_0 - x_i)

with ``f`` the Andronov-Hopf (2.16) or Van der Pol (4.2) oscillator at the gait
frequency ``omega_i`` of the avatar's current style mix. Each avatar walks along
the heading of :class:`synergy_core.crowd.navigator.Navigator` at the speed of its style
mix, scaled by its frequency relative to the style's (a frequency perturbation or
hurry changes the step rate at fixed step length).

Styles are morphed per avatar with weights over the styles of a
:class:`~synergy_core.crowd.bodies.CycleLibrary` (DESIGN.md 3): a base style, a
distance-controlled morph to another style near avatars of other groups (sigmoid, 5.6),
and the turning morph towards the left or right turning walk in proportion to the
turning rate (5.12). Joint angles are the style-weighted gait cycles of recorded data
sampled at the oscillator's phase; world joint positions follow by forward kinematics
with the root yawed to the heading and the lowest joint on the floor.
:class:`~synergy_core.crowd.generator_crowd.GeneratorCrowd` instead drives the online
synthesis: learned synergies, Van der Pol primitives and foot-planted propagation.

Everything is stepped as arrays over all avatars; there is no loop per avatar.
"""

from __future__ import annotations

import numpy as np

from synergy_core.body.skeleton import Skeleton
from synergy_core.crowd.bodies import CycleLibrary
from synergy_core.crowd.events import CrowdRecord, Following, Perturbation, StyleMorph, ZoneCoupling
from synergy_core.crowd.navigation import (
    NavigationParams,
    heading_vector,
    turn_morph,
)
from synergy_core.crowd.navigator import Navigator
from synergy_core.crowd.neighbours import NeighbourList
from synergy_core.dynamics.convergence import angular_dispersion
from synergy_core.dynamics.coupling import CouplingGraph, PeriodicDrive
from synergy_core.dynamics.integrate import check_step, rk4_step
from synergy_core.dynamics.primitives import hopf, van_der_pol, van_der_pol_rate
from synergy_core.errors import ConfigError

#: Styles used for the turning morph (labels of :func:`synergy_core.body.gait.label_style`).
TURN_LEFT, TURN_RIGHT = "turn-left", "turn-right"


class Crowd:
    """N walking avatars with coupled first oscillators and navigation.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
        Start positions ``(x, z)``, metres.
    headings : ndarray, shape (N,)
        Start headings, radians.
    goals : ndarray, shape (N, 2)
        Goals, metres (NaN rows: none).
    style_weights : ndarray, shape (N, S)
        Base style mix of each avatar (one-hot for a pure style).
    period_s, speed_m_s : ndarray, shape (S,)
        Gait period and walking speed of each style (a :class:`CycleLibrary`'s, or
        given directly when there is no body).
    dt : float
        Step, seconds.
    phase0 : ndarray, shape (N,)
        Initial oscillator phases, radians (the state starts on the limit cycle).
    oscillator : {"hopf", "vdp"}
    vdp : dict, optional
        Van der Pol ``zeta`` (1/s) and ``a`` (amplitude parameter).
    coupling : CouplingGraph, optional
        Couples the avatars ``members`` (default: all but the leader).
    members : ndarray of int, optional
    leader : int, optional
        Avatar whose oscillator is the one-way leader x_0 (needs ``coupling.alpha > 0``).
    drive : PeriodicDrive, optional
        External virtual leader instead of a leader avatar.
    navigation : NavigationParams, optional
    columns : synergy_core.crowd.obstacles.Columns, optional
    goal_radius_m : float
    body : CycleLibrary, optional
        Gives joint angles and positions; without it only roots, headings and phases.
    turning : bool
        Morph into the body's turning styles in proportion to the turning rate.
    morphs : list of StyleMorph
    perturbations : list of Perturbation
    groups : ndarray of int, shape (N,)
        Group label of each avatar (for :class:`StyleMorph`).
    styles : list of str, length S, optional
        Names of the S styles (default: the body's, else ``style0``, ...).
    goal_velocity : ndarray, shape (N, 2), optional
        Goals move at this velocity, m/s (a marching formation's slots).
    waypoints : ndarray, shape (N, W, 2), optional
        Cyclic paths: an avatar walks through its waypoints in turn, starting with
        the first, instead of stopping at a goal (NaN rows: none).
    zone : ZoneCoupling, optional
        State-dependent coupling instead of ``coupling``.
    partners : ndarray of int, shape (P, 2), optional
        Pairs whose phase difference is tracked (``partner_phase``, ``partner_inside``
        per step: the absolute wrapped difference, and whether both are in the zone).
    body_styles : ndarray of int, shape (S,), optional
        The body style whose gait cycle each of the S styles plays (default: style s
        is body style s); lets a group walk a body style at its own speed or period.
    following : Following, optional
    """

    def __init__(
        self,
        positions: np.ndarray,
        headings: np.ndarray,
        goals: np.ndarray,
        style_weights: np.ndarray,
        period_s: np.ndarray,
        speed_m_s: np.ndarray,
        dt: float,
        phase0: np.ndarray,
        oscillator: str = "hopf",
        vdp: dict | None = None,
        coupling: CouplingGraph | None = None,
        members: np.ndarray | None = None,
        leader: int | None = None,
        drive: PeriodicDrive | None = None,
        navigation: NavigationParams | None = None,
        columns=None,
        goal_radius_m: float = 0.5,
        body: CycleLibrary | None = None,
        turning: bool = True,
        morphs: list[StyleMorph] | None = None,
        perturbations: list[Perturbation] | None = None,
        groups: np.ndarray | None = None,
        styles: list[str] | None = None,
        goal_velocity: np.ndarray | None = None,
        following: Following | None = None,
        body_styles: np.ndarray | None = None,
        waypoints: np.ndarray | None = None,
        zone: ZoneCoupling | None = None,
        partners: np.ndarray | None = None,
    ) -> None:
        self.positions = np.array(positions, dtype=float)
        n = len(self.positions)
        self.n = n
        self.dt = float(dt)
        self.t = 0.0
        self.base_weights = np.array(style_weights, dtype=float)
        self.period_s = np.asarray(period_s, dtype=float)
        self.speed_m_s = np.asarray(speed_m_s, dtype=float)
        self.body = body
        if styles is None:
            styles = (
                body.styles if body is not None else [f"style{i}" for i in range(len(period_s))]
            )
        if len(styles) != self.base_weights.shape[1] or len(styles) != len(self.period_s):
            raise ConfigError("style_weights, period_s and styles must agree on the styles")
        self.styles = list(styles)
        self.navigator = Navigator(headings, goals, navigation, columns, goal_radius_m)
        self.waypoints = None if waypoints is None else np.asarray(waypoints, dtype=float)
        self.waypoint = np.zeros(n, dtype=int)
        if self.waypoints is not None:
            walking = ~np.isnan(self.waypoints[:, 0, 0])
            self.navigator.passing = walking
            self.navigator.goals[walking] = self.waypoints[walking, 0]
        self.zone = zone
        self.partners = None if partners is None else np.asarray(partners, dtype=int)
        self.partner_phase: list[np.ndarray] = []
        self.partner_inside: list[np.ndarray] = []
        self._zone_graph: tuple[bytes, CouplingGraph] | None = None
        self.goals0 = self.navigator.goals.copy()
        self.goal_velocity = None if goal_velocity is None else np.asarray(goal_velocity, float)
        self.following = following
        self.gap = np.zeros(0 if following is None else len(following.followers))
        self.morphs = list(morphs or [])
        self.perturbations = list(perturbations or [])
        self.groups = np.zeros(n, int) if groups is None else np.asarray(groups, int)
        S = self.base_weights.shape[1]
        self.body_styles = np.arange(S) if body_styles is None else np.asarray(body_styles, int)
        if body is not None and (
            self.body_styles.shape != (S,) or np.any(self.body_styles >= len(body.styles))
        ):
            raise ConfigError(f"body_styles must give one of the body's styles for each of {S}")
        self.turn_styles = None
        if turning and body is not None and {TURN_LEFT, TURN_RIGHT} <= set(body.styles):
            self.turn_styles = (body.styles.index(TURN_LEFT), body.styles.index(TURN_RIGHT))
        if oscillator not in ("hopf", "vdp"):
            raise ConfigError(f"oscillator must be 'hopf' or 'vdp', got {oscillator!r}")
        self.oscillator = oscillator
        self.vdp = {"zeta": 1.0, "a": 1.0, **(vdp or {})}
        self.coupling = coupling
        self.leader = leader
        self.drive = drive
        if coupling is not None:
            if members is None:
                members = np.setdiff1d(np.arange(n), [] if leader is None else [leader])
            self.members = np.asarray(members, dtype=int)
            if coupling.n != len(self.members):
                raise ConfigError(
                    f"coupling graph has {coupling.n} avatars but {len(self.members)} are coupled"
                )
            if coupling.alpha > 0 and leader is None and drive is None:
                raise ConfigError("coupling alpha > 0 needs a leader avatar or a drive")
        else:
            self.members = np.zeros(0, int)
        self.weights = self.base_weights.copy()
        self.omega = self._frequency()
        amp = 1.0 if oscillator == "hopf" else 2.0 * np.sqrt(self.vdp["a"])
        phase0 = np.asarray(phase0, dtype=float)
        if oscillator == "hopf":
            self.state = np.stack([np.cos(phase0), np.sin(phase0)], axis=-1)
        else:
            self.state = amp * np.stack([np.cos(phase0), -self.omega * np.sin(phase0)], axis=-1)
        check_step(self.dt, self._fastest_rate())
        self.velocities = np.zeros_like(self.positions)
        self._everyone_coupled = np.array_equal(self.members, np.arange(n))
        params = self.navigator.params
        self.neighbours = NeighbourList(params.predict_range_m, close_radius=params.slow_distance_m)
        self.min_distance_m = np.inf
        self.min_column_gap_m = np.inf
        self.dispersion: list[float] = []
        self.gap_history: list[np.ndarray] = []  # following gaps after each step, metres
        self.group_dispersion: list[float] = []  # members only, when there is a leader
        self.sync_set = self._sync_set()

    # -- pieces of one step ---------------------------------------------------------
    def _fastest_rate(self) -> float:
        """Largest Jacobian eigenvalue magnitude to expect, rad/s, for the RK4 step check:
        the oscillator's (at the fastest style and perturbation) plus the coupling's
        ``|k| lambda_max(L) + alpha``."""
        scale = max([1.0] + [p.frequency_scale for p in self.perturbations])
        if self.zone is not None:
            scale *= max(1.0, float(self.zone.outside_scale.max()))
        omega = float(2 * np.pi / self.period_s.min())
        if self.following is not None and self.following.control == "frequency":
            # |xi| <= |m| d_sat (sigmoid), or |m| times the 8 m range (linear)
            c = self.following.coupling
            reach = c.d_sat if c.xi == "sigmoid" else self.navigator.params.predict_range_m
            omega = max(omega, float(np.max(np.abs(c.omega0) + np.abs(c.m) * reach)))
        omega *= scale
        if self.oscillator == "hopf":
            rate = omega + 2.0  # eigenvalues of the Hopf Jacobian: |1 - 2 r^2 +- i omega|
        else:
            rate = van_der_pol_rate(self.vdp["zeta"], self.vdp["a"], omega)
        return rate + self._coupling_rate()

    def _coupling_rate(self) -> float:
        """``|k| lambda_max(L) + alpha`` of the couplings, 1/s."""
        rate = 0.0
        for graph in (
            self.coupling,
            None if self.zone is None else self.zone.graph(np.ones(self.n, bool)),
        ):
            if graph is not None:
                rate += abs(graph.k) * graph.laplacian_max()
                rate += graph.alpha
        return rate

    def _sync_set(self) -> np.ndarray:
        """Avatars whose phases should agree: the coupled ones and their leader avatar."""
        if self.coupling is None:
            return np.arange(self.n)
        extra = [] if self.leader is None else [self.leader]
        return np.union1d(self.members, extra).astype(int)

    def _frequency(self) -> np.ndarray:
        """Gait angular frequency of each avatar, rad/s: its style mix (5.5), or the
        distance-frequency coupling of a follower (2.46), times a perturbation."""
        omega = 2 * np.pi * (self.weights @ (1.0 / self.period_s))
        f = self.following
        if f is not None:
            own = f.leaders < 0
            target = np.where(
                own[:, None], self.navigator.goals[f.followers], self.positions[f.leaders]
            )
            ahead = heading_vector(self.navigator.heading[f.followers])
            lead = np.einsum("fa,fa->f", target - self.positions[f.followers], ahead)
            self.gap = lead - f.distance_m
            if f.control == "frequency":
                omega[f.followers] = f.coupling.omega(self.gap)
        if self.zone is not None:
            outside = ~self.zone.inside(self.positions)
            omega[outside] *= self.zone.outside_scale[outside]
        for p in self.perturbations:
            if p.t_on <= self.t < p.t_off:
                omega[p.avatar] *= p.frequency_scale
        return omega

    def _style_weights(self) -> np.ndarray:
        """Base style, distance morphs (5.6) and the turning morph (5.12) as weights (N, S)."""
        w = self.base_weights.copy()
        for m in self.morphs:
            eta = m.eta(self.positions, self.groups)
            target = np.zeros(w.shape[1])
            target[m.target] = 1.0
            w[m.avatars] = (1 - eta)[:, None] * w[m.avatars] + eta[:, None] * target
        if self.turn_styles is not None:
            eta, left = turn_morph(self.navigator.turn_rate, self.navigator.params.max_turn_rate)
            turn = np.zeros_like(w)
            turn[left, self.turn_styles[0]] = 1.0
            turn[~left, self.turn_styles[1]] = 1.0
            w = (1 - eta)[:, None] * w + eta[:, None] * turn
        return w

    def _rhs(self, state: np.ndarray, omega: np.ndarray, coupling: np.ndarray) -> np.ndarray:
        if self.oscillator == "hopf":
            d = hopf(state, omega)
        else:
            d = van_der_pol(state, self.vdp["zeta"], self.vdp["a"], omega)
        return d + coupling

    def coupling_term(self, state: np.ndarray | None = None) -> np.ndarray:
        """Coupling input of every avatar's first oscillator, shape (N, 2).

        ``k sum_j A_ij (x_j - x_i) + alpha b_i (x_0 - x_i)`` for the coupled avatars, 0
        for the others, at ``state`` (N, 2) (default: the current state), at the current
        time and positions (zones).
        """
        state = self.state if state is None else state
        out = np.zeros_like(state)
        if self.zone is not None:
            inside = self.zone.inside(self.positions)
            key = inside.tobytes()
            if self._zone_graph is None or self._zone_graph[0] != key:
                self._zone_graph = (key, self.zone.graph(inside))
            lead = None if self.zone.drive is None else self.zone.drive.state(self.t)
            out += self._zone_graph[1].force(state, lead, self.t)
        if self.coupling is not None:
            if self.leader is not None:
                lead = state[self.leader]
            else:
                lead = None if self.drive is None else self.drive.state(self.t)
            if self._everyone_coupled:  # graph node i is avatar i
                out += self.coupling.force(state, lead, self.t)
            else:
                out[self.members] = self.coupling.force(state[self.members], lead, self.t)
        return out

    def oscillator_frequency(self) -> np.ndarray:
        """Angular frequency (N,) of the first oscillators this step, rad/s."""
        return self.omega

    def first_oscillator_rhs(self, state: np.ndarray) -> np.ndarray:
        """Time derivative (N, 2) of the coupled first oscillators at ``state`` (N, 2).

        The oscillator (2.16 or 4.2) at :meth:`oscillator_frequency` plus
        :meth:`coupling_term` at the same state: the system the crowd integrates (the
        coupling is evaluated inside every RK4 stage) and the one the contraction
        report of its scenario is stated for.
        """
        return self._rhs(state, self.oscillator_frequency(), self.coupling_term(state))

    def phases(self) -> np.ndarray:
        """First-oscillator phases (N,), radians, increasing along the cycle."""
        if self.oscillator == "hopf":
            return np.arctan2(self.state[:, 1], self.state[:, 0])
        return np.arctan2(-self.state[:, 1] / self.omega, self.state[:, 0])

    def step(self) -> None:
        """Advance every avatar by ``dt``: styles, oscillators, headings, positions."""
        pairs = self._begin_step()
        self.state = rk4_step(self.first_oscillator_rhs, self.state, self.dt)
        self.navigator.step(self.positions, self.velocities, self.dt, 2 * np.pi / self.omega, pairs)
        self.velocities = self.navigator.velocities(self.positions, self._walking_speed(), pairs)
        self.positions = self.positions + self.dt * self.velocities
        self._end_step()

    def _begin_step(self):
        """Neighbour pairs, the closest distance so far, style weights and frequencies."""
        p = self.navigator.params
        if (self.neighbours.radius, self.neighbours.close_radius) != (
            p.predict_range_m, min(p.slow_distance_m, p.predict_range_m)
        ):  # navigation parameters set after building
            self.neighbours = NeighbourList(p.predict_range_m, close_radius=p.slow_distance_m)
        pairs = self.neighbours.pairs(self.positions)
        self.min_distance_m = min(self.min_distance_m, pairs.min_distance())
        self.weights = self._style_weights()
        self.omega = self._frequency()
        return pairs

    def _walking_speed(self) -> np.ndarray:
        """Style speed times the frequency ratio (fixed stride), or the follower's stride."""
        style_omega = 2 * np.pi * (self.weights @ (1.0 / self.period_s))
        speed = (self.weights @ self.speed_m_s) * self.omega / style_omega
        f = self.following
        if f is not None and f.control == "stride":
            stride = f.coupling.omega(self.gap) / f.coupling.omega0
            speed[f.followers] *= np.clip(stride, 0.0, None)
        return speed

    def _end_step(self) -> None:
        """Clock, waypoints, moving goals and the per-step measurements."""
        self.t += self.dt
        if self.waypoints is not None:
            passed = self.navigator.passing & self.navigator.reached(self.positions)
            self.waypoint[passed] = (self.waypoint[passed] + 1) % self.waypoints.shape[1]
            self.navigator.goals[passed] = self.waypoints[passed, self.waypoint[passed]]
        if self.goal_velocity is not None:
            self.navigator.goals = self.goals0 + self.t * self.goal_velocity
        if len(self.navigator.columns):
            gap = self.navigator.columns.surface_distance(self.positions)
            self.min_column_gap_m = min(self.min_column_gap_m, float(gap.min()))
        if self.partners is not None:
            ph = self.phases()
            a, b = self.partners[:, 0], self.partners[:, 1]
            self.partner_phase.append(np.abs(np.angle(np.exp(1j * (ph[a] - ph[b])))))
            inside = self.zone.inside(self.positions) if self.zone is not None else None
            self.partner_inside.append(
                np.ones(len(a), bool) if inside is None else inside[a] & inside[b]
            )
        if self.following is not None:
            self.gap_history.append(self.gap.copy())
        if len(self.sync_set) > 1:
            self.dispersion.append(float(angular_dispersion(self.phases()[self.sync_set])))
        if self.leader is not None and len(self.members) > 1:
            self.group_dispersion.append(float(angular_dispersion(self.phases()[self.members])))

    def frame(self) -> dict[str, np.ndarray]:
        """The current state as arrays: roots (N,3), headings, phases, states, angles, positions."""
        roots = np.stack([self.positions[:, 0], np.zeros(self.n), self.positions[:, 1]], axis=-1)
        out = {
            "roots": roots,
            "headings": self.navigator.heading.copy(),
            "phases": self.phases(),
            "states": self.state.copy(),
            "weights": self.weights.copy(),
        }
        if self.body is not None:
            to_body = np.zeros((len(self.styles), len(self.body.styles)))
            to_body[np.arange(len(self.styles)), self.body_styles] = 1.0
            dof = self.body.angles(self.phases(), self.weights @ to_body)
            out["angles"] = dof.astype(np.float32)
            out["positions"] = self.body.positions(dof, self.positions, out["headings"]).astype(
                np.float32
            )
        return out

    def run(self, duration_s: float, record_every: int = 1, progress=None) -> CrowdRecord:
        """Simulate ``duration_s`` seconds, recording every ``record_every``-th step.

        ``progress(step, n_steps)``, if given, is called every 64 steps.

        Returns
        -------
        CrowdRecord
            Arrays stacked over recorded frames (the first is the initial state).
        """
        n_steps = int(round(duration_s / self.dt))
        frames, times = [self.frame()], [self.t]
        for s in range(1, n_steps + 1):
            self.step()
            if s % record_every == 0:
                frames.append(self.frame())
                times.append(self.t)
            if progress is not None and s % 64 == 0:
                progress(s, n_steps)
        rec = {key: np.stack([f[key] for f in frames]) for key in frames[0]}
        return CrowdRecord(
            times=np.asarray(times),
            roots=rec["roots"],
            headings=rec["headings"],
            phases=rec["phases"],
            states=rec["states"],
            weights=rec["weights"],
            angles=rec.get("angles"),
            positions=rec.get("positions"),
        )

    def oscillator_params(self) -> dict | None:
        """Van der Pol ``zeta``, ``a``, ``omega0`` of the first oscillators (None for Hopf),
        for :func:`synergy_core.dynamics.contraction.analyse`."""
        if self.oscillator == "hopf":
            return None
        return {**self.vdp, "omega0": float(np.median(self.omega))}

    @property
    def skeleton(self) -> Skeleton | None:
        """Rig of the recorded joint positions (None without a body)."""
        return None if self.body is None else self.body.skeleton

    @property
    def dof_labels(self) -> list[str] | None:
        """Labels of the recorded joint angles (None without a body)."""
        return None if self.body is None else list(self.body.dof_labels)

    def reached(self) -> np.ndarray:
        """Bool (N,): avatar is at its goal."""
        return self.navigator.reached(self.positions)
