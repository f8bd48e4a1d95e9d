"""Convergence statistics from a real `synergy convergence --sweep` output and real
`synergy simulate` run files: tables, the thesis's claims as tests, the figure."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from synergy_core.cli import main
from synergy_core.crowd import scenario


def synergy(*args) -> subprocess.CompletedProcess:
    """Run ``synergy ARGS`` in this process; its exit status and what it printed."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    done = synergy("convergence", "--sweep", "--topologies", "all-to-all,chain,ring,star",
                   "--n", "3..6", "--k-over-bound", "1.5,2,3", "--n-sims", "10",
                   "--processes", "1", "--no-figures", "--out", out)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """Two seeds of the thesis's chain scenario at the bound (run.json files)."""
    out = tmp_path_factory.mktemp("runs")
    text = Path(scenario.__file__).with_name("scenarios").joinpath(
        "thesis-4-chain-fulfils.toml").read_text()
    for seed in (1, 2):
        toml = out / f"chain-seed{seed}.toml"
        lines = [f"seed = {seed}" if ln.startswith("seed =") else ln for ln in text.splitlines()]
        toml.write_text("\n".join(lines) + "\n")
        done = synergy("simulate", toml, "-o", out / f"run{seed}.npz", "--duration", "5")
        assert done.returncode == 0, done.stderr
    return out


def test_convergence_tables_and_claims(sweep, runs, tmp_path):
    out = tmp_path / "conv"
    done = synergy("analyze", "convergence", sweep, "--out", out, "--runs", runs)
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(out / "convergence.csv")
    assert list(table.columns[:7]) == ["topology", "n", "slope_measured", "slope_theory",
                                       "ratio", "ci_low", "ci_high"]  # fmt: skip
    assert len(table) == 16
    # the theory's slope lambda2 (DESIGN.md 6) for every topology and N
    expected = {"all-to-all": lambda n: n, "chain": lambda n: 2 * (1 - np.cos(np.pi / n)),
                "ring": lambda n: 2 * (1 - np.cos(2 * np.pi / n)), "star": lambda n: 1.0}
    for r in table.itertuples():
        assert r.slope_theory == pytest.approx(expected[r.topology](r.n), rel=1e-6)
        assert 0.9 < r.ratio < 1.1
        assert r.ci_low <= r.slope_measured <= r.ci_high
    claims = pd.read_csv(out / "claims.csv")
    assert list(claims.columns) == ["claim", "statistic", "p", "holds"]
    assert len(claims) == 3 and claims["holds"].all() and (claims["p"] < 0.05).all()
    rises = claims[claims["claim"].str.contains("all-to-all")].iloc[0]
    assert rises["statistic"] > 0
    assert (claims[~claims["claim"].str.contains("all-to-all")]["statistic"] < 0).all()
    sync = pd.read_csv(out / "sync_times.csv").set_index("scenario")
    row = sync.loc["thesis-4-chain-fulfils"]
    times = [json.loads(f.read_text())["sync_time_s"] for f in sorted(runs.glob("run*.json"))]
    synced = [t for t in times if t is not None]
    assert row["runs"] == 2 and row["synchronized"] == len(synced) >= 1
    assert row["sync_time_median_s"] == pytest.approx(np.median(synced))
    assert 0 < row["sync_time_median_s"] < 5
    png = Image.open(out / "figures" / "convergence.png")
    assert png.size[0] > 800 and np.asarray(png.convert("L")).std() > 10
    assert (out / "figures" / "convergence.svg").is_file()
    assert "data:image/png;base64," in (out / "report.html").read_text()
    assert "holds" in done.stdout


def test_claim_with_too_few_sizes_and_missing_sweep(sweep, tmp_path):
    rates = pd.read_csv(sweep / "rates.csv")
    small = tmp_path / "small"
    small.mkdir()
    rates[rates["n"] <= 4].to_csv(small / "rates.csv", index=False)
    done = synergy("analyze", "convergence", small, "--out", tmp_path / "o")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert ">= 3 group sizes" in done.stderr
    done = synergy("analyze", "convergence", tmp_path / "nowhere", "--out", tmp_path / "o")
    assert done.returncode == 2 and "no rates.csv" in done.stderr
