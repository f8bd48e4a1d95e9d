"""Response path and frame timing under Xvfb (flips paced to 60 Hz: Xvfb has no vsync).

Keys and clicks of the simulated observer are injected with xdotool at its reaction
times after the onset flip and read back through PsychoPy's Keyboard ('ptb') and Slider;
the frame loop is probed with a deliberate 50 ms stall (child process).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from experiments_support import ROOT, rating_design, read_tsv, synergy, video_set
from xvfb_display import xvfb_display  # noqa: F401

from experiments.design import load
from experiments.observer import SimulatedObserver


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synth-timing")
    manifest = video_set(folder / "stim", {"source": ["original", "pca"], "display": ["avatar"]})
    return folder, manifest


def _expected(design: Path, rows: list[dict], seed: int):
    obs = SimulatedObserver(load(design), seed, "01")
    return [obs.answer(int(r["trial"]), {"source": r["source"], "display": r["display"]},
                       r["stimulus"]) for r in rows]  # fmt: skip


def test_injected_keys_give_their_reaction_times(synth, tmp_path, xvfb_display):  # noqa: F811
    folder, manifest = synth
    design = rating_design(folder, manifest, repeats=6, during=True)
    run = synergy("experiment", "run", design, "--participant", "01", "--out", tmp_path,
                  "--simulate", "4", "--simulate-input", "xdotool",
                  "--window", "400x300")  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    rows = read_tsv(next(tmp_path.rglob("*_beh.tsv")))
    assert len(rows) == 12 and {r["answered_by"] for r in rows} == {"simulated-xdotool"}
    expected = _expected(design, rows, 4)
    assert [int(r["response"]) for r in rows] == [a.value for a in expected]
    errors_ms = np.array([float(r["rt_s"]) - a.rt_s for r, a in zip(rows, expected, strict=True)])
    errors_ms *= 1e3
    print("rt error ms: median", np.median(errors_ms), "max", errors_ms.max())
    assert abs(np.median(errors_ms)) < 20.0
    assert np.ptp([a.rt_s for a in expected]) > 0.1  # the delays really differ


def test_mouse_rating_lands_on_the_intended_tick(synth, tmp_path, xvfb_display):  # noqa: F811
    folder, manifest = synth
    design = rating_design(folder, manifest, repeats=2, method="slider")
    run = synergy("experiment", "run", design, "--participant", "01", "--out", tmp_path,
                  "--simulate", "6", "--simulate-input", "xdotool",
                  "--window", "400x300")  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    rows = read_tsv(next(tmp_path.rglob("*_beh.tsv")))
    expected = _expected(design, rows, 6)
    assert len(rows) == 4 and len({a.value for a in expected}) > 1
    assert [int(r["response"]) for r in rows] == [a.value for a in expected]


@pytest.fixture(scope="module")
def probe(synth, tmp_path_factory, xvfb_display):  # noqa: F811
    folder, manifest = synth
    design = rating_design(folder, manifest, repeats=1)
    out = tmp_path_factory.mktemp("probe") / "probe.json"
    script = Path(__file__).parent / "experiments_frame_probe.py"
    done = subprocess.run([sys.executable, str(script), str(design), str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())


def test_clean_trial_drops_no_frame_at_60hz_pacing(probe):
    assert probe["vsync"] is False and probe["refresh_s"] == pytest.approx(1 / 60)
    clean = probe["clean"]
    assert clean["stats"]["n_frames"] == 30
    assert clean["stats"]["n_dropped"] == 0, clean["stats"]


def test_stall_is_detected_and_the_video_resumes_at_the_frame_for_its_time(probe):
    D = probe["refresh_s"]
    stall = probe["stall"]
    assert stall["stats"]["n_dropped"] >= 2
    frames = stall["frames"]  # trial, frame, flip_s, interval_ms, dropped, content_time_s, phase
    onset = frames[0][2]
    late = next(i for i, f in enumerate(frames) if f[3] is not None and f[3] > 50.0)
    assert late == 10 and frames[late][4] >= 2  # the stalled flip missed >= 2 refreshes
    after = frames[late + 1]
    k_before, k_after = round(frames[late][5] / D), round(after[5] / D)
    assert k_after - k_before >= 3  # content skipped the missed refreshes
    for f in frames[late + 1:]:  # time-locked again: content time = refreshes since onset * D
        assert abs(f[5] - (f[2] - onset)) < 0.5 * D
    shown = dict(map(tuple, stall["shown"]))
    fps = stall["fps"]
    for i, f in enumerate(frames):
        assert shown[i] == min(int(f[5] * fps + 1e-6), 29)


def test_photodiode_patch_is_white_on_stimulus_frames_only(probe):
    phases, corners = probe["diode"]["phases"], probe["diode"]["corners"]
    assert len(corners) == len(phases) and phases.count("stimulus") > 10
    for phase, rgb in zip(phases, corners, strict=True):
        assert rgb == ([255, 255, 255] if phase == "stimulus" else [0, 0, 0]), phase
