import numpy as np
import pytest

from synergy_core.body.gait import (
    CYCLE_COLUMNS,
    angles_to_motion,
    cycle_set,
    detect_cycles,
    dof_angles,
    heading,
    one_shot_trial,
)
from synergy_core.demixing.learning import DEEPMIMIC_GAIT

WALK_CLIPS = [c for c in DEEPMIMIC_GAIT if c != "humanoid3d_run"]


@pytest.fixture(scope="module")
def cycles(gait_clips):
    return cycle_set(gait_clips)


def test_walk_cycles_plausible(cycles):
    t = cycles.table
    walk = t[t["clip"].isin(WALK_CLIPS)]
    assert len(walk) == len(WALK_CLIPS)
    assert walk["period_s"].between(1.2, 1.35).all(), walk
    straight = walk[walk["style"] == "straight"]
    assert set(straight["clip"]) == {"walker/0walk_forward", "humanoid3d_walk"}
    assert straight["speed_m_s"].between(0.8, 1.2).all()
    assert walk["speed_m_s"].between(0.65, 1.2).all()
    assert list(t.columns[: len(CYCLE_COLUMNS)]) == CYCLE_COLUMNS


def test_turn_direction_labels(cycles):
    t = cycles.table.set_index("clip")
    for clip in ("walker/turn_left0", "walker/turn_left1"):
        assert t.loc[clip, "style"] == "turn-left" and t.loc[clip, "turn_rate_deg_s"] > 12
    for clip in ("walker/turn_right0", "walker/turn_right1"):
        assert t.loc[clip, "style"] == "turn-right" and t.loc[clip, "turn_rate_deg_s"] < -12
    assert t.loc["humanoid3d_run", "style"] == "run"


def test_knees_half_a_cycle_apart(cycles):
    """Knee flexion of the left leg lags the right one by about T/2."""
    T = cycles.T
    for n, clip in enumerate(cycles.table["clip"]):
        if clip not in WALK_CLIPS:
            continue
        right = cycles.angles[n, :, cycles.dof_labels.index("right_knee.z")]
        left = cycles.angles[n, :, cycles.dof_labels.index("left_knee.z")]
        xc = [np.dot(right - right.mean(), np.roll(left, -k) - left.mean()) for k in range(T)]
        lag = int(np.argmax(xc))
        assert abs(lag - T / 2) <= 0.1 * T, (clip, lag)


def test_hinge_axes_dropped_and_shape(cycles):
    assert cycles.angles.shape == (len(cycles.table), cycles.T, len(cycles.dof_labels))
    assert "right_knee.x" not in cycles.dof_labels and "right_knee.z" in cycles.dof_labels
    assert np.all(np.isfinite(cycles.angles))


def test_non_gait_clips_give_no_cycles(deepmimic):
    for clip in (
        "humanoid3d_dance_a",
        "humanoid3d_dance_b",
        "humanoid3d_crawl",
        "humanoid3d_cartwheel",
        "humanoid3d_backflip",
        "humanoid3d_jump",
        "humanoid3d_roll",
        "humanoid3d_spin",
    ):
        assert detect_cycles(deepmimic[clip]) == [], clip


def test_dof_round_trip(deepmimic):
    m = deepmimic["walker/turn_left0"]
    dof = dof_angles(m)
    back = angles_to_motion(
        dof, m.skeleton, m.fps, root_positions=m.root_positions, headings=heading(m)
    )
    np.testing.assert_allclose(back.rotations, m.rotations, atol=1e-9)
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-9)


def test_one_shot_keeps_start_and_end(deepmimic, cycles):
    m = deepmimic["humanoid3d_punch"]
    trial = one_shot_trial(m, 100, cycles.dof_labels)
    full = dof_angles(m, cycles.dof_labels)
    assert trial.shape == (100, len(cycles.dof_labels))
    np.testing.assert_allclose(trial[0], full[0])
    np.testing.assert_allclose(trial[-1], full[-1])


def test_long_take_cycles(walk_take):
    cs = cycle_set({"test": walk_take})
    t = cs.table
    assert len(t) > 60
    styles = set(t["style"])
    assert {"straight", "turn-left", "turn-right", "slow-crouched"} <= styles, t[
        "style"
    ].value_counts()
    straight = t[t["style"] == "straight"]
    assert straight["period_s"].median() == pytest.approx(1.3, abs=0.1)
    assert straight["speed_m_s"].median() == pytest.approx(1.0, abs=0.2)
    assert straight["turn_rate_deg_s"].abs().max() <= 12
    crouched = t[t["style"] == "slow-crouched"]
    knee = "knee_flexion_min_deg"
    assert crouched[knee].median() > straight[knee].median() + 10
    assert crouched["speed_m_s"].median() < straight["speed_m_s"].median() - 0.1
    assert crouched["period_s"].median() > straight["period_s"].median()
