"""Every shipped design (experiments/*.toml), simulated for 6 participants by
``synergy experiment simulate``, analyses to a report with ``--factor`` for each of its
factors (issue 21); psignifit refitted directly on the staircase trials agrees; the
report renders in headless Chromium with its text and figures."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import warnings
from html import escape as html_escape
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.simulation import simulate_sessions
from synergy_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = sorted((ROOT / "experiments").glob("*.toml"))
CHROMIUM = Path("/usr/bin/chromium")


def synergy(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def check_contract(out: Path) -> dict:
    """The output contract, every figure of every analysis that ran present and
    referenced by the report; returns results.json."""
    for name in ("report.html", "results.json", "models.csv"):
        assert (out / name).is_file(), name
    assert (out / "figures").is_dir()
    res = json.loads((out / "results.json").read_text())
    ran = {k: v for k, v in res["analyses"].items() if v["ran"]}
    assert ran, res["analyses"]
    html = (out / "report.html").read_text()
    for name, a in ran.items():
        assert a["paragraph"] and a["figures"], name
        for fig in a["figures"]:
            assert (out / fig).stat().st_size > 2000
            if fig.endswith(".png"):
                assert f'data-file="{fig}"' in html
    for a in res["analyses"].values():
        if not a["ran"]:
            assert a["reason"] and "\n" not in a["reason"]
            assert html_escape(a["reason"]) in html
    assert len(pd.read_csv(out / "models.csv")) > 0
    return res


@pytest.mark.slow
@pytest.mark.parametrize("design", DESIGNS, ids=lambda p: p.stem)
def test_every_shipped_design_analyses_with_each_factor(design, tmp_path):
    data = simulate_sessions(design, tmp_path / "data", 6, 21)
    side = json.loads(next(data.rglob("*_beh.json")).read_text())
    factors = list(side["Design"]["factors"])
    assert factors
    for factor in factors:
        out = tmp_path / f"out-{factor}"
        rc, stdout, err = synergy("analyze", data, "--out", out, "--factor", factor)
        assert rc == 0, err
        assert "Traceback" not in err + stdout
        res = check_contract(out)
        assert res["factor"] == factor and res["question"] == " ".join(
            side["TaskDescription"].split())
        kind = side["Design"]["response"]
        ran = {k for k, v in res["analyses"].items() if v["ran"]}
        expected = {"rating": {"ratings"}, "yesno": {"detection"}, "2afc": {"detection"},
                    "staircase": {"psychometric", "staircase"}}[kind]
        assert expected <= ran, res["analyses"]
        if kind in ("yesno", "2afc"):
            det = pd.read_csv(out / "detection.csv")
            levels = side["Design"]["factors"][factor]
            target = side["Design"].get("target", {})
            if factor not in target or kind == "2afc":
                assert set(map(str, levels)) <= set(det.loc[det["split"] == factor,
                                                            "condition"])
        if kind == "rating":
            summary = pd.read_csv(out / "ratings_summary.csv")
            assert list(summary["condition"]) == side["Design"]["factors"][factor]
        if kind == "staircase":
            _psignifit_directly(out)


def _psignifit_directly(out: Path) -> None:
    """The pooled threshold equals psignifit run directly on the same kept trials."""
    import psignifit

    trials = pd.read_csv(out / "trials.csv", keep_default_na=False)
    kept = trials[(trials["excluded"].astype(str) == "False")
                  & (trials["correct"].astype(str) != "")]
    x = kept["staircase_intensity"].astype(float).to_numpy()
    k = kept["correct"].astype(float).to_numpy()
    levels = np.unique(x)
    block = np.array([[v, k[x == v].sum(), (x == v).sum()] for v in levels])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = psignifit.psignifit(block, sigmoid="logistic", experiment_type="2AFC",
                                  verbose=False)
    psy = pd.read_csv(out / "psychometric.csv")
    pooled = psy[psy["participant"] == "pooled"].iloc[0]
    assert pooled["threshold"] == pytest.approx(fit.get_parameter_estimate()["threshold"],
                                                rel=1e-6)
    rev = pd.read_csv(out / "staircase_reversals.csv")
    assert len(rev) == 6 and rev["threshold"].between(x.min(), x.max()).all()


def test_report_in_headless_chromium(tmp_path):
    from PIL import Image

    data = simulate_sessions(ROOT / "experiments" / "crowd-synchrony.toml", tmp_path / "d",
                             6, 22)
    out = tmp_path / "out"
    rc, _, err = synergy("analyze", data, "--out", out, "--factor", "display")
    assert rc == 0, err
    check_contract(out)
    shot = tmp_path / "report.png"
    url = (out / "report.html").resolve().as_uri()
    base = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
            "--hide-scrollbars", f"--user-data-dir={tmp_path / 'profile'}"]
    subprocess.run([*base, f"--screenshot={shot}", "--window-size=1200,2600", url],
                   check=True, capture_output=True, timeout=120)
    dom = subprocess.run([*base, "--dump-dom", url], check=True, capture_output=True,
                         text=True, timeout=120).stdout
    for text in ("Signal detection and proportion correct", "pooled counts d' =",
                 "participant mean d' =", "By display", "Do the walkers walk in step?",
                 "Exclusions", "Software versions"):
        assert text in dom, text
    assert dom.count("<img") >= 1 and 'data-file="figures/detection.png"' in dom
    img = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    assert img.shape[:2] == (2600, 1200)
    assert img.std() > 20  # not blank
    # the figure drew: saturated blue (C0) and red (C3) marker pixels in the page
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    blue = (b - r > 80) & (b - g > 30)
    red = (r - g > 80) & (r - b > 80)
    assert blue.sum() > 50 and red.sum() > 50
