"""Rating scales of 2..11 points (``[response] keys``) are analysed on their own range:
a 9-point session's answers above 7 are ratings, not errors, and the ordinal models have
one threshold fewer than the points used."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd

from analysis.io import load_sessions

DESIGN = Path(__file__).resolve().parents[1] / "experiments" / "naturalness-rating.toml"
NINE = [
    "--set", 'response.keys=["1","2","3","4","5","6","7","8","9"]',
    "--set", "observer.rating.cutpoints=[1.5,2.5,3.5,4.5,5.5,6.5,7.5,8.5]",
    "--set", "observer.rating.means={original=7.5,offline=6.5,online=5.5,pca=4}",
]


def synergy(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", "import sys; from synergy_core.cli import main; "
           "sys.exit(main())", *args]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def test_nine_point_scale_is_analysed_on_its_range(tmp_path):
    sim = synergy("experiment", "simulate", str(DESIGN), "--out", str(tmp_path / "s"),
                  "--participants", "4", *NINE)  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    data = load_sessions(tmp_path / "s")
    assert set(data["scale_points"]) == {9}
    ratings = pd.to_numeric(data["response"], errors="coerce")
    assert ratings.max() > 7  # the simulated observer uses the top of the scale
    done = synergy("analyze", str(tmp_path / "s"), "--out", str(tmp_path / "a"))
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    models = pd.read_csv(tmp_path / "a" / "models.csv")
    used = ratings[data["trial_type"] == "main"].nunique()
    for model in ("ordinal", "clmm"):
        th = models[(models["model"] == model) & models["term"].str.startswith("threshold")]
        assert len(th) == used - 1, (model, th)
    assert "Ratings (1-9)" in (tmp_path / "a" / "report.html").read_text()


def test_a_rating_above_the_scale_is_one_line(tmp_path):
    sim = synergy("experiment", "simulate", str(DESIGN), "--out", str(tmp_path / "s"),
                  "--participants", "2")  # a 7-point design
    assert sim.returncode == 0, sim.stderr
    tsv = next((tmp_path / "s").rglob("*_beh.tsv"))
    table = pd.read_csv(tsv, sep="\t", dtype=str, keep_default_na=False)
    table.loc[table["trial_type"] == "main", "response"] = "9"
    table.to_csv(tsv, sep="\t", index=False)
    done = synergy("analyze", str(tmp_path / "s"), "--out", str(tmp_path / "a"))
    assert "Traceback" not in done.stderr
    assert "has rating '9'; expected 1..7" in done.stderr + (
        (tmp_path / "a" / "report.html").read_text() if (tmp_path / "a").exists() else "")
