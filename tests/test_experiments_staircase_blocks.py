"""A single staircase (StairHandler / QuestPlusHandler) over several blocks (issue 20).

One staircase runs on across the blocks, ``n_trials`` more per block (a two-block run
equals a one-block run of twice the trials); ``per_block = true`` starts a new one in
each block. A session killed (SIGKILL, in a window under Xvfb) in block 2 resumes with
the staircase replayed from the recorded answers: the same levels as an unbroken run.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from experiments_support import ROOT, SYNERGY, read_tsv, video_set
from xvfb_display import xvfb_display  # noqa: F401

from experiments import design as edesign
from experiments.session import Session
from experiments.stimset import resolve

STAIRS = """
[experiment]
name = "stairs"
seed = 8
response = "staircase"

[display]
window = "400x300"
stimulus_height_deg = 3.0

[stimuli]
manifest = "{manifest}"

[factors]
source = ["synth"]
morph = [0.2, 0.4, 0.6, 0.8, 1.0]

[response]
target = {{ source = "original" }}

[timeline]
fixation_s = 0.05
blank_s = 0.05
response_window_s = 3.0

[staircase]
factor = "morph"
method = "{method}"
steps = [0.2]
n_down = 2
n_trials = {n_trials}
per_block = {per_block}
{blocks}
[observer.choice]
threshold = 0.5
width = 0.1

[observer.rt]
shift_s = 0.2
mu = -1.6
sigma = 0.3
"""
TWO_BLOCKS = '[[blocks]]\nname = "a"\n\n[[blocks]]\nname = "b"\n'
KEYS = ("trial", "block", "staircase_intensity", "response", "correct")


@pytest.fixture(scope="module")
def morph_set(tmp_path_factory):
    folder = tmp_path_factory.mktemp("morph-stairs")
    levels = {"source": ["original", "synth"], "morph": [0.2, 0.4, 0.6, 0.8, 1.0]}
    return video_set(folder / "stim", levels, seconds=0.1)


def stairs_design(path: Path, manifest: Path, method: str = "updown", n_trials: int = 6,
                  per_block: bool = False, blocks: str = TWO_BLOCKS) -> Path:  # fmt: skip
    path.write_text(STAIRS.format(manifest=manifest, method=method, n_trials=n_trials,
                                  per_block=str(per_block).lower(), blocks=blocks))  # fmt: skip
    return path


def _simulate(path: Path, out: Path, resume: bool = False) -> list[dict]:
    d = edesign.load(path)
    return Session(d, "01", "1", out, resolve(d), simulate=2, resume=resume).simulate()


def _key(rows: list[dict]) -> list[tuple]:
    """The compared columns of rows from ``simulate`` (values) or a TSV (strings)."""
    def text(k, v):
        if k == "staircase_intensity":
            return float(v)
        return str(int(v)) if isinstance(v, bool) else str(v)

    return [tuple(text(k, r[k]) for k in KEYS) for r in rows]


@pytest.mark.parametrize("method", ["updown", "questplus"])
def test_one_staircase_runs_on_across_two_blocks(morph_set, tmp_path, method):
    two = _simulate(stairs_design(tmp_path / "two.toml", morph_set, method), tmp_path / "a")
    assert [r["block"] for r in two] == ["a"] * 6 + ["b"] * 6
    one = _simulate(stairs_design(tmp_path / "one.toml", morph_set, method, n_trials=12,
                                  blocks=""), tmp_path / "b")  # fmt: skip
    # block b continues block a's staircase: the levels of one block of 12 trials
    assert [r["staircase_intensity"] for r in two] == [r["staircase_intensity"] for r in one]
    assert len({r["staircase_intensity"] for r in two}) > 1  # it moved


def test_per_block_staircases_start_again_in_each_block(morph_set, tmp_path):
    path = stairs_design(tmp_path / "d.toml", morph_set, per_block=True)
    rows = _simulate(path, tmp_path / "a")
    a, b = rows[:6], rows[6:]
    assert [r["block"] for r in b] == ["b"] * 6
    assert a[0]["staircase_intensity"] == b[0]["staircase_intensity"] == 1.0
    assert a[-1]["staircase_intensity"] != 1.0  # block a's staircase went down first
    # cut in block 2 and resumed: block b's own staircase is replayed, same levels
    _simulate(path, tmp_path / "b")
    tsv = next((tmp_path / "b").rglob("*_beh.tsv"))
    tsv.write_text("".join(tsv.read_text().splitlines(keepends=True)[:10]))  # 9 trials
    _simulate(path, tmp_path / "b", resume=True)
    assert _key(read_tsv(tsv)) == _key(rows)


def test_bad_per_block_names_the_key(morph_set, tmp_path):
    path = stairs_design(tmp_path / "d.toml", morph_set)
    path.write_text(path.read_text().replace("per_block = false", 'per_block = "yes"'))
    with pytest.raises(edesign.DesignError, match=r"\[staircase.per_block\] must be bool"):
        edesign.load(path)


def test_sigkill_in_block_two_then_resume_replays_the_staircase(
        morph_set, tmp_path, xvfb_display):  # noqa: F811  # fmt: skip
    path = stairs_design(tmp_path / "d.toml", morph_set)
    whole = _simulate(path, tmp_path / "whole")
    cmd = [*SYNERGY, "experiment", "run", str(path), "--participant", "01", "--out",
           str(tmp_path / "cut"), "--simulate", "2", "--window", "400x300"]  # fmt: skip
    tsv = tmp_path / "cut" / "sub-01" / "ses-1" / "beh" / "sub-01_ses-1_task-stairs_beh.tsv"
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and (not tsv.exists() or len(read_tsv(tsv)) < 8):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)  # two trials into block b
    proc.wait()
    cut = read_tsv(tsv)
    assert 8 <= len(cut) < 12 and cut[-1]["block"] == "b"
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, cwd=ROOT,
                             timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows = read_tsv(tsv)
    assert rows[: len(cut)] == cut  # the recorded trials untouched
    assert _key(rows) == _key(whole)  # block b's levels as in the unbroken run


HOSTILE = [  # (overrides, the line's key and problem): each passed `check`, then failed or
    # misled at run (IndexError / TypeError in StairHandler, trials at a clamped level,
    # a group or block level the staircase silently overrode)
    ({"staircase.steps": []}, "[staircase.steps] []: give a non-empty list"),
    ({"staircase.steps": ["a"]}, "[staircase.steps] ['a']: give a non-empty list"),
    ({"staircase.start": 5.0}, "[staircase.start] 5 is outside the staircase factor's levels"),
    ({"staircase.method": "questplus", "staircase.start": -1.0}, "[staircase.start] -1 is "),
    ({"counterbalance.between": "morph"}, "[counterbalance.between] 'morph' is the staircase"),
    ({"blocks": [{"name": "a", "levels": {"morph": [0.2]}}]}, "[blocks.0.levels.morph] the "),
    ({"factors.morph": [0.6]}, "[factors.morph] the staircase factor needs at least 2 levels"),
    ({"staircase.stairs": [{"label": "x", "steps": []}, {"label": "y"}]},
     "[staircase.stairs.0.steps] []: give a non-empty list"),
    ({"staircase.stairs": [{"label": "x"}, {"label": "y", "start": 2.0}]},
     "[staircase.stairs.1.start] 2 is outside"),
]  # fmt: skip


@pytest.mark.parametrize("overrides, line", HOSTILE, ids=[h[1][:24] for h in HOSTILE])
def test_hostile_staircase_values_are_refused_by_check(morph_set, tmp_path, capsys, overrides,
                                                        line):  # fmt: skip
    from synergy_core.cli import main

    path = stairs_design(tmp_path / "d.toml", morph_set)
    with pytest.raises(edesign.DesignError, match=re.escape(line)):
        edesign.load(path, overrides)
    args = [a for k, v in overrides.items() for a in ("--set", f"{k}={json.dumps(v)}")]
    values = [x for v in overrides.values() for x in (v if isinstance(v, list) else [v])]
    if not any(isinstance(x, dict) for x in values):  # --set takes TOML: no inline tables here
        assert main(["experiment", "check", str(path), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and line in err[0] and str(path) in err[0]


def test_one_step_size_may_be_a_number(morph_set, tmp_path):
    path = stairs_design(tmp_path / "d.toml", morph_set)
    path.write_text(path.read_text().replace("steps = [0.2]", "steps = 0.2"))
    assert edesign.load(path).staircase["steps"] == [0.2]
    rows = _simulate(path, tmp_path / "a")
    assert [r["staircase_intensity"] for r in rows][:3] == [1.0, 0.8, 0.6]


@pytest.mark.parametrize("how", ["conditions", "staircase"])
def test_check_refuses_a_condition_without_a_stimulus(tmp_path, capsys, how):
    """Every level is in the manifest, one combination is not: before, `check` passed
    and the run stopped (a conditions file, or a staircase level missing for the target)."""
    import csv

    from synergy_core.cli import main

    levels = {"source": ["original", "synth"], "morph": [0.2, 0.6, 1.0]}
    manifest = video_set(tmp_path / "stim", levels, seconds=0.1)
    with open(manifest, newline="") as f:
        rows = list(csv.DictReader(f))
    gone = [r for r in rows if r["source"] == "original" and float(r["morph"]) == 0.6]
    with open(manifest, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(r for r in rows if r not in gone)
    if how == "staircase":
        path = stairs_design(tmp_path / "d.toml", manifest)
        path.write_text(path.read_text().replace("[0.2, 0.4, 0.6, 0.8, 1.0]", "[0.2, 0.6, 1.0]"))
        key = "[factors] no stimulus"
    else:
        (tmp_path / "c.csv").write_text("source,morph\nsynth,0.2\noriginal,0.6\n")
        path = tmp_path / "d.toml"
        path.write_text(f'[experiment]\nname = "cov"\nresponse = "rating"\n[stimuli]\n'
                        f'manifest = "{manifest}"\n[conditions]\nfile = "c.csv"\n')
        key = "[conditions.file] no stimulus"
    assert main(["experiment", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0] and "'source': 'original'" in err[0], err
    assert "'morph': 0.6" in err[0]


@pytest.mark.parametrize("overrides, far", [
    ({"response.alternatives": 8}, "+-31.5 deg"),  # 3.5 x 1.5 x 6 deg: two-thirds off-screen
    ({"display.stimulus_height_deg": 40.0}, "+-60.0 deg"),
    ({"display.stimulus_height_deg": 12.0, "display.width_cm": 20.0}, "+-18.0 deg"),
])  # fmt: skip
def test_choices_that_do_not_fit_the_window_are_refused(tmp_path, overrides, far):
    """Before, `check` passed and the outer alternatives were drawn outside the window
    (unseen; a mouse answer impossible); simulations did not notice."""
    path = tmp_path / "d.toml"
    path.write_text('[experiment]\nname = "fit"\nresponse = "nafc"\n[display]\n'
                    'stimulus_height_deg = 6.0\n[stimuli]\nmanifest = "m.csv"\n'
                    '[factors]\nsource = ["pca"]\n[response]\nalternatives = 3\n'
                    'method = "mouse"\ntarget = { source = "original" }\n')
    assert edesign.load(path).response_opts["alternatives"] == 3  # +-9 deg: fits
    with pytest.raises(edesign.DesignError, match=re.escape(far)) as err:
        edesign.load(path, overrides)
    assert "[display.stimulus_height_deg]" in str(err.value) and "outside the window" in str(
        err.value)  # fmt: skip


@pytest.mark.parametrize("method", ["slider", "vas"])
def test_key_counterbalancing_of_a_mouse_scale_is_refused(tmp_path, method):
    """Before, a reversed key mapping was recorded (cb_keys) but the slider's direction was
    not reversed: the counterbalancing the sidecar claimed did not happen."""
    path = tmp_path / "d.toml"
    path.write_text('[experiment]\nname = "cbk"\nresponse = "rating"\n[stimuli]\n'
                    'manifest = "m.csv"\n[factors]\nsource = ["pca"]\n[response]\n'
                    f'method = "{method}"\n[counterbalance]\nkeys = "reverse"\n')
    with pytest.raises(edesign.DesignError, match=re.escape(
            f"[counterbalance.keys] a response by {method} has no key mapping")):  # fmt: skip
        edesign.load(path)
    assert edesign.load(path, {"counterbalance.keys": "none"}).counterbalance["keys"] == "none"


@pytest.mark.parametrize("overrides, line", [
    ({"catch.key": "Space"}, "[catch.key] 'Space' is no PsychoPy key name"),
    ({"catch.key": "spacebar"}, "[catch.key] 'spacebar' is no PsychoPy key name"),
    ({"response.keys": ["1", "2", "3", "4", "5", "6", "seven"]},
     "[response.keys] 'seven' is no PsychoPy key name"),
])  # fmt: skip
def test_keys_the_keyboard_never_reports_are_refused(tmp_path, overrides, line):
    """Before, `check` passed and the key could never be pressed: every catch trial
    failed (the participant then excluded by the catch rule), or a point never answered."""
    path = tmp_path / "d.toml"
    path.write_text('[experiment]\nname = "keys"\nresponse = "rating"\n[stimuli]\n'
                    'manifest = "m.csv"\n[factors]\nsource = ["pca"]\n[catch]\ncount = 1\n')
    assert edesign.load(path).catch["key"] == "space"
    assert edesign.load(path, {"catch.key": "return"}).catch["key"] == "return"
    with pytest.raises(edesign.DesignError, match=re.escape(line)):
        edesign.load(path, overrides)


STAIRS_TABLES = ('[[staircase.stairs]]\nlabel = "high"\nstart = 1.0\nn_trials = 4\n\n'
                 '[[staircase.stairs]]\nlabel = "low"\nstart = 0.2\nn_trials = 4\n\n')


@pytest.mark.parametrize("per_block", [False, True])
def test_interleaved_stairs_per_block_or_across_blocks_resume_alike(morph_set, tmp_path,
                                                                     per_block):  # fmt: skip
    path = stairs_design(tmp_path / "d.toml", morph_set, per_block=per_block,
                         blocks=STAIRS_TABLES + TWO_BLOCKS)  # fmt: skip
    rows = _simulate(path, tmp_path / "a")
    assert [r["block"] for r in rows] == ["a"] * 8 + ["b"] * 8
    first = {}
    for r in rows[8:]:
        first.setdefault(r["staircase_label"], r["staircase_intensity"])
    last_a = {r["staircase_label"]: r["staircase_intensity"] for r in rows[:8]}
    if per_block:  # each block's stairs start again at their start levels
        assert first == {"high": 1.0, "low": 0.2}
    else:  # the stairs run on: as one block of 8 trials per stair
        one = stairs_design(tmp_path / "one.toml", morph_set,
                            blocks=STAIRS_TABLES.replace("n_trials = 4", "n_trials = 8"))
        whole = _simulate(one, tmp_path / "one")
        assert [(r["staircase_label"], r["staircase_intensity"]) for r in rows] == [
            (r["staircase_label"], r["staircase_intensity"]) for r in whole]  # fmt: skip
        assert last_a != {"high": 1.0, "low": 0.2}
    _simulate(path, tmp_path / "b")
    tsv = next((tmp_path / "b").rglob("*_beh.tsv"))
    tsv.write_text("".join(tsv.read_text().splitlines(keepends=True)[:12]))  # 3 into block b
    _simulate(path, tmp_path / "b", resume=True)
    assert [r["staircase_label"] for r in read_tsv(tsv)] == [r["staircase_label"] for r in rows]
    assert _key(read_tsv(tsv)) == _key(rows)


def test_catch_proportion_that_rounds_to_no_catch_trial_is_refused(tmp_path):
    """Before, `check` passed and the session had no catch trial at all (the catch rule
    then had nothing to score)."""
    path = tmp_path / "d.toml"
    path.write_text('[experiment]\nname = "c"\nresponse = "rating"\n[stimuli]\n'
                    'manifest = "m.csv"\n[factors]\nsource = ["pca", "offline"]\n'
                    '[[blocks]]\nname = "a"\nrepeats = 5\n[[blocks]]\nname = "b"\n'
                    'repeats = 1\n[catch]\nproportion = 0.1\n')
    with pytest.raises(edesign.DesignError, match=re.escape(
            "[catch.proportion] 0.1 of block 'b''s 2 trials rounds to no catch trial")):
        edesign.load(path)
    d = edesign.load(path, {"catch.proportion": 0.5})  # 5 in block a, 1 in block b
    assert [t.trial_type for t in d.trials("1", "1")].count("catch") == 6
