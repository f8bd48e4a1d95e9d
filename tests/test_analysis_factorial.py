"""The factorial rating model and the ordinal mixed model (issue 21), on the shipped
rating designs simulated by the sessions' own command, with cross-checks against
statsmodels refitted directly (MixedLM, OrderedModel) and the crash cases of the issue.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf
from statsmodels.miscmodels.ordinal_model import OrderedModel

from analysis import exclusions, factorial, ordinal, ratings
from analysis.io import load_sessions
from analysis.simulation import simulate_sessions

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = {"naturalness": ROOT / "experiments" / "naturalness-rating.toml",
           "crowd": ROOT / "experiments" / "crowd-naturalness.toml"}  # fmt: skip


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("shipped")
    return {name: simulate_sessions(path, root / name, 6, 7) for name, path in DESIGNS.items()}


def rows_of(folder: Path, factors: list[str]) -> pd.DataFrame:
    data = exclusions.kept(exclusions.apply(load_sessions(folder)))
    return factorial.factorial_rows(data, factors)[0]


def analyze(*args) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", "import sys; from synergy_core.cli import main; "
           "sys.exit(main())", "analyze", *map(str, args)]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("design", ["naturalness", "crowd"])
def test_shipped_designs_analyse_with_every_factor(shipped, tmp_path, design):
    """Every shipped rating design analyses in full and with --factor for each factor
    (the two-level factors crashed with KeyError 'p-corr')."""
    factors = {"naturalness": ["source", "display"], "crowd": ["coupling", "display"]}[design]
    for option in [[], *(["--factor", f] for f in factors)]:
        out = tmp_path / "-".join(["out", *option])
        done = analyze(shipped[design], "--out", out, *option)
        assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
        terms = pd.read_csv(out / "factorial_terms.csv")
        expect = [option[1]] if option else [*factors, " x ".join(factors)]
        assert list(terms["term"]) == expect
        assert terms["p"].between(0, 1).all()
        models = pd.read_csv(out / "models.csv")
        clmm = models[models["model"] == "clmm"]
        th = clmm[clmm["term"].str.startswith("threshold")]["estimate"].to_numpy()
        assert len(th) >= 3 and np.all(np.diff(th) > 0)
        contrasts = pd.read_csv(out / "contrasts.csv")
        assert (contrasts["p_holm"] >= contrasts["p_unc"] - 1e-12).all()
        html = (out / "report.html").read_text()
        assert "sensitivity: the ordinal and the linear model" in html
        # each stimulus of these designs is its own cell of the full factorial model:
        # said in one line beside the result, not a crash
        assert ("one stimulus per cell" in html) == (not option)


def test_factorial_matches_statsmodels_refit(shipped):
    rows = rows_of(shipped["crowd"], ["coupling", "display"])
    res = factorial.analyse_factorial(rows, ["coupling", "display"])
    assert res.kind == "lmm" and res.random == ["participant"]
    data = rows.assign(participant=rows["participant"].astype(str))
    model = smf.mixedlm("rating ~ C(coupling, Sum) * C(display, Sum)", data,
                        groups=np.ones(len(data)), re_formula="0",
                        vc_formula={"participant": "0 + C(participant)"})
    # statsmodels refitted directly, each optimiser; the factorial fit is the best one
    fits = [model.fit(reml=True, method=m) for m in ("lbfgs", "powell")]
    direct = max((f for f in fits if f.converged), key=lambda f: f.llf)
    assert res.fit.llf == pytest.approx(direct.llf, abs=1e-8)
    coef = res.coefficients.iloc[:4]
    np.testing.assert_allclose(coef["estimate"], direct.fe_params, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(coef["se"], direct.bse_fe, rtol=1e-6)
    # 1-df terms: the Type-III Wald chi2 is the coefficient's z squared
    z2 = (direct.fe_params / direct.bse_fe).to_numpy()[1:] ** 2
    np.testing.assert_allclose(res.terms["statistic"], z2, rtol=1e-6)
    # a balanced design: the cell marginal means are the raw cell means
    cells = res.emmeans[res.emmeans["effect"] == "coupling x display"]
    raw = rows.groupby(["coupling", "display"], observed=True)["rating"].mean()
    for r in cells.itertuples():
        assert r.mean == pytest.approx(raw[(r.coupling, r.display)], abs=1e-6)
        assert r.ci_low < r.mean < r.ci_high
    # contrasts within each level of the other factor; one per family here, so Holm = raw
    con = res.contrasts
    assert set(con["by"]) == {"display=pointlight", "display=avatar", "coupling=below",
                              "coupling=above"}
    np.testing.assert_allclose(con["p_holm"], con["p_unc"])
    avatar = con[(con["factor"] == "coupling") & (con["by"] == "display=avatar")].iloc[0]
    assert avatar["estimate"] == pytest.approx(raw[("below", "avatar")] - raw[("above",
                                                                             "avatar")])


def test_holm_within_families_of_four_sources(shipped):
    rows = rows_of(shipped["naturalness"], ["source", "display"])
    res = factorial.analyse_factorial(rows, ["source", "display"])
    fam = res.contrasts[(res.contrasts["factor"] == "source")
                        & (res.contrasts["by"] == "display=avatar")]  # fmt: skip
    assert len(fam) == 6
    p = np.sort(fam["p_unc"].to_numpy())
    holm = np.minimum(1, np.maximum.accumulate(p * np.arange(6, 0, -1)))
    np.testing.assert_allclose(np.sort(fam["p_holm"].to_numpy()), holm)
    assert any("one stimulus per cell" in w for w in res.warnings)


def test_ordinal_thresholds_are_transformed_params(shipped):
    rows = rows_of(shipped["crowd"], ["coupling"])
    table = ratings.ordinal_model(rows.assign(condition=rows["coupling"]))
    levels = np.sort(rows["rating"].unique())
    endog = pd.Categorical(rows["rating"].to_numpy(), categories=levels, ordered=True)
    x = (rows["coupling"] == "above").to_numpy(float)[:, None]
    direct = OrderedModel(endog, x, distr="logit").fit(method="bfgs", disp=False,
                                                        maxiter=500)  # fmt: skip
    th = direct.model.transform_threshold_params(direct.params)[1:-1]
    got = table[table["term"].str.startswith("threshold")]["estimate"].to_numpy()
    np.testing.assert_allclose(got, th, rtol=1e-4, atol=1e-4)
    assert np.all(np.diff(got) > 0)


def test_clmm_with_no_participant_variance_is_ordered_model(shipped):
    rows = rows_of(shipped["naturalness"], ["source", "display"])
    res = ordinal.ordinal_factorial(rows, ["source", "display"])
    X, _ = ordinal._design(rows, ["source", "display"])
    codes = rows["rating"].map({v: i for i, v in enumerate(sorted(rows["rating"].unique()))})
    model = ordinal.RandomInterceptCLM(codes.to_numpy(), X, rows["participant"])
    params = np.asarray(res.fit.params)
    # the thresholds reported are OrderedModel's transform of the fitted parameters
    th = res.coefficients[res.coefficients["term"].str.startswith("threshold")]
    np.testing.assert_allclose(th["estimate"], model.ordered.transform_threshold_params(
        params[:-1])[1:-1])  # fmt: skip
    # sd -> 0: the marginal likelihood is OrderedModel's at the same parameters
    flat = params.copy()
    flat[-1] = -30.0
    assert model.loglike(flat) == pytest.approx(model.ordered.loglike(flat[:-1]), rel=1e-10)
    # ... and the random intercept improves on it for these data (sd_participant 0.5)
    assert model.loglike(params) > model.ordered.loglike(flat[:-1])


def test_clmm_fit_equals_ordered_model_when_participants_do_not_differ():
    """Synthetic ground truth: every participant the same (u = 0); the CLMM fit sends
    its sd towards 0 and its estimates to OrderedModel's."""
    rng = np.random.default_rng(3)
    n_part, per = 30, 40
    x = rng.integers(0, 2, n_part * per).astype(float)
    latent = 0.8 * x + rng.logistic(size=len(x))
    cuts = np.array([-1.5, -0.5, 0.3, 1.2, 2.0])
    y = np.searchsorted(cuts, latent)
    groups = np.repeat(np.arange(n_part), per)
    X = pd.DataFrame({"x": x})
    om = OrderedModel(pd.Categorical(y, ordered=True), X, distr="logit").fit(
        method="bfgs", disp=False, maxiter=1000)  # fmt: skip
    model = ordinal.RandomInterceptCLM(y, X, groups)
    fit = model.fit(start_params=np.append(ordinal.start_params(y, 1, "logit"), np.log(0.5)),
                    method="bfgs", maxiter=2000, disp=False)
    sd = np.exp(fit.params[-1])
    assert sd < 0.35
    np.testing.assert_allclose(model.thresholds(fit.params),
                               om.model.transform_threshold_params(om.params)[1:-1], atol=0.05)
    assert fit.params[0] == pytest.approx(om.params.iloc[0], abs=0.05)
    assert fit.llf >= om.llf - 1e-6


def test_clmm_recovers_known_parameters():
    """Synthetic ground truth with a participant SD of 1 (logit link)."""
    rng = np.random.default_rng(11)
    n_part, per = 60, 30
    x = np.tile(np.repeat([0.0, 1.0], per // 2), n_part)
    u = np.repeat(rng.normal(0, 1.0, n_part), per)
    cuts = np.array([-2.0, -1.0, 0.0, 1.0, 2.0, 3.0])
    y = np.searchsorted(cuts, 0.7 * x + u + rng.logistic(size=len(x)))
    model = ordinal.RandomInterceptCLM(y, pd.DataFrame({"x": x}), np.repeat(np.arange(n_part),
                                                                            per))
    fit = model.fit(start_params=np.append(ordinal.start_params(y, 1, "logit"), np.log(0.5)),
                    method="bfgs", maxiter=2000, disp=False)
    se = np.sqrt(np.diag(fit.cov_params()))
    assert abs(fit.params[0] - 0.7) < 3 * se[0]
    assert abs(np.exp(fit.params[-1]) - 1.0) < 3 * se[-1] * np.exp(fit.params[-1])
    np.testing.assert_allclose(model.thresholds(fit.params), cuts, atol=0.5)


def test_one_stimulus_per_condition_is_one_line(tmp_path):
    from tests.analysis_sessions import write_session

    rng = np.random.default_rng(1)
    for p in range(6):
        write_session(tmp_path / "s", f"p{p}", rng, stimuli_per_level=1, reps=3)
    rows = ratings.rating_table(load_sessions(tmp_path / "s"), "source")
    vc, notes = ratings.random_effects(rows, ["condition"])
    assert list(vc) == ["participant"] and "one stimulus per cell of condition" in notes[0]
    table = ratings.mixed_table(ratings.mixed_model(rows))
    var = table[table["term"].str.startswith("var(")]
    assert np.isfinite(var[["estimate", "ci_low", "ci_high"]].to_numpy()).all()
    done = analyze(tmp_path / "s", "--out", tmp_path / "o")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    assert "one stimulus per cell" in (tmp_path / "o" / "report.html").read_text()


def test_zero_participant_variance_is_bounded(tmp_path):
    """No participant variance: the profile interval of var(participant) starts at 0 and
    its search is bounded (it ended in a brentq traceback after 210 s on 600 sessions)."""
    folder = simulate_sessions(ROOT / "analysis" / "designs" / "recovery-rating.toml",
                               tmp_path / "zero", 60, 5,
                               {"observer.rating.sd_participant": 0.0,
                                "observer.stimulus_seed": 5})  # fmt: skip
    rows = ratings.rating_table(load_sessions(folder), "source")
    fit = ratings.mixed_model(rows)
    t0 = time.perf_counter()
    table = ratings.mixed_table(fit).set_index("term")
    assert time.perf_counter() - t0 < 60
    part = table.loc["var(participant)"]
    assert part["ci_low"] == 0.0 and np.isfinite(part["ci_high"])
    assert part["estimate"] < part["ci_high"] < 0.2


def test_sensitivity_line():
    lin = pd.DataFrame({"term": ["a", "b"], "p": [0.01, 0.2]})
    same = pd.DataFrame({"term": ["a", "b"], "p": [0.02, 0.5]})
    assert "agree on every term" in ordinal.sensitivity(lin, same)
    other = pd.DataFrame({"term": ["a", "b"], "p": [0.3, 0.5]})
    line = ordinal.sensitivity(lin, other)
    assert "disagree" in line and "a is significant in the linear model (p = 0.01)" in line
    coef_l = pd.DataFrame({"term": ["a[S.x]"], "estimate": [0.4]})
    coef_o = pd.DataFrame({"term": ["a[S.x]"], "estimate": [-0.2]})
    assert "opposite signs" in ordinal.sensitivity(lin, same, linear_coef=coef_l,
                                                   ordinal_coef=coef_o)


def test_factorial_and_threshold_recovery_small(tmp_path):
    """A CI-sized run of analysis.recovery_factorial (the 200-data-set run is the slow
    test below): the intervals of the interaction (truth 0), of the source effect and
    of the ordinal thresholds hold the truth, and the errors are of the size the
    intervals claim."""
    from analysis.recovery_factorial import run_factorial_recovery

    res = run_factorial_recovery(datasets=3, participants=8, seed=40, out=tmp_path)
    assert res["interaction_intervals"] == 3 and res["thresholds_intervals"] == 18
    fac = pd.read_csv(tmp_path / "recovery_factorial.csv")
    assert fac["covered"].sum() >= 7
    ordi = pd.read_csv(tmp_path / "recovery_ordinal.csv")
    th = ordi[ordi["term"].str.startswith("threshold")]
    z = (th["estimate"] - th["truth"]) / th["se"]
    assert th["covered"].mean() >= 14 / 18 and abs(z.mean()) < 1.0 and z.std() < 1.8
    np.testing.assert_allclose(th.groupby("term")["truth"].first(),
                               [-1.8, -1.0, -0.3, 0.3, 1.0, 1.8], atol=1e-12)


@pytest.mark.slow
def test_factorial_and_threshold_recovery_200_datasets():
    """Coverage over 200 simulated data sets (``python -m analysis.recovery_factorial
    --datasets 200`` reports the same numbers).

    Why 200: a nominal 95 % interval that is 20 % too narrow (half-width 0.8 x 1.96)
    covers 2 Phi(1.568) - 1 = 88.3 %. With 200 intervals the count of covered ones is
    Binomial(200, p): a correct interval (p = 0.95) lands in 90-99 % (180..198) with
    probability 0.998, and the too-narrow one (p = 0.883) reaches 180 only with
    probability 0.27, so it is caught 73 % of the time from one term alone; the six
    thresholds give 1200 intervals (correlated within a data set), where the too-narrow
    interval passes 1080 with probability 0.036.
    """
    from analysis.recovery_factorial import run_factorial_recovery

    res = run_factorial_recovery(datasets=200, participants=8, seed=1000)
    for key in ("interaction", "source", "thresholds"):
        assert 0.90 <= res[f"coverage_{key}"] <= 0.99, (key, res)


def test_power_covers_the_factorial_and_ordinal_models():
    from analysis.power import power_analysis
    from analysis.recovery_factorial import FACTORIAL_DESIGN

    res = power_analysis(FACTORIAL_DESIGN, -2.0, [8], reps=2, contrast="original,pca")
    point = res["curve"][0]
    assert point["power"] == 1.0 and point["power_factorial"] == 1.0
    assert point["power_ordinal"] == 1.0 and 0.0 <= point["interaction_rejections"] <= 1.0


def test_sidecar_that_is_a_json_list_is_one_line(shipped, tmp_path):
    import shutil

    data = tmp_path / "s"
    shutil.copytree(shipped["crowd"] / "sub-sim001", data / "sub-sim001")
    sidecar = sorted(data.rglob("*_beh.json"))[0]
    sidecar.write_text("[1, 2]")
    done = analyze(data, "--out", tmp_path / "o")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "must be a JSON object, not a list" in done.stderr and sidecar.name in done.stderr
