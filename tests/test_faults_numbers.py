"""Property tests: random finite and non-finite numbers for every numeric command-line
option and the numeric TOML keys of designs and scenarios give a clear error naming the
option or key, or a valid result within the accepted range; never a traceback.
"""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synergy_core import crowd as sc
from synergy_core.cli import build_parser, main
from synergy_core.crowd.scenario import scenario_dir
from synergy_core.errors import ConfigError, SynergyError

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),  # TOML integers are 64-bit
    st.sampled_from([0, -1, 1, 0.5, 1e-300, 1e300, 1e9, 2**31, float("nan"), float("-inf")]),
)


def _numeric_options() -> list[tuple[str, argparse.Action]]:
    found = []

    def walk(parser: argparse.ArgumentParser, prefix: str) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{prefix} {name}".strip())
            elif action.type in (int, float) or hasattr(action.type, "accepted"):
                found.append((prefix, action))

    walk(build_parser(), "")
    return found


OPTIONS = _numeric_options()


def test_every_numeric_option_has_an_accepted_range():
    unchecked = sorted((cmd, a.option_strings[0]) for cmd, a in OPTIONS
                       if not hasattr(a.type, "accepted"))  # fmt: skip
    assert unchecked == []
    assert len(OPTIONS) >= 55


CHECKED = [(cmd, a) for cmd, a in OPTIONS if hasattr(a.type, "accepted")]


@pytest.mark.parametrize("cmd, action", CHECKED, ids=[f"{c} {a.dest}" for c, a in CHECKED])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=numbers)
def test_option_values_are_in_range_or_refused(cmd, action, value):
    lo, hi, lo_open, integer = action.type.accepted
    text = repr(value) if isinstance(value, float) else str(value)
    try:
        parsed = action.type(text)
    except argparse.ArgumentTypeError as err:
        assert text in str(err) and ("integer" in str(err) or "number" in str(err))
        return
    assert math.isfinite(parsed)
    assert lo is None or (parsed > lo if lo_open else parsed >= lo)
    assert hi is None or parsed <= hi
    assert not integer or parsed == int(parsed)


@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(value=numbers)
def test_argparse_names_the_option(capsys, value):
    """Through the real command line: an error names the option and exits with 2."""
    text = repr(value) if isinstance(value, float) else str(value)
    try:
        code = main(["contraction", "--topology", "ring", "--n", "4", "--k", text])
    except SystemExit as stop:
        code = stop.code
        assert code == 2 and "argument --k" in capsys.readouterr().err
        return
    assert code == 0 and math.isfinite(float(text)) and abs(float(text)) <= 1e6
    capsys.readouterr()


def _toml(value) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(value)


RENDER_KEYS = ["width", "height", "fps", "duration_s", "elevation_deg", "dot_radius_px",
               "n_avatars"]  # fmt: skip


def _design_text(key: str, value) -> str:
    render = {"width": 32, "height": 32, "fps": 20, "duration_s": 0.5}
    speed = 1.0
    if key == "speed":
        speed = value
    else:
        render[key] = value
    lines = ["[render]", *(f"{k} = {_toml(v)}" for k, v in render.items()), "[factors]",
             'source = ["original"]', 'style = ["walk"]', f"speed = [{_toml(speed)}]",
             "[styles]", 'walk = "deepmimic:walker/0walk_forward"']  # fmt: skip
    return "\n".join(lines)


@pytest.mark.parametrize("key", [*RENDER_KEYS, "speed"])
@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(value=numbers)
def test_design_numbers(tmp_path, key, value):
    from stimuli.design import load_design

    path = tmp_path / "d.toml"
    path.write_text(_design_text(key, value))
    try:
        design = load_design(path)
    except ConfigError as err:
        assert str(err).startswith(f"{path}: [") and key in str(err), str(err)
        return
    got = design.factors["speed"][0] if key == "speed" else design.render[key]
    assert math.isfinite(got) and (got > 0 or key == "elevation_deg")


SCENARIO_KEYS = ["fps", "duration_s", "record_fps", "seed"]


@pytest.mark.parametrize("key", SCENARIO_KEYS)
@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(value=numbers)
def test_scenario_numbers(tmp_path, key, value):
    base = (scenario_dir() / "thesis-1-all-to-all-fulfils.toml").read_text()
    body = "\n".join(ln for ln in base.splitlines() if ln.split("=")[0].strip() != key)
    path = tmp_path / "s.toml"
    path.write_text(f"{key} = {_toml(value)}\n{body}")
    try:
        scenario = sc.load(path)
    except ConfigError as err:
        assert str(err).startswith(str(path)) and f"'{key}'" in str(err), str(err)
        return
    got = getattr(scenario, key)
    assert math.isfinite(got)
    if key != "seed":
        assert 0 < got <= 86400
    tomllib.loads(Path(path).read_text())  # the file was valid TOML


BIO_FACTORS = ["azimuth", "lifetime", "dots", "mask_dots", "dot_deg"]


@pytest.mark.parametrize("key", BIO_FACTORS)
@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(value=numbers)
def test_biomotion_factor_numbers(tmp_path, key, value):
    """Numeric levels of the biological-motion factors of a batch design."""
    from stimuli.design import load_design
    from stimuli.limits import BIO_RANGES

    path = tmp_path / "d.toml"
    text = _design_text("speed", 1.0).replace("[styles]", f"display = [\"pointlight\"]\n"
                                              f"{key} = [{_toml(value)}]\n[styles]")  # fmt: skip
    path.write_text(text)
    lo, hi = BIO_RANGES[key]
    off = value == 0 and key in ("lifetime", "dot_deg") and type(value) is type(lo)
    inside = math.isfinite(value) and lo <= value <= hi and (key != "dot_deg" or value > 0)
    try:
        design = load_design(path)
    except ConfigError as err:
        assert str(err).startswith(f"{path}: [factors.{key}]"), str(err)
        assert inside or off or "must be" in str(err), str(err)
        return
    assert inside or off
    assert design.factors[key] == [value]


#: (design, --set key, value -> override value, key named in the message): one case per
#: pattern of experiments.ranges.RANGES.
RATING = "experiments/naturalness-rating.toml"
LIVE = "experiments/crowd-synchrony.toml"
STAIR = "experiments/which-recorded-live.toml"
PLAIN = [
    "experiment.seed", "display.refresh_hz", "display.refresh_tolerance", "display.width_cm",
    "display.distance_cm", "display.photodiode_size_px", "display.stimulus_height_deg",
    "timeline.fixation_s", "timeline.blank_s", "timeline.feedback_s",
    "timeline.response_window_s", "order.max_run_length", "order.break_every",
    "practice.trials", "response.isi_s", "observer.stimulus_seed",
    "observer.rating.means.original", "observer.rating.sd_participant",
    "observer.rating.sd_stimulus", "observer.rating.sd_noise", "observer.choice.threshold",
    "observer.choice.width", "observer.choice.lapse", "observer.choice.guess",
    "observer.choice.p_correct", "observer.yesno.dprime", "observer.yesno.criterion",
    "observer.rt.shift_s", "observer.rt.mu", "observer.rt.sigma", "stimuli.render.width",
    "stimuli.render.fps", "stimuli.render.duration_s",
]  # fmt: skip
EXPERIMENT_CASES = [
    *((RATING, k, lambda v: v, k) for k in PLAIN),
    (RATING, "display.color", lambda v: [0.0, v, 0.0], "display.color.1"),
    (RATING, "blocks", lambda v: [{"name": "main", "repeats": v}], "blocks.0.repeats"),
    (RATING, "factors.contrast", lambda v: [v], "factors.contrast.0"),
    (RATING, "observer.rating.cutpoints", lambda v: [v, 2.5, 3.5, 4.5, 5.5, 6.5],
     "observer.rating.cutpoints.0"),
    (STAIR, "staircase.start", lambda v: v, "staircase.start"),
    (STAIR, "staircase.steps", lambda v: [v], "staircase.steps.0"),
    *((STAIR, f"staircase.{k}", lambda v: v, f"staircase.{k}")
      for k in ("n_up", "n_down", "n_trials")),
    *((LIVE, f"stimuli.live.{k}", lambda v: v, f"stimuli.live.{k}")
      for k in ("duration_s", "dot_deg", "separation_deg", "azimuth_deg", "elevation_deg",
                "eta", "noise_sd", "coupling_levels.below", "lifetime", "dots",
                "mask_dots")),
    (STAIR, "stimuli.live.azimuth", lambda v: v, "stimuli.live.azimuth"),
    *((RATING, k, lambda v: v, k) for k in ("catch.count", "catch.proportion",
                                            "observer.catch.p_correct", "response.alternatives")),
    *((STAIR, "staircase.stairs", lambda v, k=k: [{"label": "a", k: v}, {"label": "b"}],
       f"staircase.stairs.0.{k}") for k in ("start", "n_up", "n_down", "n_trials")),
    (STAIR, "staircase.stairs", lambda v: [{"label": "a", "steps": [v]}, {"label": "b"}],
     "staircase.stairs.0.steps.0"),
    (LIVE, "stimuli.live.field_deg", lambda v: [v, 12.0], "stimuli.live.field_deg.0"),
    *((LIVE, "stimuli.live.interaction",
       lambda v, k=k: [{"key": "space", "action": "perturb", "avatar": 0, k: v}],
       f"stimuli.live.interaction.0.{k}") for k in ("duration_s", "frequency_scale")),
]  # fmt: skip


def test_every_design_range_is_exercised():
    from experiments.ranges import RANGES, _pattern

    assert {_pattern(named) for *_, named in EXPERIMENT_CASES} >= set(RANGES) - {
        "stimuli.render.height", "stimuli.render.elevation_deg", "stimuli.render.dot_radius_px",
        "stimuli.render.n_avatars", "stimuli.render.supersample",  # as in test_design_numbers
        "stimuli.live.interaction.*.avatar",  # checked with the avatars of the crowd
    }  # fmt: skip


@pytest.mark.parametrize("design, key, build, named", EXPERIMENT_CASES,
                         ids=[c[3] for c in EXPERIMENT_CASES])  # fmt: skip
@settings(max_examples=6, deadline=None)
@given(value=numbers)
def test_experiment_design_numbers(design, key, build, named, value):
    """Every numeric key of an experiment design (through ``--set``): an error names the
    key and the range, or the design loads with the number inside its range."""
    from experiments.design import load
    from experiments.ranges import RANGES, _pattern

    lo, hi, lo_open, integer = RANGES[_pattern(named)]
    inside = math.isfinite(value) and (not integer or isinstance(value, int))
    inside = inside and (lo is None or (value > lo if lo_open else value >= lo))
    inside = inside and (hi is None or value <= hi)
    try:
        load(design, {key: build(value)})
    except SynergyError as err:  # DesignError, LiveDesignError
        assert str(err).startswith(f"{design}: ["), str(err)
        assert inside or f"[{named}] " in str(err) and "must be" in str(err), str(err)
        return
    assert inside


MONITOR_KEYS = ["width_cm", "distance_cm", "gamma", "min_luminance_cd_m2"]


@pytest.mark.parametrize("key", MONITOR_KEYS)
@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(value=numbers)
def test_monitor_numbers(tmp_path, key, value):
    """The numbers of a monitor TOML (``--monitor``, batch factor ``monitor``)."""
    from stimuli.monitor import load_monitor

    table = {"width_cm": 53.0, "distance_cm": 57.0, key: value}
    path = tmp_path / "m.toml"
    path.write_text("[monitor]\nresolution = [800, 600]\n"
                    + "".join(f"{k} = {_toml(v)}\n" for k, v in table.items()))  # fmt: skip
    try:
        monitor = load_monitor(path)
    except ConfigError as err:
        assert str(err).startswith(f"{path}: [monitor."), str(err)
        assert key in str(err) or "max_luminance" in str(err), str(err)
        return
    got = getattr(monitor, key)
    assert math.isfinite(got) and 0 < got <= 1e4 or key == "min_luminance_cd_m2" and got >= 0
