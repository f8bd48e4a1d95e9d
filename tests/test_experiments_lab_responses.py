"""Response kinds answered in a real PsychoPy window under Xvfb (issue 20): an N-point
key scale with counterbalanced (reversed) keys and catch trials, a visual-analogue
slider, and an n-alternative choice by a mouse click on a stimulus.

The simulated observer's answers go through the real input path: xdotool types the key
of the participant's mapping, or presses and releases the mouse (``mousedown``, sleep,
``mouseup``: STACK.md) on the slider position or the chosen stimulus.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from experiments_support import read_tsv, synergy, video_set
from xvfb_display import xvfb_display  # noqa: F401

from experiments.design import load
from experiments.observer import SimulatedObserver


@pytest.fixture(scope="module")
def stim(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lab-responses")
    levels = {"source": ["original", "pca", "offline"], "display": ["avatar"]}
    return video_set(folder / "stim", levels, seconds=0.25)


def _design(folder: Path, manifest: Path, kind: str, body: str, repeats: int = 2) -> Path:
    path = folder / "design.toml"
    path.write_text(f"""
[experiment]
name = "labresp"
seed = 21
response = "{kind}"

[display]
refresh_hz = 60.0
window = "400x300"
stimulus_height_deg = 3.0

[stimuli]
manifest = "{manifest}"

[factors]
source = ["pca", "offline"]
display = ["avatar"]

[[blocks]]
name = "main"
repeats = {repeats}

[timeline]
fixation_s = 0.05
blank_s = 0.05
response_window_s = 4.0

[observer.rt]
shift_s = 0.25
mu = -1.2
sigma = 0.3
""" + body)
    return path


def _run(design: Path, out: Path, participant: str) -> list[dict]:
    run = synergy("experiment", "run", design, "--participant", participant, "--out", out,
                  "--simulate", "7", "--simulate-input", "xdotool", "--window", "400x300",
                  timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    rows = read_tsv(next(out.rglob("*_beh.tsv")))
    assert {r["answered_by"] for r in rows} == {"simulated-xdotool"}
    return rows


def test_five_point_key_scale_with_reversed_keys_and_catch_trials(stim, tmp_path,
                                                                  xvfb_display):  # noqa: F811
    design = _design(tmp_path, stim, "rating", """
[counterbalance]
keys = "reverse"

[catch]
count = 1
key = "space"

[response]
keys = ["a", "s", "d", "f", "g"]

[observer.rating]
factor = "source"
means = { pca = 1.8, offline = 4.2 }
sd_noise = 0.8

[observer.catch]
p_correct = 1.0
""")
    rows = _run(design, tmp_path / "out", "02")  # participant 2: keys reversed
    assert len(rows) == 5 and {r["cb_keys"] for r in rows} == {"g f d s a"}
    meta = json.loads(next((tmp_path / "out").rglob("*_beh.json")).read_text())
    assert meta["Counterbalance"]["key_mapping"] == ["g", "f", "d", "s", "a"]
    obs = SimulatedObserver(load(design), 7, "02")
    for r in rows:
        catch = r["catch_answer"] if r["trial_type"] == "catch" else None
        a = obs.answer(int(r["trial"]), {"source": r["source"], "display": r["display"]},
                       r["stimulus"], catch_key=catch)  # fmt: skip
        assert r["response"] == str(a.value)  # the reversed key gave the intended point
        # reaction times from the prompt (xdotool at the model's rt after its first flip)
        assert float(r["rt_prompt_s"]) == pytest.approx(a.rt_s, abs=0.04)
        assert float(r["rt_s"]) == pytest.approx(
            float(r["rt_prompt_s"]) + float(r["response_onset_s"]) - float(r["onset_s"]),
            abs=1e-5)  # fmt: skip
    catch = [r for r in rows if r["trial_type"] == "catch"]
    assert len(catch) == 1 and catch[0]["response"] == "space" and catch[0]["correct"] == "1"
    assert len({r["response"] for r in rows if r["trial_type"] == "main"}) > 1


def test_visual_analogue_slider_records_the_clicked_position(stim, tmp_path,
                                                             xvfb_display):  # noqa: F811
    design = _design(tmp_path, stim, "rating", """
[response]
method = "vas"

[observer.rating]
factor = "source"
means = { pca = 2.4, offline = 5.3 }
sd_noise = 0.7
""")
    rows = _run(design, tmp_path / "out", "01")
    obs = SimulatedObserver(load(design), 7, "01")
    want = [obs.answer(int(r["trial"]), {"source": r["source"], "display": r["display"]},
                       r["stimulus"]).value for r in rows]  # fmt: skip
    got = [float(r["response"]) for r in rows]
    print("vas intended", want, "recorded", got)
    assert len(rows) == 4 and len(set(want)) > 1
    # 240 px for 6 units: one pixel is 0.025; the click lands within 2 px
    assert np.max(np.abs(np.array(got) - np.array(want))) < 0.06
    assert any(v != round(v) for v in got)  # continuous, not ticks


def test_mouse_click_on_one_of_three_stimuli(stim, tmp_path, xvfb_display):  # noqa: F811
    design = _design(tmp_path, stim, "nafc", """
[response]
alternatives = 3
method = "mouse"
target = { source = "original" }

[observer.choice]
p_correct = 0.6
""", repeats=3)
    rows = _run(design, tmp_path / "out", "01")
    obs = SimulatedObserver(load(design), 7, "01")
    want = [obs.answer(int(r["trial"]), {"source": r["source"], "display": r["display"]},
                       r["stimulus"], r["target_side"]) for r in rows]  # fmt: skip
    assert len(rows) == 6
    assert [r["response"] for r in rows] == [a.value for a in want]
    assert len({r["response"] for r in rows}) > 1 and len({r["target_side"] for r in rows}) > 1
    assert all(r["correct"] == str(int(r["response"] == r["target_side"])) for r in rows)
    rt_err = [float(r["rt_prompt_s"]) - a.rt_s for r, a in zip(rows, want, strict=True)]
    print("mouse rt error ms", np.round(np.array(rt_err) * 1e3, 1))
    assert all(-0.005 < e < 0.06 for e in rt_err)  # press seen at the next event dispatch


def test_shipped_counterbalanced_design_runs_in_a_window(tmp_path, xvfb_display):  # noqa: F811
    """naturalness-blocks.toml as participant 3 (cell 2: the first block order, keys
    reversed), answered by xdotool: every trial once, block order and keys as assigned."""
    from experiments_support import ROOT

    design = ROOT / "experiments" / "naturalness-blocks.toml"
    rows = _run(design, tmp_path, "3")
    d = load(design)
    a = d.assignment("3")
    assert a.keys == ["5", "4", "3", "2", "1"] and a.cell == 2
    assert [int(r["trial"]) for r in rows] == list(range(1, 12))
    blocks = [r["block"] for r in rows if r["trial_type"] != "practice"]
    assert list(dict.fromkeys(blocks)) == a.block_order
    assert all(r["display"] == r["block"] for r in rows if r["trial_type"] != "practice")
    obs = SimulatedObserver(d, 7, "3")
    for r in rows:
        catch = r["catch_answer"] if r["trial_type"] == "catch" else None
        want = obs.answer(int(r["trial"]), {"source": r["source"], "display": r["display"]},
                          r["stimulus"], catch_key=catch).value  # fmt: skip
        assert r["response"] == str(want)
    assert sum(r["trial_type"] == "catch" for r in rows) == 2
