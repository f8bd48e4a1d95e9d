"""Accepted ranges of the numbers a stimulus command or design takes, checked on entry.

One table, :data:`RENDER_RANGES`, serves the ``[render]`` keys of a design TOML and the
matching options of ``synergy stimuli render``; each range is what renders sensibly
(a frame of 100000 x 100000 pixels or a dot radius of 1e9 px is refused, with the
range, before anything is computed). Video frame rates must also be exact
(:func:`stimuli.outputs.exact_rate`).
"""

from __future__ import annotations

from pathlib import Path

from stimuli.outputs import FPS_RANGE, OutputError, exact_rate
from synergy_core.config import RangeError, check, fits_in_memory, option
from synergy_core.errors import ConfigError

#: key -> (lowest, highest, lowest excluded, whole numbers only); units in the key names.
RENDER_RANGES = {
    "width": (16, 7680, False, True),
    "height": (16, 4320, False, True),
    "fps": (*FPS_RANGE, False, False),
    "duration_s": (0.0, 3600.0, True, False),
    "elevation_deg": (-89.0, 89.0, False, False),
    "dot_radius_px": (0.0, 200.0, True, False),
    "n_avatars": (1, 1000, False, True),
    "supersample": (1, 8, False, True),
}
#: Biological-motion options of ``stimuli render`` and batch factors (``stimuli.options``,
#: ``stimuli.biofactors``): name -> (lowest, highest); whole numbers for counts. A
#: factor's "off" level (``lifetime = 0``, ``dot_deg = 0``, ``azimuth = "none"``) is
#: accepted besides.
BIO_RANGES = {
    "azimuth": (-360.0, 360.0),  # degrees
    "lifetime": (1, 10000),  # frames
    "dots": (1, 1000),  # limited-lifetime dots per walker
    "mask_dots": (1, 10000),
    "mask_scale": (0.0, 100.0),  # times the walker's box, lowest excluded
    "dot_deg": (0.0, 10.0),  # degrees of visual angle, lowest excluded
    "dot_luminance": (0.0, 10000.0),  # cd/m^2
    "harmonics": (1, 64),
    "distance": (0.0, 1000.0),  # metres, lowest excluded
}
#: Factor -> its "off" level, accepted outside the range.
_BIO_OFF = {"azimuth": "none", "lifetime": 0, "dot_deg": 0.0}
#: Ranges whose lowest value is excluded.
_BIO_LO_OPEN = ("mask_scale", "dot_deg", "distance")
#: Speed factor of a played clip (times the recorded speed).
SPEED_RANGE = (0.0, 10.0)
#: Bytes per joint position held while rendering (float64 x, y, z).
_BYTES_PER_JOINT = 3 * 8


def check_render_key(path: Path, key: str, value) -> float | int:
    """Check one ``[render]`` number of a design; a :class:`ConfigError` names the key."""
    lo, hi, lo_open, integer = RENDER_RANGES[key]
    try:
        return check(value, f"render.{key}", lo, hi, lo_open=lo_open, integer=integer)
    except RangeError as err:
        raise ConfigError(f"{path}: [render.{key}] {err}") from None


def check_render_numbers(path: Path, render: dict) -> None:
    """Check the ``[render]`` numbers of a design (ranges, even frame sizes).

    Raises
    ------
    ConfigError
        Naming the file, the key and the accepted range.
    """
    for key in RENDER_RANGES:
        if key in render:
            check_render_key(path, key, render[key])
    for key in ("width", "height"):
        if render.get(key, 0) % 2:
            raise ConfigError(f"{path}: [render.{key}] {render[key]}: must be even (H.264)")
    if render.get("format") == "mp4":
        try:
            exact_rate(render["fps"], "fps")
        except OutputError as err:
            raise ConfigError(f"{path}: [render.fps] {err}") from None


def check_factor_numbers(path: Path, speeds: list, viewpoints: list) -> None:
    """Check the numeric levels of the ``speed`` and ``viewpoint`` factors.

    Raises
    ------
    ConfigError
        Naming the file, the factor and the accepted range.
    """
    try:
        for s in speeds:
            check(s, "level", 0.0, SPEED_RANGE[1], lo_open=True)
    except RangeError as err:
        raise ConfigError(f"{path}: [factors.speed] {err} (times the recorded speed)") from None
    try:
        for v in viewpoints:
            if not isinstance(v, str):
                check(v, "level", -360.0, 360.0)
    except RangeError as err:
        raise ConfigError(f"{path}: [factors.viewpoint] {err} (degrees)") from None


def check_clip_memory(n_frames: float, n_avatars: int, n_joints: int, what: str) -> None:
    """Refuse up front a clip whose joint positions would not fit in memory."""
    fits_in_memory(n_frames * n_avatars * n_joints * _BYTES_PER_JOINT, what)


def bio_option(key: str):
    """The ``argparse`` type of the biological-motion option ``key`` (:data:`BIO_RANGES`)."""
    lo, hi = BIO_RANGES[key]
    return option(lo, hi, lo_open=key in _BIO_LO_OPEN, integer=isinstance(lo, int))


def check_biomotion_level(path: Path, key: str, value) -> None:
    """Check a numeric level of a biological-motion factor (:data:`BIO_RANGES`).

    Other factors and each factor's "off" level pass; a :class:`ConfigError` names the
    file, the factor and the accepted range.
    """
    if key not in BIO_RANGES or (key in _BIO_OFF and value == _BIO_OFF[key]
                                 and type(value) is type(_BIO_OFF[key])):  # fmt: skip
        return
    lo, hi = BIO_RANGES[key]
    try:
        check(value, "level", lo, hi, lo_open=key in _BIO_LO_OPEN, integer=isinstance(lo, int))
    except RangeError as err:
        off = f" (or {_BIO_OFF[key]!r}: off)" if key in _BIO_OFF else ""
        raise ConfigError(f"{path}: [factors.{key}] {err}{off}") from None
