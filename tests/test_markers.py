"""Point-light marker sets on the real rigs (DeepMimic humanoid, walk-take BVH rigs)."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_core.body.markers import POINT_LIGHT_MARKERS, MarkerError, Markers, point_light_set
from synergy_core.body.skeleton import Skeleton
from synergy_core.io.datasets import load_dataset


@pytest.fixture(scope="module")
def motions():
    takes = load_dataset("walk-take")
    clips = load_dataset("deepmimic", clips=["humanoid3d_walk", "walker/0walk_forward"])
    return {**takes, **clips}


EXPECTED_JOINTS = {
    "test": {"head": "Head", "left_shoulder": "LeftArm", "right_elbow": "RightForeArm",
             "left_wrist": "LeftHand", "right_hip": "RightUpLeg", "left_knee": "LeftLeg",
             "right_ankle": "RightFoot"},
    "test3": {"head": "face", "left_shoulder": "upper_arm.L", "right_elbow": "forearm.R",
              "left_wrist": "forearm.L_end", "right_hip": "thigh.R", "left_knee": "shin.L",
              "right_ankle": "foot.R"},
    "humanoid3d_walk": {"head": "head", "left_shoulder": "left_shoulder",
                        "right_elbow": "right_elbow", "left_wrist": "left_wrist",
                        "right_hip": "right_hip", "left_knee": "left_knee",
                        "right_ankle": "right_ankle"},
}


@pytest.mark.parametrize("clip", sorted(EXPECTED_JOINTS))
def test_point_light_set_maps_every_rig(motions, clip):
    ms = point_light_set(motions[clip].skeleton)
    assert ms.labels == tuple(POINT_LIGHT_MARKERS) and len(ms.labels) == 13
    mapped = dict(zip(ms.labels, ms.joint_names, strict=True))
    for label, joint in EXPECTED_JOINTS[clip].items():
        assert mapped[label] == joint
    assert len(set(ms.joint_names)) == 13


@pytest.mark.parametrize("clip", ["test", "test3", "humanoid3d_walk", "walker/0walk_forward"])
def test_markers_are_anatomically_placed(motions, clip):
    """Left markers lie on the body's left (feet point forward), the head on top."""
    motion = motions[clip]
    ms = point_light_set(motion.skeleton)
    p = ms.markers(motion).positions
    assert p.shape == (motion.n_frames, 13, 3)

    def at(label):
        return p[:, ms.labels.index(label)]

    joints = motion.positions()
    forward = np.zeros((motion.n_frames, 3))  # the feet point forward
    for side in ("left", "right"):
        ankle = ms.joints[ms.labels.index(f"{side}_ankle")]
        children = motion.skeleton.children(ankle)
        toe = children[np.argmax(np.linalg.norm(motion.skeleton.offsets[children], axis=1))]
        forward += joints[:, toe] - joints[:, ankle]
    forward[:, 1] = 0.0
    left = np.cross([0.0, 1.0, 0.0], forward)
    for side in ("hip", "shoulder", "knee"):
        across = at(f"left_{side}") - at(f"right_{side}")
        assert np.mean(np.sum(across * left, axis=1) > 0) > 0.95, side
    height = p[..., 1]
    assert np.all(at("head")[:, 1] >= np.max(height[:, 7:], axis=1))  # above hips, knees, ankles
    assert np.mean(at("left_knee")[:, 1] > at("left_ankle")[:, 1]) > 0.95


def test_positions_vectorised_over_avatars(motions):
    motion = motions["walker/0walk_forward"]
    ms = point_light_set(motion.skeleton)
    joints = np.stack([motion.positions(), motion.positions() + 1.0])  # (2 avatars, F, J, 3)
    out = ms.positions(joints)
    assert out.shape == (2, motion.n_frames, 13, 3)
    np.testing.assert_allclose(out[1] - out[0], 1.0)
    np.testing.assert_array_equal(out[0, :, 2], joints[0, :, ms.joints[2]])


def _chain_rig(names):
    n = len(names)
    return Skeleton(names=tuple(names), parents=np.arange(-1, n - 1), offsets=np.ones((n, 3)))


def test_unmappable_rig_names_the_missing_markers():
    rig = _chain_rig(["Hips", "Spine", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot"])
    with pytest.raises(MarkerError) as info:
        point_light_set(rig)
    message = str(info.value)
    for label in ("left_shoulder", "right_hip", "right_ankle"):
        assert label in message
    assert "left_hip," not in message and "LeftUpLeg" in message  # lists the rig's joints


def test_overrides():
    names = ["pelvis", "chest", "skull", "lclav", "lhum", "lrad", "lhand", "rhum", "rrad", "rhand",
             "lfem", "ltib", "ltal", "rfem", "rtib", "rtal"]
    rig = _chain_rig(names)
    labels = list(POINT_LIGHT_MARKERS)
    overrides = dict(zip(labels, ["skull", "lhum", "rhum", "lrad", "rrad", "lhand", "rhand",
                                  "lfem", "rfem", "ltib", "rtib", "ltal", "rtal"], strict=True))
    ms = point_light_set(rig, overrides=overrides)
    assert ms.joint_names == tuple(overrides.values())
    with pytest.raises(MarkerError, match="no joint named 'nose'"):
        point_light_set(rig, overrides={**overrides, "head": "nose"})
    with pytest.raises(MarkerError, match="unknown markers tail"):
        point_light_set(rig, overrides={"tail": "pelvis"})


def test_markers_validation_and_gaps():
    pos = np.zeros((4, 2, 3))
    pos[1:3, 1] = np.nan
    m = Markers(("a", "b"), pos, 100.0)
    assert m.gaps == {"a": 0, "b": 2}
    assert m.duration == 0.04 and m.marker("b").shape == (4, 3)
    with pytest.raises(KeyError, match="no marker 'c'"):
        m.marker("c")
    with pytest.raises(MarkerError, match="shape"):
        Markers(("a",), pos, 100.0)
    with pytest.raises(MarkerError, match="repeated: a"):
        Markers(("a", "a"), pos, 100.0)
    with pytest.raises(MarkerError, match="fps"):
        Markers(("a", "b"), pos, 0.0)
