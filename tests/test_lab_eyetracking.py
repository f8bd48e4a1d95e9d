"""Eye tracking: ioHub's MouseGaze simulated tracker in real sessions under Xvfb.

The mouse is the gaze: ``xdotool`` holds it on the fixation cross (the window's centre)
or away from it while ``synergy experiment run`` runs in a child process.
"""

from __future__ import annotations

import gzip
import json
import subprocess

import pytest
from experiments_support import SYNERGY, read_tsv
from lab_support import lab_design, session_files
from xvfb_display import xvfb_display  # noqa: F401

from experiments import design as edesign
from experiments.eyetracking import EVENT_COLUMNS, SAMPLE_COLUMNS
from synergy_core.cli import main

EYE = """
[eyetracking]
device = "mousegaze"
calibrate = "{calibrate}"
fixation_radius_deg = 2.0
fixation_ms = 150
fixation_timeout_s = 0.6
max_tries = 3
"""
#: The centre of a window centred on the 1920x1080 Xvfb screen, and a point far from it.
CENTRE, AWAY = (960, 540), (1300, 300)


@pytest.mark.parametrize(
    "table,key",
    [
        ('device = "webcam"', "[eyetracking.device] 'webcam': use one of mousegaze"),
        ('device = "mousegaze"\ncalibrate = "always"', "[eyetracking.calibrate] 'always'"),
        ('device = "mousegaze"\nfixation_radius_deg = 0', "[eyetracking.fixation_radius_deg]"),
        ('device = "mousegaze"\nmax_tries = 0', "[eyetracking.max_tries]"),
        ('device = "mousegaze"\nmax_tries = 2.5', "[eyetracking.max_tries]"),
        ('device = "mousegaze"\nfixation = 3', "[eyetracking.fixation] unknown key"),
    ],
)  # fmt: skip
def test_bad_eyetracking_table_is_refused_with_one_line(tmp_path, capsys, table, key):
    path = lab_design(tmp_path, f"[eyetracking]\n{table}\n")
    with pytest.raises(edesign.DesignError) as err:
        edesign.load(path)
    assert str(path) in str(err.value) and key in str(err.value)
    assert main(["experiment", "check", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0]


def _session(tmp_path, calibrate: str, gaze: tuple[int, int]):
    """Run a 2-trial eye-tracked session with the mouse held at ``gaze``."""
    tables = EYE.format(calibrate=calibrate) + '[triggers]\nbackend = "none"\n'
    design = lab_design(tmp_path, tables)
    out = tmp_path / "data"
    x, y = gaze
    hold = subprocess.Popen(["bash", "-c", f"while true; do xdotool mousemove {x} {y}; "
                             "sleep 0.1; done"])  # fmt: skip
    try:
        run = subprocess.run([*SYNERGY, "experiment", "run", str(design), "--participant", "1",
                              "--out", str(out), "--simulate", "4", "--simulate-input",
                              "xdotool", "--window", "400x300"], capture_output=True,
                             text=True, timeout=400)  # fmt: skip
    finally:
        hold.terminate()
        hold.wait()
    assert run.returncode == 0, run.stderr[-3000:]
    f = session_files(out, "1")
    stem = f["stem"]
    with gzip.open(f["eye"] / f"{stem}_gaze.tsv.gz", "rt") as fh:
        samples = [ln.split("\t") for ln in fh.read().splitlines()]
    events = read_tsv(f["eye"] / f"{stem}_gazeevents.tsv")
    return f, read_tsv(f["beh"]), samples, events, read_tsv(f["frames"])


def test_mousegaze_session_records_gaze_and_passes_the_fixation(tmp_path, xvfb_display):  # noqa: F811
    f, trials, samples, events, frames = _session(tmp_path, "block", CENTRE)
    assert [r["fixation_tries"] for r in trials] == ["1", "1"]
    assert [r["fixation_ok"] for r in trials] == ["1", "1"]
    assert samples[0] == list(SAMPLE_COLUMNS) and list(events[0]) == list(EVENT_COLUMNS)
    rows = samples[1:]
    assert len(rows) > 20  # 50 Hz over the trials
    assert {r[1] for r in rows} == {"1", "2"}
    times = [float(r[0]) for r in rows]
    assert times == sorted(times)
    last = float(frames[-1]["flip_s"])
    assert 0.0 < times[0] and times[-1] < last + 1.0  # on the session clock
    held = [r for r in rows if float(r[0]) > float(trials[0]["onset_s"])]
    assert all(abs(float(r[2])) < 1 and abs(float(r[3])) < 1 for r in held)  # on the cross
    kinds = [e["event"] for e in events]
    assert kinds.count("calibration") == 1 and "CALIBRATION_OK" in events[0]["detail"]
    assert kinds.count("fixation_ok") == 2 and "fixation_failed" not in kinds
    # the fixation check's flips are in the frames file, before each trial's fixation
    for r in trials:
        check = [fr for fr in frames if fr["trial"] == r["trial"]
                 and fr["phase"] == "fixation_check"]  # fmt: skip
        assert check and float(check[-1]["flip_s"]) < float(r["onset_s"])
    side = json.loads(f["json"].read_text())
    meta = side["Display"]["EyeTracking"]
    assert meta["device"] == "mousegaze" and meta["samples"].endswith("_gaze.tsv.gz")
    assert "fixation check" in side["fixation_tries"]["Description"]


def test_fixation_held_away_repeats_the_fixation(tmp_path, xvfb_display):  # noqa: F811
    f, trials, samples, events, frames = _session(tmp_path, "never", AWAY)
    assert [r["fixation_tries"] for r in trials] == ["3", "3"]  # max_tries, each failed
    assert [r["fixation_ok"] for r in trials] == ["0", "0"]
    failed = [e for e in events if e["event"] == "fixation_failed"]
    assert [(e["trial"], e["detail"]) for e in failed] == [
        (t, f"try {i}") for t in ("1", "2") for i in (1, 2, 3)]  # fmt: skip
    for e in failed:  # each try lasted the timeout, gaze far from the cross
        assert float(e["duration_s"]) == pytest.approx(0.6, abs=0.1)
        assert (float(e["gaze_x_px"]) ** 2 + float(e["gaze_y_px"]) ** 2) ** 0.5 > 100
    assert "calibration" not in [e["event"] for e in events]
    assert len(samples) > 20


def test_resumed_gaze_files_keep_only_committed_trials(tmp_path):
    """After a kill: the unfinished trial's samples (and a cut gzip member) are dropped."""
    from experiments.eyetracking import keep_trials

    gaze = tmp_path / "g_gaze.tsv.gz"
    member = lambda rows: gzip.compress("".join(r + "\n" for r in rows).encode())  # noqa: E731
    header = "\t".join(SAMPLE_COLUMNS)
    with open(gaze, "wb") as f:
        f.write(member([header]) + member(["1.0\t1\t0\t0\t5\t0", "1.1\t1\t1\t1\t5\t0"]))
        f.write(member(["2.0\t2\t0\t0\t5\t0"]))
        f.write(member(["3.0\t3\t0\t0\t5\t0"])[:-6])  # killed while writing
    keep_trials(gaze, {"1"})
    with gzip.open(gaze, "rt") as f:
        assert f.read().splitlines() == [header, "1.0\t1\t0\t0\t5\t0", "1.1\t1\t1\t1\t5\t0"]
    events = tmp_path / "g_gazeevents.tsv"
    events.write_text("\t".join(EVENT_COLUMNS) + "\n1.0\t1\tfixation_ok\t0.2\t0\t0\ttry 1\n"
                      "2.0\t2\tfixation_failed\t0.6\t300\t200\ttry 1\n2.5\t2\tfix")  # fmt: skip
    keep_trials(events, {"1", "3"})
    assert [r["trial"] for r in read_tsv(events)] == ["1"]


def test_tracker_without_its_plugin_stops_before_the_window(tmp_path, capsys):
    """EyeLink's ioHub device needs PsychoPy's SR Research plugin (not installed here)."""
    design = lab_design(tmp_path, '[eyetracking]\ndevice = "eyelink"\n')
    out = tmp_path / "data"
    code = main(["experiment", "run", str(design), "--participant", "1", "--out", str(out),
                 "--simulate", "1"])  # fmt: skip
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert "[eyetracking] device 'eyelink' needs" in lines[0]
    assert "psychopy-eyetracker-sr-research" in lines[0] and not out.exists()
