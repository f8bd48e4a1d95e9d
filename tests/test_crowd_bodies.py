"""Crowds of synthesised walkers: the coupling the bound is stated for, examples 5 and 8."""

import numpy as np
import pytest

from synergy_core import crowd as sc
from synergy_core.dynamics.contraction import _complement_basis
from synergy_core.dynamics.convergence import fit_offset_rate

THREE = """
name = "three"
description = "three synthesised walkers coupled all-to-all"
duration_s = 2.0
seed = 3

[[group]]
n = 3
layout = "line"
spacing_m = 2.0
style = "straight"

[coupling]
topology = "all-to-all"
k = {k}

[navigation]
gain_avoid = 0.0
gain_predict = 0.0
"""


def transverse_lambda_max(crowd, state: np.ndarray, eps: float = 1e-6) -> float:
    """Largest eigenvalue of the symmetric part of the transverse Jacobian (1/s) of the
    right-hand side the crowd integrates, by central differences at ``state`` (N, 2)."""
    n = crowd.n
    jac = np.empty((2 * n, 2 * n))
    for c in range(2 * n):
        d = np.zeros(2 * n)
        d[c] = eps
        up = crowd.first_oscillator_rhs(state + d.reshape(n, 2)).reshape(-1)
        down = crowd.first_oscillator_rhs(state - d.reshape(n, 2)).reshape(-1)
        jac[:, c] = (up - down) / (2 * eps)
    p = np.kron(_complement_basis(n), np.eye(2))
    t = p @ jac @ p.T
    return float(np.linalg.eigvalsh(0.5 * (t + t.T))[-1])


def test_reported_bound_is_the_bound_of_the_simulated_coupling(tmp_path):
    """Where the report says the bound holds, the simulated avatars' linearised transverse
    dynamics contract at the reported rate, on the run and anywhere in the region;
    where it is violated, they expand somewhere."""
    path = tmp_path / "three.toml"
    path.write_text(THREE.format(k=0.6))
    s = sc.load(path)
    crowd, record, result = sc.run(s)
    report = result["contraction"]
    assert report["oscillator"] == "hopf" and report["holds"]
    rate = report["guaranteed_rate"]
    assert rate == pytest.approx(0.6 * 3 - 1.0)
    rng = np.random.default_rng(0)
    states = [np.zeros((3, 2))] + list(record.states[::10])
    states += list(rng.uniform(-1.5, 1.5, (40, 3, 2)))
    worst = max(transverse_lambda_max(crowd, x) for x in states)
    assert worst <= -rate + 1e-6
    assert worst == pytest.approx(-rate, abs=1e-4)  # reached near the origin: tight
    path.write_text(THREE.format(k=0.2))
    weak = sc.build(sc.load(path))
    assert not sc.metrics(sc.load(path), weak)["contraction"]["holds"]
    assert transverse_lambda_max(weak, np.zeros((3, 2))) > 0


def bodiless(name: str, seed: int) -> sc.Scenario:
    """A shipped example with its seed replaced and Hopf pacemakers only (no body).

    The pacemakers' equations and couplings do not involve the body (the bodies
    follow them), so the phase dynamics are those of the synthesised crowd.
    """
    s = sc.load(name)
    s.seed, s.body = seed, "none"
    for g in s.groups:
        g.period_s, g.speed_m_s = 1.28, 1.0
    return s


SEEDS = range(1, 6)


def decay_rate(name: str, seed: int, duration_s: float = 12.0) -> float:
    crowd, _, result = sc.run(bodiless(name, seed), duration_s)
    r = np.asarray(crowd.dispersion)
    return fit_offset_rate(np.arange(len(r)) * crowd.dt, r, start=0.5, stop=1e-2)[1]


def test_example_5_below_the_bound_is_slower_than_example_4_for_every_seed():
    """Chain of three: k = 0.333 (below the bound k >= 1) against k = 1.0, five seeds; the
    measured rates of R scale with k lambda2 (the slowest phase mode)."""
    fast = np.array([decay_rate("thesis-4-chain-fulfils", seed) for seed in SEEDS])
    slow = np.array([decay_rate("thesis-5-chain-violates", seed, 24.0) for seed in SEEDS])
    assert np.all(slow < 0.6 * fast)
    assert np.median(fast) == pytest.approx(1.0, rel=0.25)
    assert np.median(slow) == pytest.approx(0.333, rel=0.25)


@pytest.mark.parametrize("seed", SEEDS)
def test_example_8_group_and_leader_after_coupling_and_each_perturbation(seed):
    """k = 0.2, alpha = 0.25: kN + alpha > 1 keeps the group in step with itself, but the
    leader-lock condition lambda_min(kL + alpha I) = alpha > 1 (2.34) fails: the group
    follows its leader's phase only at the rate alpha, about 9 s per decade of R."""
    crowd, _, result = sc.run(bodiless("thesis-8-leader-perturbed", seed))
    assert result["contraction"]["holds"] and not result["contraction"]["leader_lock"]
    windows = result["leader"]["windows"]
    events = ["uncoupled", "coupled", "perturbed", "released", "perturbed", "released"]
    assert [w["event"] for w in windows] == events
    uncoupled, coupled, leader_on, leader_off, member_on, member_off = windows
    assert uncoupled["r_group_end"] > 0.3 and uncoupled["r_with_leader_end"] > 0.3
    for w in (coupled, leader_on, leader_off, member_off):
        assert w["r_group_end"] < 0.01  # the group stays in step with itself
    assert member_on["r_group_end"] > 0.3  # the perturbed member falls out of step
    assert leader_on["r_with_leader_end"] > 0.3  # the leader runs away from the group
    # after the leader's perturbation the group is still catching up 10 s later ...
    assert 0.05 < leader_off["r_with_leader_end"] < 0.5 * leader_on["r_with_leader_end"]
    # ... after a member's it is back in step with the group and leader within 3 s
    assert member_off["resync_s"] is not None and member_off["resync_s"] < 3.0
    assert result["leader"]["locked"] and result["agrees"]["all"]
