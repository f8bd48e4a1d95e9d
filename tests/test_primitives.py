"""Dynamic primitives (thesis 4.2, 2.16, 4.3) and the fixed-step RK4 integrator."""

import numpy as np
import pytest

from synergy_core.dynamics.integrate import check_step, rk4_step
from synergy_core.dynamics.primitives import (
    hopf,
    limit_cycle,
    limit_cycle_period,
    point_attractor,
    point_attractor_solution,
    van_der_pol,
    van_der_pol_rate,
)
from synergy_core.errors import SynergyError


def integrate(rhs, state, dt, n, *args):
    for _ in range(n):
        state = rk4_step(rhs, state, dt, *args)
    return state


def test_rk4_is_fourth_order_on_harmonic_oscillator():
    # y'' = -w^2 y, exact solution cos(w t); error must fall ~16x when dt halves.
    w = 2.0

    def rhs(s, w):
        return np.stack((s[..., 1], -w * w * s[..., 0]), axis=-1)

    errs = []
    for n in (50, 100):
        s = integrate(rhs, np.array([1.0, 0.0]), 1.0 / n, n, w)
        errs.append(abs(s[0] - np.cos(w)))
    assert 12 < errs[0] / errs[1] < 20


def test_check_step_accepts_real_time_and_rejects_unstable():
    assert check_step(1 / 120, 2 * np.pi) == pytest.approx(2 * np.pi / 120)
    with pytest.raises(SynergyError, match="dt <="):
        check_step(0.5, 10.0)
    with pytest.raises(SynergyError, match="positive"):
        check_step(0.0, 1.0)


def test_step_rejected_by_check_really_blows_up():
    # A too-large step for a stiff linear decay y' = -lam y grows instead of decaying.
    lam = 100.0
    with pytest.raises(SynergyError):
        check_step(0.05, lam)
    y = integrate(lambda s: -lam * s, np.array([1.0]), 0.05, 20)
    assert abs(y[0]) > 1.0
    check_step(0.005, lam)
    y = integrate(lambda s: -lam * s, np.array([1.0]), 0.005, 20)
    assert abs(y[0]) < 1e-3


def test_van_der_pol_vectorised_matches_scalar_and_broadcasts_parameters():
    rng = np.random.default_rng(0)
    state = rng.normal(size=(5, 3, 2))
    omega0 = np.linspace(4.0, 8.0, 5)[:, None]
    out = van_der_pol(state, 1.5, 1.0, omega0)
    y, v = state[2, 1]
    assert out.shape == (5, 3, 2)
    assert out[2, 1, 0] == v
    assert out[2, 1, 1] == pytest.approx(-1.5 * (y * y - 1.0) * v - omega0[2, 0] ** 2 * y)


def test_velocity_coupling_and_noise_terms():
    state = np.array([[[0.0, 1.0], [0.0, 3.0], [0.0, -1.0]]])
    base = van_der_pol(state, 1.0, 1.0, 2.0)
    coupled = van_der_pol(state, 1.0, 1.0, 2.0, k=0.5, noise=np.array([0.0, 7.0, 0.0]))
    # k * sum_{m != l} (y_m' - y_l') for l = 0: 0.5 * ((3 - 1) + (-1 - 1)) = 0
    # l = 1: 0.5 * ((1 - 3) + (-1 - 3)) = -3, plus noise 7; l = 2: 0.5 * (2 + 4) = 3
    np.testing.assert_allclose(coupled[..., 1] - base[..., 1], [[0.0, 4.0, 3.0]])
    np.testing.assert_array_equal(coupled[..., 0], base[..., 0])


def test_limit_cycle_is_periodic_and_equidistant():
    zeta, a, omega0 = 2.0, 1.0, 2 * np.pi
    period = limit_cycle_period(zeta, a, omega0)
    cyc = limit_cycle(zeta, a, omega0, 200)
    assert cyc.shape == (200, 2)
    assert cyc[0, 1] == pytest.approx(0.0, abs=1e-9)
    assert cyc[0, 0] == pytest.approx(cyc[:, 0].max())
    # stepping RK4 one sample interval from sample k lands on sample k+1
    dt = period / 200
    sub = 10
    s = integrate(lambda x: van_der_pol(x, zeta, a, omega0), cyc[:-1], dt / sub, sub)
    np.testing.assert_allclose(s, cyc[1:], atol=1e-6)
    s = integrate(lambda x: van_der_pol(x, zeta, a, omega0), cyc[-1:], dt / sub, sub)
    np.testing.assert_allclose(s[0], cyc[0], atol=1e-6)
    # small damping: nearly harmonic, amplitude 2 sqrt(a), period 2 pi / omega0
    assert limit_cycle(0.1, 4.0, 3.0, 50)[:, 0].max() == pytest.approx(4.0, rel=1e-2)
    assert limit_cycle_period(0.1, 4.0, 3.0) == pytest.approx(2 * np.pi / 3.0, rel=1e-2)


def test_period_scales_with_omega0_at_fixed_zeta_ratio():
    p1 = limit_cycle_period(1.0, 1.0, 1.0)
    p3 = limit_cycle_period(3.0, 1.0, 3.0)
    assert p3 == pytest.approx(p1 / 3.0, rel=1e-7)


def test_van_der_pol_rejects_non_positive_parameters():
    with pytest.raises(SynergyError, match="zeta"):
        limit_cycle(-1.0, 1.0, 1.0, 10)


def test_van_der_pol_rate_bounds_the_frequency():
    rate = van_der_pol_rate(1.0, 1.0, 2 * np.pi)
    assert 2 * np.pi * 0.9 < rate < 2 * np.pi * 3
    assert van_der_pol_rate(1.0, 1.0, 2 * np.pi, k=2.0, n_coupled=3) == pytest.approx(rate + 6.0)


def test_hopf_converges_to_unit_circle_at_omega():
    rng = np.random.default_rng(1)
    state = rng.uniform(-2, 2, size=(64, 2))
    omega = np.full(64, 3.0)
    state = integrate(hopf, state, 0.01, 1500, omega)
    np.testing.assert_allclose(np.hypot(state[:, 0], state[:, 1]), 1.0, atol=1e-8)
    before = np.arctan2(state[:, 1], state[:, 0])
    after_state = integrate(hopf, state, 0.01, 10, omega)
    after = np.arctan2(after_state[:, 1], after_state[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (after - before))), 0.3, atol=1e-6)


def test_point_attractor_follows_closed_form_and_flips_with_u():
    u = 8.0
    t = np.linspace(-1.0, 1.0, 401)
    exact = point_attractor_solution(t, u)
    y = np.array([exact[0]])
    num = [y[0]]
    for _ in range(len(t) - 1):
        y = rk4_step(point_attractor, y, t[1] - t[0], u)
        num.append(y[0])
    np.testing.assert_allclose(num, exact, atol=1e-7)
    # the speed profile is bell-shaped with its peak u/4 at the half-way point
    speed = point_attractor(exact, u)
    assert speed.max() == pytest.approx(u / 4, rel=1e-3)
    assert abs(t[np.argmax(speed)]) < 0.01
    # at a fixed point nothing happens without the pulse; the pulse starts the movement
    assert point_attractor(np.array([1.0]), -u)[0] == 0.0
    assert point_attractor(np.array([1.0]), -u, pulse=-0.5)[0] < 0.0
