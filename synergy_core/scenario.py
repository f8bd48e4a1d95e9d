"""Crowd scenarios as TOML files, validated on load (thesis 5.2, 6; DESIGN.md 6).

A scenario names its groups of avatars, the couplings of their first oscillators,
perturbations, navigation constants, columns, and what the theory predicts.
Shipped scenarios live in ``synergy_core/scenarios/*.toml`` (:func:`available`).
Every error names the file and the key. Keys (units in the names; defaults in
brackets):

* top level: ``name``, ``description``, ``duration_s``, ``fps`` [60],
  ``record_fps`` [fps], ``seed`` [0], ``body`` ["walk-take:test": the gait cycles
  of a dataset clip give joint angles; "none": roots, headings and phases only].
* ``[oscillator]``: ``kind`` ["hopf" | "vdp"], ``zeta``, ``a`` [1, 1] (Van der Pol).
* ``[[group]]``: ``name``; ``layout`` ["line" abreast | "grid" | "explicit"] with
  ``n``, ``spacing_m`` [1.5], ``columns``, ``stagger`` (grid), ``origin`` [x, z]
  or ``positions`` (explicit); ``heading_deg`` [0 = +x]; ``jitter_m`` [0];
  ``style`` ["straight"]; ``speed_m_s`` and ``period_s`` [the style's];
  ``phase`` ["random" | "equal"]; ``goal`` ["none" | "ahead" with
  ``goal_distance_m`` | "offset" with ``goal_offset`` | "explicit" with ``goals``];
  ``goal_velocity`` [0, 0] m/s (moving goals); ``waypoints`` (a cyclic path);
  ``near_style``, ``near_distance_m`` [4], ``near_gamma`` [2] (style change near
  avatars of other groups, 5.6).
* ``[coupling]``: ``topology`` (all-to-all, chain, ring, star) or ``adjacency``,
  ``k``, ``alpha`` [0], ``leader`` (avatar) or ``drive_period_s`` (a beat),
  ``members`` [all but the leader], ``schedule`` [[t_on, t_off], ...].
* ``[zone]``: couplings only inside ``rect`` [x_min, x_max, z_min, z_max] between
  ``partners`` [[a, b], ...] and neighbouring couples (:func:`couples_adjacency`),
  ``k``, ``alpha``, ``drive_period_s``, ``outside_frequency_scale``,
  ``outside_frequency_spread``.
* ``[[perturbation]]``: ``avatar``, ``t_on``, ``t_off``, ``frequency_scale``.
* ``[[following]]``: ``follower``, ``leader`` (avatar or "goal"), ``m`` (rad/s per
  m), ``xi`` ["sigmoid" | "linear"], ``d_sat`` [0.5], ``distance_m`` [0],
  ``control`` ["frequency" | "stride"].
* ``[navigation]``: any :class:`~synergy_core.navigation.NavigationParams` field,
  ``goal_radius_m`` [0.5]. ``[columns]``: ``centres``, ``radius_m`` [0.4].
* ``[sync]``: ``threshold`` [0.05] on the angular dispersion R, ``hold_s`` [2].
* ``[expect]``: ``synchronized`` with ``synchronized_within_s``,
  ``min_distance_m``, ``goals_reached``, ``following_converges``,
  ``partners_resync``; :func:`agreement` checks the run against them.

Running a scenario (:func:`run`) gives a :class:`synergy_core.crowd.CrowdRecord`
and the metrics of :func:`metrics`; :func:`save` writes ``run.npz`` (what the
renderer needs: world joint positions, parents, joint names, fps, plus roots,
headings, angles, phases, times) and ``run.json`` (metrics) atomically.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.contraction import analyse
from synergy_core.convergence import sync_time as convergence_sync_time
from synergy_core.coupling import CouplingError, CouplingGraph, PeriodicDrive, adjacency
from synergy_core.crowd import (
    Crowd,
    CrowdRecord,
    CycleLibrary,
    Following,
    GeneratorCrowd,
    Perturbation,
    StyleMorph,
    ZoneCoupling,
)
from synergy_core.errors import ConfigError
from synergy_core.following import DistanceFrequencyCoupling
from synergy_core.navigation import Columns, NavigationParams, bearing

#: Name of the single style of a scenario without a body (``body = "none"``); each
#: group then gives its own ``period_s`` and ``speed_m_s``.
_NO_BODY_STYLE = "walk"

#: A follower whose final gap (distance kept minus the set distance) is below this
#: has converged, metres.
FOLLOW_TOLERANCE_M = 0.25


class _Table:
    """A TOML table with the file and key path for error messages."""

    def __init__(self, data: dict, where: str) -> None:
        self.data = data
        self.where = where
        self.used: set[str] = set()

    def err(self, name: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.where}: key '{name}' {problem}")

    def get(self, name: str, kind, default=..., check=None, problem: str = ""):
        self.used.add(name)
        if name not in self.data:
            if default is ...:
                raise self.err(name, "is required")
            return default
        value = self.data[name]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.err(name, f"must be {names}, got {value!r}")
        if check is not None and not check(value):
            raise self.err(name, f"{problem}, got {value!r}")
        return value

    def points(self, name: str, default=...) -> np.ndarray | None:
        value = self.get(name, list, default)
        if value is None:
            return None
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise self.err(name, "must be a list of [x, z] pairs of numbers") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
            raise self.err(name, f"must be a list of [x, z] pairs of numbers, got {value!r}")
        return arr

    def point(self, name: str, default=...) -> np.ndarray:
        """One floor point ``[x, z]`` in metres, shape (2,)."""
        value = self.get(name, list, default)
        arr = (
            np.asarray(value, dtype=float)
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            else np.zeros(0)
        )
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise self.err(name, f"must be a point [x, z] of two numbers (metres), got {value!r}")
        return arr

    def table(self, name: str, required: bool = False) -> _Table:
        self.used.add(name)
        value = self.data.get(name, None)
        if value is None:
            if required:
                raise self.err(name, "(a table) is required")
            value = {}
        if not isinstance(value, dict):
            raise self.err(name, "must be a table")
        return _Table(value, f"{self.where} [{name}]")

    def tables(self, name: str) -> list[_Table]:
        self.used.add(name)
        value = self.data.get(name, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.err(name, "must be an array of tables [[...]]")
        return [_Table(v, f"{self.where} [[{name}]] #{i + 1}") for i, v in enumerate(value)]

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(f"{self.where}: unknown key(s) {unknown}")


def _positive(x) -> bool:
    return math.isfinite(x) and x > 0


@dataclass
class Group:
    """One group of avatars of a scenario (see the module text)."""

    name: str
    positions: np.ndarray
    heading: float
    style: str
    goals: np.ndarray
    speed_m_s: float | None
    period_s: float | None
    phase: str
    goal_velocity: np.ndarray
    waypoints: np.ndarray | None = None
    near_style: str | None = None
    near_distance_m: float = 4.0
    near_gamma: float = 2.0


@dataclass
class Scenario:
    """A validated scenario (see :func:`load`)."""

    name: str
    description: str
    source: str
    duration_s: float
    fps: float
    record_fps: float
    seed: int
    body: str
    oscillator: str
    vdp: dict
    groups: list[Group]
    coupling: dict | None
    perturbations: list[Perturbation]
    navigation: NavigationParams
    goal_radius_m: float
    columns: Columns
    sync_threshold: float
    sync_hold_s: float
    following: list[dict] = field(default_factory=list)
    zone: dict | None = None
    expect: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return sum(len(g.positions) for g in self.groups)


def _offsets(t: _Table) -> np.ndarray:
    """Group-frame offsets (forward, left) of a 'line' or 'grid' layout, metres."""
    layout = t.get(
        "layout",
        str,
        "line",
        lambda v: v in ("line", "grid", "explicit"),
        "must be 'line', 'grid' or 'explicit'",
    )
    n = t.get("n", int, check=lambda v: v >= 1, problem="must be a positive integer")
    spacing = t.get("spacing_m", float, 1.5, _positive, "must be a positive distance")
    if layout == "line":  # side by side, abreast of the walking direction
        return np.stack([np.zeros(n), (np.arange(n) - (n - 1) / 2) * spacing], axis=-1)
    cols = t.get(
        "columns", int, int(np.ceil(np.sqrt(n))), lambda v: v >= 1, "must be a positive integer"
    )
    stagger = t.get("stagger", bool, False)
    r, c = np.divmod(np.arange(n), cols)
    left = (c - (cols - 1) / 2 + 0.5 * (r % 2) * stagger) * spacing
    return np.stack([-r * spacing, left], axis=-1)


def _rotate(offsets: np.ndarray, heading: float) -> np.ndarray:
    """Group-frame offsets (forward, left) to floor vectors (x, z) at ``heading``."""
    fwd = np.array([np.cos(heading), -np.sin(heading)])
    left = np.array([-np.sin(heading), -np.cos(heading)])
    return offsets[:, :1] * fwd + offsets[:, 1:] * left


def _group(t: _Table, index: int) -> Group:
    name = t.get("name", str, f"group{index + 1}")
    heading = math.radians(t.get("heading_deg", float, 0.0, math.isfinite, "must be finite"))
    if t.data.get("layout") == "explicit":
        t.get("layout", str)
        pos = t.points("positions")
    else:
        origin = t.point("origin", [0.0, 0.0])
        pos = origin + _rotate(_offsets(t), heading)
    jitter = t.get("jitter_m", float, 0.0, lambda v: v >= 0, "must be >= 0")
    rng = np.random.default_rng(t.get("seed", int, index))
    slots = pos  # goals 'ahead' and 'offset' keep the layout's order (formation slots)
    pos = pos + rng.normal(0.0, jitter, pos.shape)
    n = len(pos)
    goal = t.get(
        "goal",
        str,
        "none",
        lambda v: v in ("none", "ahead", "offset", "explicit"),
        "must be 'none', 'ahead', 'offset' or 'explicit'",
    )
    if goal == "none":
        goals = np.full((n, 2), np.nan)
    elif goal == "ahead":
        dist = t.get("goal_distance_m", float, check=_positive, problem="must be positive")
        goals = slots + dist * np.array([np.cos(heading), -np.sin(heading)])
    elif goal == "offset":
        goals = slots + t.point("goal_offset")
    else:
        goals = t.points("goals")
        if len(goals) != n:
            raise t.err("goals", f"must have one [x, z] goal per avatar ({n}), got {len(goals)}")
    goal_velocity = t.point("goal_velocity", [0.0, 0.0])
    waypoints = t.points("waypoints", None)
    group = Group(
        name=name,
        waypoints=waypoints,
        goal_velocity=goal_velocity,
        positions=pos,
        heading=heading,
        style=t.get("style", str, "straight"),
        goals=goals,
        speed_m_s=t.get("speed_m_s", float, None, _positive, "must be a positive speed"),
        period_s=t.get("period_s", float, None, _positive, "must be a positive period"),
        phase=t.get(
            "phase",
            str,
            "random",
            lambda v: v in ("random", "equal"),
            "must be 'random' or 'equal'",
        ),
        near_style=t.get("near_style", str, None),
        near_distance_m=t.get("near_distance_m", float, 4.0, _positive, "must be positive"),
        near_gamma=t.get("near_gamma", float, 2.0, _positive, "must be positive"),
    )
    t.done()
    return group


def _coupling(t: _Table, n: int) -> dict | None:
    if not t.data:
        return None
    out = {
        "k": t.get("k", float, check=math.isfinite, problem="must be a finite gain"),
        "alpha": t.get("alpha", float, 0.0, lambda v: math.isfinite(v) and v >= 0, "must be >= 0"),
        "leader": t.get(
            "leader", int, None, lambda v: 0 <= v < n, f"must be an avatar index in 0..{n - 1}"
        ),
        "drive_period_s": t.get("drive_period_s", float, None, _positive, "must be positive"),
    }
    if out["leader"] is not None and out["drive_period_s"] is not None:
        raise t.err("drive_period_s", "cannot be combined with 'leader' (one x_0 only)")
    members = t.get("members", list, None)
    if members is None:
        members = [i for i in range(n) if i != out["leader"]]
    if not all(isinstance(m, int) and 0 <= m < n for m in members) or len(set(members)) < 2:
        raise t.err("members", f"must list at least 2 distinct avatar indices in 0..{n - 1}")
    if out["leader"] in members:
        raise t.err("members", "must not contain the leader")
    out["members"] = np.asarray(members, int)
    m = len(members)
    if "adjacency" in t.data:
        try:
            a = np.asarray(t.get("adjacency", list), dtype=float)
        except (TypeError, ValueError):
            raise t.err("adjacency", "must be a square matrix of numbers") from None
        out["topology"] = a
        out["name"] = "custom"
    else:
        topology = t.get("topology", str)
        out["name"] = topology
        try:
            out["topology"] = adjacency(topology, m)
        except CouplingError as err:
            raise t.err("topology", str(err)) from None
    if out["topology"].shape != (m, m):
        raise t.err("adjacency", f"must be {m} x {m} for the {m} coupled avatars")
    schedule = t.get("schedule", list, None)
    try:
        out["graph"] = CouplingGraph(
            out["topology"], out["k"], alpha=out["alpha"], schedule=schedule
        )
    except CouplingError as err:
        raise ConfigError(f"{t.where}: {err}") from None
    if out["alpha"] > 0 and out["leader"] is None and out["drive_period_s"] is None:
        raise t.err("alpha", "> 0 needs a 'leader' avatar or a 'drive_period_s'")
    t.done()
    return out


def _zone(t: _Table, n: int) -> dict | None:
    """The ``[zone]`` table: couplings inside a rectangle between partners and couples."""
    if not t.data:
        return None
    rect = t.get("rect", list)
    if len(rect) != 4 or not all(isinstance(v, (int, float)) for v in rect):
        raise t.err("rect", f"must be [x_min, x_max, z_min, z_max] in metres, got {rect!r}")
    partners = t.get("partners", list)
    try:
        pairs = np.asarray(partners, dtype=int)
    except (TypeError, ValueError):
        raise t.err("partners", "must be a list of [a, b] avatar index pairs") from None
    if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.min() < 0 or pairs.max() >= n:
        raise t.err("partners", f"must be a list of [a, b] avatar index pairs in 0..{n - 1}")
    out = {
        "rect": tuple(float(v) for v in rect),
        "partners": pairs,
        "k": t.get("k", float, check=math.isfinite, problem="must be a finite gain"),
        "alpha": t.get("alpha", float, 0.0, lambda v: v >= 0, "must be >= 0"),
        "drive_period_s": t.get("drive_period_s", float, None, _positive, "must be positive"),
        "outside_frequency_scale": t.get(
            "outside_frequency_scale", float, 1.0, _positive, "must be positive"
        ),
        "outside_frequency_spread": t.get(
            "outside_frequency_spread", float, 0.0, lambda v: 0 <= v < 1, "must be in [0, 1)"
        ),
    }
    if out["alpha"] > 0 and out["drive_period_s"] is None:
        raise t.err("alpha", "> 0 needs a 'drive_period_s' (the beat)")
    t.done()
    return out


def couples_adjacency(partners: np.ndarray, n: int) -> np.ndarray:
    """Partners coupled to each other and to the couples before and after them in the list."""
    a = np.zeros((n, n))
    a[partners[:, 0], partners[:, 1]] = 1.0
    for c0, c1 in zip(partners[:-1], partners[1:], strict=True):
        a[np.ix_(c0, c1)] = 1.0
    a = np.maximum(a, a.T)
    np.fill_diagonal(a, 0.0)
    return a


def load(path_or_name: str | Path) -> Scenario:
    """Load and validate a scenario: a path to a TOML file or a shipped scenario's name.

    Raises
    ------
    ConfigError
        Unreadable TOML, or a missing, mistyped, out-of-range or unknown key; the
        message names the file and the key.
    """
    path = resolve(path_or_name)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    top = _Table(data, str(path))
    fps = top.get("fps", float, 60.0, _positive, "must be a positive rate in Hz")
    groups = [_group(t, i) for i, t in enumerate(top.tables("group"))]
    if not groups:
        raise top.err("group", "needs at least one [[group]] table")
    n = sum(len(g.positions) for g in groups)
    osc = top.table("oscillator")
    coupling = _coupling(top.table("coupling"), n)
    perturbations = []
    for t in top.tables("perturbation"):
        p = Perturbation(
            avatar=t.get(
                "avatar", int, check=lambda v: 0 <= v < n, problem=f"must be in 0..{n - 1}"
            ),
            t_on=t.get("t_on", float, check=math.isfinite, problem="must be a time in s"),
            t_off=t.get("t_off", float, check=lambda v: not math.isnan(v), problem="not a time"),
            frequency_scale=t.get("frequency_scale", float, check=_positive, problem="must be > 0"),
        )
        if p.t_off <= p.t_on:
            raise t.err("t_off", f"must be after t_on ({p.t_on})")
        t.done()
        perturbations.append(p)
    following = []
    for t in top.tables("following"):
        leader = t.get(
            "leader",
            (int, str),
            check=lambda v: v == "goal" or (isinstance(v, int) and 0 <= v < n),
            problem=f"must be an avatar in 0..{n - 1} or 'goal'",
        )
        following.append(
            {
                "follower": t.get(
                    "follower",
                    int,
                    check=lambda v: 0 <= v < n,
                    problem=f"must be an avatar in 0..{n - 1}",
                ),
                "leader": -1 if leader == "goal" else leader,
                "m": t.get("m", float, check=math.isfinite, problem="must be a finite gain"),
                "xi": t.get(
                    "xi",
                    str,
                    "sigmoid",
                    lambda v: v in ("linear", "sigmoid"),
                    "must be 'linear' or 'sigmoid'",
                ),
                "d_sat": t.get("d_sat", float, 0.5, _positive, "must be a positive distance"),
                "distance_m": t.get("distance_m", float, 0.0, lambda v: v >= 0, "must be >= 0"),
                "control": t.get(
                    "control",
                    str,
                    "frequency",
                    lambda v: v in ("frequency", "stride"),
                    "must be 'frequency' or 'stride'",
                ),
            }
        )
        if following[-1]["follower"] == following[-1]["leader"]:
            raise t.err("leader", "must differ from the follower")
        t.done()
    zone = _zone(top.table("zone"), n)
    nav_t = top.table("navigation")
    goal_radius = nav_t.get("goal_radius_m", float, 0.5, _positive, "must be positive")
    nav_fields = {k: nav_t.get(k, float) for k in list(nav_t.data) if k != "goal_radius_m"}
    try:
        navigation = NavigationParams(**nav_fields)
    except TypeError as err:
        raise ConfigError(f"{nav_t.where}: {err}") from None
    except ConfigError as err:
        raise ConfigError(f"{nav_t.where}: {err}") from None
    col_t = top.table("columns")
    centres = col_t.points("centres") if "centres" in col_t.data else np.zeros((0, 2))
    columns = Columns(centres, col_t.get("radius_m", float, 0.4, _positive, "must be positive"))
    col_t.done()
    sync = top.table("sync")
    expect = top.table("expect")
    exp = {
        "synchronized": expect.get("synchronized", bool, None),
        "synchronized_within_s": expect.get(
            "synchronized_within_s", float, None, _positive, "must be positive"
        ),
        "min_distance_m": expect.get("min_distance_m", float, None, _positive, "must be > 0"),
        "following_converges": expect.get("following_converges", bool, None),
        "partners_resync": expect.get("partners_resync", bool, None),
        "goals_reached": expect.get(
            "goals_reached", float, None, lambda v: 0 <= v <= 1, "must be a fraction in [0, 1]"
        ),
    }
    if (exp["synchronized"] is None) != (exp["synchronized_within_s"] is None):
        raise expect.err("synchronized_within_s", "and 'synchronized' go together")
    expect.done()
    scenario = Scenario(
        name=top.get("name", str),
        description=top.get("description", str),
        source=str(path),
        duration_s=top.get("duration_s", float, check=_positive, problem="must be positive"),
        fps=fps,
        record_fps=top.get("record_fps", float, fps, _positive, "must be positive"),
        seed=top.get("seed", int, 0),
        body=top.get("body", str, "walk-take:test"),
        oscillator=osc.get(
            "kind", str, "hopf", lambda v: v in ("hopf", "vdp"), "must be 'hopf' or 'vdp'"
        ),
        vdp={k: osc.get(k, float, 1.0, _positive, "must be positive") for k in ("zeta", "a")},
        groups=groups,
        coupling=coupling,
        perturbations=perturbations,
        navigation=navigation,
        goal_radius_m=goal_radius,
        columns=columns,
        sync_threshold=sync.get("threshold", float, 0.05, _positive, "must be positive"),
        sync_hold_s=sync.get("hold_s", float, 2.0, _positive, "must be positive"),
        following=following,
        zone=zone,
        expect=exp,
    )
    for t in (osc, sync, nav_t, top):
        t.done()
    return scenario


def scenario_dir() -> Path:
    """Folder of the shipped scenarios."""
    return Path(str(resources.files("synergy_core") / "scenarios"))


def available() -> dict[str, str]:
    """Shipped scenarios: name -> one-line description."""
    out = {}
    for path in sorted(scenario_dir().glob("*.toml")):
        data = tomllib.loads(path.read_text())
        out[path.stem] = str(data.get("description", "")).strip().splitlines()[0]
    return out


def resolve(path_or_name: str | Path) -> Path:
    """A scenario file: an existing path, or the shipped scenario of that name."""
    path = Path(path_or_name)
    if path.is_file():
        return path
    shipped = scenario_dir() / f"{path_or_name}.toml"
    if shipped.is_file():
        return shipped
    raise ConfigError(
        f"no scenario file {str(path_or_name)!r} and no shipped scenario of that name; "
        f"shipped: {', '.join(available())}"
    )


@cache
def body_library(spec: str) -> CycleLibrary:
    """Gait-cycle library from a dataset clip, ``"dataset:clip"`` (cached per process)."""
    from synergy_core.datasets import load_dataset
    from synergy_core.gait import cycle_set

    dataset, _, clip = spec.partition(":")
    motions = load_dataset(dataset, clips=[clip] if clip else None)
    return CycleLibrary.from_cycle_set(cycle_set(motions))


@cache
def synergy_model(spec: str):
    """The SynergyModel of ``body = "generator:SPEC"``: a model file, or "quick" for the
    3-source anechoic model of the DeepMimic walking and turning cycles (cached)."""
    from synergy_core.cli.synthesize import load_model

    return load_model(None if spec == "quick" else spec)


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
        if name not in self.model.styles:
            raise ConfigError(f"{where}: unknown style {name!r}; available: {self.styles}")
        return self.styles.index(name)


def build(scenario: Scenario) -> Crowd:
    """The :class:`~synergy_core.crowd.Crowd` of a scenario, at time 0.

    With ``body = "generator:MODEL"`` the avatars are online-synthesised walkers
    (:class:`~synergy_core.crowd.GeneratorCrowd`); their groups take the model's
    styles and may not set their own ``speed_m_s`` or ``period_s``.
    """
    model = None
    if scenario.body.startswith("generator:"):
        model = synergy_model(scenario.body.partition(":")[2])
        for g in scenario.groups:
            if g.period_s is not None or g.speed_m_s is not None or g.near_style is not None:
                raise ConfigError(
                    f"{scenario.source}: group '{g.name}': speed_m_s, period_s and near_style "
                    "are not available with a generator body"
                )
    body = None if scenario.body == "none" or model is not None else body_library(scenario.body)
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
        from synergy_core.mapping import SynergyMapping
        from synergy_core.synthesis import OnlineGenerator

        # a stiffer limit cycle than the mapping's default: the crowd coupling pulls
        # the amplitude down while the walkers synchronise (GeneratorCrowd.ZETA_RATIO)
        mapping = SynergyMapping(zeta_ratio=GeneratorCrowd.ZETA_RATIO)
        generator = OnlineGenerator(
            model,
            scenario.n,
            [model.styles[s] for s in np.argmax(style_weights, axis=1)],
            1.0 / scenario.fps,
            mapping=mapping.fit(model.sources, model.periodic),
            phase=np.concatenate(phase0) / (2 * np.pi),
            positions=np.concatenate(positions),
            headings=np.concatenate(headings),
        )
        vdp_a = generator.mapping.a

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
    return GeneratorCrowd(generator, "straight", "turn-left", "turn-right", **kwargs)


def sync_time(dispersion: np.ndarray, dt: float, threshold: float, hold_s: float) -> float | None:
    """Start of the final stretch with R below ``threshold`` (s), if it lasts ``hold_s``.

    :func:`synergy_core.convergence.sync_time` on the step start times, with the hold.

    Parameters
    ----------
    dispersion : ndarray, shape (F,)
        Angular dispersion after each step (step f ends at time (f + 1) dt).
    """
    start = convergence_sync_time(np.arange(len(dispersion)) * dt, dispersion, threshold)
    if np.isnan(start) or len(dispersion) * dt - start < hold_s:
        return None
    return start


def metrics(scenario: Scenario, crowd: Crowd) -> dict:
    """Outcome of a finished run (the ``run.json`` contents).

    Keys: synchronized, sync_time_s (None if never), final_dispersion, min_distance_m
    (over the steps), min_column_gap_m, goals_reached (fraction of the avatars with a
    fixed goal that reached it; None without such goals; waypoints and moving goals
    do not count), contraction (the report of :func:`synergy_core.contraction.analyse`),
    contraction_bound_holds, expect and agrees (the measured outcome against the
    scenario's stated prediction).
    """
    r = np.asarray(crowd.dispersion)
    t_sync = (
        sync_time(r, crowd.dt, scenario.sync_threshold, scenario.sync_hold_s) if len(r) else None
    )
    has_goal = ~np.isnan(crowd.navigator.goals[:, 0]) & ~crowd.navigator.passing
    if crowd.goal_velocity is not None:  # moving goals (formation slots) are not arrivals
        has_goal &= ~np.any(crowd.goal_velocity != 0, axis=1)
    c = scenario.coupling
    report = None
    if scenario.zone is not None:
        z = scenario.zone
        a = couples_adjacency(z["partners"], scenario.n)
        report = analyse(
            a,
            k=z["k"],
            alpha=z["alpha"] if z["drive_period_s"] else 0.0,
            oscillator=crowd.oscillator,
            params=crowd.oscillator_params(),
        )
    if c is not None:
        topology = c["topology"] if c["name"] == "custom" else c["name"]
        report = analyse(
            topology,
            len(c["members"]),
            c["k"],
            c["alpha"],
            oscillator=crowd.oscillator,
            params=crowd.oscillator_params(),
        )
    out = {
        "scenario": scenario.name,
        "n_avatars": crowd.n,
        "duration_s": crowd.t,
        "synchronized": t_sync is not None,
        "sync_time_s": t_sync,
        "sync_threshold": scenario.sync_threshold,
        "final_dispersion": float(r[-1]) if len(r) else None,
        "min_distance_m": crowd.min_distance_m if crowd.n > 1 else None,
        "min_column_gap_m": crowd.min_column_gap_m if len(scenario.columns) else None,
        "goals_reached": float(crowd.reached()[has_goal].mean()) if has_goal.any() else None,
        "contraction": None if report is None else report.as_dict(),
        "contraction_bound_holds": bool(report is not None and report.holds),
    }
    if crowd.partners is not None:
        out.update(partner_metrics(crowd))
    if crowd.following is not None:
        out["following_gap_m"] = crowd.gap.tolist()
        out["following_contracting"] = np.atleast_1d(crowd.following.coupling.contracting).tolist()
        out["following_converged"] = bool(np.all(np.abs(crowd.gap) < FOLLOW_TOLERANCE_M))
    out["expect"] = {k: v for k, v in scenario.expect.items() if v is not None}
    out["agrees"] = agreement(out, scenario.expect)
    return out


#: Partners count as in step when their phases differ by less than this, radians.
PARTNER_SYNC_RAD = 0.1


def partner_metrics(crowd: Crowd) -> dict:
    """Re-synchronisation of partners on entering the zone (the folk dance's corridor).

    For every entry of a partner pair into the zone after t = 0 (both inside), the
    time until their phase difference falls below :data:`PARTNER_SYNC_RAD`, if that
    happens before one of them leaves.

    Returns
    -------
    dict
        ``partner_entries``, ``partner_phase_at_entry_rad`` (mean difference at entry),
        ``partner_resynced_fraction``, ``partner_resync_s_median`` (None if none).
    """
    diff = np.asarray(crowd.partner_phase)  # (F, P)
    inside = np.asarray(crowd.partner_inside)
    at_entry, times, resynced = [], [], 0
    for p in range(diff.shape[1]):
        entries = np.flatnonzero(inside[1:, p] & ~inside[:-1, p]) + 1
        for e in entries:
            stay = np.flatnonzero(~inside[e:, p])
            end = e + (stay[0] if len(stay) else len(inside) - e)
            if end == len(inside):
                continue  # still inside when the run ended: not judged
            at_entry.append(diff[e, p])
            ok = np.flatnonzero(diff[e:end, p] < PARTNER_SYNC_RAD)
            if len(ok):
                resynced += 1
                times.append(ok[0] * crowd.dt)
    n = len(at_entry)
    return {
        "partner_entries": n,
        "partner_phase_at_entry_rad": float(np.mean(at_entry)) if n else None,
        "partner_resynced_fraction": resynced / n if n else None,
        "partner_resync_s_median": float(np.median(times)) if times else None,
    }


def agreement(result: dict, expect: dict) -> dict:
    """Per stated prediction, whether the run agrees (bool), and ``all``."""
    checks = {}
    if expect.get("synchronized") is not None:
        t = result["sync_time_s"]
        within = t is not None and t <= expect["synchronized_within_s"]
        checks["synchronized"] = within == expect["synchronized"]
    if expect.get("min_distance_m") is not None:
        d = result["min_distance_m"]
        checks["min_distance_m"] = d is not None and d >= expect["min_distance_m"]
    if expect.get("goals_reached") is not None:
        g = result["goals_reached"]
        checks["goals_reached"] = g is not None and g >= expect["goals_reached"]
    if expect.get("partners_resync") is not None:
        f = result.get("partner_resynced_fraction")
        checks["partners_resync"] = (f is not None and f >= 0.9) == expect["partners_resync"]
    if expect.get("following_converges") is not None:
        checks["following_converges"] = (
            result.get("following_converged") == expect["following_converges"]
        )
    checks["all"] = all(checks.values())
    return checks


def run(scenario: Scenario, duration_s: float | None = None) -> tuple[Crowd, CrowdRecord, dict]:
    """Simulate a scenario (optionally shortened) and measure it."""
    crowd = build(scenario)
    every = max(1, int(round(scenario.fps / scenario.record_fps)))
    record = crowd.run(scenario.duration_s if duration_s is None else duration_s, every)
    return crowd, record, metrics(scenario, crowd)


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def save(
    out: str | Path, scenario: Scenario, crowd: Crowd, record: CrowdRecord, result: dict
) -> tuple[Path, Path]:
    """Write ``out`` (.npz) and the metrics beside it (.json), both atomically.

    The npz holds ``times`` (F,), ``roots`` (F, N, 3), ``headings`` (F, N),
    ``phases`` (F, N), ``states`` (F, N, 2), ``style_weights`` (F, N, S) over
    ``styles`` (S,), ``fps`` (recorded frame rate) and, with
    a body, ``angles`` (F, N, D), ``positions`` (F, N, J, 3) float32, ``parents``
    (J,), ``joint_names`` (J,), ``dof_labels`` (D,).
    """
    out = Path(out)
    arrays = {
        "times": record.times,
        "roots": record.roots,
        "headings": record.headings,
        "phases": record.phases,
        "states": record.states,
        "style_weights": record.weights,
        "styles": np.asarray(crowd.styles),
        "fps": np.asarray(scenario.record_fps),
    }
    if crowd.skeleton is not None:
        arrays.update(
            angles=record.angles,
            positions=record.positions.astype(np.float32),
            parents=crowd.skeleton.parents,
            joint_names=np.asarray(crowd.skeleton.names),
            dof_labels=np.asarray(crowd.dof_labels),
        )
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    js = out.with_suffix(".json")
    with atomic_path(js) as tmp:
        tmp.write_text(json.dumps(_json_safe(result), indent=2) + "\n")
    return out, js
