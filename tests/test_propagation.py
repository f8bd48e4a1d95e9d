"""Foot-planted propagation (DESIGN.md 4) and the foot-skate measure, on real gait."""

from functools import cache

import numpy as np
import pandas as pd
import pytest
from synth_support import gait_cycles, gait_model

from synergy_core.body.motion import Motion
from synergy_core.dynamics.mapping import SynergyMapping
from synergy_core.io.bvh import read_bvh
from synergy_core.synthesis.generator import OnlineGenerator
from synergy_core.synthesis.propagation import foot_points, foot_skate, motion_foot_skate
from synergy_core.synthesis.recording import Recording, export

DT = 1 / 120


@pytest.fixture(scope="module")
def model():
    return gait_model()


@cache
def mapping():
    model = gait_model()
    return SynergyMapping().fit(model.sources, model.periodic)


def synthesise(model, style, seconds, n=1, **kw):
    g = OnlineGenerator(model, n, style, DT, mapping=mapping(), **kw)
    rec = Recording(g)
    pos = []
    for _ in range(int(seconds / DT)):
        pos.append(g.step()[1])
        rec.capture()
    return g, rec, np.array(pos)


def test_skate_measure_sees_a_sliding_foot():
    # ground truth: one mocap pose held still, then dragged at 0.5 m/s
    _, d = gait_cycles()
    clip = d["walker/0walk_forward"]
    F = 60
    rot = np.broadcast_to(clip.rotations[:1], (F,) + clip.rotations.shape[1:]).copy()
    root = np.broadcast_to(clip.root_positions[:1], (F, 3)).copy()
    still = Motion(clip.skeleton, 30.0, root, rot)
    assert motion_foot_skate(still).mean_m_s == pytest.approx(0.0, abs=1e-12)
    root[:, 0] += 0.5 * np.arange(F) / 30.0
    dragged = Motion(clip.skeleton, 30.0, root, rot)
    s = motion_foot_skate(dragged)
    assert s.mean_m_s == pytest.approx(0.5, rel=1e-9)
    assert s.p95_m_s == pytest.approx(0.5, rel=1e-9)


def test_synthesised_walking_skates_no_more_than_the_mocap(model):
    _, d = gait_cycles()
    mocap = motion_foot_skate(d["walker/0walk_forward"])
    _, rec, pos = synthesise(model, "straight", 4.0)
    synth = foot_skate(pos[:, 0], model.skeleton, 1 / DT)
    print(
        f"foot skate m/s: mocap mean {mocap.mean_m_s:.4f} p95 {mocap.p95_m_s:.4f}; "
        f"synthesised mean {synth.mean_m_s:.4f} p95 {synth.p95_m_s:.4f}"
    )
    assert synth.mean_m_s <= 1.5 * mocap.mean_m_s
    assert synth.p95_m_s <= 1.5 * mocap.p95_m_s
    # and the avatar does walk: at least half the mocap speed, at most 1.5 times
    speed = np.linalg.norm(pos[-1, 0, 0, [0, 2]] - pos[0, 0, 0, [0, 2]]) / 4.0
    clip = d["walker/0walk_forward"]
    mocap_speed = np.linalg.norm(clip.root_positions[-1, [0, 2]] - clip.root_positions[0, [0, 2]])
    mocap_speed /= (clip.n_frames - 1) / clip.fps
    assert 0.5 * mocap_speed < speed < 1.5 * mocap_speed


def test_contact_point_stays_put_while_it_bears_weight(model):
    feet = foot_points(model.skeleton)
    g = OnlineGenerator(model, 3, "straight", DT, mapping=mapping(), phase=[0.0, 0.3, 0.6])
    pos, anchors = [], []
    for _ in range(int(2.0 / DT)):
        pos.append(g.step()[1])
        # the contact point chosen from this pose is held during the next step
        anchors.append(feet[g.planter.stance, g.planter._anchor_point])
    pos = np.array(pos)
    avatars = np.arange(3)
    held = np.array(
        [pos[f + 1, avatars, anchors[f]] - pos[f, avatars, anchors[f]] for f in range(len(pos) - 1)]
    )
    assert np.abs(held[..., [0, 2]]).max() < 1e-12
    # while the whole body does move forward
    assert np.linalg.norm(pos[-1, :, 0, [0, 2]] - pos[0, :, 0, [0, 2]], axis=0).min() > 1.0
    # the lowest foot point is on the floor at every frame
    lowest = pos[:, :, feet.reshape(-1), 1].min(axis=2)
    np.testing.assert_allclose(lowest, 0.0, atol=1e-12)


def test_turning_style_turns_like_the_mocap(model):
    cs, _ = gait_cycles()
    mocap_rate = cs.table.loc[cs.table["style"] == "turn-left", "turn_rate_deg_s"].mean()
    g, rec, _ = synthesise(model, "turn-left", 5.0)
    h = rec.headings[:, 0]
    rate = np.degrees(h[-1] - h[int(1.0 / DT)]) / 4.0
    assert rate > 0  # a left turn
    assert rate == pytest.approx(mocap_rate, rel=0.35)
    g, rec, _ = synthesise(model, "straight", 5.0)
    straight = np.degrees(rec.headings[-1, 0] - rec.headings[int(1.0 / DT), 0]) / 4.0
    assert abs(straight) < 0.5 * abs(rate)


def test_pelvis_rises_and_falls_like_the_mocap(model):
    _, d = gait_cycles()
    clip = d["walker/0walk_forward"]
    mocap = np.ptp(clip.positions()[:, 0, 1])
    _, rec, pos = synthesise(model, "straight", 3.0)
    synth = np.ptp(pos[int(1 / DT) :, 0, 0, 1])
    assert synth == pytest.approx(mocap, rel=0.5)


def test_export_writes_bvh_and_csv_of_the_synthesised_world_motion(model, tmp_path):
    _, rec, pos = synthesise(model, "turn-left", 1.0)
    motion = export(rec, tmp_path / "walk.bvh", tmp_path / "walk.csv")
    np.testing.assert_allclose(motion.positions(), pos[:, 0], atol=1e-12)
    back = read_bvh(tmp_path / "walk.bvh")
    names = [n for n in motion.skeleton.names if n in back.skeleton.names]
    ours = motion.positions()[:, [motion.skeleton.index(n) for n in names]]
    theirs = back.positions()[:, [back.skeleton.index(n) for n in names]]
    np.testing.assert_allclose(theirs, ours, atol=1e-9)
    table = pd.read_csv(tmp_path / "walk.csv")
    assert list(table.columns) == ["time_s", *model.dof_labels]
    np.testing.assert_allclose(table.iloc[:, 1:].to_numpy(), rec.angles[:, 0], atol=1e-8)
