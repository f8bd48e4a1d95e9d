"""The Crowd: coupled first oscillators, perturbations, style morphs, the gait-cycle body."""

import numpy as np
import pytest

from synergy_core.body.rotations import axis_angle_matrix
from synergy_core.crowd import Crowd, CycleLibrary, Perturbation, StyleMorph, body_library
from synergy_core.crowd.navigation import NavigationParams
from synergy_core.dynamics.coupling import CouplingGraph, adjacency
from synergy_core.errors import ConfigError

STILL = NavigationParams(gain_avoid=0.0, gain_predict=0.0)


def crowd(n=3, phase0=None, period=(1.2,), speed=(1.0,), **kwargs):
    """Avatars abreast along z, walking +x, no goals, one style unless weights given."""
    pos = np.stack([np.zeros(n), 3.0 * np.arange(n)], axis=-1)
    weights = kwargs.pop("style_weights", np.ones((n, 1)))
    return Crowd(
        positions=pos,
        headings=np.zeros(n),
        goals=np.full((n, 2), np.nan),
        style_weights=weights,
        period_s=np.array(period),
        speed_m_s=np.array(speed),
        dt=1 / 60,
        phase0=np.linspace(0.0, 2.0, n) if phase0 is None else phase0,
        navigation=STILL,
        **kwargs,
    )


def phase_spread(c):
    z = np.exp(1j * c.phases())
    return 1.0 - abs(z.mean())


@pytest.mark.parametrize("oscillator", ["hopf", "vdp"])
def test_coupling_synchronises_and_uncoupled_phases_keep_their_offsets(oscillator):
    free = crowd(oscillator=oscillator)
    coupled = crowd(oscillator=oscillator, coupling=CouplingGraph(adjacency("all-to-all", 3), 1.0))
    start = phase_spread(free)
    free.run(10.0)
    coupled.run(10.0)
    assert phase_spread(coupled) < 1e-4
    if oscillator == "hopf":  # uniform phase speed on the circle: offsets are kept exactly
        assert phase_spread(free) == pytest.approx(start, rel=1e-3)
    else:  # Van der Pol's geometric phase is not uniform along its cycle
        assert phase_spread(free) > 0.5 * start
    assert len(coupled.dispersion) == 600 and coupled.dispersion[-1] < coupled.dispersion[0]


def test_leader_entrains_members_and_is_not_affected():
    graph = CouplingGraph(adjacency("all-to-all", 3), 0.01, alpha=1.0)
    led = crowd(n=4, phase0=np.array([0.0, 1.0, 2.0, 3.0]), coupling=graph, leader=0)
    alone = crowd(n=4, phase0=np.array([0.0, 1.0, 2.0, 3.0]))
    led.run(8.0)
    alone.run(8.0)
    assert np.allclose(led.state[0], alone.state[0], atol=1e-12)  # one-way coupling
    assert np.allclose(np.angle(np.exp(1j * (led.phases()[1:] - led.phases()[0]))), 0, atol=1e-3)


def test_frequency_perturbation_speeds_up_steps_and_walking():
    c = crowd(n=2, phase0=np.zeros(2), perturbations=[Perturbation(1, 0.0, 1.0, 1.5)])
    c.run(1.0)
    omega = 2 * np.pi / 1.2
    dphi = np.angle(np.exp(1j * (c.phases()[1] - c.phases()[0])))
    assert dphi == pytest.approx(0.5 * omega * 1.0, abs=0.05)
    # step length is kept: 50 % more steps walk 50 % further
    assert c.positions[1, 0] == pytest.approx(1.5 * c.positions[0, 0], rel=1e-3)
    assert c.positions[0, 0] == pytest.approx(1.0, rel=1e-3)


def test_style_morph_rises_near_the_other_group():
    weights = np.array([[1.0, 0.0], [0.0, 1.0]])
    c = crowd(
        n=2,
        style_weights=weights,
        period=(1.2, 1.8),
        speed=(1.0, 0.6),
        groups=np.array([0, 1]),
        morphs=[StyleMorph(np.array([0]), 1, distance_m=4.0, gamma=4.0)],
    )
    c.positions = np.array([[0.0, 0.0], [0.0, 10.0]])
    assert c._style_weights()[0, 1] < 1e-6
    c.positions = np.array([[0.0, 0.0], [0.0, 1.0]])
    w = c._style_weights()
    assert w[0, 1] > 0.99 and np.allclose(w.sum(axis=1), 1.0)
    assert np.allclose(w[1], [0.0, 1.0])  # only the listed avatars change style


def test_coupled_count_must_match_the_graph():
    with pytest.raises(ConfigError, match="coupling graph has 2 avatars"):
        crowd(n=4, coupling=CouplingGraph(adjacency("chain", 2), 1.0))
    with pytest.raises(ConfigError, match="alpha > 0 needs a leader"):
        crowd(n=3, coupling=CouplingGraph(adjacency("chain", 3), 1.0, alpha=0.5))


@pytest.fixture(scope="module")
def body() -> CycleLibrary:
    return body_library("walk-take:test")


def test_body_plays_the_recorded_cycles_and_mixes_styles(body):
    straight = body.style_index("straight")
    crouched = body.style_index("slow-crouched")
    w = np.zeros((2, len(body.styles)))
    w[0, straight] = 1.0
    w[1, [straight, crouched]] = 0.5
    dof = body.angles(np.zeros(2), w)
    assert np.allclose(dof[0], body.cycles[straight, 0])
    assert np.allclose(dof[1], 0.5 * (body.cycles[straight, 0] + body.cycles[crouched, 0]))
    T = body.cycles.shape[1]
    half = body.angles(np.full(1, 2 * np.pi * 10.5 / T), w[:1])  # between samples 10 and 11
    assert np.allclose(half[0], body.cycles[straight, 10:12].mean(axis=0))
    with pytest.raises(ConfigError, match="unknown style 'moonwalk'"):
        body.style_index("moonwalk")


def test_body_stands_on_the_floor_and_turns_with_the_heading(body):
    w = np.zeros((1, len(body.styles)))
    w[0, body.style_index("straight")] = 1.0
    dof = body.angles(np.array([1.0]), w)
    floor = np.array([[2.0, -3.0]])
    at0 = body.positions(dof, floor, np.zeros(1))[0]
    turned = body.positions(dof, floor, np.array([np.pi / 2]))[0]
    assert at0[:, 1].min() == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(at0[0, [0, 2]], floor[0])
    rot = axis_angle_matrix("Y", np.pi / 2)
    assert np.allclose(turned - turned[0], (at0 - at0[0]) @ rot.T, atol=1e-9)


def test_crowd_records_what_the_renderer_needs(body):
    S = len(body.styles)
    w = np.zeros((2, S))
    w[:, body.style_index("straight")] = 1.0
    c = Crowd(
        positions=np.array([[0.0, 0.0], [0.0, 2.0]]),
        headings=np.zeros(2),
        goals=np.array([[5.0, 0.0], [5.0, 2.0]]),
        style_weights=w,
        period_s=body.period_s,
        speed_m_s=body.speed_m_s,
        dt=1 / 60,
        phase0=np.zeros(2),
        body=body,
    )
    rec = c.run(1.0, record_every=2)
    J, D = body.skeleton.n_joints, len(body.dof_labels)
    assert rec.positions.shape == (31, 2, J, 3) and rec.positions.dtype == np.float32
    assert rec.angles.shape == (31, 2, D)
    assert rec.roots.shape == (31, 2, 3) and rec.phases.shape == (31, 2)
    assert np.allclose(np.diff(rec.times), 2 / 60)
    assert np.all(rec.roots[-1, :, 0] > 0.5)  # walked towards +x
