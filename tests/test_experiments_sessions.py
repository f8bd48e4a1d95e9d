"""Sessions in a PsychoPy window under Xvfb: shipped designs, kill and resume, bad input.

Windows open in child processes (``synergy experiment run``); the ``xvfb_display``
fixture provides the display.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pytest
from bids_support import assert_valid_bids, beh_files
from experiments_support import ROOT, SYNERGY, rating_design, read_tsv, synergy, video_set
from xvfb_display import xvfb_display  # noqa: F401

from experiments.bids import COLUMNS, FRAME_COLUMNS
from experiments.design import load
from experiments.session import Session
from experiments.stimset import resolve
from synergy_core.cli import main

SHIPPED = {"naturalness-rating.toml": ("naturalness", 10), "which-recorded.toml":
           ("whichrecorded", 6)}  # fmt: skip


def _files(out, participant, task, session="1"):
    stem = out / f"sub-{participant}" / f"ses-{session}" / "beh" / f"sub-{participant}_ses-{session}_task-{task}"  # noqa: E501
    return [stem.with_name(stem.name + s) for s in ("_beh.tsv", "_beh.json", "_frames.tsv")]


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_experiment_complete_session(tmp_path, xvfb_display, name):  # noqa: F811
    task, n = SHIPPED[name]
    run = synergy("experiment", "run", ROOT / "experiments" / name, "--participant", "7",
                  "--out", tmp_path, "--simulate", "3", "--window", "800x600",
                  timeout=900)  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    tsv, side, frames_tsv = _files(tmp_path, "7", task)
    assert f"data: {tsv}" in run.stdout
    rows, frames = read_tsv(tsv), read_tsv(frames_tsv)
    assert [int(r["trial"]) for r in rows] == list(range(1, n + 1))
    assert list(rows[0])[:16] == list(COLUMNS) and list(frames[0]) == list(FRAME_COLUMNS)
    assert all(v not in ("", None) for r in rows for v in r.values())  # every column filled
    assert_valid_bids(tmp_path)  # a real session in a window: a valid BIDS dataset
    (found,) = beh_files(tmp_path, subject="7", task=task)
    assert found.get_entities()["session"] == "1"
    meta = json.loads(side.read_text())
    assert meta["TaskName"] == task and meta["Session"]["completed"] is True
    assert meta["Display"]["vsync"] is False  # Xvfb: flips paced to 60 Hz
    assert meta["SimulatedObserver"]["seed"] == 3
    for r in rows:
        stim = [f for f in frames if f["trial"] == r["trial"] and f["phase"] == "stimulus"]
        assert len(stim) == int(r["n_frames"]) > 0
        assert sum(int(f["dropped"]) for f in stim) == int(r["n_dropped"])
        assert float(stim[0]["flip_s"]) == pytest.approx(float(r["onset_s"]), abs=1e-6)
        after = [f for f in frames if f["trial"] == r["trial"] and f["phase"] == "blank"]
        assert float(after[0]["flip_s"]) == pytest.approx(float(r["offset_s"]), abs=1e-6)
        assert float(r["rt_s"]) > float(r["offset_s"]) - float(r["onset_s"])
        if task == "naturalness":
            assert 1 <= int(r["response"]) <= 7 and r["correct"] == "n/a"
        else:
            assert r["response"] in ("left", "right") and r["correct"] == str(
                int(r["response"] == r["target_side"]))  # fmt: skip
            assert r["source"] != "original" and r["target_stimulus"].startswith("original")


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synth")
    manifest = video_set(folder / "stim", {"source": ["original", "pca"], "display": ["avatar"]})
    return folder, rating_design(folder, manifest, repeats=4)


def _run(design, out, *extra):
    return [*SYNERGY, "experiment", "run", str(design), "--participant", "01", "--out",
            str(out), "--simulate", "9", "--window", "400x300", *extra]  # fmt: skip


def test_sigkill_mid_trial_then_resume_gives_every_trial_once_in_order(
        synth, tmp_path, capsys, xvfb_display):  # noqa: F811  # fmt: skip
    folder, design = synth
    # the uninterrupted run with the same seed: same order generator and observer, no window
    d = load(design)
    ref = Session(d, "01", "1", tmp_path / "whole", resolve(d), simulate=9).simulate()
    tsv = _files(tmp_path / "cut", "01", "synth")[0]
    proc = subprocess.Popen(_run(design, tmp_path / "cut"), cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not tsv.exists() or len(read_tsv(tsv)) < 3):
        time.sleep(0.02)
    time.sleep(0.25)  # into the next trial (0.1 s fixation + 0.5 s stimulus + response)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    cut = read_tsv(tsv)
    assert 3 <= len(cut) < 8
    before = {p: p.read_bytes() for p in tsv.parent.iterdir()}
    assert main(_run(design, tmp_path / "cut")[3:]) == 2  # without --resume: refused
    assert "already holds this session" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in tsv.parent.iterdir()} == before
    resumed = subprocess.run(_run(design, tmp_path / "cut", "--resume"), capture_output=True,
                             text=True, cwd=ROOT, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows = read_tsv(tsv)
    keys = ("trial", "stimulus", "source", "response")
    assert [tuple(r[k] for k in keys) for r in rows] == [
        tuple(str(r[k]) for k in keys) for r in ref]  # fmt: skip
    assert rows[: len(cut)] == cut  # recorded trials untouched
    frames = read_tsv(_files(tmp_path / "cut", "01", "synth")[2])
    for r in rows:
        n = sum(f["trial"] == r["trial"] and f["phase"] == "stimulus" for f in frames)
        assert n == int(r["n_frames"])
    meta = json.loads(_files(tmp_path / "cut", "01", "synth")[1].read_text())
    assert len(meta["Session"]["resumed"]) == 1 and meta["Session"]["completed"]


def test_bad_input_stops_before_the_first_trial(synth, tmp_path, capsys, monkeypatch):
    folder, design = synth
    stim = folder / "stim"

    def run(*extra, out=tmp_path):
        code = main(["experiment", "run", str(design), "--out", str(out), "--simulate", "1",
                     *extra])  # fmt: skip
        return code, capsys.readouterr().err

    code, err = run("--participant", "../evil")
    assert code == 2 and "--participant '../evil'" in err
    # no display and no Xvfb to start one
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    code, err = run("--participant", "01")
    assert code == 2 and "no display" in err and "no Xvfb" in err
    monkeypatch.undo()
    assert not (tmp_path / "sub-01").exists()
    # a changed stimulus file, then a missing one
    victim = next(stim.glob("source-pca*.mp4"))
    original = victim.read_bytes()
    try:
        victim.write_bytes(original[:-10] + b"0123456789")
        code, err = run("--participant", "01")
        assert code == 2 and str(victim) in err and "differs from the manifest" in err
        victim.unlink()
        code, err = run("--participant", "01")
        assert code == 2 and str(victim) in err and "missing" in err
    finally:
        victim.write_bytes(original)
    assert not (tmp_path / "sub-01").exists()


def test_without_participant_a_dialog_asks(synth, tmp_path, xvfb_display):  # noqa: F811
    folder, design = synth
    argv = [*SYNERGY, "experiment", "run", str(design), "--out", str(tmp_path), "--simulate",
            "2", "--window", "400x300", "--set", "blocks=[{name = \"main\", repeats = 1}]",
            "--participant-info", "age=29"]  # shown in the dialog, recorded
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    found = subprocess.run(["xdotool", "search", "--sync", "--name", "^synth$"],
                           capture_output=True, text=True, timeout=120)  # fmt: skip
    window = found.stdout.split()[0]
    subprocess.run(["xdotool", "windowfocus", "--sync", window, "type", "--delay", "30", "42"],
                   check=True, timeout=30)  # fmt: skip
    time.sleep(0.3)
    subprocess.run(["xdotool", "key", "--window", window, "Return"], check=True, timeout=30)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    rows = read_tsv(_files(tmp_path, "42", "synth")[0])
    assert len(rows) == 2 and {r["participant"] for r in rows} == {"42"}
    assert read_tsv(tmp_path / "participants.tsv") == [{"participant_id": "sub-42", "age": "29"}]
