"""Building a :class:`~synergy_core.crowd.crowd.Crowd` from a validated scenario.

The scenario's ``body`` picks the avatars' bodies: online-synthesised walkers of a learned
synergy model (``generator:MODEL``, the default ``generator:quick`` learns one from the
default dataset; :class:`~synergy_core.crowd.generator_crowd.GeneratorCrowd`), the recorded
gait cycles of a dataset clip replayed at the oscillator phase (``replay:DATASET[:CLIP]``,
:class:`~synergy_core.crowd.bodies.CycleLibrary`), or none (``none``: roots, headings and
phases only). Groups name their style by a model style or a gait label of the cycle table
(``straight``, ``turn-left``, ...; :meth:`SynergyModel.resolve_style`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from synergy_core.crowd.bodies import CycleLibrary
from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.events import Following, StyleMorph, ZoneCoupling
from synergy_core.crowd.following import DistanceFrequencyCoupling
from synergy_core.crowd.generator_crowd import GeneratorCrowd
from synergy_core.crowd.navigation import bearing
from synergy_core.crowd.scenario import _NO_BODY_STYLE, Scenario, couples_adjacency
from synergy_core.dynamics.coupling import PeriodicDrive
from synergy_core.errors import ConfigError, SynergyError

#: Prefixes of the ``body`` key.
BODY_KINDS = ("generator:", "replay:")


def body_kind(scenario: Scenario) -> tuple[str, str]:
    """``("generator" | "replay" | "none", spec)`` of a scenario's ``body`` key.

    Raises
    ------
    ConfigError
        Any other value; the message names the file and the key.
    """
    if scenario.body == "none":
        return "none", ""
    for prefix in BODY_KINDS:
        if scenario.body.startswith(prefix) and scenario.body[len(prefix):]:
            return prefix[:-1], scenario.body[len(prefix):]
    raise ConfigError(
        f"{scenario.source}: key 'body' must be 'generator:MODEL' (a model file or folder, "
        f"or 'quick'), 'replay:DATASET[:CLIP]' or 'none', got {scenario.body!r}"
    )


@cache
def body_library(spec: str) -> CycleLibrary:
    """Gait-cycle library from a dataset clip, ``"dataset:clip"`` (cached per process)."""
    from synergy_core.body.gait import cycle_set
    from synergy_core.io.datasets import load_dataset

    dataset, _, clip = spec.partition(":")
    motions = load_dataset(dataset, clips=[clip] if clip else None)
    return CycleLibrary.from_cycle_set(cycle_set(motions))


@cache
def synergy_model(spec: str):
    """The SynergyModel of ``body = "generator:SPEC"``: a model file, or "quick" for the
    3-source anechoic model of the DeepMimic walking and turning cycles (cached)."""
    from synergy_core.demixing.model_store import load_model

    return load_model(None if spec == "quick" else spec)


_MAPPINGS: dict[int, object] = {}


def crowd_mapping(model):
    """The fitted :class:`~synergy_core.dynamics.mapping.SynergyMapping` (default parameters)
    of a model, fitted once per model object in this process."""
    from synergy_core.dynamics.mapping import SynergyMapping

    key = id(model)
    if key not in _MAPPINGS:
        _MAPPINGS[key] = (model, SynergyMapping().fit(model.sources, model.periodic))
    return _MAPPINGS[key][1]


@dataclass(frozen=True)
class _ModelStyles:
    """The styles of a SynergyModel in the shape :func:`build` reads from a body."""

    model: object

    @property
    def styles(self) -> list[str]:
        return list(self.model.styles)

    @property
    def period_s(self) -> np.ndarray:
        return np.asarray(self.model.period_s, dtype=float)

    @property
    def speed_m_s(self) -> np.ndarray:  # walking speed comes from foot planting
        return np.ones(len(self.model.styles))

    def style_index(self, name: str, where: str = "style") -> int:
        """Index of the model style ``name`` names: a style, or a gait label."""
        try:
            return self.styles.index(self.model.resolve_style(name))
        except SynergyError as err:
            raise ConfigError(f"{where}: {err}") from None


def build(scenario: Scenario) -> Crowd:
    """The :class:`~synergy_core.crowd.crowd.Crowd` of a scenario, at time 0.

    With ``body = "generator:MODEL"`` the avatars are online-synthesised walkers
    (:class:`~synergy_core.crowd.crowd.GeneratorCrowd`); their groups take the model's
    styles and may not set their own ``speed_m_s`` or ``period_s``.
    """
    model = None
    kind, spec = body_kind(scenario)
    if kind == "generator":
        model = synergy_model(spec)
        for g in scenario.groups:
            if g.period_s is not None or g.speed_m_s is not None:
                raise ConfigError(
                    f"{scenario.source}: group '{g.name}': speed_m_s and period_s "
                    "are not available with a generator body"
                )
    body = body_library(spec) if kind == "replay" else None
    if model is not None:
        body = _ModelStyles(model)
    if body is None:
        styles = [_NO_BODY_STYLE]
        for g in scenario.groups:
            if g.period_s is None or g.speed_m_s is None:
                raise ConfigError(
                    f"{scenario.source}: group '{g.name}' needs period_s and speed_m_s "
                    "when body = 'none'"
                )
        period = np.array([1.0])
        speed = np.array([1.0])
    else:
        styles = list(body.styles)
        period, speed = body.period_s.copy(), body.speed_m_s.copy()
    body_styles = list(range(len(styles)))
    # Groups that set their own period or speed get a private copy of their style.
    weights, morphs, groups, positions, headings, goals, moving = [], [], [], [], [], [], []
    paths: list[np.ndarray | None] = []
    rng = np.random.default_rng(scenario.seed)
    phase0 = []
    start = 0
    for gi, g in enumerate(scenario.groups):
        n = len(g.positions)
        where = f"{scenario.source} [[group]] '{g.name}'.style"
        s = 0 if body is None else body.style_index(g.style, where)
        if g.period_s is not None or g.speed_m_s is not None or body is None:
            styles = styles + [f"{g.style}@{g.name}"]
            period = np.append(period, g.period_s if g.period_s else period[s])
            speed = np.append(speed, g.speed_m_s if g.speed_m_s else speed[s])
            body_styles.append(s)
            s = len(styles) - 1
        weights.append((s, n))
        if g.near_style is not None:
            target = (
                body.style_index(g.near_style, where.replace(".style", ".near_style"))
                if body is not None
                else 0
            )
            morphs.append(
                StyleMorph(np.arange(start, start + n), target, g.near_distance_m, g.near_gamma)
            )
        groups.append(np.full(n, gi))
        positions.append(g.positions)
        goals.append(g.goals)
        moving.append(np.broadcast_to(g.goal_velocity, (n, 2)))
        paths.append(g.waypoints)
        heading = np.where(
            np.isnan(g.goals[:, 0]), g.heading, bearing(np.nan_to_num(g.goals - g.positions))
        )
        headings.append(heading)
        phase0.append(rng.uniform(0, 2 * np.pi, n) if g.phase == "random" else np.zeros(n))
        start += n
    S = len(styles)
    style_weights = np.zeros((scenario.n, S))
    row = 0
    for s, n in weights:
        style_weights[row : row + n, s] = 1.0
        row += n
    following = None
    if scenario.following:
        f = scenario.following
        followers = np.array([x["follower"] for x in f])
        leaders = np.array([x["leader"] for x in f])
        w = style_weights
        follower_omega = 2 * np.pi * (w[followers] @ (1.0 / period))
        follower_speed = w[followers] @ speed
        goal_speed = np.linalg.norm(np.concatenate(moving)[followers], axis=-1)
        leader_speed = np.where(leaders < 0, goal_speed, w[leaders] @ speed)
        xi = {x["xi"] for x in f}
        control = {x["control"] for x in f}
        if len(xi) > 1 or len(control) > 1:
            raise ConfigError(
                f"{scenario.source} [[following]]: use one 'xi' and one 'control' for all"
            )
        following = Following(
            followers=followers,
            leaders=leaders,
            coupling=DistanceFrequencyCoupling(
                omega0=follower_omega * leader_speed / follower_speed,  # matches the target
                m=np.array([x["m"] for x in f]),
                xi=xi.pop(),
                d_sat=float(max(x["d_sat"] for x in f)),
            ),
            distance_m=np.array([x["distance_m"] for x in f]),
            control=control.pop(),
        )
    waypoints = None
    lengths = {len(w) for w in paths if w is not None}
    if len(lengths) > 1:
        raise ConfigError(f"{scenario.source}: every group's 'waypoints' must have the same length")
    if lengths:
        W = lengths.pop()
        waypoints = np.concatenate(
            [
                np.broadcast_to(w, (len(g.positions), W, 2))
                if w is not None
                else np.full((len(g.positions), W, 2), np.nan)
                for w, g in zip(paths, scenario.groups, strict=True)
            ]
        )
        walking = ~np.isnan(waypoints[:, 0, 0])
        first = waypoints[walking, 0] - np.concatenate(positions)[walking]
        headings = [np.where(walking, 0.0, np.concatenate(headings))]
        headings[0][walking] = bearing(first)
    generator = None
    vdp_a = None if scenario.oscillator == "hopf" else scenario.vdp["a"]
    if model is not None:
        from synergy_core.synthesis.generator import OnlineGenerator

        generator = OnlineGenerator(
            model,
            scenario.n,
            [model.styles[s] for s in np.argmax(style_weights, axis=1)],
            1.0 / scenario.fps,
            mapping=crowd_mapping(model),
            phase=np.concatenate(phase0) / (2 * np.pi),
            positions=np.concatenate(positions),
            headings=np.concatenate(headings),
        )
        vdp_a = None  # the generators are paced by Hopf oscillators

    def beat(period_s: float) -> PeriodicDrive:
        """A drive on the limit cycle of the first oscillators (Hopf, or Van der Pol's
        ``(y, y')`` with amplitude ``2 sqrt(a)``)."""
        if vdp_a is None:
            return PeriodicDrive(2 * np.pi / period_s)
        return PeriodicDrive(2 * np.pi / period_s, amplitude=2 * np.sqrt(vdp_a), form="velocity")

    zone = None
    z = scenario.zone
    if z is not None:
        spread = rng.uniform(-1, 1, scenario.n) * z["outside_frequency_spread"]
        zone = ZoneCoupling(
            rect=z["rect"],
            adjacency=couples_adjacency(z["partners"], scenario.n),
            k=z["k"],
            alpha=z["alpha"],
            drive=None if z["drive_period_s"] is None else beat(z["drive_period_s"]),
            outside_scale=z["outside_frequency_scale"] * (1.0 + spread),
        )
    c = scenario.coupling
    drive = None
    if c is not None and c["drive_period_s"] is not None:
        drive = beat(c["drive_period_s"])
    kwargs = dict(
        positions=np.concatenate(positions),
        headings=np.concatenate(headings),
        goals=np.concatenate(goals),
        style_weights=style_weights,
        period_s=period,
        speed_m_s=speed,
        dt=1.0 / scenario.fps,
        phase0=np.concatenate(phase0),
        oscillator=scenario.oscillator,
        vdp=scenario.vdp,
        coupling=None if c is None else c["graph"],
        members=None if c is None else c["members"],
        leader=None if c is None else c["leader"],
        drive=drive,
        navigation=scenario.navigation,
        columns=scenario.columns,
        goal_radius_m=scenario.goal_radius_m,
        body=body,
        morphs=morphs,
        perturbations=scenario.perturbations,
        groups=np.concatenate(groups),
        styles=styles,
        goal_velocity=np.concatenate(moving) if np.any(np.concatenate(moving)) else None,
        following=following,
        body_styles=None if body is None else np.array(body_styles),
        waypoints=waypoints,
        zone=zone,
        partners=None if z is None else z["partners"],
    )
    if generator is None:
        return Crowd(**kwargs)
    for key in ("body", "body_styles"):
        kwargs.pop(key)
    turning = [model.resolve_style(label) for label in ("straight", "turn-left", "turn-right")]
    return GeneratorCrowd(generator, *turning, **kwargs)
