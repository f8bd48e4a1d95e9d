"""Contraction bounds (thesis 2.4, DESIGN.md 6): lambda2, the thesis examples, sup lambda_max."""

import warnings

import numpy as np
import pytest

from synergy_core.dynamics.contraction import (
    ContractionError,
    ContractionWarning,
    analyse,
    lambda2,
    numerical_jacobian,
    oscillator_sup_lambda_max,
    sup_lambda_max_js,
)
from synergy_core.dynamics.coupling import CouplingGraph, adjacency, laplacian
from synergy_core.dynamics.integrate import rk4_step
from synergy_core.dynamics.primitives import hopf, van_der_pol


@pytest.mark.parametrize("n", [3, 4, 7, 12, 20])
def test_lambda2_matches_the_closed_forms(n):
    closed = {
        "all-to-all": n,
        "chain": 2 * (1 - np.cos(np.pi / n)),
        "ring": 2 * (1 - np.cos(2 * np.pi / n)),
        "star": 1.0,
    }
    for topology, value in closed.items():
        assert lambda2(laplacian(adjacency(topology, n))) == pytest.approx(value, rel=1e-10)


def test_disconnected_graph_has_zero_lambda2_and_no_bound():
    a = np.zeros((4, 4))
    a[0, 1] = a[1, 0] = a[2, 3] = a[3, 2] = 1.0
    assert lambda2(laplacian(a)) == pytest.approx(0.0, abs=1e-12)
    report = analyse(a, k=100.0)
    assert not report.holds and report.bound == np.inf and report.topology == "custom"
    assert report.as_dict()["bound"] is None  # JSON has no inf


@pytest.mark.parametrize(
    "topology, n, k, alpha, holds",
    [
        ("all-to-all", 3, 0.334, 0.0, True),  # example 1
        ("all-to-all", 3, 0.111, 0.0, False),  # example 2
        ("all-to-all", 3, -2.0, 0.0, False),  # example 3
        ("chain", 3, 1.0, 0.0, True),  # example 4, at the bound k >= 1
        ("chain", 3, 0.333, 0.0, False),  # example 5
        ("all-to-all", 4, 0.01, 0.0, False),  # example 6
        ("all-to-all", 4, 0.01, 1.0, True),  # example 7: kN + alpha > 1
        ("all-to-all", 4, 0.2, 0.25, True),  # example 8
    ],
)
def test_thesis_examples(topology, n, k, alpha, holds):
    report = analyse(topology, n, k, alpha)
    assert report.holds is holds
    assert report.sup_lambda_max == 1.0
    assert (report.margin >= -1e-9) is holds
    if holds:
        assert report.guaranteed_rate == pytest.approx(max(k * report.lambda2 + alpha - 1, 0))
    else:
        assert report.guaranteed_rate == 0.0


@pytest.mark.parametrize(
    "topology, n, alpha, mask",
    [
        ("ring", 8, 0.0, None),
        ("star", 6, 0.3, None),
        ("chain", 5, 3.0, np.array([True, False, False, False, True])),
    ],
)
def test_bound_is_the_threshold_of_the_condition(topology, n, alpha, mask):
    bound = analyse(topology, n, 1.0, alpha, leader_mask=mask).bound
    assert np.isfinite(bound) and bound > 0
    assert analyse(topology, n, bound * 1.001, alpha, leader_mask=mask).holds
    assert not analyse(topology, n, bound * 0.999, alpha, leader_mask=mask).holds


def test_leader_feeding_few_avatars_weakly_can_never_guarantee_sync():
    # lambda_min(kL + alpha B) <= alpha |b| / N (Rayleigh quotient of the ones vector)
    mask = np.array([True, False, False, False, True])
    assert analyse("chain", 5, 1.0, 0.8, leader_mask=mask).bound == np.inf


def test_leader_lock_is_the_stricter_condition():
    # Example 8 synchronises the group (kN + alpha > 1) but alpha < 1 guarantees no
    # lock onto the leader's own trajectory; alpha = 1.5 does.
    assert analyse("all-to-all", 4, 0.2, 0.25).leader_lock is False
    assert analyse("all-to-all", 4, 0.2, 1.5).leader_lock is True
    assert analyse("all-to-all", 4, 0.2).leader_lock is None


def test_numerical_sup_of_hopf_is_one_and_follows_the_radius():
    jac = numerical_jacobian(hopf, 2.0)
    assert sup_lambda_max_js(jac, [(-1.5, 1.5), (-1.5, 1.5)]) == pytest.approx(1.0, abs=1e-6)
    # eigenvalues 1 - r^2 and 1 - 3 r^2: on a box away from the origin the sup is at r_min
    assert sup_lambda_max_js(jac, [(0.8, 1.2), (0.0, 0.1)]) == pytest.approx(1 - 0.64, abs=1e-6)
    assert oscillator_sup_lambda_max("hopf") == 1.0


def test_numerical_jacobian_of_van_der_pol_matches_the_analytic_one():
    zeta, a, w = 1.3, 0.7, 5.0
    s = np.random.default_rng(0).normal(size=(10, 2))
    y, v = s[:, 0], s[:, 1]
    want = np.zeros((10, 2, 2))
    want[:, 0, 1] = 1
    want[:, 1, 0] = -2 * zeta * y * v - w * w
    want[:, 1, 1] = -zeta * (y * y - a)
    np.testing.assert_allclose(numerical_jacobian(van_der_pol, zeta, a, w)(s), want, atol=1e-6)


def test_van_der_pol_bound_synchronises_three_oscillators():
    params = {"zeta": 1.0, "a": 1.0, "omega0": 2 * np.pi}
    report = analyse("all-to-all", 3, 1.0, oscillator="vdp", params=params)
    assert report.sup_lambda_max > params["zeta"] * params["a"]  # at least the origin's
    k = 1.2 * report.bound
    graph = CouplingGraph(adjacency("all-to-all", 3), k)
    theta = np.diag([1.0, 1.0 / params["omega0"]])  # the metric of the bound
    x = np.array([[2.0, 0.0], [-1.0, 8.0], [0.5, -9.0]])
    dt = 0.002

    def rhs(state):
        return van_der_pol(state, 1.0, 1.0, 2 * np.pi) + graph.force(state)

    spread = []
    for _ in range(1500):
        x = rk4_step(rhs, x, dt)
        z = x @ theta
        spread.append(np.linalg.norm(z - z.mean(axis=0)))
    # contraction in the metric: the spread shrinks at least at the guaranteed rate
    assert spread[-1] < spread[0] * np.exp(-report.guaranteed_rate * 1499 * dt) * 1.01
    assert spread[-1] < 1e-3


def test_violated_bound_warns():
    with pytest.warns(ContractionWarning, match="scenario.toml: all-to-all .* k = 0.111"):
        analyse("all-to-all", 3, 0.111).warn_if_violated("scenario.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        analyse("all-to-all", 3, 0.334).warn_if_violated("scenario.toml")


def test_bad_input():
    with pytest.raises(ContractionError, match="unknown oscillator"):
        analyse("ring", 5, 1.0, oscillator="duffing")
    with pytest.raises(ContractionError, match="needs the number of avatars"):
        analyse("ring")
    with pytest.raises(ContractionError, match="region"):
        sup_lambda_max_js(numerical_jacobian(hopf, 1.0), [(1.0, 0.0)])
    with pytest.raises(ContractionError, match="square"):
        lambda2(np.ones(3))


def test_cli_prints_the_bound_as_json_and_text(capsys, tmp_path):
    import json

    from synergy_core.cli import main

    assert main(["contraction", "--topology", "ring", "--n", "8", "--k", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["holds"] is False
    assert out["lambda2"] == pytest.approx(2 * (1 - np.cos(2 * np.pi / 8)))
    assert out["bound"] == pytest.approx(1 / out["lambda2"])
    path = tmp_path / "graph.csv"
    np.savetxt(path, adjacency("star", 5), delimiter=",")
    assert main(["contraction", "--adjacency", str(path), "--k", "1.5"]) == 0
    text = capsys.readouterr().out
    assert "custom coupling of 5 hopf" in text and "guaranteed: yes" in text
    assert main(["contraction", "--adjacency", str(tmp_path / "none.csv"), "--k", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err
