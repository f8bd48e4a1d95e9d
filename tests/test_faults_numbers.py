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
from synergy_core.errors import ConfigError

#: Numeric options of other packages' commands, validated by their owners (issues 10, 16):
#: listed so that any other unchecked numeric option fails this test.
NOT_YET = {
    ("experiment run", "--simulate"), ("experiment simulate", "--participants"),
    ("experiment simulate", "--sessions"), ("experiment simulate", "--seed"),
    ("experiment timing", "--refresh-hz"), ("experiment timing", "--seconds"),
    ("stimuli render", "--azimuth"), ("stimuli render", "--lifetime"),
    ("stimuli render", "--dots"), ("stimuli render", "--mask-dots"),
    ("stimuli render", "--mask-scale"), ("stimuli render", "--dot-deg"),
    ("stimuli render", "--dot-luminance"), ("stimuli render", "--harmonics"),
    ("stimuli render", "--distance"),
}  # fmt: skip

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
    unchecked = sorted(
        (cmd, a.option_strings[0]) for cmd, a in OPTIONS
        if not hasattr(a.type, "accepted") and (cmd, a.option_strings[0]) not in NOT_YET
    )  # fmt: skip
    assert unchecked == []
    assert len([a for _, a in OPTIONS if hasattr(a.type, "accepted")]) >= 40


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
