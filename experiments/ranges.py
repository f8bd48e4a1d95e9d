"""Accepted ranges of the numbers of an experiment design TOML, checked on load.

:func:`check_numbers` reads the raw design (after ``--set`` overrides) before the
type and consistency checks of :func:`experiments.design.load`: a non-finite or absurd
number gets one line naming the file, the key and the accepted range. Ranges are what a
session can sensibly run (a 1e9 s fixation or a 1e300 cm screen is refused); the
``[stimuli.render]`` keys take the stimulus designs' ranges (``stimuli.limits``).
The other checks here are of values a run would otherwise trip over late: the window,
the display colour, the response keys and the participant dialog's fields.
"""

from __future__ import annotations

import re
from pathlib import Path

from stimuli.limits import RENDER_RANGES
from synergy_core.config import RangeError, check

#: Keys the session itself reads: escape stops it, space goes on from a text screen.
RESERVED_KEYS = ("escape", "space")
#: Smallest and largest window side, pixels (``[display] window = "WxH"``).
WINDOW_PX = (100, 16384)

#: Largest seed (TOML integers are signed 64-bit).
SEED_MAX = 2**63 - 1
#: Dotted key -> (lowest, highest, lowest excluded, whole numbers only). ``*`` matches
#: any key of a table, any element of a list or any entry of an array of tables.
RANGES: dict[str, tuple] = {
    "experiment.seed": (0, SEED_MAX, False, True),
    "display.refresh_hz": (1.0, 480.0, False, False),
    "display.refresh_tolerance": (0.0, 1.0, False, False),  # fraction of a frame
    "display.width_cm": (0.0, 1000.0, True, False),
    "display.distance_cm": (0.0, 10000.0, True, False),
    "display.color.*": (-1.0, 1.0, False, False),  # PsychoPy rgb
    "display.photodiode_size_px": (1, 2000, False, True),
    "display.stimulus_height_deg": (0.0, 180.0, True, False),
    "timeline.fixation_s": (0.0, 600.0, False, False),
    "timeline.blank_s": (0.0, 600.0, False, False),
    "timeline.feedback_s": (0.0, 600.0, False, False),
    "timeline.response_window_s": (0.0, 3600.0, True, False),
    "order.max_run_length": (1, 10000, False, True),  # leave it out: no limit
    "order.break_every": (0, 100000, False, True),
    "practice.trials": (0, 10000, False, True),
    "blocks.*.repeats": (1, 1000, False, True),
    "response.isi_s": (0.0, 60.0, False, False),
    "staircase.start": (-1e6, 1e6, False, False),
    "staircase.steps.*": (0.0, 1e6, True, False),
    "staircase.n_up": (1, 100, False, True),
    "staircase.n_down": (1, 100, False, True),
    "staircase.n_trials": (1, 10000, False, True),
    "staircase.stairs.*.start": (-1e6, 1e6, False, False),
    "staircase.stairs.*.steps.*": (0.0, 1e6, True, False),
    "staircase.stairs.*.n_up": (1, 100, False, True),
    "staircase.stairs.*.n_down": (1, 100, False, True),
    "staircase.stairs.*.n_trials": (1, 10000, False, True),
    "response.alternatives": (2, 8, False, True),
    "catch.count": (0, 1000, False, True),
    "catch.proportion": (0.0, 1.0, False, False),
    "observer.catch.p_correct": (0.0, 1.0, False, False),
    "factors.*.*": (None, None, False, False),  # numeric levels: finite
    "observer.stimulus_seed": (0, SEED_MAX, False, True),
    "observer.rating.means.*": (-1e3, 1e3, False, False),
    "observer.rating.sd_participant": (0.0, 100.0, False, False),
    "observer.rating.sd_stimulus": (0.0, 100.0, False, False),
    "observer.rating.sd_noise": (0.0, 100.0, False, False),
    "observer.rating.cutpoints.*": (-1e3, 1e3, False, False),
    "observer.choice.threshold": (-1e6, 1e6, False, False),
    "observer.choice.width": (0.0, 1e6, True, False),
    "observer.choice.lapse": (0.0, 1.0, False, False),
    "observer.choice.guess": (0.0, 1.0, False, False),
    "observer.choice.p_correct": (0.0, 1.0, False, False),
    "observer.yesno.dprime": (-20.0, 20.0, False, False),
    "observer.yesno.criterion": (-20.0, 20.0, False, False),
    "observer.rt.shift_s": (0.0, 60.0, False, False),
    "observer.rt.mu": (-10.0, 10.0, False, False),  # log seconds
    "observer.rt.sigma": (0.0, 10.0, False, False),
    "stimuli.live.duration_s": (0.0, 600.0, True, False),
    "stimuli.live.dot_deg": (0.0, 10.0, True, False),
    "stimuli.live.field_deg.*": (0.0, 180.0, True, False),
    "stimuli.live.separation_deg": (0.0, 180.0, True, False),
    "stimuli.live.azimuth_deg": (-360.0, 360.0, False, False),
    "stimuli.live.elevation_deg": (-90.0, 90.0, False, False),
    "stimuli.live.eta": (0.0, 1.0, False, False),
    "stimuli.live.noise_sd": (0.0, 100.0, False, False),
    "stimuli.live.coupling_levels.*": (-1e3, 1e3, False, False),  # k / bound
    "stimuli.live.lifetime": (0, 10000, False, True),  # frames, 0: off
    "stimuli.live.dots": (1, 1000, False, True),
    "stimuli.live.mask_dots": (1, 10000, False, True),
    "stimuli.live.azimuth": (-360.0, 360.0, False, False),
    "stimuli.live.interaction.*.avatar": (0, 100000, False, True),
    "stimuli.live.interaction.*.duration_s": (0.0, 600.0, True, False),
    "stimuli.live.interaction.*.frequency_scale": (0.0, 100.0, True, False),
    **{f"stimuli.render.{k}": r for k, r in RENDER_RANGES.items()},
}
#: Tables whose values are not type-checked elsewhere: anything but a number is refused.
_NUMBERS_ONLY = ("observer.",)


def _leaves(node, prefix: str):
    """(dotted key, value) of every leaf of a TOML node; list elements keyed by index."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict | list):
            yield from _leaves(value, dotted)
        else:
            yield dotted, value


def _pattern(dotted: str) -> str | None:
    """The :data:`RANGES` pattern matching ``dotted`` (``*`` for any one part)."""
    parts = dotted.split(".")
    for pattern in RANGES:
        want = pattern.split(".")
        if len(want) == len(parts) and all(w in ("*", p) for w, p in zip(want, parts, strict=True)):
            return pattern
    return None


def check_numbers(path: Path, raw: dict) -> None:
    """Check every number of a raw design against :data:`RANGES`.

    Values of another type are left to the type checks of the design's loader, except
    in the ``[observer]`` tables.

    Raises
    ------
    experiments.design.DesignError
        Naming the file, the dotted key and the accepted range.
    """
    from experiments.design import fail

    for dotted, value in _leaves(raw, ""):
        pattern = _pattern(dotted)
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if pattern is None or not (number or dotted.startswith(_NUMBERS_ONLY)):
            continue
        lo, hi, lo_open, integer = RANGES[pattern]
        try:
            check(value, "", lo, hi, lo_open=lo_open, integer=integer)
        except RangeError as err:
            fail(path, dotted, str(err).lstrip())


def window_problem(text) -> str | None:
    """What is wrong with a window spec (``fullscreen`` or ``WIDTHxHEIGHT``), or None."""
    lo, hi = WINDOW_PX
    if text == "fullscreen":
        return None
    match = re.fullmatch(r"(\d{1,6})x(\d{1,6})", text) if isinstance(text, str) else None
    if match is None:
        return f"{text!r}: use fullscreen or WIDTHxHEIGHT, e.g. 1024x768"
    if not all(lo <= int(v) <= hi for v in match.groups()):
        return f"{text!r}: width and height must be {lo} to {hi} pixels"
    return None


def check_display(path: Path, display: dict) -> None:
    """``[display] window`` and ``color`` (after the defaults are merged in)."""
    from experiments.design import fail

    color = display["color"]
    if len(color) != 3 or not all(isinstance(c, int | float) and not isinstance(c, bool)
                                  for c in color):  # fmt: skip
        fail(path, "display.color", f"must be three numbers -1..1 (red, green, blue), "
             f"got {color!r}")  # fmt: skip
    problem = window_problem(display["window"])
    if problem:
        fail(path, "display.window", problem)


def check_keys(path: Path, keys: list[str]) -> None:
    """Response keys are named, distinct and none is a key the session reads itself."""
    from experiments.design import fail

    for key in keys:
        if not key.strip() or key != key.strip():
            fail(path, "response.keys", f"{key!r} is no key name")
        if key.lower() in RESERVED_KEYS:
            fail(path, "response.keys", f"{key!r} is reserved (escape stops the session, "
                 "space goes on from a text screen); choose another key")  # fmt: skip
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        fail(path, "response.keys", f"{', '.join(map(repr, twice))} given more than once; "
             "each answer needs its own key")  # fmt: skip


def check_fields(path: Path, fields: dict) -> None:
    """``[participant] fields``: each a default value or a non-empty list of choices."""
    from experiments.design import fail

    scalar = (str, int, float, bool)
    for key, value in fields.items():
        if not (isinstance(value, scalar) or isinstance(value, list) and value
                and all(isinstance(v, scalar) for v in value)):  # fmt: skip
            fail(path, f"participant.fields.{key}", "must be a default value or a non-empty "
                 f"list of choices, got {value!r}")  # fmt: skip
