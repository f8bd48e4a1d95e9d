"""Short complete sessions of the shipped live designs with the simulated observer (issue 12).

Each session runs ``synergy experiment run`` in a child process under the shared Xvfb
(windows live in child processes only, see tests/xvfb_display.py), shortened with
``--set`` and fewer block repeats. The walker design uses a small model of the real
DeepMimic gait cycles, the crowd designs thesis example 1 on recorded gait cycles.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from xvfb_display import xvfb_display  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
RUN = "import sys; from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """A small anechoic model of the DeepMimic walking, turning and running cycles."""
    from synergy_core.body import gait
    from synergy_core.demixing import AnechoicDemixing
    from synergy_core.demixing.datamatrix import StyleMatrix
    from synergy_core.demixing.evaluation import fit_matrix
    from synergy_core.demixing.model import SynergyModel
    from synergy_core.demixing.model_store import QUICK_CLIPS
    from synergy_core.io.datasets import load_dataset

    clips = load_dataset("deepmimic")
    cycles = gait.cycle_set({c: clips[c] for c in QUICK_CLIPS})
    matrix = StyleMatrix.from_cycle_set(cycles)
    est = fit_matrix(AnechoicDemixing(n_sources=3, n_restarts=1, max_iter=50, random_state=0),
                     matrix)  # fmt: skip
    model = SynergyModel.from_estimator(est, matrix, cycles.skeleton, "anechoic",
                                        {"dataset": "deepmimic", "clips": list(QUICK_CLIPS)})
    path = tmp_path_factory.mktemp("model") / "anechoic"
    model.save(path)
    return path.with_suffix(".json")


def _session(design: str, out: Path, *sets: str, keys: bool = False):
    """Run a shortened shipped design; its trial rows, frame rows and sidecar.

    ``keys``: xdotool types the space bar every 0.3 s while the session runs.
    """
    text = (ROOT / "experiments" / design).read_text()
    short = out / design
    for many in ("repeats = 4", "repeats = 3"):
        text = text.replace(many, "repeats = 1")
    short.write_text(text)
    args = ["experiment", "run", str(short), "--participant", "01", "--out", str(out),
            "--window", "640x480",
            "--simulate", "3", "--set", "stimuli.live.duration_s=0.8",
            "--set", "timeline.response_window_s=1.5"]  # fmt: skip
    for s in sets:
        args += ["--set", s]
    typist = None
    if keys:
        typist = subprocess.Popen(["xdotool"] + ["sleep", "0.3", "key", "space"] * 200,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        done = subprocess.run([sys.executable, "-c", RUN, *args], capture_output=True,
                              text=True, timeout=300)  # fmt: skip
    finally:
        if typist is not None:
            typist.kill()
            typist.wait()
    assert done.returncode == 0, done.stdout + done.stderr
    beh = next((out / "sub-01" / "ses-1" / "beh").glob("*_beh.tsv"))
    frames = beh.with_name(beh.name.replace("_beh.tsv", "_frames.tsv"))
    read = lambda p: list(csv.DictReader(p.open(), delimiter="\t"))  # noqa: E731
    return read(beh), read(frames), json.loads(beh.with_suffix(".json").read_text())


def _check_time_locked(rows: list[dict], frames: list[dict], sidecar: dict) -> None:
    D = sidecar["Display"]["refresh_interval_s"]
    for row in rows:
        stim = [f for f in frames if f["trial"] == row["trial"] and f["phase"] == "stimulus"]
        assert len(stim) == int(row["n_frames"]) > 0
        k = np.array([float(f["content_time_s"]) for f in stim]) / D
        np.testing.assert_allclose(k, np.round(k), atol=1e-4)  # content time k D (6 decimals)
        assert k[0] == 0 and np.all(np.diff(np.round(k)) >= 1)
        for col in ("synthesis_ms_median", "drawing_ms_median", "live_step_ms"):
            assert float(row[col]) >= 0


def test_which_recorded_live_staircase(xvfb_display, model_file, tmp_path):  # noqa: F811
    model = f'stimuli.live.model="{model_file}"'
    rows, frames, sidecar = _session("which-recorded-live.toml", tmp_path,
                                     "staircase.n_trials=4", model)  # fmt: skip
    assert [int(r["trial"]) for r in rows] == [1, 2, 3, 4]
    _check_time_locked(rows, frames, sidecar)
    for r in rows:  # the recorded walker (eta 0) on target_side, the staircase's eta beside
        eta = [float(e) for e in r["live_eta"].split(";")]
        side = 0 if r["target_side"] == "left" else 1
        assert eta[side] == 0.0
        assert eta[1 - side] == pytest.approx(float(r["staircase_intensity"]))
        assert r["correct"] == str(int(r["response"] == r["target_side"]))
    assert float(rows[0]["staircase_intensity"]) == 1.0  # the staircase's start


def test_crowd_synchrony_below_and_above_the_bound(xvfb_display, tmp_path):  # noqa: F811
    """With the space bar typed during the session: the perturbation is logged with its
    key time, the refresh that first shows it and the latency."""
    rows, frames, sidecar = _session("crowd-synchrony.toml", tmp_path, keys=True)
    assert len(rows) == 4 and {r["response"] for r in rows} <= {"yes", "no"}
    _check_time_locked(rows, frames, sidecar)
    for r in rows:  # three walkers all-to-all: k > 1/3 (DESIGN.md 6)
        assert float(r["contraction_bound_k"]) == pytest.approx(1 / 3)
    for r in rows:
        assert r["coupling_vs_bound"] == r["coupling"]
        k_over_bound = 3.0 if r["coupling"] == "above" else 0.3
        assert float(r["coupling_k"]) == pytest.approx(k_over_bound / 3)
    pressed = [r for r in rows if r["key"] == "space"]
    assert pressed  # keys typed during a stimulus reached the stimulus
    from experiments.live.stimulus import MAX_LEAD

    D_ms = 1e3 * sidecar["Display"]["refresh_interval_s"]
    for r in pressed:
        assert r["effect_frame"] == r["key_frame"]  # shown from the next refresh on
        stim = [f for f in frames if f["trial"] == r["trial"] and f["phase"] == "stimulus"]
        shown = stim[int(r["effect_frame"])]
        # the key arrived after the previous poll (at most MAX_LEAD D before the previous
        # flip), so the latency is at most that flip's interval plus the lead, plus the
        # X input delay (tens of ms on a loaded 2-core CI machine); the interval is D
        # unless the loaded machine dropped that refresh
        interval_ms = float(shown["interval_ms"]) if shown["interval_ms"] else D_ms
        assert 0 < float(r["input_latency_ms"]) < interval_ms + MAX_LEAD * D_ms + 40.0
        if shown["dropped"] == "0":
            assert float(r["input_latency_ms"]) < (1 + MAX_LEAD) * D_ms + 40.0


def test_crowd_naturalness_ratings(xvfb_display, tmp_path):  # noqa: F811
    rows, frames, sidecar = _session("crowd-naturalness.toml", tmp_path)
    assert len(rows) == 4 and all(1 <= int(r["response"]) <= 7 for r in rows)
    _check_time_locked(rows, frames, sidecar)
    avatar = [r for r in rows if r["display"] == "avatar"]
    assert avatar and all(float(r["upload_ms_median"]) > 0 for r in avatar)  # offscreen path


def test_timing_self_test_prints_the_contract_keys(xvfb_display, model_file):  # noqa: F811
    args = ["experiment", "timing", "--json", "--seconds", "0.3", "--window", "640x480",
            "--model", str(model_file)]  # fmt: skip
    done = subprocess.run([sys.executable, "-c", RUN, *args], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(out) == {
        "frame_interval_ms_median", "frame_interval_ms_p99", "dropped_frames",
        "live_frame_ms_16_pointlight", "live_frame_ms_64_pointlight",
        "live_frame_ms_16_avatar", "live_frame_ms_64_avatar", "input_latency_ms",
    }  # fmt: skip
    assert all(np.isfinite(v) and v >= 0 for v in out.values())
    assert out["live_frame_ms_64_avatar"] > out["live_frame_ms_64_pointlight"]
    from experiments.live.stimulus import MAX_LEAD

    # one refresh (as long as the test's slow refreshes when the loaded machine drops some)
    # plus the poll's lead plus the X input delay
    D_ms = 1000 / 60
    interval_ms = max(D_ms, out["frame_interval_ms_p99"])
    assert 0 < out["input_latency_ms"] < interval_ms + MAX_LEAD * D_ms + 40.0
