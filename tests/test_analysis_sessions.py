"""Analysis of session files written by the sessions' own writer (`synergy experiment
simulate` on the shipped designs), the output contract of `synergy analyze`, and bad
input: no sessions, a TSV cut mid-row, mixed designs, a one-level factor, duplicates."""

from __future__ import annotations

import contextlib
import io
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from analysis.io import TRIAL_COLUMNS, load_sessions
from analysis.simulation import simulate_sessions
from synergy_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
RATING = ROOT / "experiments" / "naturalness-rating.toml"
CHOICE = ROOT / "experiments" / "which-recorded.toml"
STAIRCASE = ROOT / "analysis" / "designs" / "recovery-staircase.toml"

YESNO = """[experiment]
name = "recordedornot"
seed = 5
response = "yesno"
[stimuli]
batch = "naturalness"
render = { width = 64, height = 48, fps = 30, duration_s = 1.0 }
[factors]
source = ["original", "offline", "online"]
item = [1, 2, 3, 4]
[[blocks]]
name = "main"
repeats = 2
[response]
target = { source = "original" }
[observer.yesno]
dprime = 1.5
criterion = 0.2
"""

ONE_LEVEL = """[experiment]
name = "onelevel"
seed = 5
response = "rating"
[stimuli]
batch = "naturalness"
render = { width = 64, height = 48, fps = 30, duration_s = 1.0 }
[factors]
source = ["original"]
item = [1, 2, 3]
[observer.rating]
factor = "source"
means = { original = 5.0 }
"""


def synergy(*args) -> subprocess.CompletedProcess:
    """Run ``synergy ARGS`` in this process; its exit status and what it printed."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


def one_line_error(done: subprocess.CompletedProcess) -> str:
    """Exit 2, no traceback, one line on stderr; return it."""
    assert done.returncode == 2, done.stderr + done.stdout
    assert "Traceback" not in done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr
    return lines[0]


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("sessions")
    yesno = root / "recordedornot.toml"
    yesno.write_text(YESNO)
    one = root / "onelevel.toml"
    one.write_text(ONE_LEVEL)
    return {
        "rating": simulate_sessions(RATING, root / "rating", 5, 1),
        "choice": simulate_sessions(CHOICE, root / "choice", 8, 2),
        "yesno": simulate_sessions(yesno, root / "yesno", 8, 3),
        "staircase": simulate_sessions(STAIRCASE, root / "staircase", 4, 4),
        "onelevel": simulate_sessions(one, root / "onelevel", 3, 5),
    }


def test_load_sessions_tidy_table(sessions):
    data, infos = load_sessions(sessions["rating"], with_info=True)
    assert list(data.columns[: len(TRIAL_COLUMNS)]) == TRIAL_COLUMNS
    assert {"design", "source_file", "source", "display"} <= set(data.columns)
    assert len(infos) == 5 and data["participant"].nunique() == 5
    assert (data["design"] == "naturalness").all()
    assert list(data["source"].cat.categories) == ["original", "offline", "online", "pca"]
    per = data.groupby("participant", observed=True).size()
    assert (per == infos[0].n_trials).all()
    assert not data.duplicated(["participant", "session", "trial"]).any()
    assert infos[0].observer["rating"]["means"]["original"] == 5.5


def test_analyze_ratings_contract(sessions, tmp_path):
    out = tmp_path / "out"
    done = synergy("analyze", sessions["rating"], "--out", out)
    assert done.returncode == 0, done.stderr
    assert "report:" in done.stdout and "LMM condition effect" in done.stdout
    trials = pd.read_csv(out / "trials.csv", keep_default_na=False)
    assert {"excluded", "exclusion_reason", "design", "source_file"} <= set(trials.columns)
    practice = trials["block"] == "practice"
    assert practice.any() and (trials.loc[practice, "exclusion_reason"] == "practice").all()
    assert (trials.loc[~practice, "excluded"].astype(str) == "False").all()
    summary = pd.read_csv(out / "ratings_summary.csv")
    assert list(summary.columns) == ["condition", "n", "mean", "ci_low", "ci_high"]
    assert list(summary["condition"]) == ["original", "offline", "online", "pca"]
    assert (summary["ci_low"] <= summary["mean"]).all() and (
        summary["mean"] <= summary["ci_high"]).all()
    models = pd.read_csv(out / "models.csv")
    assert list(models.columns) == ["model", "term", "estimate", "se", "ci_low", "ci_high", "p"]
    assert set(models["model"]) == {"lmm", "ordinal", "lmm-factorial", "clmm"}
    lmm = models[models["model"] == "lmm"].set_index("term")
    assert {"condition[offline]", "condition[pca]", "var(participant)",
            "var(stimulus)"} <= set(lmm.index)  # fmt: skip
    var = lmm.loc[["var(participant)", "var(stimulus)", "var(residual)"]]
    assert ((var["ci_low"] <= var["estimate"]) & (var["estimate"] < var["ci_high"])).all()
    # the lowest latent mean (pca 3.8 vs original 5.5) comes out lowest in both models
    ordinal = models[models["model"] == "ordinal"].set_index("term")
    assert lmm.loc["condition[pca]", "estimate"] < 0 and ordinal.loc["condition[pca]",
                                                                     "estimate"] < 0
    contrasts = pd.read_csv(out / "contrasts.csv")
    assert len(contrasts) == 6 and (contrasts["p_holm"] >= contrasts["p_unc"]).all()
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and 'src="http' not in html
    assert "statsmodels" in html and "Exclusions" in html
    for stem in ("ratings",):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 5000
        assert (out / "figures" / f"{stem}.svg").read_text().lstrip().startswith("<?xml")


def test_analyze_forced_choice_yesno_staircase(sessions, tmp_path):
    done = synergy("analyze", sessions["choice"], "--out", tmp_path / "c")
    assert done.returncode == 0, done.stderr
    det = pd.read_csv(tmp_path / "c" / "detection.csv")
    assert list(det.columns[:6]) == ["participant", "condition", "dprime", "criterion", "pc",
                                     "ci_low"]  # fmt: skip
    assert {"dprime", "criterion", "pc", "ci_low", "ci_high"} <= set(det.columns)
    pooled = det[(det["participant"] == "pooled")].set_index("condition")
    assert {"all", "offline", "online", "pca"} <= set(pooled.index)
    assert "Which one is the recorded person?" in done.stdout  # the design's own question
    bt = pd.read_csv(tmp_path / "c" / "bradley_terry.csv")
    assert len(bt) == 4 and (bt["ci_low"] <= bt["scale"]).all()

    done = synergy("analyze", sessions["yesno"], "--out", tmp_path / "y")
    assert done.returncode == 0, done.stderr
    det = pd.read_csv(tmp_path / "y" / "detection.csv")
    row = det[(det["participant"] == "pooled") & (det["condition"] == "all")].iloc[0]
    assert row["task"] == "yesno"
    assert row["ci_low"] <= 1.5 <= row["ci_high"]  # the observer's d'
    assert row["ci_low"] > 0  # and it is told apart from chance

    done = synergy("analyze", sessions["staircase"], "--out", tmp_path / "s")
    assert done.returncode == 0, done.stderr
    psy = pd.read_csv(tmp_path / "s" / "psychometric.csv")
    assert list(psy.columns[:6]) == ["participant", "condition", "threshold", "slope", "ci_low",
                                     "ci_high"]  # fmt: skip
    pooled = psy[psy["participant"] == "pooled"].iloc[0]
    assert pooled["ci_low"] <= 0.5 <= pooled["ci_high"]  # the observer's threshold a
    assert len(psy) == 5 and (psy["slope"] > 0).all()
    assert (tmp_path / "s" / "figures" / "psychometric.png").is_file()


def test_no_sessions(tmp_path):
    (tmp_path / "empty").mkdir()
    line = one_line_error(synergy("analyze", tmp_path / "empty", "--out", tmp_path / "o"))
    assert "no sessions found" in line and "empty" in line
    assert not (tmp_path / "o" / "report.html").exists()


def test_cut_mid_row(sessions, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(sessions["rating"], data)
    tsv = sorted(data.rglob("*_beh.tsv"))[0]
    lines = tsv.read_text().split("\n")
    n_complete = len(lines) - 3  # header, trials..., "" ; the last trial gets cut
    tsv.write_text("\n".join(lines[:-2]) + "\n" + lines[-2][: len(lines[-2]) // 2])
    done = synergy("analyze", data, "--out", tmp_path / "o")
    assert done.returncode == 0, done.stderr
    assert f"cut off mid-row after {n_complete} complete trials" in done.stdout
    assert tsv.name in done.stdout
    trials = pd.read_csv(tmp_path / "o" / "trials.csv")
    assert (trials["source_file"] == str(tsv)).sum() == n_complete
    assert "cut off mid-row" in (tmp_path / "o" / "report.html").read_text()


def test_mixed_designs(sessions, tmp_path):
    data = tmp_path / "mixed"
    shutil.copytree(sessions["rating"], data / "a")
    shutil.copytree(sessions["yesno"], data / "b")
    line = one_line_error(synergy("analyze", data, "--out", tmp_path / "o"))
    assert "mixed designs" in line and "_beh.tsv" in line


def test_one_level_factor(sessions, tmp_path):
    line = one_line_error(synergy("analyze", sessions["onelevel"], "--out", tmp_path / "o"))
    assert "'source' has one level (original)" in line


def test_duplicate_trials_and_missing_sidecar(sessions, tmp_path):
    data = tmp_path / "dup"
    shutil.copytree(sessions["rating"], data / "a")
    shutil.copytree(sessions["rating"] / "sub-sim001", data / "b" / "sub-sim001")
    line = one_line_error(synergy("analyze", data, "--out", tmp_path / "o"))
    assert "duplicate trial" in line and "sim001" in line
    shutil.rmtree(data / "b")
    sidecar = sorted(data.rglob("*_beh.json"))[0]
    sidecar.unlink()
    line = one_line_error(synergy("analyze", data, "--out", tmp_path / "o"))
    assert "sidecar" in line and sidecar.name in line


def test_bad_options(sessions, tmp_path):
    line = one_line_error(synergy("analyze", sessions["rating"], "--out", tmp_path / "o",
                                  "--factor", "colour"))  # fmt: skip
    assert "--factor 'colour'" in line
    line = one_line_error(synergy("analyze", sessions["rating"], "--out", tmp_path / "o",
                                  "--rt-min", "5", "--rt-max", "1"))  # fmt: skip
    assert "RT window" in line


def test_pipeline_stage_analyses_the_experiment_session(sessions, tmp_path):
    from types import SimpleNamespace

    from analysis.pipeline import stage

    tsv = sorted(sessions["rating"].rglob("*_beh.tsv"))[0]
    lines: list[str] = []
    ctx = SimpleNamespace(out=tmp_path, results={"experiment": {"trials": tsv,
                          "folder": sessions["rating"]}}, report=lines.append)  # fmt: skip
    stage(ctx)
    report = tmp_path / "analysis" / "report.html"
    assert report.is_file() and ctx.results["analysis"]["report"] == report
    assert any(str(report.resolve()) in ln for ln in lines)
    assert any("1 session(s)" in ln for ln in lines)
    summary = pd.read_csv(tmp_path / "analysis" / "ratings_summary.csv")
    assert len(summary) == 4 and summary["ci_low"].notna().all()


def test_everything_excluded(sessions, tmp_path):
    line = one_line_error(synergy("analyze", sessions["rating"], "--out", tmp_path / "o",
                                  "--rt-min", "0.01", "--rt-max", "0.02"))  # fmt: skip
    assert "every trial was excluded" in line or "too few to model" in line


def test_main_job_mode_reports_what_it_cannot_analyse(sessions, tmp_path):
    from analysis.exclusions import ExclusionRules
    from analysis.study import analyse

    res = analyse(sessions["rating"], tmp_path, rules=ExclusionRules(rt_min_s=0.01,
                  rt_max_s=0.02), strict=False)  # fmt: skip
    assert res.headlines == [res.headlines[0]] and "every trial was excluded" in res.headlines[0]
    assert "every trial was excluded" in (tmp_path / "report.html").read_text()
    trials = pd.read_csv(tmp_path / "trials.csv")
    assert trials["excluded"].all()


def test_package_level_reader(sessions):
    import analysis

    assert analysis.load_sessions is load_sessions
    assert len(analysis.load_sessions(sessions["choice"])) > 0
