"""Coupling graphs, Laplacians, diffusive and leader coupling, schedules, periodic drive."""

import numpy as np
import pytest

from synergy_core.dynamics.coupling import (
    CouplingError,
    CouplingGraph,
    PeriodicDrive,
    adjacency,
    laplacian,
)
from synergy_core.dynamics.integrate import rk4_step
from synergy_core.dynamics.primitives import hopf
from synergy_core.errors import SynergyError


@pytest.mark.parametrize("topology", ["all-to-all", "chain", "ring", "star"])
def test_named_graphs_are_symmetric_with_expected_degrees(topology):
    n = 7
    a = adjacency(topology, n)
    assert a.shape == (n, n)
    np.testing.assert_array_equal(a, a.T)
    np.testing.assert_array_equal(np.diag(a), 0)
    degree = a.sum(axis=1)
    expected = {
        "all-to-all": np.full(n, n - 1),
        "chain": np.r_[1, np.full(n - 2, 2), 1],
        "ring": np.full(n, 2),
        "star": np.r_[n - 1, np.ones(n - 1)],
    }[topology]
    np.testing.assert_array_equal(degree, expected)
    lap = laplacian(a)
    np.testing.assert_allclose(lap.sum(axis=1), 0)
    np.testing.assert_array_equal(np.diag(lap), degree)


def test_force_matches_the_diffusive_sum_with_leader_and_batch_axes():
    rng = np.random.default_rng(1)
    n = 5
    a = rng.uniform(0, 1, (n, n)) * (rng.uniform(size=(n, n)) < 0.6)  # directed, weighted
    np.fill_diagonal(a, 0)
    mask = np.array([True, False, True, False, False])
    graph = CouplingGraph(a, k=0.7, alpha=0.4, leader_mask=mask)
    x = rng.normal(size=(3, n, 2))
    x0 = rng.normal(size=(3, 2))
    got = graph.force(x, x0, t=0.0)
    want = np.zeros_like(x)
    for s in range(3):
        for i in range(n):
            want[s, i] = 0.7 * sum(a[i, j] * (x[s, j] - x[s, i]) for j in range(n))
            if mask[i]:
                want[s, i] += 0.4 * (x0[s] - x[s, i])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_synchronous_state_feels_no_coupling():
    graph = CouplingGraph.from_topology("ring", 6, k=2.0)
    x = np.tile([0.3, -0.8], (6, 1))
    np.testing.assert_allclose(graph.force(x), 0, atol=1e-15)


def test_schedule_switches_couplings_on_and_off():
    graph = CouplingGraph.from_topology("chain", 3, k=1.0, schedule=[(1.0, 2.0), (5.0, np.inf)])
    x = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    for t, on in [(0.5, False), (1.0, True), (1.99, True), (2.0, False), (4.0, False), (1e6, True)]:
        assert graph.active(t) is on
        assert bool(np.any(graph.force(x, t=t) != 0)) is on


def test_periodic_drive_is_a_solution_of_the_oscillator():
    omega = 2 * np.pi / 1.2
    drive = PeriodicDrive(omega, phase=0.4)
    t = np.linspace(0, 3, 301)
    x = drive.state(t)
    assert x.shape == (301, 2)
    h = 1e-6
    derivative = (drive.state(t + h) - drive.state(t - h)) / (2 * h)
    np.testing.assert_allclose(derivative, hopf(x, omega), atol=1e-6)
    velocity = PeriodicDrive(omega, amplitude=2.0, form="velocity")
    y = velocity.state(t)
    dy = (velocity.state(t + h)[:, 0] - velocity.state(t - h)[:, 0]) / (2 * h)
    np.testing.assert_allclose(dy, y[:, 1], atol=1e-6)


def test_periodic_drive_entrains_oscillators_as_a_virtual_leader():
    # Four uncoupled Hopf oscillators at the beat's frequency, fed one way by the beat.
    omega, dt = 2 * np.pi, 0.01
    drive = PeriodicDrive(omega)
    graph = CouplingGraph(np.zeros((4, 4)), k=0.0, alpha=1.5)
    phi = np.array([2.0, -2.5, 1.0, 3.0])
    x = np.stack((np.cos(phi), np.sin(phi)), axis=-1)

    def rhs(state, x0):
        return hopf(state, omega) + graph.force(state, x0)

    for step in range(1000):
        x = rk4_step(rhs, x, dt, drive.state(step * dt))
    lag = np.angle(np.exp(1j * (np.arctan2(x[:, 1], x[:, 0]) - omega * 1000 * dt)))
    np.testing.assert_allclose(lag, lag[0], atol=1e-6)  # locked to one another
    # and to the beat, up to the half-step delay of holding x0 constant over a step
    assert abs(lag[0]) < 0.5 * omega * dt + 1e-3


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: adjacency("grid", 4), "unknown coupling topology"),
        (lambda: adjacency("ring", 2), "n >= 3"),
        (lambda: laplacian(np.ones((2, 3))), "square"),
        (lambda: laplacian(-np.ones((2, 2)) + np.eye(2)), "negative"),
        (lambda: laplacian(np.eye(2)), "zero diagonal"),
        (lambda: CouplingGraph(np.zeros((2, 2)), k=np.nan), "finite"),
        (lambda: CouplingGraph(np.zeros((2, 2)), k=1, alpha=-1), "alpha"),
        (lambda: CouplingGraph(np.zeros((2, 2)), 1, leader_mask=np.ones(3, bool)), "leader_mask"),
        (lambda: CouplingGraph(np.zeros((2, 2)), 1, schedule=[(2.0, 1.0)]), "t_off <= t_on"),
        (lambda: CouplingGraph(np.zeros((2, 2)), 1, alpha=1).force(np.zeros((2, 2))), "leader"),
        (lambda: CouplingGraph(np.zeros((2, 2)), 1).force(np.zeros((3, 2))), r"\(\.\.\., 2, D\)"),
        (lambda: PeriodicDrive(1.0, amplitude=0.0), "amplitude"),
    ],
)
def test_bad_input_raises_synergy_errors(call, match):
    with pytest.raises(CouplingError, match=match) as info:
        call()
    assert isinstance(info.value, SynergyError)
