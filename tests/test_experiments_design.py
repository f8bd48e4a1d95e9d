"""Experiment designs, trial orders, session files and the simulated observer (no display)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from experiments_support import ROOT, read_tsv

from experiments import design as edesign
from experiments.bids import COLUMNS, FRAME_COLUMNS, SessionError, SessionPaths, SessionWriter
from experiments.timing import DisplayError, check_refresh, missed_refreshes
from synergy_core.cli import main

RATING = ROOT / "experiments" / "naturalness-rating.toml"
CHOICE = ROOT / "experiments" / "which-recorded.toml"


def _variant(tmp_path: Path, old: str, new: str, src: Path = RATING) -> Path:
    text = src.read_text()
    assert old in text
    path = tmp_path / src.name
    path.write_text(text.replace(old, new))
    return path


def test_shipped_designs_check(capsys):
    for path, n in ((RATING, 10), (CHOICE, 6)):
        assert main(["experiment", "check", str(path)]) in (0, 1)  # 1: stimuli changed
        out = capsys.readouterr().out
        assert f"trials: {n}" in out and "expected duration:" in out


@pytest.mark.parametrize(
    "old,new,key",
    [
        ("seed = 2026", "seed = 2026\ncolour = 1", "[experiment.colour] unknown key"),
        ('display = ["avatar", "pointlight"]\n\n[instructions]', "display = []\n\n[instructions]",
         "[factors.display] a factor needs a non-empty list"),
        ("[order]", "[ordering]\n[order]", "[ordering] unknown table"),
        ("fixation_s = 0.5", "fixation_s = -1.0",
         "[timeline.fixation_s] -1.0: must be a finite number from 0 to 600"),
        ('means = { original = 5.5, offline = 5.0, online = 4.6, pca = 3.8 }',
         "means = { original = 5.5 }", "[observer.rating.means] no mean for offline"),
    ],
)  # fmt: skip
def test_bad_design_names_file_and_key(tmp_path, capsys, old, new, key):
    path = _variant(tmp_path, old, new)
    with pytest.raises(edesign.DesignError) as err:
        edesign.load(path)
    assert str(path) in str(err.value) and key in str(err.value)
    assert main(["experiment", "check", str(path)]) == 2
    assert key in capsys.readouterr().err


def test_order_is_seeded_per_participant_and_constrained():
    d = edesign.load(RATING, {"blocks": [{"name": "main", "repeats": 6}],
                              "order": {"max_run_length": 2, "run_factor": "source",
                                        "break_every": 10}})  # fmt: skip
    a, b = d.trials("01", "1"), d.trials("01", "1")
    assert [t.condition for t in a] == [t.condition for t in b]
    assert [t.condition for t in d.trials("02", "1")] != [t.condition for t in a]
    assert [t.trial_type for t in a[:2]] == ["practice", "practice"]
    main = [t for t in a if t.trial_type == "main"]
    assert len(main) == 48 and [t.index for t in a] == list(range(1, 51))
    for cond in d.conditions():  # every condition exactly `repeats` times
        assert sum(t.condition == cond for t in main) == 6
    for p in ("01", "02", "03", "04"):
        sources = [t.condition["source"] for t in d.trials(p, "1") if t.trial_type == "main"]
        runs = [len(list(g)) for _, g in __import__("itertools").groupby(sources)]
        assert max(runs) <= 2
    assert [i for i, t in enumerate(main) if t.break_before] == [10, 20, 30, 40]


def test_impossible_run_constraint_is_reported():
    d = edesign.load(RATING, {"factors.source": ["original"],
                              "observer.rating.means": {"original": 5.0},
                              "order": {"max_run_length": 1, "run_factor": "source"}})  # fmt: skip
    with pytest.raises(edesign.DesignError, match=r"\[order.max_run_length\] 1 cannot be met"):
        d.trials("01", "1")


def test_simulate_writes_the_session_files(tmp_path):
    argv = ["experiment", "simulate", str(RATING), "--out", str(tmp_path), "--participants", "3",
            "--seed", "5", "--set", "observer.rating.means.pca=1.0"]  # fmt: skip
    assert main(argv) == 0
    folder = tmp_path / "sub-sim002" / "ses-1" / "beh"
    trials = read_tsv(folder / "sub-sim002_ses-1_task-naturalness_beh.tsv")
    frames = read_tsv(folder / "sub-sim002_ses-1_task-naturalness_frames.tsv")
    assert list(trials[0])[:16] == list(COLUMNS) and list(frames[0]) == list(FRAME_COLUMNS)
    assert [int(r["trial"]) for r in trials] == list(range(1, 11))
    assert all(v != "" for r in trials for v in r.values())
    for r in trials:
        assert 1 <= int(r["response"]) <= 7 and float(r["rt_s"]) > 0
        assert int(r["n_frames"]) == sum(f["trial"] == r["trial"] for f in frames)
    side = json.loads((folder / "sub-sim002_ses-1_task-naturalness_beh.json").read_text())
    assert side["SimulatedObserver"]["rating"]["means"]["pca"] == 1.0
    assert side["Display"]["simulated"] is True and side["Session"]["completed"] is True
    described = set(COLUMNS) - {"participant", "session", "task"}  # BIDS entities: not keys
    assert set(side) >= described | {"TaskName", "Design", "SoftwareVersions"}
    assert not set(side) & {"participant", "session", "task", "subject"}


def test_observer_follows_its_model():
    from experiments.observer import SimulatedObserver

    d = edesign.load(RATING)
    obs = SimulatedObserver(d, 3, "01")
    means = {}
    for level in ("original", "pca"):
        ans = [obs.answer(i, {"source": level, "display": "avatar"}, f"s{i % 4}")
               for i in range(4000)]  # fmt: skip
        means[level] = np.mean([a.value for a in ans])
        rts = np.array([a.rt_s for a in ans])
        # shifted log-normal: median = shift + exp(mu)
        assert abs(np.median(rts) - (0.25 + np.exp(-0.7))) < 0.02
    assert means["original"] - means["pca"] > 1.2
    assert obs.answer(7, {"source": "pca", "display": "avatar"}, "s1") == obs.answer(
        7, {"source": "pca", "display": "avatar"}, "s1")  # fmt: skip
    c = SimulatedObserver(edesign.load(CHOICE), 3, "01")
    wins = [c.answer(i, {"source": "pca", "display": "avatar"}, "x", "left").value == "left"
            for i in range(4000)]  # fmt: skip
    assert abs(np.mean(wins) - 0.8) < 0.03


def test_writer_refuses_an_existing_session_and_resumes_after_a_cut(tmp_path):
    paths = SessionPaths.of(tmp_path, "01", "1", "demo")
    cols = list(COLUMNS)
    w = SessionWriter(paths, cols)
    for i in (1, 2):
        w.write_trial({"trial": i, "participant": "01"}, [(i, 0, 0.1, None, 0, 0.0, "stimulus")])
    w.close()
    before = paths.trials.read_bytes()
    with pytest.raises(SessionError, match="already holds this session"):
        SessionWriter(paths, cols)
    assert paths.trials.read_bytes() == before
    with open(paths.trials, "a") as f:  # a kill in the middle of writing trial 3
        f.write("01\t1\tmain\t3\tde")
    with open(paths.frames, "a") as f:
        f.write("3\t0\t0.2\tn/a\t0\t0.0\tstimulus\n")
    r = SessionWriter(paths, cols, resume=True)
    assert [row["trial"] for row in r.completed] == ["1", "2"]
    r.close()
    assert paths.trials.read_bytes() == before
    assert [f["trial"] for f in read_tsv(paths.frames)] == ["1", "2"]


@pytest.mark.parametrize("label", ["../x", "a/b", "01_2", "a.b", ""])
def test_participant_labels_with_path_characters_are_refused(tmp_path, label):
    with pytest.raises(SessionError, match="letters and digits"):
        SessionPaths.of(tmp_path, label, "1", "demo")
    assert list(tmp_path.iterdir()) == []


def test_refresh_check():
    flips = np.arange(40) / 50.0  # a 50 Hz display
    with pytest.raises(DisplayError, match="50.0 Hz but .* refresh_hz is 60 Hz"):
        check_refresh(flips, 60.0, 0.05)
    ok = check_refresh(np.arange(40) / 59.9, 60.0, 0.05)
    assert ok.vsync and abs(ok.interval_s - 1 / 59.9) < 1e-9
    fast = check_refresh(np.arange(40) / 900.0, 60.0, 0.05)  # Xvfb: no vsync
    assert not fast.vsync and fast.interval_s == 1 / 60.0
    D = 1 / 60
    assert [missed_refreshes(x * D, D) for x in (1.0, 1.4, 1.6, 2.0, 3.0, 4.0)] == [
        0, 0, 1, 1, 2, 3]  # fmt: skip


STAIRCASE = """
[experiment]
name = "stair"
seed = 5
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
method = "{method}"
start = 1.0
steps = [0.2]
n_up = 1
n_down = 3
n_trials = 40

[observer.choice]
threshold = 0.5
width = 0.1
lapse = 0.02
"""


@pytest.fixture(scope="module")
def morph_set(tmp_path_factory):
    from experiments_support import video_set

    folder = tmp_path_factory.mktemp("morph")
    levels = {"source": ["original", "synth"], "morph": [0.2, 0.4, 0.6, 0.8, 1.0]}
    return folder, video_set(folder / "stim", levels, seconds=0.1)


@pytest.mark.parametrize("method", ["updown", "questplus"])
def test_staircase_runs_psychopy_handlers_and_resumes_alike(morph_set, tmp_path, method):
    from experiments.session import Session
    from experiments.stimset import resolve

    folder, manifest = morph_set
    path = tmp_path / "stair.toml"
    path.write_text(STAIRCASE.format(manifest=manifest, method=method))
    d = edesign.load(path)
    whole = Session(d, "01", "1", tmp_path / "a", resolve(d), simulate=2).simulate()
    x = [r["staircase_intensity"] for r in whole]
    assert len(whole) == 40 and set(x) <= {0.2, 0.4, 0.6, 0.8, 1.0}
    assert all(r["target_stimulus"].startswith("source-original") for r in whole)
    assert all(f"morph-{r['morph']}" in r["stimulus"] for r in whole)
    assert 0.3 <= np.mean(x[-15:]) <= 0.8 and x[0] == 1.0  # it came down towards threshold
    # cut after 17 trials, resume: the staircase is replayed from the recorded answers
    Session(d, "01", "1", tmp_path / "b", resolve(d), simulate=2).simulate()
    tsv = next((tmp_path / "b").rglob("*_beh.tsv"))
    lines = tsv.read_text().splitlines(keepends=True)
    tsv.write_text("".join(lines[:18]))
    Session(d, "01", "1", tmp_path / "b", resolve(d), simulate=2, resume=True).simulate()
    again = read_tsv(tsv)
    assert [float(r["staircase_intensity"]) for r in again] == x
    assert [r["correct"] for r in again] == [str(int(r["correct"])) for r in whole]


def test_yesno_correct_is_signal_detection(morph_set, tmp_path):
    from experiments.session import Session
    from experiments.stimset import resolve

    folder, manifest = morph_set
    path = tmp_path / "yesno.toml"
    path.write_text(STAIRCASE.format(manifest=manifest, method="updown")
                    .replace('"staircase"', '"yesno"').split("[staircase]")[0]
                    .replace('["synth"]', '["original", "synth"]')
                    .replace("[0.2, 0.4, 0.6, 0.8, 1.0]", "[1.0]")
                    + "[[blocks]]\nname = \"main\"\nrepeats = 400\n"
                    + "[observer.yesno]\ndprime = 2.0\ncriterion = 0.0\n")  # fmt: skip
    d = edesign.load(path)
    rows = Session(d, "01", "1", tmp_path, resolve(d), simulate=4, durable=False).simulate()
    hits = np.mean([r["response"] == "yes" for r in rows if r["source"] == "original"])
    fas = np.mean([r["response"] == "yes" for r in rows if r["source"] == "synth"])
    assert abs(hits - 0.841) < 0.05 and abs(fas - 0.159) < 0.05  # Phi(+-d/2)
    assert all(r["correct"] == ((r["response"] == "yes") == (r["source"] == "original"))
               for r in rows)  # fmt: skip


def test_sequential_pair_shows_first_then_blank_then_second():
    from experiments.stimulus import PairStimulus

    class Fake:
        def __init__(self):
            self.duration_s, self.drawn = 1.0, []

        def prepare(self, win):
            pass

        def draw(self, frame, t):
            self.drawn.append(round(t, 6))

    a, b = Fake(), Fake()
    pair = PairStimulus(a, b, sequential=True, isi_s=0.5)
    pair.prepare(None)
    assert pair.duration_s == 2.5
    D = 0.25
    for k in range(10):
        pair.draw(k, k * D)
    assert a.drawn == [0.0, 0.25, 0.5, 0.75] and b.drawn == [0.0, 0.25, 0.5, 0.75]
    side = PairStimulus(Fake(), Fake(), sequential=False)
    side.prepare(None)
    side.draw(0, 0.5)
    assert side.duration_s == 1.0 and side.left.drawn == side.right.drawn == [0.5]
