"""Stimulus-set designs: a TOML file of factors, crossed into cells, validated on load.

Example (``stimuli/designs/naturalness.toml``)::

    [design]
    name = "naturalness"
    seed = 1
    repetitions = 2

    [render]
    width = 320
    height = 240
    fps = 30
    duration_s = 3.0
    camera = "follow"           # fixed | orbit | follow
    format = "mp4"              # mp4 | png
    markers = []                # point-light markers shown (default: all 13)
    n_avatars = 1               # avatars of the online source, side by side

    [factors]
    source = ["original"]       # original | offline | online | pca | run
    style = ["walk"]
    speed = [1.0]
    scenario = ["none"]
    viewpoint = ["front", "side"]
    display = ["avatar", "pointlight", "pointlight-phase"]

    [styles]                    # style -> clip of the original motion capture
    walk = "deepmimic:walker/0walk_forward"

    [models]                    # SynergyModel files of the model sources
    offline = "models/anechoic.npz"

    [scenarios]                 # scenario -> crowd run file of ``synergy simulate``,
    sync = "runs/sync.npz"      # a scenario TOML, or the name of a shipped scenario
    fulfils = "thesis-1-all-to-all-fulfils"

Cells are the crossing of every factor and every repetition. A ``run`` source renders
the run file of its scenario (style and speed then have one level, as listed first),
and every other source has scenario ``none``; other combinations are not cells.
"""

from __future__ import annotations

import hashlib
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

from stimuli.biofactors import BIOMOTION_FACTORS, biomotion_levels, name_parts
from stimuli.camera import VIEWPOINTS
from stimuli.limits import check_factor_numbers, check_render_numbers
from synergy_core.config import read_toml
from synergy_core.errors import ConfigError

SOURCES = ("original", "offline", "online", "pca", "run")
#: Display factor level -> (render mode, condition).
DISPLAYS = {
    "avatar": ("avatar", "upright"),
    "avatar-inverted": ("avatar", "inverted"),
    "pointlight": ("pointlight", "upright"),
    "pointlight-inverted": ("pointlight", "inverted"),
    "pointlight-spatial": ("pointlight", "spatial"),
    "pointlight-phase": ("pointlight", "phase"),
}
FACTORS = ("source", "style", "speed", "scenario", "viewpoint", "display")
RENDER_DEFAULTS = {
    "width": 640,
    "height": 480,
    "fps": 60.0,
    "duration_s": 4.0,
    "camera": "follow",
    "elevation_deg": 10.0,
    "projection": "perspective",
    "dot_radius_px": 4.0,
    "markers": [],
    "floor": True,
    "shadows": True,
    "antialias": "msaa",
    "n_avatars": 1,
    "format": "mp4",
    "body": "smooth",
    "fourier_out": False,
}


@dataclass(frozen=True)
class Cell:
    """One stimulus: a level of every factor, a repetition and its seed."""

    source: str
    style: str
    speed: float
    scenario: str
    viewpoint: str
    display: str
    repetition: int
    seed: int
    treadmill: bool = False
    azimuth: float | str = "none"
    lifetime: int = 0
    dots: int = 8
    mask: str = "none"
    mask_dots: int = 50
    monitor: str = "none"
    dot_deg: float = 0.0
    markers: str = "13"
    occlusion: bool = False

    def factors(self) -> dict:
        return ({f: getattr(self, f) for f in FACTORS} | {"repetition": self.repetition}
                | self.biomotion())  # fmt: skip

    def biomotion(self) -> dict:
        """Levels of the biological-motion factors (``stimuli.biofactors``)."""
        return {f: getattr(self, f) for f in BIOMOTION_FACTORS}

    def filename(self, suffix: str) -> str:
        """A file name unique to the cell's levels, safe on every file system."""
        parts = [self.source, self.style, f"speed{self.speed:g}", self.scenario,
                 str(self.viewpoint), self.display, *name_parts(self.biomotion()),
                 f"rep{self.repetition}"]  # fmt: skip
        stem = "_".join(re.sub(r"[^A-Za-z0-9.-]+", "-", p) for p in parts)
        return stem + suffix


@dataclass(frozen=True)
class Design:
    """A validated design."""

    path: Path
    name: str
    seed: int
    repetitions: int
    render: dict
    factors: dict
    styles: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)
    scenarios: dict = field(default_factory=dict)

    @property
    def suffix(self) -> str:
        return ".mp4" if self.render["format"] == "mp4" else ""

    def cells(self) -> list[Cell]:
        """Every cell, in a fixed order (factors crossed, repetitions innermost)."""
        f = self.factors
        out = []
        for src, sty, spd, scn, view, disp in itertools.product(*(f[k] for k in FACTORS)):
            if (src == "run") != (scn != "none"):
                continue
            if src == "run" and (sty != f["style"][0] or spd != f["speed"][0]):
                continue
            for bio in itertools.product(*(f[k] for k in BIOMOTION_FACTORS)):
                levels = dict(zip(BIOMOTION_FACTORS, bio, strict=True))
                extra = "".join(f"|{k}={v!r}" for k, v in levels.items()
                                if v != BIOMOTION_FACTORS[k])  # fmt: skip
                for rep in range(self.repetitions):
                    key = f"{self.seed}|{src}|{sty}|{spd!r}|{scn}|{view}|{disp}|{rep}{extra}"
                    seed = int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")
                    out.append(Cell(src, sty, float(spd), scn, str(view), disp, rep, seed,
                                    **levels))  # fmt: skip
        return out


#: Most repetitions of one cell a design may ask for (each is a video file).
MAX_REPETITIONS = 10_000


def _fail(path: Path, key: str, problem: str):
    raise ConfigError(f"{path}: [{key}] {problem}")


def _list_of(path, raw, key, types, allowed=None) -> list:
    value = raw.get(key)
    if not isinstance(value, list) or not value:
        _fail(path, f"factors.{key}", "must be a non-empty list")
    for v in value:
        if not isinstance(v, types) or isinstance(v, bool):
            _fail(path, f"factors.{key}", f"level {v!r} has the wrong type")
        if allowed is not None and v not in allowed:
            _fail(path, f"factors.{key}", f"unknown level {v!r}; allowed: {', '.join(allowed)}")
    if len(set(value)) != len(value):
        _fail(path, f"factors.{key}", "levels must be distinct")
    return value


def load_design(path: str | Path) -> Design:
    """Read and validate a design TOML; errors name the file and the key.

    Raises
    ------
    ConfigError
    """
    path = Path(path)
    raw = read_toml(path, "design")
    known = {"design", "render", "factors", "styles", "models", "scenarios"}
    for key in raw:
        if key not in known:
            _fail(path, key, f"unknown table; tables are {', '.join(sorted(known))}")
    d = raw.get("design", {})
    for key in d:
        if key not in ("name", "seed", "repetitions"):
            _fail(path, f"design.{key}", "unknown key; keys are name, seed, repetitions")
    name = d.get("name", path.stem)
    seed, reps = d.get("seed", 0), d.get("repetitions", 1)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        _fail(path, "design.seed", f"must be a non-negative integer, got {seed!r}")
    if not isinstance(reps, int) or isinstance(reps, bool) or not 1 <= reps <= MAX_REPETITIONS:
        _fail(path, "design.repetitions",
              f"must be an integer from 1 to {MAX_REPETITIONS}, got {reps!r}")  # fmt: skip

    render = dict(RENDER_DEFAULTS)
    for key, value in raw.get("render", {}).items():
        if key not in RENDER_DEFAULTS:
            _fail(path, f"render.{key}", f"unknown key; keys are {', '.join(RENDER_DEFAULTS)}")
        default = RENDER_DEFAULTS[key]
        ok = isinstance(value, type(default)) or (
            isinstance(default, float) and isinstance(value, int)
        )
        if not ok or (isinstance(value, bool) and not isinstance(default, bool)):
            _fail(path, f"render.{key}", f"must be {type(default).__name__}, got {value!r}")
        render[key] = float(value) if isinstance(default, float) else value
    check_render_numbers(path, render)
    checks = {
        "width": render["width"] >= 16 and render["width"] % 2 == 0,
        "height": render["height"] >= 16 and render["height"] % 2 == 0,
        "fps": render["fps"] > 0,
        "duration_s": render["duration_s"] > 0,
        "camera": render["camera"] in ("fixed", "orbit", "follow"),
        "projection": render["projection"] in ("perspective", "orthographic"),
        "dot_radius_px": render["dot_radius_px"] > 0,
        "markers": all(isinstance(m, str) for m in render["markers"]),
        "antialias": render["antialias"] in ("msaa", "none"),
        "n_avatars": render["n_avatars"] >= 1,
        "format": render["format"] in ("mp4", "png"),
        "body": render["body"] in ("smooth", "capsules"),
    }
    for key, ok in checks.items():
        if not ok:
            _fail(path, f"render.{key}", f"invalid value {render[key]!r}")

    fr = raw.get("factors")
    if not isinstance(fr, dict):
        _fail(path, "factors", "missing; it lists the levels of each factor")
    for key in fr:
        if key not in FACTORS and key not in BIOMOTION_FACTORS:
            _fail(path, f"factors.{key}", "unknown factor; factors are "
                  f"{', '.join((*FACTORS, *BIOMOTION_FACTORS))}")  # fmt: skip
    factors = {
        "source": _list_of(path, fr, "source", str, SOURCES),
        "style": _list_of(path, fr, "style", str) if "style" in fr else ["walk"],
        "speed": _list_of(path, fr, "speed", (int, float)) if "speed" in fr else [1.0],
        "scenario": _list_of(path, fr, "scenario", str) if "scenario" in fr else ["none"],
        "viewpoint": _list_of(path, fr, "viewpoint", (str, int, float))
        if "viewpoint" in fr
        else ["side"],
        "display": _list_of(path, fr, "display", str, tuple(DISPLAYS))
        if "display" in fr
        else ["avatar"],
    }
    for v in factors["viewpoint"]:
        if isinstance(v, str) and v not in VIEWPOINTS:
            _fail(
                path, "factors.viewpoint", f"unknown viewpoint {v!r}; use {', '.join(VIEWPOINTS)}"
            )
    check_factor_numbers(path, factors["speed"], factors["viewpoint"])
    if any(s <= 0 for s in factors["speed"]):
        _fail(path, "factors.speed", "speed factors must be positive")
    factors |= biomotion_levels(path, fr, factors["display"])

    tables = {t: raw.get(t, {}) for t in ("styles", "models", "scenarios")}
    for t, table in tables.items():
        for k, v in table.items():
            if not isinstance(v, str):
                _fail(path, f"{t}.{k}", f"must be a string, got {v!r}")
    if "original" in factors["source"]:
        for s in factors["style"]:
            if s not in tables["styles"]:
                _fail(path, f"styles.{s}", "style used by the original source has no clip")
    for src in ("offline", "online", "pca"):
        if src in factors["source"] and src not in tables["models"]:
            _fail(path, f"models.{src}", f"source {src!r} needs a SynergyModel file")
    for s in factors["scenario"]:
        if s != "none" and s not in tables["scenarios"]:
            _fail(path, f"scenarios.{s}", "scenario has no run file")
    if ("run" in factors["source"]) != any(s != "none" for s in factors["scenario"]):
        _fail(path, "factors.scenario", "source 'run' and scenarios other than 'none' go together")
    base = path.parent
    models = {k: str((base / v).resolve()) for k, v in tables["models"].items()}
    scenarios = {}
    for k, v in tables["scenarios"].items():
        if v.endswith((".npz", ".toml")):
            scenarios[k] = str((base / v).resolve())
        else:
            from synergy_core.crowd.scenario import available

            if v not in available():
                _fail(path, f"scenarios.{k}", f"{v!r} is no run file (.npz), scenario file "
                      f"(.toml) or shipped scenario ({', '.join(available())})")  # fmt: skip
            scenarios[k] = v
    design = Design(path, name, seed, reps, render, factors, tables["styles"], models, scenarios)
    if not design.cells():
        _fail(path, "factors", "the factors cross into no cell")
    from stimuli.cellid import check_collisions

    check_collisions(design)
    return design
