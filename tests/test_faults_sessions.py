"""Fault injection, experiment sessions: Ctrl-C and SIGTERM mid-session lose no answered
trial, stop with one line and exit code 130, and ``--resume`` completes the session with
every trial once, in order (SIGKILL: ``tests/test_experiments_sessions.py``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from experiments_support import ROOT, SYNERGY, rating_design, read_tsv, video_set
from timing_support import deadline, slowness, wait_for
from xvfb_display import xvfb_display  # noqa: F401

from experiments.bids import COLUMNS


def _run(design, out, *extra) -> list[str]:
    return [*SYNERGY, "experiment", "run", str(design), "--participant", "01", "--out",
            str(out), "--simulate", "9", "--window", "400x300", *extra]  # fmt: skip


def _interrupt(cmd: list[str], tsv, sig: int, after_rows: int) -> list[dict]:
    """Run ``cmd``, send ``sig`` to its process group once ``tsv`` has ``after_rows`` rows;
    check the clean stop and return the rows kept.

    The stop must come within 5 s on an idle machine, scaled by the slowness measured
    just before the signal (:mod:`timing_support`; the measurement also lets the session
    run on into its next trial)."""
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        wait_for(lambda: tsv.exists() and len(read_tsv(tsv)) >= after_rows, 600,
                 f"{after_rows} answered trials in {tsv.name}",
                 alive=lambda: proc.poll() is None)  # fmt: skip
        factor = slowness()
        assert proc.poll() is None, f"the session ended before the signal: {proc.returncode}"
        os.killpg(proc.pid, sig)  # Ctrl-C reaches the whole process group
        start = time.monotonic()
        err = proc.communicate(timeout=max(30.0, deadline(10.0, factor)))[1]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    stopped_s = time.monotonic() - start
    assert proc.returncode == 130, (proc.returncode, err)
    assert stopped_s < deadline(5.0, factor), (stopped_s, factor, err)
    assert "Traceback" not in err and "synergy: interrupted" in err, err
    rows = read_tsv(tsv)
    assert [int(r["trial"]) for r in rows] == list(range(1, len(rows) + 1))
    assert all(list(r)[:16] == list(COLUMNS) and None not in r.values() for r in rows)
    return rows


@pytest.mark.timing
def test_interrupted_session_keeps_every_answered_trial_and_resumes(
        tmp_path, xvfb_display):  # noqa: F811  # fmt: skip
    manifest = video_set(tmp_path / "stim", {"source": ["original", "pca"],
                                             "display": ["avatar"]})  # fmt: skip
    design = rating_design(tmp_path, manifest, repeats=4)
    out = tmp_path / "data"
    tsv = out / "sub-01" / "ses-1" / "beh" / "sub-01_ses-1_task-synth_beh.tsv"
    first = _interrupt(_run(design, out), tsv, signal.SIGINT, 2)
    assert 2 <= len(first) < 8
    second = _interrupt(_run(design, out, "--resume"), tsv, signal.SIGTERM, len(first) + 1)
    assert len(first) < len(second) < 8 and second[: len(first)] == first
    resumed = subprocess.run(_run(design, out, "--resume"), capture_output=True, text=True,
                             cwd=ROOT, timeout=600)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows = read_tsv(tsv)
    assert [int(r["trial"]) for r in rows] == list(range(1, 9))
    assert rows[: len(second)] == second  # answered trials untouched
