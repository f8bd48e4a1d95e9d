"""Designs a lab expects (issue 20), no display: counterbalancing, catch trials,
conditions files, response kinds simulated, interleaved staircases with resume.

Synthetic videos (``experiments_support.video_set``) only where a session needs files;
the shipped design ``naturalness-blocks.toml`` otherwise.
"""

from __future__ import annotations

import itertools
import json
import re
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from experiments_support import ROOT, read_tsv, video_set

from experiments import counterbalance as cb
from experiments import design as edesign
from experiments.session import Session
from experiments.stimset import resolve
from synergy_core.cli import main

BLOCKS = ROOT / "experiments" / "naturalness-blocks.toml"


def _four_blocks() -> dict:
    return {"blocks": [{"name": n, "repeats": 1} for n in ("A", "B", "C", "D")]}


def test_latin_square_over_four_participants_puts_each_block_in_each_position_once():
    d = edesign.load(BLOCKS, _four_blocks())
    orders = []
    for p in ("1", "2", "3", "4"):
        trials = [t for t in d.trials(p, "1") if t.trial_type != "practice"]
        seen = list(dict.fromkeys(t.block for t in trials))
        assert seen == d.assignment(p).block_order
        assert {t.extras["cb_block_order"] for t in trials} == {"-".join(seen)}
        orders.append(seen)
    for position in range(4):
        assert sorted(o[position] for o in orders) == ["A", "B", "C", "D"]
    # balanced (Williams): each block follows each other block exactly once
    pairs = Counter((o[i], o[i + 1]) for o in orders for i in range(3))
    assert set(pairs.values()) == {1} and len(pairs) == 12
    # participant 5 starts the block cycle again (keys reversed), 9 the whole cycle
    assert d.assignment("5").block_order == orders[0] and d.assignment("sim009").cell == 0


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_williams_squares_are_balanced(n):
    rows = cb.williams(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for pos in range(n):  # each item equally often in each position
        assert len(set(Counter(r[pos] for r in rows).values())) == 1
    follow = Counter((r[i], r[i + 1]) for r in rows for i in range(n - 1))
    assert len(follow) == n * (n - 1) and len(set(follow.values())) == 1
    assert len(cb.orders("permutation", n)) == len(list(itertools.permutations(range(n))))


def test_key_mapping_and_group_are_counterbalanced_and_recorded(tmp_path):
    d = edesign.load(BLOCKS)
    keys = ["1", "2", "3", "4", "5"]
    want = {"1": keys, "2": keys, "3": keys[::-1], "4": keys[::-1]}
    for p, k in want.items():
        s = Session(d, p, "1", tmp_path, None, simulate=1, durable=False, verify_files=False)
        assert s.design.response_opts["keys"] == k
        rows = s.simulate()
        assert {r["cb_keys"] for r in rows} == {" ".join(k)}
        meta = json.loads(s.paths.sidecar.read_text())
        c = meta["Counterbalance"]
        assert c["key_mapping"] == k and c["participant_number"] == int(p)
        assert c["cell"] == int(p) - 1 and c["n_cells"] == 4
        assert meta["cb_keys"]["Description"].startswith("The participant's response keys")
        assert meta["Design"]["response_options"] | {"keys": None} == {
            "keys": None, "method": "keys", "points": 5, "rt_reference": "prompt",
            "labels": ["very unnatural", "very natural"]}
    # a between-subject factor: each participant sees one level, alternating by number
    g = edesign.load(BLOCKS, {"counterbalance": {"blocks": "none", "between": "display"},
                              "blocks": [{"name": "main", "repeats": 1}]})  # fmt: skip
    for p, level in (("1", "avatar"), ("2", "pointlight"), ("3", "avatar")):
        assert {t.condition["display"] for t in g.trials(p, "1")} == {level}
        assert g.assignment(p).group == level
    with pytest.raises(edesign.DesignError, match="needs a participant label with a number"):
        g.trials("abc", "1")


def test_catch_trials_carry_their_required_answer_and_the_catch_rule_applies(tmp_path):
    from analysis.exclusions import apply
    from analysis.io import load_sessions

    d = edesign.load(BLOCKS, {"observer.catch.p_correct": 0.5})
    for p in range(1, 9):
        s = Session(d, f"sim{p:03d}", "1", tmp_path, None, simulate=3, durable=False,
                    verify_files=False)  # fmt: skip
        rows = s.simulate()
        catch = [r for r in rows if r["trial_type"] == "catch"]
        assert Counter(r["block"] for r in catch) == {"avatar": 1, "pointlight": 1}
        assert all(r["catch_answer"] == "space" for r in catch)
        assert all(r["correct"] == (r["response"] == "space") for r in catch)
        assert all(r.get("catch_answer") is None for r in rows if r["trial_type"] != "catch")
    data = apply(load_sessions(tmp_path))
    is_catch = data["trial_type"] == "catch"
    assert data.loc[is_catch, "excluded"].all()
    pc = data[is_catch].groupby("participant", observed=True)["correct"].mean()
    bad, good = set(pc[pc < 0.75].index), set(pc[pc >= 0.75].index)
    assert bad and good  # the rule has something to do, both ways
    for p in bad:
        assert data.loc[data["participant"] == p, "excluded"].all()
    kept = data[data["participant"].isin(good) & ~is_catch & (data["trial_type"] == "main")]
    assert not kept["excluded"].all()


def _conditions_design(folder: Path, name: str) -> Path:
    text = BLOCKS.read_text().replace("naturalness-conditions.csv", name)
    path = folder / "design.toml"
    path.write_text(text)
    return path


def test_csv_and_xlsx_conditions_files_give_the_same_trials(tmp_path):
    import openpyxl

    rows = [["source", "display", "speed"], ["original", "avatar", 1.0], ["pca", "avatar", 1.5],
            ["original", "pointlight", 1.0], ["pca", "pointlight", 1.5]]  # fmt: skip
    (tmp_path / "c.csv").write_text("\n".join(",".join(map(str, r)) for r in rows) + "\n")
    wb = openpyxl.Workbook()
    for r in rows:
        wb.active.append(r)
    wb.save(tmp_path / "c.xlsx")
    a = edesign.load(_conditions_design(tmp_path, "c.csv"))
    b = edesign.load(_conditions_design(tmp_path, "c.xlsx"))
    assert a.factors == b.factors == {"source": ["original", "pca"],
                                      "display": ["avatar", "pointlight"], "speed": [1, 1.5]}
    assert a.conditions() == b.conditions() and len(a.conditions()) == 4
    for p in ("1", "2", "7"):
        assert a.trials(p, "1") == b.trials(p, "1")


@pytest.mark.parametrize("name,problem", [
    ("../outside.csv", "is outside the design's folder"),
    ("missing.csv", "no such file"),
    ("c.txt", "use a .csv or .xlsx file"),
    ("blank.csv", "row 3, column 'display'"),
])  # fmt: skip
def test_bad_conditions_file_is_one_line(tmp_path, capsys, name, problem):
    sub = tmp_path / "d"
    sub.mkdir()
    (tmp_path / "outside.csv").write_text("source,display\noriginal,avatar\n")
    (sub / "c.txt").write_text("source,display\noriginal,avatar\n")
    (sub / "blank.csv").write_text("source,display\noriginal,avatar\npca,\n")
    path = _conditions_design(sub, name)
    with pytest.raises(edesign.DesignError, match="conditions.file"):
        edesign.load(path)
    assert main(["experiment", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert problem in err and "Traceback" not in err and len(err.splitlines()) == 1


@pytest.fixture(scope="module")
def choice_set(tmp_path_factory):
    folder = tmp_path_factory.mktemp("choice")
    levels = {"source": ["original", "pca", "offline"], "display": ["avatar"]}
    return folder, video_set(folder / "stim", levels, seconds=0.1)


def choice_design(folder: Path, manifest: Path, body: str, name: str = "d.toml") -> Path:
    """A design on the synthetic 3-source set: ``body`` adds the response tables."""
    path = folder / name
    path.write_text(f"""
[experiment]
name = "labdesign"
seed = 4
response = "{{kind}}"

[display]
window = "400x300"
stimulus_height_deg = 3.0

[stimuli]
manifest = "{manifest}"

[factors]
source = ["pca", "offline"]
display = ["avatar"]

[[blocks]]
name = "main"
repeats = 10

[timeline]
fixation_s = 0.05
blank_s = 0.05
response_window_s = 3.0

[observer.rt]
shift_s = 0.2
mu = -1.6
sigma = 0.3
""" + body)
    return path


KINDS = {
    "rating11": ("rating", '[response]\nkeys = ["0","1","2","3","4","5","6","7","8","9","minus"]\n'
                 '[observer.rating]\nfactor = "source"\nmeans = { pca = 3.0, offline = 8.0 }\n'),
    "vas": ("rating", '[response]\nmethod = "vas"\nkeys = ["1","2","3","4","5","6","7"]\n'
            '[observer.rating]\nfactor = "source"\nmeans = { pca = 2.5, offline = 5.5 }\n'),
    "nafc3keys": ("nafc", '[response]\nalternatives = 3\ntarget = { source = "original" }\n'
                  '[observer.choice]\np_correct = 0.7\n'),
    "2afcmouse": ("2afc", '[response]\nmethod = "mouse"\ntarget = { source = "original" }\n'
                  '[observer.choice]\np_correct = 0.8\n'),
    "nafc3mouse": ("nafc", '[response]\nalternatives = 3\nmethod = "mouse"\n'
                   'target = { source = "original" }\n[observer.choice]\np_correct = 0.7\n'),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(KINDS))
def test_each_response_kind_simulated_headless(choice_set, tmp_path, name):
    folder, manifest = choice_set
    kind, body = KINDS[name]
    path = choice_design(tmp_path, manifest, body)
    path.write_text(path.read_text().replace("{kind}", kind))
    d = edesign.load(path)
    rows = Session(d, "01", "1", tmp_path / "out", resolve(d), simulate=5).simulate()
    assert len(rows) == 20
    values = [r["response"] for r in rows]
    if name == "rating11":
        assert set(values) <= set(range(1, 12)) and max(values) >= 8 and min(values) <= 4
    elif name == "vas":
        assert all(1.0 <= v <= 7.0 for v in values) and len(set(values)) > 10
        assert any(v != round(v) for v in values)  # continuous
    else:
        names = ["left", "right"] if kind == "2afc" else ["1", "2", "3"]
        assert set(values) <= set(names) and set(r["target_side"] for r in rows) == set(names)
        assert all(r["correct"] == (r["response"] == r["target_side"]) for r in rows)
        assert 0.4 < np.mean([r["correct"] for r in rows]) < 1.0
    if kind == "nafc":
        for r in rows:
            by_pos = r["stimuli_by_position"].split(";")
            assert by_pos[int(r["target_side"]) - 1] == r["target_stimulus"]
            assert all(s.startswith("source-original") == (i == int(r["target_side"]) - 1)
                       for i, s in enumerate(by_pos))  # fmt: skip
    assert all(r["rt_prompt_s"] == pytest.approx(r["rt_s"] - (r["response_onset_s"] - r["onset_s"]))
               for r in rows)  # fmt: skip


MULTI = """
[experiment]
name = "multistair"
seed = 8
response = "staircase"

[stimuli]
manifest = "{manifest}"

[factors]
source = ["synth"]
morph = [0.2, 0.4, 0.6, 0.8, 1.0]

[response]
target = {{ source = "original" }}

[staircase]
factor = "morph"
steps = [0.2]
n_up = 1
n_down = 2
interleave = "random"

[[staircase.stairs]]
label = "high"
start = 1.0
n_trials = 12

[[staircase.stairs]]
label = "low"
start = 0.2
n_trials = 12
n_down = 3

[observer.choice]
threshold = 0.5
width = 0.1
"""


def test_interleaved_staircases_run_multistairhandler_and_resume_alike(tmp_path_factory,
                                                                       tmp_path):  # fmt: skip
    folder = tmp_path_factory.mktemp("morph-multi")
    levels = {"source": ["original", "synth"], "morph": [0.2, 0.4, 0.6, 0.8, 1.0]}
    manifest = video_set(folder / "stim", levels, seconds=0.1)
    path = tmp_path / "multi.toml"
    path.write_text(MULTI.format(manifest=manifest))
    d = edesign.load(path)
    assert d.n_main_trials() == 24
    whole = Session(d, "01", "1", tmp_path / "a", resolve(d), simulate=2).simulate()
    labels = [r["staircase_label"] for r in whole]
    assert Counter(labels) == {"high": 12, "low": 12}
    assert labels != sorted(labels) and len(set(labels[:2])) == 2  # interleaved
    x = {lab: [r["staircase_intensity"] for r in whole if r["staircase_label"] == lab]
         for lab in ("high", "low")}  # fmt: skip
    assert x["high"][0] == 1.0 and x["low"][0] == 0.2
    # cut after 9 trials, resume: both staircases replayed from the recorded answers
    Session(d, "01", "1", tmp_path / "b", resolve(d), simulate=2).simulate()
    tsv = next((tmp_path / "b").rglob("*_beh.tsv"))
    lines = tsv.read_text().splitlines(keepends=True)
    tsv.write_text("".join(lines[:10]))
    Session(d, "01", "1", tmp_path / "b", resolve(d), simulate=2, resume=True).simulate()
    again = read_tsv(tsv)
    assert [r["staircase_label"] for r in again] == labels
    assert [float(r["staircase_intensity"]) for r in again] == [r["staircase_intensity"]
                                                                for r in whole]  # fmt: skip
    assert [r["correct"] for r in again] == [str(int(r["correct"])) for r in whole]
    # two blocks: each stair runs its n_trials per block, continuing across blocks
    two = edesign.load(path, {"blocks": [{"name": "a"}, {"name": "b"}]})
    rows = Session(two, "01", "1", tmp_path / "c", resolve(two), simulate=2).simulate()
    assert len(rows) == 48 and Counter(r["staircase_label"] for r in rows) == {"high": 24,
                                                                              "low": 24}


def test_every_shipped_design_checks_simulates_and_analyses(tmp_path, capsys):
    """Every experiments/*.toml: `experiment check`, `experiment simulate`, `synergy analyze`."""

    for path in sorted((ROOT / "experiments").glob("*.toml")):
        assert main(["experiment", "check", str(path)]) in (0, 1), path  # 1: stimuli changed
        out = tmp_path / path.stem
        assert main(["experiment", "simulate", str(path), "--out", str(out),
                     "--participants", "4"]) == 0, path  # fmt: skip
        assert main(["analyze", str(out), "--out", str(tmp_path / f"{path.stem}-report")]) == 0
        capsys.readouterr()


def test_design_key_reference_is_generated_from_the_schema():
    from experiments.schema import render

    assert (ROOT / "docs" / "design-keys.md").read_text() == render()


def test_copy_of_shipped_design_with_its_conditions_file(tmp_path):
    """A design and its conditions file copied elsewhere load alike (paths are relative)."""
    for name in ("naturalness-blocks.toml", "naturalness-conditions.csv"):
        shutil.copy(ROOT / "experiments" / name, tmp_path / name)
    a, b = edesign.load(BLOCKS), edesign.load(tmp_path / "naturalness-blocks.toml")
    assert a.trials("3", "1") == b.trials("3", "1")


def test_every_accepted_design_key_is_described():
    from experiments.schema import missing

    assert missing() == []


@pytest.mark.parametrize("overrides,key", [
    ({"counterbalance.blocks": "random"}, "[counterbalance.blocks] 'random': use none"),
    ({"counterbalance.between": "colour"}, "[counterbalance.between] 'colour' is not a design"),
    ({"catch.key": "1"}, "[catch.key] '1' is also a response key"),
    ({"catch.proportion": 0.2}, "[catch] give one of count"),
    ({"catch.count": -1}, "[catch.count] -1: must be"),
    ({"response.keys": [str(i) for i in range(12)]},
     "[response.keys] a rating scale needs 2 to 11"),
    ({"response.method": "mouse"}, "[response.method] 'mouse': a rating design takes keys, slider"),
    ({"response.alternatives": 3}, "[response.alternatives] only an nafc design"),
    ({"blocks": [{"name": "a", "levels": {"display": ["nope"]}}, {"name": "b"}]},
     "[blocks.0.levels.display] ['nope']: not levels"),
    ({"timeline.rt_reference": "key"}, "[timeline.rt_reference] 'key': use stimulus or prompt"),
    ({"observer.rating.cutpoints": [1.5, 2.5]}, "[observer.rating.cutpoints] needs 4 increasing"),
])  # fmt: skip
def test_bad_lab_design_keys_name_file_and_key(overrides, key):
    with pytest.raises(edesign.DesignError) as err:
        edesign.load(BLOCKS, overrides)
    assert str(BLOCKS) in str(err.value) and key in str(err.value)


def test_bad_staircase_and_choice_keys_name_the_key(tmp_path):
    path = tmp_path / "multi.toml"
    path.write_text(MULTI.format(manifest="m.csv"))
    for overrides, key in (({"staircase.method": "questplus"}, "[staircase.method] interleaved"),
                           ({"staircase.interleave": "shuffle"}, "[staircase.interleave]"),
                           ({"staircase.stairs": [{"label": "x"}]}, "[staircase.stairs] needs 2"),
                           ({"staircase.stairs": [{"label": "x"}, {"label": "x"}]},
                            "stair labels must be distinct")):  # fmt: skip
        with pytest.raises(edesign.DesignError, match=re.escape(key)):
            edesign.load(path, overrides)
    nafc = choice_design(tmp_path, Path("m.csv"), KINDS["nafc3keys"][1], "n.toml")
    nafc.write_text(nafc.read_text().replace("{kind}", "nafc"))
    for overrides, key in (({"response.alternatives": 9}, "[response.alternatives] 9"),
                           ({"response.keys": ["1", "2"]}, "needs 3 keys, got 2"),
                           ({"response.layout": "sequential"}, "[response.layout] nafc")):
        with pytest.raises(edesign.DesignError, match=re.escape(key)):
            edesign.load(nafc, overrides)
