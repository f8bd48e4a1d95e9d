"""Sessions as a BIDS dataset: validator, pybids, participants, PsychoPy CSV, one writer.

Every shipped design is simulated and checked with the official validator (0 errors)
and pybids; real sessions run in PsychoPy windows under Xvfb in child processes: a
second writer on a running session is refused with the holder's pid, a lock left by a
killed process is taken over, and the resumed session holds every trial once, its log
and frame rows kept and its times on one clock.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import time

import pandas as pd
import pytest
from bids_support import assert_valid_bids, beh_files
from experiments_support import ROOT, SYNERGY, rating_design, read_tsv, video_set
from xvfb_display import xvfb_display  # noqa: F401

from analysis.io import load_sessions
from experiments import design as edesign
from experiments.bids import SessionError
from experiments.bids_dataset import add_participants, parse_info
from synergy_core.cli import main

DESIGNS = sorted(p.name for p in (ROOT / "experiments").glob("*.toml"))


@pytest.mark.parametrize("name", DESIGNS)
def test_every_shipped_design_simulated_is_a_valid_bids_dataset(tmp_path, name):
    design = edesign.load(ROOT / "experiments" / name)
    out = tmp_path / "data"
    assert main(["experiment", "simulate", str(ROOT / "experiments" / name), "--out", str(out),
                 "--participants", "2", "--seed", "4"]) == 0  # fmt: skip
    assert_valid_bids(out)
    files = beh_files(out)
    assert sorted(f.get_entities()["subject"] for f in files) == ["sim001", "sim002"]
    for f in files:
        ent = f.get_entities()
        assert (ent["session"], ent["task"], ent["datatype"]) == ("1", design.name, "beh")
        meta = f.get_metadata()
        assert meta["TaskName"] == design.name and meta["Design"]["sha256"] == design.sha256
        assert meta["onset_s"]["Units"] == "s" and "session" not in meta
    desc = json.loads((out / "dataset_description.json").read_text())
    assert desc["BIDSVersion"] and desc["Name"] == design.title
    assert desc["GeneratedBy"][0]["Name"] == "synergy-lab"
    parts = pd.read_csv(out / "participants.tsv", sep="\t")
    assert list(parts["participant_id"]) == ["sub-sim001", "sub-sim002"]
    # the PsychoPy wide CSV: the trial TSV's columns and rows, readable by pandas
    tsv = files[0].path
    trials = pd.read_csv(tsv, sep="\t", dtype=str, keep_default_na=False)
    wide = pd.read_csv(tsv.replace("_beh.tsv", "_psychopy.csv"), dtype=str,
                       keep_default_na=False)  # fmt: skip
    assert list(wide.columns[2:2 + len(trials.columns)]) == list(trials.columns)
    assert {"expName", "psychopyVersion", "date", "frameRate"} <= set(wide.columns)
    assert wide[list(trials.columns)].equals(trials)
    data = load_sessions(out)  # the analysis reader reads the new sidecars
    assert len(data) == 2 * len(trials) and set(data["design"]) == {design.name}


def test_labels_are_matched_whole(tmp_path, capsys):
    design = ROOT / "experiments" / "naturalness-rating.toml"
    for option, value, extra in (("--participant", "02\n", []),
                                 ("--session", "1\n", ["--participant", "02"])):  # fmt: skip
        argv = ["experiment", "run", str(design), "--out", str(tmp_path), *extra, option, value]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"{option} {value!r}" in err and "letters and digits" in err, err
    assert list(tmp_path.iterdir()) == []
    for old, new, key in (('name = "naturalness"', 'name = "naturalness\\n"', "experiment.name"),
                          ('name = "main"', 'name = "main\\n"', "blocks.0.name")):  # fmt: skip
        text = design.read_text()
        assert old in text, old
        path = tmp_path / "bad.toml"
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(edesign.DesignError, match=rf"\[{key}\]"):
            edesign.load(path)


def test_participant_info_is_checked():
    fields = {"age": "", "handedness": ["right", "left", "both"]}
    assert parse_info(["age=31", "handedness=left", "group=A"], fields) == {
        "age": "31", "handedness": "left", "group": "A"}  # fmt: skip
    for item, problem in (("age", "KEY=VALUE"), ("1x=2", "KEY=VALUE"),
                          ("participant_id=x", "KEY=VALUE"), ("handedness=up", "not one of"),
                          ("age=3\t1", "tab or a line break")):  # fmt: skip
        with pytest.raises(SessionError, match=problem):
            parse_info([item], fields)


def test_participants_of_concurrent_sessions_are_all_kept(tmp_path):
    """Three processes register participants at once (as sessions do when they open): the
    dataset lock keeps every row (no lost update)."""
    from experiments.bids_dataset import register

    design = edesign.load(ROOT / "experiments" / "naturalness-rating.toml")

    def worker(first):
        for i in range(first, 30, 3):
            register(tmp_path, design, "test", {f"p{i}": {"group": str(first)}})

    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=worker, args=(k,)) for k in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    parts = pd.read_csv(tmp_path / "participants.tsv", sep="\t", dtype=str)
    assert sorted(parts["participant_id"]) == sorted(f"sub-p{i}" for i in range(30))
    assert dict(zip(parts["participant_id"], parts["group"], strict=True))["sub-p4"] == "1"
    doc = json.loads((tmp_path / "participants.json").read_text())
    assert set(doc) == {"participant_id", "group"}
    assert json.loads((tmp_path / "dataset_description.json").read_text())["BIDSVersion"]
    # a later session of a listed participant fills in a value, keeps the others
    add_participants(tmp_path, {"p4": {"age": "30"}}, {})
    parts = pd.read_csv(tmp_path / "participants.tsv", sep="\t", dtype=str,
                        keep_default_na=False).set_index("participant_id")  # fmt: skip
    assert parts.loc["sub-p4", "age"] == "30" and parts.loc["sub-p4", "group"] == "1"
    assert parts.loc["sub-p5", "age"] == "n/a" and len(parts) == 30


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synth")
    manifest = video_set(folder / "stim", {"source": ["original", "pca"], "display": ["avatar"]})
    return rating_design(folder, manifest, repeats=5)


def _run(design, out, *extra):
    return [*SYNERGY, "experiment", "run", str(design), "--participant", "01", "--out",
            str(out), "--simulate", "9", "--window", "400x300", "--participant-info",
            "age=33", *extra]  # fmt: skip


def _wait_rows(tsv, n, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (not tsv.exists() or len(read_tsv(tsv)) < n):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)


def _check_session(out, n):
    beh = out / "sub-01" / "ses-1" / "beh"
    rows = read_tsv(beh / "sub-01_ses-1_task-synth_beh.tsv")
    assert [int(r["trial"]) for r in rows] == list(range(1, n + 1))  # every trial once
    frames = read_tsv(beh / "sub-01_ses-1_task-synth_frames.tsv")
    for r in rows:
        stim = [f for f in frames if f["trial"] == r["trial"] and f["phase"] == "stimulus"]
        assert len(stim) == int(r["n_frames"]) > 0
        assert float(stim[0]["flip_s"]) == pytest.approx(float(r["onset_s"]), abs=1e-6)
    onsets = [float(r["onset_s"]) for r in rows]
    assert onsets == sorted(onsets) and len(set(onsets)) == n  # one clock
    flips = [float(f["flip_s"]) for f in frames]
    assert flips == sorted(flips)
    wide = pd.read_csv(beh / "sub-01_ses-1_task-synth_psychopy.csv", dtype=str)
    assert list(wide["trial"]) == [r["trial"] for r in rows]
    assert not list(beh.glob(".*"))  # no lock or temporary file left
    assert_valid_bids(out)
    parts = pd.read_csv(out / "participants.tsv", sep="\t", dtype=str)
    assert list(parts["participant_id"]) == ["sub-01"] and list(parts["age"]) == ["33"]
    return rows, frames


def test_second_writer_is_refused_with_the_holders_pid(synth, tmp_path, xvfb_display):  # noqa: F811
    out = tmp_path / "data"
    tsv = out / "sub-01" / "ses-1" / "beh" / "sub-01_ses-1_task-synth_beh.tsv"
    design = synth.with_name("long.toml")
    design.write_text(synth.read_text().replace("repeats = 5", "repeats = 15"))
    first = subprocess.Popen(_run(design, out), cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _wait_rows(tsv, 2, first)
        seconds = [subprocess.Popen(_run(design, out, *extra), cwd=ROOT, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
                   for extra in (("--resume",), ())]  # fmt: skip
        for second in seconds:
            err = second.communicate(timeout=120)[1]
            assert second.returncode == 2, err[-2000:]
            assert f"pid {first.pid}," in err and "Traceback" not in err, err
            assert len(err.strip().splitlines()) == 1, err
        assert first.poll() is None  # the second writers came while the first ran
        _, err = first.communicate(timeout=300)
        assert first.returncode == 0, err[-2000:]
    finally:
        if first.poll() is None:
            first.kill()
    _check_session(out, 30)


def test_stale_lock_of_a_killed_run_is_taken_over(synth, tmp_path, xvfb_display):  # noqa: F811
    out = tmp_path / "data"
    beh = out / "sub-01" / "ses-1" / "beh"
    tsv = beh / "sub-01_ses-1_task-synth_beh.tsv"
    first = subprocess.Popen(_run(synth, out), cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    _wait_rows(tsv, 3, first)
    time.sleep(0.2)  # into the next trial
    os.kill(first.pid, signal.SIGKILL)
    first.wait()
    lock = beh / ".sub-01_ses-1_task-synth.lock"
    assert f"pid {first.pid}," in lock.read_text()  # left behind by the killed process
    cut = read_tsv(tsv)
    log_before = (beh / "sub-01_ses-1_task-synth_log.txt").read_text()
    assert log_before
    resumed = subprocess.run(_run(synth, out, "--resume"), cwd=ROOT, capture_output=True,
                             text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows, _ = _check_session(out, 10)
    assert rows[: len(cut)] == cut
    log = (beh / "sub-01_ses-1_task-synth_log.txt").read_text()
    assert log.startswith(log_before) and len(log) > len(log_before)  # appended, kept
    side = json.loads((beh / "sub-01_ses-1_task-synth_beh.json").read_text())
    assert side["Session"]["completed"] and len(side["Session"]["resumed"]) == 1
    # the resumed run continues the first run's clock: its first onset comes after the
    # cut run's last trial by at least the time the resume took to start
    assert float(rows[len(cut)]["onset_s"]) > float(cut[-1]["offset_s"])


def test_dataset_files_come_from_the_design_and_what_is_there_is_kept(tmp_path, capsys):
    design = str(ROOT / "experiments" / "naturalness-rating.toml")
    out = tmp_path / "data"
    out.mkdir()
    (out / ".bidsignore").write_text("mine/\n")
    assert main(["experiment", "simulate", design, "--out", str(out), "--set",
                 'experiment.authors=["Ada Lovelace", "Alan Turing"]', "--set",
                 'experiment.dataset_name="Walking naturalness"']) == 0  # fmt: skip
    desc = json.loads((out / "dataset_description.json").read_text())
    assert desc["Authors"] == ["Ada Lovelace", "Alan Turing"]
    assert desc["Name"] == "Walking naturalness"
    assert (out / ".bidsignore").read_text().splitlines()[0] == "mine/"  # kept, extended
    assert "*_frames.tsv" in (out / ".bidsignore").read_text()
    assert_valid_bids(out)
    # another session into the same dataset keeps its description
    before = (out / "dataset_description.json").read_bytes()
    assert main(["experiment", "simulate", design, "--out", str(out), "--sessions", "2"]) == 2
    assert "already holds this session" in capsys.readouterr().err  # ses-1 is there
    assert (out / "dataset_description.json").read_bytes() == before
    # a broken description is reported, not replaced
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "dataset_description.json").write_text("{not json")
    assert main(["experiment", "simulate", design, "--out", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "dataset_description.json: not valid JSON" in err and len(err.splitlines()) == 1
    assert (bad / "dataset_description.json").read_text() == "{not json"
    with pytest.raises(edesign.DesignError, match=r"\[experiment.authors\]"):
        edesign.load(design, {"experiment.authors": [1, 2]})
