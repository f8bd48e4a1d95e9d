"""Test support: session files written to the contract by a simulated observer.

This is *not* the sessions issue's writer: it is the analysis tests' own,
contract-exact generator (CONTRACTS.md "Session files" and "Simulated observer",
DESIGN.md 7) for bad-input cases (cut rows, mixed designs, one-level factors) that the
real writer never produces on purpose. Recovery runs through ``synergy experiment
simulate``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from scipy import stats

from analysis.io import TRIAL_COLUMNS


def rating_observer(means: dict, sd_participant=0.5, sd_stimulus=0.3, sd_noise=1.0) -> dict:
    """``[observer.rating]`` of DESIGN.md 7 with the thesis's 1..7 cut points."""
    return {"rating": {"factor": "source", "means": means, "sd_participant": sd_participant,
                       "sd_stimulus": sd_stimulus, "sd_noise": sd_noise,
                       "cutpoints": [1.5, 2.5, 3.5, 4.5, 5.5, 6.5]}}


def write_session(
    out: Path, participant: str, rng: np.random.Generator, response: str = "rating",
    observer: dict | None = None, factors: dict | None = None, stimuli_per_level: int = 4,
    reps: int = 1, design: str = "test-design", stimulus_effects: dict | None = None,
) -> Path:
    """Write one session of a simulated observer; return the trial TSV path.

    ``response`` is ``rating`` (latent r* = mu + u + v + e cut into 1..7), ``2afc``
    (P(correct | x) = g + (1 - g - l) F((x - a) / b) over the ``intensity`` factor) or
    ``yesno`` (equal-variance Gaussian SDT, signal = recorded).
    """
    factors = factors or {"source": ["recorded", "offline", "online", "pca"]}
    observer = observer or rating_observer(
        {"recorded": 5.5, "offline": 4.8, "online": 4.5, "pca": 4.0})
    stimulus_effects = stimulus_effects if stimulus_effects is not None else {}
    rows = []
    u = 0.0
    if response == "rating":
        u = float(rng.normal(0, observer["rating"]["sd_participant"]))
    cells = [dict(zip(factors, combo, strict=True)) for combo in _product(factors)]
    trials = [(cell, s) for cell in cells for s in range(stimuli_per_level)] * reps
    order = rng.permutation(len(trials))
    for i, j in enumerate(order, start=1):
        cell, s = trials[j]
        stim = "_".join(str(v) for v in cell.values()) + f"_{s}"
        row = {c: "n/a" for c in TRIAL_COLUMNS}
        sha = hashlib.sha256(stim.encode()).hexdigest()
        row.update(participant=participant, session="1", block="1", trial=i, task="test",
                   stimulus=f"{stim}.mp4", stimulus_sha256=sha,
                   onset_s=f"{i * 6.0:.4f}", offset_s=f"{i * 6.0 + 4:.4f}", n_frames=240,
                   n_dropped=0, frame_interval_ms_mean="16.667", frame_interval_ms_max="17.1")
        row["rt_s"] = f"{0.3 + rng.lognormal(-0.5, 0.4):.4f}"
        if response == "rating":
            p = observer["rating"]
            v = stimulus_effects.setdefault(stim, float(rng.normal(0, p["sd_stimulus"])))
            latent = p["means"][cell[p["factor"]]] + u + v + rng.normal(0, p["sd_noise"])
            row["response"] = int(1 + np.searchsorted(p["cutpoints"], latent))
        elif response == "2afc":
            p = observer["choice"]
            x = float(cell["intensity"])
            f = stats.logistic.cdf((x - p["threshold"]) / p["width"])
            ok = rng.random() < 0.5 + (0.5 - p["lapse"]) * f
            row.update(response="left" if ok else "right", correct=int(ok))
        else:
            p = observer["yesno"]
            signal = cell["source"] == "recorded"
            evidence = rng.normal(p["dprime"] / 2 if signal else -p["dprime"] / 2, 1.0)
            yes = evidence > p["criterion"]
            row.update(response="yes" if yes else "no", correct=int(yes == signal))
        row.update({f: cell[f] for f in factors})
        rows.append(row)
    beh = out / f"sub-{participant}" / "ses-1" / "beh"
    beh.mkdir(parents=True, exist_ok=True)
    stem = f"sub-{participant}_ses-1_task-test"
    columns = [*TRIAL_COLUMNS, *factors]
    lines = ["\t".join(columns)] + ["\t".join(str(r[c]) for c in columns) for r in rows]
    tsv = beh / f"{stem}_beh.tsv"
    tsv.write_text("\n".join(lines) + "\n")
    sidecar = {
        "TaskName": "test",
        "Design": {"name": design, "file": f"{design}.toml",
                   "sha256": hashlib.sha256(design.encode()).hexdigest(),
                   "factors": factors, "response": response,
                   **({"target": {"source": "recorded"}} if response == "yesno" else {})},
        "SoftwareVersions": {"synergy-lab": "test", "python": "3.11"},
        "Display": {"refresh_hz_measured": 60.0, "refresh_hz_expected": 60.0, "simulated": True},
        "SimulatedObserver": {**observer, "participant_offset": u},
    }
    tsv.with_suffix(".json").write_text(json.dumps(sidecar, indent=1))
    frames = ["trial\tframe\tflip_s\tinterval_ms\tdropped\tcontent_time_s"]
    for i in range(1, len(rows) + 1):
        frames += [f"{i}\t{k}\t{i * 6 + k / 60:.5f}\t16.667\t0\t{k / 60:.5f}" for k in range(3)]
    (beh / f"{stem}_frames.tsv").write_text("\n".join(frames) + "\n")
    return tsv


def _product(factors: dict):
    import itertools

    return itertools.product(*factors.values())


def write_study(out: Path, n_participants: int = 6, seed: int = 0, **kwargs) -> Path:
    """Write ``n_participants`` sessions sharing one set of stimulus effects."""
    rng = np.random.default_rng(seed)
    shared: dict = {}
    for p in range(1, n_participants + 1):
        write_session(out, f"p{p:02d}", rng, stimulus_effects=shared, **kwargs)
    return out
