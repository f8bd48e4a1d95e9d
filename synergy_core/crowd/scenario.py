"""Crowd scenarios as TOML files, validated on load (thesis 5.2, 6; DESIGN.md 6).

A scenario names its groups of avatars, the couplings of their first oscillators,
perturbations, navigation constants, columns, and what the theory predicts.
Shipped scenarios live in ``synergy_core/crowd/scenarios/*.toml`` (:func:`available`).
Every error names the file and the key. Keys (units in the names; defaults in
brackets):

* top level: ``name``, ``description``, ``duration_s``, ``fps`` [60],
  ``record_fps`` [fps], ``seed`` [0], ``body`` ["generator:quick": online-synthesised
  walkers of a synergy model, "generator:MODEL" a model file or folder of ``synergy
  learn``, "quick" a model learned from the default dataset; "replay:DATASET[:CLIP]":
  the recorded gait cycles of a dataset replayed at the oscillator phase; "none":
  roots, headings and phases only]. A group's ``style`` is a model style or a gait
  label (straight, turn-left, turn-right, run, ...).
* ``[oscillator]``: ``kind`` ["hopf" | "vdp"], ``zeta``, ``a`` [1, 1] (Van der Pol).
* ``[[group]]``: ``name``; ``layout`` ["line" abreast | "grid" | "explicit"] with
  ``n``, ``spacing_m`` [1.5], ``columns``, ``stagger`` (grid), ``origin`` [x, z]
  or ``positions`` (explicit); ``heading_deg`` [0 = +x]; ``jitter_m`` [0];
  ``style`` ["straight"]; ``speed_m_s`` and ``period_s`` [the style's];
  ``phase`` ["random" | "equal"]; ``goal`` ["none" | "ahead" with
  ``goal_distance_m`` | "offset" with ``goal_offset`` | "explicit" with ``goals``];
  ``goal_velocity`` [0, 0] m/s (moving goals); ``waypoints`` (a cyclic path);
  ``near_style``, ``near_distance_m`` [4], ``near_gamma`` [2] (style change near
  avatars of other groups, 5.6; with a generator body a gait transition,
  :class:`~synergy_core.crowd.generator_crowd.GeneratorCrowd`).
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
* ``[navigation]``: any :class:`~synergy_core.crowd.navigation.NavigationParams` field,
  ``goal_radius_m`` [0.5]. ``[columns]``: ``centres``, ``radius_m`` [0.4].
* ``[sync]``: ``threshold`` [0.05] on the angular dispersion R, ``hold_s`` [2].
* ``[expect]``: ``synchronized`` with ``synchronized_within_s``,
  ``min_distance_m``, ``goals_reached``, ``following_converges``,
  ``partners_resync``, ``decay_rate_below_per_s`` (measured rate of R after the
  couplings start), ``locks_onto_leader``; :func:`agreement` checks the run against
  them.

Running a scenario (:func:`run`) gives a :class:`synergy_core.crowd.crowd.CrowdRecord`
and the metrics of :func:`metrics`; :func:`save` writes ``run.npz`` (what the
renderer needs: world joint positions, parents, joint names, fps, plus roots,
headings, angles, phases, times) and ``run.json`` (metrics) atomically.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from synergy_core.config import MAX_DURATION_S, MAX_FPS, Table
from synergy_core.crowd.events import Perturbation
from synergy_core.crowd.navigation import NavigationParams
from synergy_core.crowd.obstacles import Columns
from synergy_core.dynamics.coupling import CouplingError, CouplingGraph, adjacency
from synergy_core.errors import ConfigError

#: The ``body`` of a scenario that names none: synthesised walkers of the quick model
#: learned from the default dataset.
DEFAULT_BODY = "generator:quick"

#: Name of the single style of a scenario without a body (``body = "none"``); each
#: group then gives its own ``period_s`` and ``speed_m_s``.
_NO_BODY_STYLE = "walk"

#: A follower whose final gap (distance kept minus the set distance) is below this
#: has converged, metres.
FOLLOW_TOLERANCE_M = 0.25



def _positive(x) -> bool:
    return math.isfinite(x) and x > 0


def _record_fps(top: Table, fps: float) -> float:
    """``record_fps``: exact, so it must divide ``fps`` into a whole number of steps."""
    rate = top.get("record_fps", float, fps, _positive, "must be positive")
    steps = fps / rate
    if rate > fps or not math.isfinite(steps) or abs(steps - round(steps)) > 1e-9 * steps:
        whole = ", ".join(f"{fps / k:g}" for k in range(1, 7))
        raise top.err("record_fps", f"{rate:g} is not fps = {fps:g} divided by a whole number "
                      f"(fps / record_fps = {steps:.6g}); use one of {whole}, ...")  # fmt: skip
    return rate


def _duration(x) -> bool:
    return _positive(x) and x <= MAX_DURATION_S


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


def _offsets(t: Table) -> np.ndarray:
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


def _group(t: Table, index: int) -> Group:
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


def _coupling(t: Table, n: int) -> dict | None:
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


def _zone(t: Table, n: int) -> dict | None:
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
    top = Table(data, str(path))
    fps = top.get("fps", float, 60.0, lambda v: _positive(v) and v <= MAX_FPS,
                  f"must be a rate in Hz above 0 and up to {MAX_FPS:g}")  # fmt: skip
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
        "decay_rate_below_per_s": expect.get(
            "decay_rate_below_per_s", float, None, _positive, "must be a positive rate (1/s)"
        ),
        "locks_onto_leader": expect.get("locks_onto_leader", bool, None),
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
        duration_s=top.get("duration_s", float, check=_duration,
                           problem=f"must be seconds above 0 and up to {MAX_DURATION_S:g}"),
        fps=fps,
        record_fps=_record_fps(top, fps),
        seed=top.get("seed", int, 0),
        body=top.get("body", str, DEFAULT_BODY),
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
    return Path(str(resources.files("synergy_core.crowd") / "scenarios"))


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

