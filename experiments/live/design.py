"""The ``[stimuli.live]`` table of an experiment design: live walkers or crowds per trial.

A design shows live stimuli instead of a manifest's videos when its ``[stimuli]`` table
holds ``live``; every error names the file and ``stimuli.live.<key>``. Keys (defaults
in brackets)::

    kind          "walker" | "crowd"
    duration_s    presentation duration, seconds [3.0]
    display       "pointlight" | "avatar" ["pointlight"]; a design factor "display" wins
    render        "offscreen" | "direct" ["offscreen"] (avatars into the window)
    dot_deg       point-light dot diameter, degrees [0.25]
    field_deg     [width, height] of a walker's field, degrees [[8.0, 10.0]]
    separation_deg  distance between the two fields of a side-by-side pair [9.0]
    azimuth_deg, elevation_deg  viewing direction [0, 0]
    # point-light content, the names of ``synergy stimuli render`` (stimuli.framedots)
    markers       "13" | "15" (Troje's: also neck and pelvis) | "label,label,..." ["13"]
    lifetime, dots  limited-lifetime dots: each lives this many refreshes (0: markers),
                  dots per walker [0, 8]
    mask, mask_dots  "none" | "scrambled" | "random" noise dots, how many ["none", 50]
    condition     "upright" | "inverted" (mirrored about the walker's mean height)
                  ["upright"]; point-light displays only (scrambling is offline only)
    occlusion     hide dots behind the walker's own body [false]; point-light only
    treadmill     walk in place (the same as in_place; give one of them)
    azimuth       facing direction relative to the viewer, degrees (0 towards the
                  viewer, +90 walking to the right; instead of azimuth_deg)
    # walker
    model         a SynergyModel file or folder, or "quick" ["quick"]
    style         gait style ["straight"]
    in_place      walk on a treadmill [true]
    parameter     "eta" | "noise_sd": the live parameter the staircase or a factor of
                  that name sets [eta]
    eta, noise_sd defaults of the synthesised walker [1.0, 0.0]
    # crowd
    scenario      a scenario file or shipped name
    coupling_levels  {level = k / bound}: the design factor "coupling" sets the gain
                  as a multiple of the contraction bound (DESIGN.md 6)
    [[stimuli.live.interaction]]  key, action (trigger | perturb | steer-left |
                  steer-right | steer-straight), avatar [0], duration_s [1.0],
                  frequency_scale [1.5]

In a two-alternative design (``2afc`` or ``staircase``) a walker trial shows two
walkers side by side: the recorded cycle (``eta = 0``) on ``target_side`` and the
synthesised one (the live parameter) on the other side.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np

from synergy_core import SynergyError

KINDS = ("walker", "crowd")
PARAMETERS = ("eta", "noise_sd")
DEFAULTS = {
    "kind": None, "duration_s": 3.0, "display": "pointlight", "render": "offscreen",
    "dot_deg": 0.25, "field_deg": [8.0, 10.0], "separation_deg": 9.0, "azimuth_deg": 0.0,
    "elevation_deg": 0.0, "model": "quick", "style": "straight", "in_place": True,
    "parameter": "eta", "eta": 1.0, "noise_sd": 0.0, "scenario": None,
    "coupling_levels": {}, "interaction": [], "markers": "13", "lifetime": 0, "dots": 8,
    "mask": "none", "mask_dots": 50, "treadmill": None, "azimuth": None,
    "condition": "upright", "occlusion": False,
}  # fmt: skip
MASK_KINDS = ("none", "scrambled", "random")
INTERACTION_KEYS = {"key", "action", "avatar", "duration_s", "frequency_scale"}


class LiveDesignError(SynergyError, ValueError):
    """The ``[stimuli.live]`` table is invalid (names the file and the key)."""


def _fail(path, key: str, problem: str):
    raise LiveDesignError(f"{path}: [stimuli.live.{key}] {problem}")


def _number(path, key: str, value, positive: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (positive and value <= 0):
        _fail(path, key, f"must be a {'positive ' if positive else ''}number, got {value!r}")
    return float(value)


def check(path: Path, table: dict, factors: dict) -> dict:
    """Validate a ``[stimuli.live]`` table; the table with defaults filled in.

    Parameters
    ----------
    path : Path
        The design file (for messages).
    table : dict
    factors : dict
        The design's factors (``display``, ``coupling`` and the live parameter's
        levels are checked against the table).
    """
    from experiments.live.stimulus import Interaction

    if not isinstance(table, dict):
        _fail(path, "", "must be a table")
    unknown = sorted(set(table) - set(DEFAULTS))
    if unknown:
        _fail(path, unknown[0], f"unknown key; keys are {', '.join(sorted(DEFAULTS))}")
    t = DEFAULTS | table
    if t["kind"] not in KINDS:
        _fail(path, "kind", f"{t['kind']!r}: use walker or crowd")
    for key in ("duration_s", "dot_deg", "separation_deg"):
        t[key] = _number(path, key, t[key], positive=True)
    for key in ("azimuth_deg", "elevation_deg", "eta", "noise_sd"):
        t[key] = _number(path, key, t[key])
    if not 0 <= t["eta"] <= 1 or t["noise_sd"] < 0:
        _fail(path, "eta", "eta must be in [0, 1] and noise_sd >= 0")
    field = t["field_deg"]
    if not isinstance(field, list) or len(field) != 2:
        _fail(path, "field_deg", f"must be [width, height] in degrees, got {field!r}")
    t["field_deg"] = [_number(path, "field_deg", v, positive=True) for v in field]
    levels = list(factors.get("display", [t["display"]]))
    if any(v not in ("pointlight", "avatar") for v in levels):
        _fail(path, "display", f"display levels must be pointlight or avatar, got {levels}")
    if t["render"] not in ("offscreen", "direct"):
        _fail(path, "render", f"{t['render']!r}: use offscreen or direct")
    if t["parameter"] not in PARAMETERS:
        _fail(path, "parameter", f"{t['parameter']!r}: use one of {', '.join(PARAMETERS)}")
    if not isinstance(t["in_place"], bool) or not isinstance(t["style"], str):
        _fail(path, "in_place", "in_place must be true/false and style a string")
    if t["kind"] == "crowd":
        if not isinstance(t["scenario"], str):
            _fail(path, "scenario", "a crowd needs a scenario file or a shipped scenario name")
        cl = t["coupling_levels"]
        if not isinstance(cl, dict):
            _fail(path, "coupling_levels", "must be a table level = k / bound")
        for level, value in cl.items():
            _number(path, f"coupling_levels.{level}", value)
        missing = [lv for lv in factors.get("coupling", []) if str(lv) not in cl]
        if missing:
            _fail(path, "coupling_levels", f"gives no k / bound for coupling levels {missing}")
    interactions = []
    for i, item in enumerate(t["interaction"]):
        where = f"interaction[{i}]"
        if not isinstance(item, dict) or set(item) - INTERACTION_KEYS or "key" not in item:
            keys = ", ".join(sorted(INTERACTION_KEYS))
            _fail(path, where, f"needs key and action; keys are {keys}")
        try:
            interactions.append(Interaction(**item))
        except (TypeError, SynergyError) as err:
            _fail(path, where, str(err))
    t["interaction"] = interactions
    _check_pointlight(path, table, t, levels)
    return t


def _integer(path, key: str, value, least: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < least:
        _fail(path, key, f"must be an integer >= {least}, got {value!r}")
    return value


def _check_pointlight(path, table: dict, t: dict, displays: list) -> None:
    """Check the point-light content keys; ``t["look"]``: the stimuli Look they make.

    ``displays``: the display levels of the design's trials."""
    from stimuli.look import Look
    from synergy_core.body.markers import MarkerError, marker_labels

    if not isinstance(t["markers"], str):
        _fail(path, "markers", f"must be a string (13, 15 or labels), got {t['markers']!r}")
    try:
        labels = marker_labels(t["markers"])
    except MarkerError as err:
        _fail(path, "markers", str(err))
    lifetime = _integer(path, "lifetime", t["lifetime"], 0)
    dots = _integer(path, "dots", t["dots"], 1)
    mask_dots = _integer(path, "mask_dots", t["mask_dots"], 1)
    if t["mask"] not in MASK_KINDS:
        _fail(path, "mask", f"{t['mask']!r}: use one of {', '.join(MASK_KINDS)}")
    from stimuli.framedots import LIVE_CONDITIONS

    if t["condition"] not in LIVE_CONDITIONS:
        _fail(path, "condition", f"{t['condition']!r}: use one of {', '.join(LIVE_CONDITIONS)} "
              "(the scrambled conditions are offline only: synergy stimuli render)")  # fmt: skip
    if not isinstance(t["occlusion"], bool):
        _fail(path, "occlusion", f"must be true or false, got {t['occlusion']!r}")
    for key, on in (("condition", t["condition"] != "upright"), ("occlusion", t["occlusion"])):
        if on and "avatar" in displays:
            _fail(path, key, "is point-light content; an avatar display cannot show it")
    if "treadmill" in table:
        if not isinstance(t["treadmill"], bool):
            _fail(path, "treadmill", f"must be true or false, got {t['treadmill']!r}")
        if "in_place" in table and table["in_place"] != t["treadmill"]:
            _fail(path, "treadmill", "contradicts in_place (they are the same option)")
        t["in_place"] = t["treadmill"]
    if t["azimuth"] is not None:
        if "azimuth_deg" in table:
            _fail(path, "azimuth", "give azimuth (facing) or azimuth_deg (view), not both")
        t["azimuth"] = _number(path, "azimuth", t["azimuth"])
    t["look"] = Look(antialias="none", markers=labels, lifetime_frames=lifetime or None,
                     n_dots=dots, mask=None if t["mask"] == "none" else t["mask"],
                     mask_dots=mask_dots, condition=t["condition"],
                     occlusion=t["occlusion"])  # fmt: skip


def columns(live: dict) -> tuple[str, ...]:
    """The extra trial-TSV columns of a live design's stimuli."""
    from experiments.live.stimulus import LiveCrowdStimulus, LiveWalkerStimulus

    return (LiveWalkerStimulus if live["kind"] == "walker" else LiveCrowdStimulus).columns


@cache
def _model(spec: str):
    """The SynergyModel of ``model`` (cached per process)."""
    from synergy_core.crowd import synergy_model

    return synergy_model(spec)


@cache
def _recorded(spec: str):
    """The recorded cycles of the model's styles (cached per process)."""
    from experiments.live.synthesis import recorded_cycles

    return recorded_cycles(_model(spec))


def live_stimulus(live: dict, condition: dict, intensity: float | None = None,
                  target_side: str | None = None, seed: int = 0):  # fmt: skip
    """The TrialStimulus of one trial.

    Parameters
    ----------
    live : dict
        A checked ``[stimuli.live]`` table (:func:`check`).
    condition : dict
        The trial's factor levels (``display``, ``coupling``, the live parameter).
    intensity : float, optional
        The staircase's level of the live parameter.
    target_side : {"left", "right"}, optional
        Side of the recorded walker in a two-alternative trial.
    seed : int
        The trial's seed: the walkers' starting phase, the crowd's starting phases.
    """
    from experiments.live.stimulus import Field, LiveCrowdStimulus, LiveWalkerStimulus

    common = dict(
        duration_s=live["duration_s"], mode=str(condition.get("display", live["display"])),
        render=live["render"], dot_deg=live["dot_deg"], interactions=live["interaction"],
        look=live["look"],
    )  # fmt: skip
    w, h = live["field_deg"]
    view = dict(size_deg=(w, h), azimuth_deg=live["azimuth_deg"],
                elevation_deg=live["elevation_deg"], facing_deg=live["azimuth"])  # fmt: skip
    if live["kind"] == "crowd":
        level = condition.get("coupling")
        k_over_bound = None if level is None else float(live["coupling_levels"][str(level)])
        return LiveCrowdStimulus(live["scenario"], k_over_bound=k_over_bound, seed=seed,
                                 fields=(Field(**view),), **common)  # fmt: skip
    parameter = live["parameter"]
    value = intensity if intensity is not None else condition.get(parameter, live[parameter])
    synth = {"eta": live["eta"], "noise_sd": live["noise_sd"], parameter: float(value)}
    if target_side is None:
        recorded = str(condition.get("source", "")) == "recorded"
        eta = (0.0 if recorded else synth["eta"],)
        fields = (Field(**view),)
    else:
        x = live["separation_deg"] / 2.0
        eta = (0.0, synth["eta"]) if target_side == "left" else (synth["eta"], 0.0)
        fields = (Field((0,), (-x, 0.0), **view), Field((1,), (x, 0.0), **view))
    noise = synth["noise_sd"]
    recorded = _recorded(live["model"]) if min(eta) < 1 else None
    phase = float(np.random.default_rng(seed).uniform()) * np.ones(len(eta))  # same for both
    return LiveWalkerStimulus(_model(live["model"]), live["style"], eta=eta, noise_sd=noise,
                              noise_avatars=[i for i, e in enumerate(eta) if e > 0],
                              recorded=recorded, phase=phase, seed=seed,
                              spacing_m=0.0, in_place=live["in_place"], fields=fields,
                              **common)  # fmt: skip
