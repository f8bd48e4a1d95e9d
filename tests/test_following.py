"""Distance-frequency following (thesis 2.5): m > 0 converges, m < 0 diverges."""

import numpy as np
import pytest

from synergy_core.crowd.following import (
    DistanceFrequencyCoupling,
    FollowingError,
    constant_profile,
    father_son,
    propagation_profile,
    simulate_following,
)

OMEGA = 2 * np.pi / 1.2
P = 0.2  # m per radian of gait phase


@pytest.fixture(scope="module")
def walk_cycle(deepmimic):
    return deepmimic["walker/0walk_forward"]


@pytest.mark.parametrize("m", [0.8, -0.8])
def test_linear_kinematics_gap_is_exponential_at_rate_m_p(m):
    # 2.41: with g = P and a leader at P omega0 the gap obeys d' = -m P d.
    coupling = DistanceFrequencyCoupling(OMEGA, m)
    run = simulate_following(coupling, OMEGA, constant_profile(P), constant_profile(P),
                             np.array([0.5, 1.5]), duration_s=8.0)
    gap = run.gap
    np.testing.assert_allclose(gap, gap[:1] * np.exp(-m * P * run.t)[:, None], rtol=1e-6)
    assert coupling.contracting is (m > 0)


def test_negative_gain_ends_walking_backwards():
    coupling = DistanceFrequencyCoupling(OMEGA, -2.0)
    run = simulate_following(coupling, OMEGA, constant_profile(P), constant_profile(P), 1.0,
                             duration_s=6.0)
    assert run.omega[-1, 0] < 0  # the follower's gait runs backwards
    assert run.follower_z[-1, 0] < run.follower_z[len(run.t) // 2, 0]


def test_diverging_linear_following_stops_with_a_clear_error():
    coupling = DistanceFrequencyCoupling(OMEGA, -5.0)
    with pytest.raises(FollowingError, match="diverges"):
        simulate_following(coupling, OMEGA, constant_profile(P), constant_profile(P), 1.0,
                           duration_s=60.0)


def test_sigmoid_coupling_slope_and_saturation():
    c = DistanceFrequencyCoupling(OMEGA, 1.5, xi="sigmoid", d_sat=0.4)
    d = np.array([-5.0, -1e-4, 0.0, 1e-4, 5.0])
    np.testing.assert_allclose(c.xi_of(d)[[0, -1]], [-1.5 * 0.4, 1.5 * 0.4], rtol=1e-6)
    np.testing.assert_allclose(c.xi_slope(d)[2], 1.5)
    assert np.all(c.xi_slope(d) > 0)
    h = 1e-6
    np.testing.assert_allclose((c.xi_of(d + h) - c.xi_of(d - h)) / (2 * h), c.xi_slope(d),
                               rtol=1e-5, atol=1e-9)


def test_real_gait_profile_has_two_steps_per_cycle(walk_cycle):
    g = propagation_profile(walk_cycle)
    period = (len(walk_cycle.root_positions) - 1) / walk_cycle.fps
    distance = walk_cycle.root_positions[-1, [0, 2]] - walk_cycle.root_positions[0, [0, 2]]
    assert g.mean * 2 * np.pi == pytest.approx(np.linalg.norm(distance), rel=0.02)
    speed = g.values * 2 * np.pi / period
    assert 0.5 < speed.mean() < 1.5  # a walk, m/s
    spectrum = np.abs(np.fft.rfft(speed - speed.mean()))
    assert np.argmax(spectrum) == 2  # two steps (speed humps) per gait cycle


def _phase_integral(profile, phi):
    grid = np.linspace(0, 2 * np.pi, 2001)
    cum = np.concatenate(([0.0], np.cumsum(np.diff(grid) * 0.5 * (profile(grid[1:])
                                                                  + profile(grid[:-1])))))
    return np.interp(phi, grid, cum)


@pytest.mark.parametrize("xi", ["linear", "sigmoid"])
def test_followers_with_equal_initial_relation_converge_to_one_trajectory(walk_cycle, xi):
    # 2.45: with real nonlinear kinematics g(phi), followers with the same
    # c = G(phi0) - z0 contract onto one trajectory when xi' > 0.
    g = propagation_profile(walk_cycle)
    phi0 = np.array([0.0, 2.0, 4.0])
    z0 = -1.5 + _phase_integral(g, phi0) - _phase_integral(g, 0.0)
    for m, contracting in ((5.0, True), (-1.5, False)):
        coupling = DistanceFrequencyCoupling(OMEGA, m, xi=xi, d_sat=0.5)
        run = simulate_following(coupling, OMEGA, g, g, -z0, duration_s=10.0,
                                 follower_phase0=phi0)
        spread = np.ptp(run.follower_z, axis=1)
        if contracting:
            assert spread[-1] < 1e-3 * spread[0]
            assert abs(run.cycle_mean_gap(1.2)).max() < 0.05
        else:  # all fall behind; the linear xi also drives them apart
            assert np.all(run.gap[-1] > run.gap[0] + 1.0)
            assert spread[-1] > (2 * spread[0] if xi == "linear" else 0.5 * spread[0])


def test_father_son_keeps_up_only_with_positive_gain(walk_cycle):
    son, coupling = father_son(walk_cycle, son_scale=0.65, m=6.0, gap0=2.0, duration_s=15.0)
    period = (len(walk_cycle.root_positions) - 1) / walk_cycle.fps
    assert coupling.omega0 == pytest.approx(2 * np.pi / period / 0.65)
    assert abs(son.cycle_mean_gap(period)[0]) < 0.02
    late = son.t > son.t[-1] - 3 * period
    assert np.ptp(son.gap[late, 0]) < 0.15  # stays close, at the son's own higher cadence
    lost, _ = father_son(walk_cycle, son_scale=0.65, m=-6.0, gap0=2.0, duration_s=15.0)
    assert lost.gap[-1, 0] > 2 * lost.gap[0, 0]


def test_bad_parameters():
    with pytest.raises(FollowingError, match="xi"):
        DistanceFrequencyCoupling(OMEGA, 1.0, xi="cubic")
    with pytest.raises(FollowingError, match="d_sat"):
        DistanceFrequencyCoupling(OMEGA, 1.0, xi="sigmoid", d_sat=0.0)
    with pytest.raises(FollowingError, match="positive"):
        constant_profile(-1.0)
