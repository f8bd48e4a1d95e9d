"""Measured convergence (thesis 6.1.4): dispersion, offset/rate fit, runs and sweeps."""

import numpy as np
import pandas as pd
import pytest
from distributed import LocalCluster

from synergy_core.crowd.phase_example import EXAMPLE_8, phase_example, thesis_crowd_examples
from synergy_core.dynamics.convergence import (
    RATE_COLUMNS,
    ConvergenceError,
    angular_dispersion,
    fit_offset_rate,
    run,
    sync_time,
)
from synergy_core.dynamics.sweep import sweep
from synergy_core.dynamics.thesis_examples import thesis_examples


def test_angular_dispersion_limits_and_small_spread():
    assert angular_dispersion(np.full(5, 1.3)) == pytest.approx(0.0, abs=1e-7)
    splay = 2 * np.pi * np.arange(8) / 8
    assert angular_dispersion(splay) == pytest.approx(1.0)
    phases = np.random.default_rng(0).normal(0.0, 1e-3, size=(4, 50))
    np.testing.assert_allclose(
        angular_dispersion(phases), phases.std(axis=-1) / np.sqrt(2), rtol=1e-3
    )
    assert angular_dispersion(np.zeros((3, 2, 6))).shape == (3, 2)


def test_fit_recovers_offset_and_rate_of_a_known_curve():
    t = np.linspace(0, 20, 2001)
    offset, rate = 2.5, 0.8
    r = 0.7 * np.exp(-rate * np.clip(t - offset, 0, None))
    got_offset, got_rate = fit_offset_rate(t, r)
    assert got_rate == pytest.approx(rate, rel=1e-6)
    assert got_offset == pytest.approx(offset, rel=1e-6)


def test_fit_gives_nan_without_decay():
    t = np.linspace(0, 10, 100)
    assert np.isnan(fit_offset_rate(t, np.full(100, 0.6))).all()
    with pytest.raises(ConvergenceError, match="same length"):
        fit_offset_rate(t, np.ones(5))


def test_measured_rate_follows_k_lambda2_above_the_bound():
    result = run("chain", 5, k=2.0 * 2.618034, n_sims=16)  # bound of a 5-chain is 2.618
    assert result.bound_holds and result.synchronized_fraction == 1.0
    assert result.rate_linear == pytest.approx(2.0, rel=1e-5)
    assert result.rate_measured == pytest.approx(result.rate_linear, rel=0.05)
    assert result.rate_measured > result.rate_theory > 0  # the bound is conservative


def test_uncoupled_group_does_not_synchronise():
    result = run("all-to-all", 4, k=0.0, n_sims=8, duration_s=10.0)
    assert not result.bound_holds
    assert np.isnan(result.rate_measured)
    assert result.synchronized_fraction == 0.0


def test_leader_sets_the_slowest_rate():
    # With a leader the mean of the group locks onto it at alpha (linearised).
    result = run("all-to-all", 3, k=0.5, alpha=0.8, n_sims=16)
    assert result.rate_linear == pytest.approx(0.8)
    assert result.rate_measured == pytest.approx(0.8, rel=0.1)


def test_reduced_sweep_slopes_follow_the_theory():
    res = sweep(
        ["all-to-all", "chain", "ring"], [4, 8], [1.2, 2.0], k_mode="bound", n_sims=12, processes=2
    )
    assert list(res.rates.columns) == RATE_COLUMNS
    assert len(res.rates) == 12
    s = res.slopes.set_index(["topology", "n"])
    assert s.loc[("all-to-all", 8), "slope_measured"] > s.loc[("all-to-all", 4), "slope_measured"]
    for topology in ("chain", "ring"):
        assert s.loc[(topology, 8), "slope_measured"] < s.loc[(topology, 4), "slope_measured"]
    np.testing.assert_allclose(s["ratio"], 1.0, atol=0.1)
    curves = res.curves(max_points=50)
    assert set(curves.columns) >= {"topology", "n", "k", "t_s", "mean_R"}
    assert curves.groupby(["topology", "n", "k"]).size().max() <= 50


def test_dask_sweep_matches_the_local_one():
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        remote = sweep(
            ["ring"], [5], [0.9, 1.5], n_sims=6, duration_s=8.0, scheduler=cluster.scheduler_address
        )
    local = sweep(["ring"], [5], [0.9, 1.5], n_sims=6, duration_s=8.0, processes=1)
    pd.testing.assert_frame_equal(remote.rates, local.rates)


def test_bad_sweep_input():
    with pytest.raises(ConvergenceError, match="k_mode"):
        sweep(["ring"], [5], [1.0], k_mode="relative")
    with pytest.raises(ConvergenceError, match="positive finite bound"):
        sweep(["ring"], [5], [1.0], alpha=2.0, k_mode="bound")
    with pytest.raises(ConvergenceError, match="n_sims"):
        run("ring", 5, 1.0, n_sims=0)


def test_cli_sweep_writes_tables_and_figures(tmp_path, capsys):
    from synergy_core.cli import main

    out = tmp_path / "sweep"
    argv = ["convergence", "--sweep", "--topologies", "all-to-all,star", "--n", "3..4",
            "--k-over-bound", "1.2,2", "--n-sims", "4", "--processes", "1", "--out", str(out)]
    assert main(argv) == 0
    rates = pd.read_csv(out / "rates.csv")
    assert {"topology", "n", "k", "alpha", "rate_measured", "rate_theory",
            "offset_time_s"} <= set(rates.columns)
    assert len(rates) == 8
    slopes = pd.read_csv(out / "slopes.csv")
    assert {"topology", "n", "slope_measured", "slope_theory"} <= set(slopes.columns)
    assert len(slopes) == 4
    for name in ("dispersion.png", "offset.png", "rate_vs_k.png", "slope_vs_n.png"):
        assert (out / name).stat().st_size > 1000
    assert not list(out.glob(".*tmp"))
    assert main(["convergence", "--sweep", "--n", "3", "--k", "1", "--out", str(out),
                 "--topologies", "grid"]) == 2
    assert "unknown ['grid']" in capsys.readouterr().err


def test_sync_time_is_when_r_stays_below_the_threshold():
    t = np.arange(10.0)
    r = np.array([0.5, 0.2, 0.04, 0.06, 0.03, 0.02, 0.01, 0.01, 0.01, 0.01])
    assert sync_time(t, r, 0.05) == 4.0
    assert sync_time(t, r, 0.05, after=6.0) == 0.0
    assert np.isnan(sync_time(t, r, 0.005))


def test_thesis_examples_agree_with_the_bound(tmp_path, capsys):
    from synergy_core.cli import main

    # the command measures examples 1-7 and example 8 read from its scenario file
    assert main(["convergence", "--thesis-examples", "--n-sims", "10", "--out",
                 str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "examples.csv", dtype={"example": str})
    direct = thesis_examples(thesis_crowd_examples()[-1:], n_sims=10, duration_s=40.0)
    assert list(direct.columns) == list(table.columns)
    table = table.set_index("example")
    holds = table["bound_holds"]
    assert list(holds[holds].index) == ["1", "4", "7", "8"]
    # bound holds: synchronised within the run, every simulation
    assert table.loc[holds, "sync_time_s"].max() < 15.0
    assert (table.loc[holds, "synchronized_fraction"] == 1.0).all()
    # violated: much slower (2 vs 1, 5 vs 4) or never (3: repulsive, 6: too weak)
    assert table.loc["2", "sync_time_s"] > 2 * table.loc["1", "sync_time_s"]
    assert table.loc["5", "sync_time_s"] > 2 * table.loc["4", "sync_time_s"]
    for name in ("3", "6"):
        assert np.isnan(table.loc[name, "sync_time_s"])
        assert table.loc[name, "synchronized_fraction"] == 0.0
    # example 8, read from its scenario file: the leader (oscillator 0) and then member
    # avatar 2 are perturbed, and everyone re-synchronises after the last perturbation
    ex8 = phase_example(EXAMPLE_8, "8")
    assert [(p[0], p[2]) for p in ex8.perturbations] == [(12.0, 0), (24.0, 2)]
    assert np.isfinite(table.loc["8", "resync_time_s"])
