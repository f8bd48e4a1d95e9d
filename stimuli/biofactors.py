"""Biological-motion factors of batch designs: the ``synergy stimuli render`` options.

A design's ``[factors]`` may cross, besides source, style, speed, scenario, viewpoint
and display (``stimuli.design``)::

    treadmill = [false, true]      # walk in place
    azimuth = [-90, 90]            # facing direction, degrees (0 towards the viewer)
    lifetime = [0, 2, 4]           # limited-lifetime dots living this many frames (0: off)
    dots = [8]                     # limited-lifetime dots per walker
    mask = ["none", "scrambled", "random"]
    mask_dots = [50, 100]
    monitor = ["lab1.toml"]        # monitor description(s), relative to the design file
    dot_deg = [0.2, 0.4]           # dot diameter in degrees (0: render.dot_radius_px)
    markers = ["13", "15"]         # marker set: 13, 15 (Troje's) or "label,label,..."
    occlusion = [false, true]      # dots hidden behind the walker's own body

and ``[render]`` takes ``fourier_out = true`` (a ``.bml`` Fourier walker beside every
cell's file). Each factor is a manifest column; a level other than the default
(:data:`BIOMOTION_FACTORS`) goes into the cell's file name and seed key. Point-light
factors need point-light displays only.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from stimuli.limits import check_biomotion_level
from synergy_core.errors import ConfigError

#: Factor -> level used when the design does not cross it.
BIOMOTION_FACTORS: dict[str, object] = {
    "treadmill": False,
    "azimuth": "none",
    "lifetime": 0,
    "dots": 8,
    "mask": "none",
    "mask_dots": 50,
    "monitor": "none",
    "dot_deg": 0.0,
    "markers": "13",
    "occlusion": False,
}
_POINTLIGHT_ONLY = ("lifetime", "mask", "dot_deg", "markers", "occlusion")
_SHORT = {"treadmill": "tread", "azimuth": "az", "lifetime": "life", "dots": "dots",
          "mask": "mask", "mask_dots": "maskdots", "monitor": "mon", "dot_deg": "deg",
          "markers": "mk", "occlusion": "occl"}  # fmt: skip


def _fail(path, key: str, problem: str):
    raise ConfigError(f"{path}: [factors.{key}] {problem}")


def _ok(key: str, v) -> bool:
    """Whether ``v`` is a valid level of factor ``key``."""
    number = isinstance(v, int | float) and not isinstance(v, bool)
    integer = isinstance(v, int) and not isinstance(v, bool)
    return {
        "treadmill": isinstance(v, bool),
        "azimuth": number or v == "none",
        "lifetime": integer and v >= 0,
        "dots": integer and v >= 1,
        "mask": v in ("none", "scrambled", "random"),
        "mask_dots": integer and v >= 1,
        "monitor": isinstance(v, str),
        "dot_deg": number and v >= 0,
        "markers": isinstance(v, str) and _marker_spec(v),
        "occlusion": isinstance(v, bool),
    }[key]


def _marker_spec(v: str) -> bool:
    """Whether ``v`` names a marker set or known marker labels."""
    from synergy_core.body.markers import MarkerError, marker_labels

    try:
        marker_labels(v)
    except MarkerError:
        return False
    return True


def biomotion_levels(path: Path, raw: dict, displays: list[str]) -> dict[str, list]:
    """Validated levels of every biological-motion factor (defaults where not crossed).

    Parameters
    ----------
    path : Path
        The design file (monitor paths are relative to its folder).
    raw : dict
        The ``[factors]`` table.
    displays : list of str
        Display levels (point-light factors need point-light displays only).
    """
    levels = {}
    for key, default in BIOMOTION_FACTORS.items():
        value = raw.get(key, [default])
        if not isinstance(value, list) or not value:
            _fail(path, key, "must be a non-empty list")
        for v in value:
            check_biomotion_level(path, key, v)
            if not _ok(key, v):
                _fail(path, key, f"invalid level {v!r}")
        if len(set(map(repr, value))) != len(value):
            _fail(path, key, "levels must be distinct")
        levels[key] = value
    levels["monitor"] = [m if m == "none" else str((path.parent / m).resolve())
                         for m in levels["monitor"]]  # fmt: skip
    avatar = [d for d in displays if not d.startswith("pointlight")]
    for key in _POINTLIGHT_ONLY:
        if avatar and any(v != BIOMOTION_FACTORS[key] for v in levels[key]):
            _fail(path, key, f"is a point-light factor; displays {', '.join(avatar)} are not")
    if any(d > 0 for d in levels["dot_deg"]) and "none" in levels["monitor"]:
        _fail(path, "dot_deg", "sizes in degrees need a monitor (factor 'monitor')")
    for m in levels["monitor"]:
        if m != "none":
            from stimuli.monitor import load_monitor

            load_monitor(m)
    return levels


def changed(levels: dict) -> dict:
    """The levels of a cell that differ from the defaults."""
    return {k: v for k, v in levels.items() if v != BIOMOTION_FACTORS[k]}


def name_parts(levels: dict) -> list[str]:
    """File-name parts of a cell's non-default biological-motion levels."""
    parts = []
    for k, v in changed(levels).items():
        if k == "monitor":
            v = Path(str(v)).stem
        if k == "markers":
            v = str(v).replace(",", "-").replace(" ", "")
        parts.append(_SHORT[k] if v is True else f"{_SHORT[k]}{v:g}" if isinstance(v, float)
                     else f"{_SHORT[k]}{v}")  # fmt: skip
    return parts


def apply_cell(design, cell, figures, look, rig, out_file: Path):
    """Apply a cell's biological-motion levels to its render (see ``stimuli.options``).

    Returns the figures (on a treadmill if asked for), look, rig (fit framing) and the
    extra keyword arguments of :func:`stimuli.render.render_frames` (a treadmill's
    ``belt``; the ``layout`` of a crowd scenario's columns and goals). Writes the
    Fourier walker beside ``out_file`` when ``[render] fourier_out`` is true.
    """
    from stimuli.options import fourier_walker, on_treadmill, place_camera

    azimuth = None if cell.azimuth == "none" else float(cell.azimuth)
    rig = place_camera(rig, azimuth, None)
    changes: dict = {"body": design.render.get("body", "smooth")}
    if cell.lifetime:
        changes.update(lifetime_frames=cell.lifetime, n_dots=cell.dots)
    if cell.mask != "none":
        changes.update(mask=cell.mask, mask_dots=cell.mask_dots)
    if cell.markers != "13":
        from synergy_core.body.markers import marker_labels

        changes["markers"] = marker_labels(cell.markers)
    if cell.occlusion:
        changes["occlusion"] = True
    if cell.dot_deg:
        from stimuli.monitor import load_monitor

        changes["dot_radius_px"] = load_monitor(cell.monitor).deg_to_px(cell.dot_deg) / 2.0
    look = replace(look, **changes)
    extra: dict = {}
    if cell.treadmill:
        figures, extra["belt"] = on_treadmill(figures)
    spec = design.scenarios.get(cell.scenario) if cell.source == "run" else None
    if spec is not None and not spec.endswith(".npz"):
        from stimuli.scene import Layout

        extra["layout"] = Layout.from_scenario(spec)
    if design.render.get("fourier_out"):
        fourier_walker(figures, 8).write(out_file.with_suffix(".bml"))
    return figures, look, rig, extra
