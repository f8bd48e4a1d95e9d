"""Delay-ambiguity removal (eq. 5.3) before interpolating styles."""

from __future__ import annotations

import numpy as np

from synergy_core.demixing.ambiguity import remove_delay_ambiguity, subperiods
from synergy_core.demixing.shifts import mix

T = 100
t = np.arange(T)
omega = 2 * np.pi / T


def test_subperiod_of_nearly_periodic_sources():
    sources = np.stack([
        np.cos(omega * t),
        np.cos(2 * omega * t) + 0.2 * np.cos(omega * t + 0.4),
        np.cos(3 * omega * t) + 0.1 * np.sin(omega * t),
    ])
    assert subperiods(sources, [True, True, True]).tolist() == [1, 2, 3]
    assert subperiods(sources, [True, False, True]).tolist() == [1, 0, 3]


def test_interpolating_corrected_delays_gives_a_trajectory_between_two_styles():
    # a source nearly periodic with T/2: its delays are ambiguous by multiples of 50
    source = np.cos(2 * omega * t) + 0.25 * np.cos(omega * t + 0.5)
    source = (source / np.linalg.norm(source))[None]
    rng = np.random.default_rng(0)
    D = 12
    w_a = rng.uniform(0.5, 1.5, (D, 1))
    tau_a = rng.uniform(-8, 8, (D, 1))
    w_b, tau_b = 1.1 * w_a, tau_a + 4.0  # a similar style
    x_a = mix(source, w_a, tau_a, [True])
    x_b = mix(source, w_b, tau_b, [True])
    # the estimate of style b landed on the other, nearly equivalent, delays
    raw_b = tau_b + T / 2 * rng.choice([-1, 1], (D, 1))
    fixed_a = remove_delay_ambiguity(x_a, source, tau_a, [True])
    fixed_b = remove_delay_ambiguity(x_b, source, raw_b, [True])
    assert fixed_b.subperiods.tolist() == [2]
    assert np.all(np.abs(fixed_b.delays) <= T / 4)
    np.testing.assert_allclose(fixed_b.delays, tau_b, atol=1e-9)
    np.testing.assert_allclose(fixed_b.weights, w_b, rtol=1e-6)

    def halfway(wa, ta, wb, tb):
        return mix(source, (wa + wb) / 2, (ta + tb) / 2, [True])

    between = halfway(fixed_a.weights, fixed_a.delays, fixed_b.weights, fixed_b.delays)
    naive = halfway(w_a, tau_a, w_b, raw_b)
    gap = np.linalg.norm(x_a - x_b)
    average = (x_a + x_b) / 2
    assert np.linalg.norm(between - x_a) < gap and np.linalg.norm(between - x_b) < gap
    assert np.linalg.norm(between - average) < 0.1 * gap
    assert np.linalg.norm(naive - average) > gap  # without the correction: not in between
