"""Synthesised walking on the default model: straight walks straight, turns turn as
recorded, and running leaves the floor (ballistic flight)."""

import numpy as np
import pytest

from synergy_core.crowd.build import synergy_model
from synergy_core.synthesis.flight import GRAVITY
from synergy_core.synthesis.generator import OnlineGenerator

DT = 1 / 120


@pytest.fixture(scope="module")
def model():
    return synergy_model("quick")  # learned from the default dataset (DeepMimic)


def walk(model, style: str, seconds: float, **kwargs):
    """Heading (F,), flight flags (F,) and root translation (F, 3) of one walker."""
    gen = OnlineGenerator(model, 1, style, DT, **kwargs)
    heading, flying, root = [], [], []
    for _ in range(round(seconds / DT)):
        gen.step()
        heading.append(gen.planter.heading[0])
        flying.append(gen.planter.flying[0])
        root.append(gen.planter.translation[0].copy())
    return np.array(heading), np.array(flying), np.array(root)


def test_a_straight_walk_of_20_s_turns_at_most_2_deg_per_s(model):
    heading, _, root = walk(model, "straight", 20.0)
    assert np.degrees(abs(heading[-1] - heading[0])) / 20.0 <= 2.0
    raw, _, _ = walk(model, "straight", 20.0, correct_heading=False)
    assert np.degrees(abs(raw[-1] - raw[0])) / 20.0 > 2.0  # what the correction removes
    recorded = model.provenance["turn_rate_deg_s"]["straight"]
    assert abs(recorded) < 12.0  # labelled straight: its wander is not part of the style
    speed = np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]]) / 20.0
    assert speed == pytest.approx(0.98, rel=0.1)  # the recorded straight walks: 0.98 m/s


@pytest.mark.parametrize("style", ["turn-left", "turn-right"])
def test_turning_styles_turn_at_their_recorded_rate(model, style):
    heading, _, _ = walk(model, style, 6.0)
    rate = np.degrees(heading[-1] - heading[0]) / 6.0
    assert rate == pytest.approx(model.provenance["turn_rate_deg_s"][style], abs=3.0)


def test_running_has_a_ballistic_flight_phase_and_walking_none(model):
    _, flying, root = walk(model, "run", 5.0)
    flying, root = flying[120:], root[120:]  # after the first second
    period = float(model.period_s[model.style_index("run")])
    take_offs = np.flatnonzero(flying[1:] & ~flying[:-1]) + 1
    landings = np.flatnonzero(~flying[1:] & flying[:-1]) + 1
    assert 0.2 < flying.mean() < 0.8
    steps = 2 * 4.0 / period
    assert steps - 1 <= len(take_offs) <= 3 * steps  # every step has a flight
    # in flight the root falls freely: second differences of its height are -g dt^2
    flights = [(a, landings[landings > a][0]) for a in take_offs if (landings > a).any()]
    start, end = max(flights, key=lambda f: f[1] - f[0])
    y = root[start:end, 1]
    assert len(y) > 5
    assert np.allclose(np.diff(y, 2), -GRAVITY * DT * DT, rtol=1e-6)
    _, walking, _ = walk(model, "straight", 5.0)
    assert not walking.any()
