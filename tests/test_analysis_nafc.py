"""n-alternative forced choice analysis (issue 21): m-AFC d' against independent
computations, sessions of an nafc design simulated by ``synergy experiment simulate``
analysed to pc (pooled counts and participant mean) against chance 1/m, splits, the
position bias, the figure and results.json; a design with a conditions file and catch
trials shows its catch exclusion in the report."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import integrate, stats

from analysis import nafc
from analysis.errors import AnalysisError
from analysis.simulation import simulate_sessions
from synergy_core.cli import main
from tests.experiments_support import video_set
from tests.test_analysis_designs import check_contract

DESIGN = """
[experiment]
name = "nafcpick"
title = "Which walker is recorded?"
seed = 11
response = "nafc"

[display]
window = "400x300"
stimulus_height_deg = 3.0

[stimuli]
manifest = "{manifest}"

{factors}

[timeline]
fixation_s = 0.05
blank_s = 0.05
response_window_s = 3.0

[response]
alternatives = {m}
target = {{ source = "original" }}
question = "Which one is the recorded walker?"

[observer.choice]
factor = "source"
p_correct = {{ pca = {p_pca}, offline = {p_offline} }}

[observer.rt]
shift_s = 0.2
mu = -1.6
sigma = 0.3
"""
CROSSED = """[factors]
source = ["pca", "offline"]
display = ["avatar", "pointlight"]

[[blocks]]
name = "main"
repeats = 8"""
CONDITIONS = """[conditions]
file = "conds.csv"

[catch]
proportion = 0.25
key = "space"

[observer.catch]
p_correct = 0.6

[[blocks]]
name = "avatar"
repeats = 4
levels = { display = ["avatar"] }

[[blocks]]
name = "pointlight"
repeats = 4
levels = { display = ["pointlight"] }"""
P_TRUE = {"pca": 0.9, "offline": 0.45}


def synergy(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def stim(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("nafc-stim")
    levels = {"source": ["original", "pca", "offline"], "display": ["avatar", "pointlight"]}
    return video_set(folder / "stim", levels, seconds=0.1)


def _design(folder: Path, manifest: Path, factors: str, m: int = 3) -> Path:
    path = folder / "nafc.toml"
    path.write_text(DESIGN.format(manifest=manifest, factors=factors, m=m,
                                  p_pca=P_TRUE["pca"], p_offline=P_TRUE["offline"]))
    return path


@pytest.fixture(scope="module")
def crossed(stim, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("nafc-crossed")
    design = _design(folder, stim, CROSSED)
    rc, _, err = synergy("experiment", "check", design)
    assert rc == 0, err
    return simulate_sessions(design, folder / "data", 6, 5)


# ---------------------------------------------------------------- m-AFC d'
@pytest.mark.parametrize("m", [2, 3, 4, 8])
@pytest.mark.parametrize("d", [-0.5, 0.0, 0.7, 1.5, 3.0])
def test_mafc_pc_matches_adaptive_quadrature_of_the_max_rule(m, d):
    """pc(d', m) against scipy's adaptive integral of φ(x - d') Φ(x)^(m-1) (the
    density of the target's draw times the chance that every foil lies below it)."""
    ref, _ = integrate.quad(lambda x: stats.norm.pdf(x - d) * stats.norm.cdf(x) ** (m - 1),
                            -np.inf, np.inf, epsabs=1e-12)
    assert nafc.pc_mafc(d, m) == pytest.approx(ref, abs=1e-9)
    if d == 0.0:
        assert nafc.pc_mafc(d, m) == pytest.approx(1.0 / m, abs=1e-12)


def test_mafc_dprime_is_sqrt2_z_for_two_alternatives_and_inverts():
    for pc in (0.55, 0.69, 0.76, 0.84, 0.92, 0.98):
        assert nafc.dprime_mafc(pc, 2) == pytest.approx(np.sqrt(2) * stats.norm.ppf(pc),
                                                        abs=1e-7)
        for m in (3, 4, 6):
            assert nafc.pc_mafc(nafc.dprime_mafc(pc, m), m) == pytest.approx(pc, abs=1e-9)
    # more alternatives need more sensitivity for the same pc; chance is d' = 0
    assert nafc.dprime_mafc(0.7, 2) < nafc.dprime_mafc(0.7, 3) < nafc.dprime_mafc(0.7, 8)
    assert nafc.dprime_mafc(0.25, 4) == pytest.approx(0.0, abs=1e-8)
    assert nafc.dprime_mafc(0.2, 4) < 0
    with pytest.raises(AnalysisError, match="strictly"):
        nafc.dprime_mafc(1.0, 3)


def test_mafc_dprime_recovers_the_sensitivity_of_simulated_max_rule_observers():
    """Monte Carlo of the decision rule itself: m draws, the target's shifted by d'."""
    rng = np.random.default_rng(3)
    for m, d in ((3, 1.0), (4, 1.8), (6, 0.6)):
        x = rng.standard_normal((200_000, m))
        x[:, 0] += d
        pc = float((x.argmax(axis=1) == 0).mean())
        se = np.sqrt(pc * (1 - pc) / len(x))
        assert abs(nafc.pc_mafc(d, m) - pc) < 4 * se
        assert nafc.dprime_mafc(pc, m) == pytest.approx(d, abs=0.03)


# ---------------------------------------------------------------- position bias
def _trials(targets: np.ndarray, chosen: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame({"participant": "p1", "target_side": targets.astype(str),
                         "response": chosen.astype(str),
                         "correct": (targets == chosen).astype(float)})


def test_position_bias_finds_an_observer_who_guesses_the_leftmost():
    rng = np.random.default_rng(8)
    targets = rng.integers(1, 5, 400)
    know = rng.random(400) < 0.4
    biased = np.where(know, targets, 1)           # guesses always position 1
    fair = np.where(know, targets, rng.integers(1, 5, 400))
    b = nafc.position_bias(_trials(targets, biased), 4)
    f = nafc.position_bias(_trials(targets, fair), 4)
    assert b["chosen"].sum() == f["chosen"].sum() == 400
    assert b["expected"].sum() == pytest.approx(400)
    assert b["p"].iloc[0] < 1e-6 and f["p"].iloc[0] > 0.01
    first = b[b["position"] == 1].iloc[0]
    assert first["chosen_prop"] > first["expected_prop"] + 0.3
    assert list(b["df"].unique()) == [3]


def test_alternatives_come_from_the_sidecar_or_the_positions_and_are_checked():
    rows = pd.DataFrame({"stimuli_by_position": ["a;b;c;d", "a;b;c;d"]})
    assert nafc.alternatives({"response_options": {"alternatives": 5}}, rows) == 5
    assert nafc.alternatives({}, rows) == 4
    with pytest.raises(AnalysisError, match="alternatives' is 12"):
        nafc.alternatives({"response_options": {"alternatives": 12}}, rows)
    with pytest.raises(AnalysisError, match="alternatives' is missing"):
        nafc.alternatives({}, pd.DataFrame({"response": ["1"]}))


# ---------------------------------------------------------------- simulated sessions
def test_simulated_nafc_sessions_analyse_against_chance(crossed, tmp_path):
    out = tmp_path / "out"
    rc, stdout, err = synergy("analyze", crossed, "--out", out)
    assert rc == 0, err
    assert "Traceback" not in stdout + err and "nafc (3 alternatives)" in stdout
    res = check_contract(out)
    a = res["analyses"]["nafc"]
    assert a["ran"] and a["figures"] == ["figures/nafc.png", "figures/nafc.svg"]
    assert sorted(a["tables"]) == ["nafc.csv", "nafc_positions.csv"]
    assert a["numbers"]["alternatives"] == 3 and a["numbers"]["above_chance"] is True
    for name in ("pooled counts pc =", "participant mean pc =", "chance 1/3", "By source",
                 "By display", "Position bias", "t(5) =", "cluster-robust errors"):
        assert name in a["paragraph"], name
    assert (out / "figures" / "nafc.png").stat().st_size > 2000
    html = (out / "report.html").read_text()
    assert 'data-file="figures/nafc.png"' in html and "3-alternative forced choice" in html

    # the numbers, recomputed from trials.csv independently of analysis.nafc
    trials = pd.read_csv(out / "trials.csv", dtype={"participant": str})
    kept = trials[~trials["excluded"]]
    table = pd.read_csv(out / "nafc.csv", dtype={"participant": str})
    every = table[table["split"] == "all"].set_index("participant")
    k, n = int(kept["correct"].sum()), len(kept)
    assert every.loc["pooled", "n_trials"] == n and every.loc["pooled", "n_correct"] == k
    assert every.loc["pooled", "binom_p"] == pytest.approx(stats.binomtest(k, n, 1 / 3).pvalue)
    per = kept.groupby("participant")["correct"].mean()
    assert every.loc[per.index, "pc"].to_numpy() == pytest.approx(per.to_numpy())
    t = stats.ttest_1samp(per.to_numpy(), 1 / 3)
    assert every.loc["mean", "t"] == pytest.approx(t.statistic)
    assert every.loc["mean", "p"] == pytest.approx(t.pvalue)
    corr = (k + 0.5) / (n + 1)
    assert nafc.pc_mafc(every.loc["pooled", "dprime"], 3) == pytest.approx(corr, abs=1e-8)

    # ground truth: the simulated observer's p_correct lies in each pooled Wilson interval
    by = table[(table["split"] == "source") & (table["participant"] == "pooled")]
    for r in by.itertuples():
        assert r.pc_ci_low <= P_TRUE[r.condition] <= r.pc_ci_high, r
    pca, off = (by.set_index("condition").loc[lv, "dprime"] for lv in ("pca", "offline"))
    assert pca > off + 0.8
    cmp = a["numbers"]["splits"]["source"]["comparison"]
    assert cmp["test"] == "paired t" and cmp["difference"] > 0

    pos = pd.read_csv(out / "nafc_positions.csv", dtype={"participant": str})
    pooled = pos[pos["participant"] == "pooled"]
    assert pooled["chosen"].sum() == n and pooled["targets"].sum() == n
    assert set(pooled["position"]) == {1, 2, 3}
    chosen = kept["response"].astype(int).value_counts()
    assert pooled.set_index("position")["chosen"].to_dict() == chosen.to_dict()
    models = pd.read_csv(out / "models.csv")
    assert {"nafc-pooled", "nafc-mean", "nafc-logit-cluster"} <= set(models["model"])
    assert a["numbers"]["chance_model"]["pc"] == pytest.approx(k / n, abs=1e-8)


def test_factor_option_splits_nafc_by_that_factor_only(crossed, tmp_path):
    out = tmp_path / "out"
    rc, _, err = synergy("analyze", crossed, "--out", out, "--factor", "display")
    assert rc == 0, err
    table = pd.read_csv(out / "nafc.csv")
    assert set(table["split"]) == {"all", "display"}
    assert set(table[table["split"] == "display"]["condition"]) == {"avatar", "pointlight"}
    res = json.loads((out / "results.json").read_text())
    assert res["factor"] == "display" and "By display" in res["analyses"]["nafc"]["paragraph"]
    assert "By source" not in res["analyses"]["nafc"]["paragraph"]


def test_conditions_file_and_catch_trials_show_the_catch_exclusion(stim, tmp_path):
    (tmp_path / "conds.csv").write_text(
        "source,display\npca,avatar\noffline,avatar\npca,pointlight\noffline,pointlight\n")
    design = _design(tmp_path, stim, CONDITIONS, m=4)
    rc, _, err = synergy("experiment", "check", design)
    assert rc == 0, err
    data = simulate_sessions(design, tmp_path / "data", 6, 9)
    out = tmp_path / "out"
    rc, stdout, err = synergy("analyze", data, "--out", out)
    assert rc == 0, err
    trials = pd.read_csv(out / "trials.csv", dtype={"participant": str})
    catch = trials["trial_type"] == "catch"
    assert catch.sum() > 0 and trials.loc[catch, "excluded"].all()
    rate = trials[catch].groupby("participant")["correct"].mean()
    gone = set(rate[rate < 0.75].index)
    assert gone and len(gone) < 6   # p_correct 0.6 on the catch trials: some fall below
    res = json.loads((out / "results.json").read_text())
    a = res["analyses"]["nafc"]
    assert a["ran"] and a["numbers"]["alternatives"] == 4 and "chance 1/4" in a["paragraph"]
    assert any("catch trial" in w for w in a["warnings"])
    table = pd.read_csv(out / "nafc.csv", dtype={"participant": str})
    every = table[table["split"] == "all"]
    assert not gone & set(every["participant"])
    kept = trials[~trials["excluded"]]
    assert int(every[every["participant"] == "pooled"]["n_trials"].iloc[0]) == len(kept)
    assert (kept["trial_type"] != "catch").all()
    check_contract(out)
    url = (out / "report.html").resolve().as_uri()
    dom = subprocess.run(["/usr/bin/chromium", "--headless", "--no-sandbox", "--disable-gpu",
                          f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", url],
                         check=True, capture_output=True, text=True, timeout=120).stdout
    for text in ("4-alternative forced choice", "pooled counts pc =", "participant mean pc =",
                 "chance 1/4", "catch trial", "correct on catch trials", "Exclusions"):
        assert text in dom, text
    assert 'data-file="figures/nafc.png"' in dom
    assert set(table["split"]) == {"all", "source", "display"}


def test_chance_model_is_the_pooled_log_odds_with_a_participant_sandwich(crossed):
    """Intercept-only logit with its offset at chance: b = logit(k/n) - logit(1/m); its
    cluster-robust variance computed by hand, G/(G-1) sum_g s_g^2 / (n p (1-p))^2."""
    from analysis.io import load_sessions

    rows = nafc.nafc_trials(load_sessions(crossed))
    glm = nafc.chance_model(rows, 3)
    y = rows["correct"].to_numpy(float)
    p = y.mean()
    logit = lambda v: np.log(v / (1 - v))  # noqa: E731
    assert glm["log_odds"] == pytest.approx(logit(p) - logit(1 / 3), abs=1e-8)
    assert glm["pc"] == pytest.approx(p, abs=1e-8)
    scores = (rows["correct"] - p).groupby(rows["participant"], observed=True).sum()
    g = len(scores)
    var = g / (g - 1) * float((scores**2).sum()) / (len(y) * p * (1 - p)) ** 2
    assert glm["se"] == pytest.approx(np.sqrt(var), rel=1e-6)
    assert glm["p"] == pytest.approx(2 * stats.norm.sf(glm["log_odds"] / np.sqrt(var)), rel=1e-5)
    with pytest.raises(AnalysisError, match="2 participants"):
        nafc.chance_model(rows[rows["participant"] == rows["participant"].iloc[0]], 3)


def test_one_participant_without_alternatives_in_the_sidecar(crossed, tmp_path):
    """m read from ``stimuli_by_position`` when the sidecar lacks it; one participant
    gets per-participant numbers and a one-line warning for the chance model."""
    import shutil

    one = tmp_path / "one"
    one.mkdir()
    for f in sorted(crossed.rglob("sub-*_beh.*"))[:2]:
        shutil.copy(f, one / f.name)
    side = next(one.glob("*_beh.json"))
    doc = json.loads(side.read_text())
    del doc["Design"]["response_options"]
    side.write_text(json.dumps(doc))
    out = tmp_path / "out"
    rc, _, err = synergy("analyze", one, "--out", out)
    assert rc == 0, err
    a = json.loads((out / "results.json").read_text())["analyses"]["nafc"]
    assert a["ran"] and a["numbers"]["alternatives"] == 3
    assert "(one participant, " in a["paragraph"] and "the pc of the participant sim" in \
        a["paragraph"]
    assert any(w.startswith("nafc chance model not fitted") for w in a["warnings"])
    table = pd.read_csv(out / "nafc.csv")
    assert not {"pooled", "mean"} & set(table["participant"])
