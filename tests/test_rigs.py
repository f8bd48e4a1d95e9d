"""Joint maps of every common rig: real files of seven conventions (five of them walking),
renamed real takes for rigs with no public file, and the geometry rules on meaningless
joint names."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from synergy_core.body.anatomy import CORE_ROLES, _strip, name_roles, split_side
from synergy_core.body.gait import cycle_table
from synergy_core.body.jointmap import attach_roles
from synergy_core.body.markers import LEG_MARKERS, POINT_LIGHT_MARKERS, point_light_set
from synergy_core.errors import SynergyError
from synergy_core.io.datasets import load_motions

# (dataset, clip, frames used) of real files from registry packages
REAL = {
    "deepmimic": ("deepmimic", "walker/0walk_forward", None),
    "long take": ("walk-take", "test", 1800),
    "CMU ASF/AMC": ("asf-amc", "test", None),
    "Plug-in Gait C3D": ("plug-in-gait", "dynamic", None),
    "Isaac Lab AMP humanoid": ("amp-humanoid", "humanoid_walk", None),
    "Mixamo BVH": ("bvh-rigs", "test_freebvh", None),
    "mocapbank BVH": ("bvh-rigs", "test_mocapbank", None),
    "standing take": ("walk-take", "test3", 600),
}
WALKING = ("deepmimic", "long take", "CMU ASF/AMC", "Plug-in Gait C3D",
           "Isaac Lab AMP humanoid")
LEGS_ONLY = ("Plug-in Gait C3D",)  # a lower-body marker set: no arms, no head


@pytest.fixture(scope="module")
def real():
    out = {}
    for label, (dataset, clip, frames) in REAL.items():
        motion = load_motions(dataset)[clip]
        out[label] = motion if frames is None else motion.slice(0, frames)
    return out


def _joints(motion) -> dict[str, str]:
    return {role: joint for role, (joint, _) in motion.skeleton.roles.items()}


@pytest.mark.parametrize("label", list(REAL))
def test_real_rig_maps_by_name_and_point_lights(real, label):
    motion = real[label]
    legs_only = label in LEGS_ONLY
    roles = motion.skeleton.roles
    body = [r for r in CORE_ROLES if not legs_only or r in LEG_MARKERS]
    assert all(roles[r][1] == "name" for r in body), roles
    markers = point_light_set(motion.skeleton).markers(motion)
    assert markers.labels == (LEG_MARKERS if legs_only else tuple(POINT_LIGHT_MARKERS))
    pos = markers.positions
    top = pos[:, markers.labels.index("left_hip" if legs_only else "head")]
    ankles = pos[:, [markers.labels.index(f"{s}_ankle") for s in ("left", "right")]]
    # head (hips) high above the feet
    assert np.median(top[:, 1] - ankles[..., 1].min(axis=1)) > (0.7 if legs_only else 0.9)
    left = markers.labels.index("left_hip")
    right = markers.labels.index("right_hip")
    width = np.linalg.norm(pos[:, left] - pos[:, right], axis=-1)
    assert 0.1 < np.median(width) < 0.45


@pytest.mark.parametrize("label", WALKING)
def test_real_walking_reaches_gait_cycles(real, label):
    table = cycle_table({label: real[label]})
    assert len(table) >= 1
    assert table["period_s"].between(0.7, 2.0).all()
    assert table["speed_m_s"].between(0.3, 2.0).all()
    assert table["knee_flexion_min_deg"].between(0.0, 40.0).all()


def test_gait_lab_trial_has_one_stride_per_foot(real):
    trial = real["Plug-in Gait C3D"]
    for side, start in (("right", 0.24), ("left", 0.80)):
        table = cycle_table({"c3d": trial}, side=side)
        assert len(table) == 1
        np.testing.assert_allclose(table["start_s"], start, atol=0.02)
        np.testing.assert_allclose(table["period_s"], 1.115, atol=0.02)
        np.testing.assert_allclose(table["speed_m_s"], 1.21, atol=0.03)
    # cut before the left foot's second strike: the right stride stands alone, no gait
    with pytest.raises(SynergyError, match="no gait cycle"):
        cycle_table({"c3d": trial.slice(0, 170)})


def test_asf_amc_walk_is_slow_straight_walking(real):
    table = cycle_table({"cmu": real["CMU ASF/AMC"]})
    assert len(table) == 4
    assert set(table["style"]) == {"straight"}
    np.testing.assert_allclose(table["period_s"].median(), 1.66, atol=0.05)


@pytest.mark.parametrize("label", list(REAL))
def test_geometry_on_meaningless_names_finds_the_name_roles(real, label):
    motion = real[label]
    by_name = {r: motion.skeleton.index(j) for r, j in _joints(motion).items()}
    names = tuple(f"j{k}" for k in range(motion.skeleton.n_joints))
    anonymous = replace(motion, skeleton=replace(motion.skeleton, names=names, roles=None))
    assert name_roles(anonymous.skeleton) == {"pelvis": 0}
    mapped = attach_roles(anonymous).skeleton.roles
    by_geometry = {r: int(j[1:]) for r, (j, m) in mapped.items()}
    assert {m for r, (_, m) in mapped.items() if r != "pelvis"} == {"geometry"}
    assert {r: by_geometry.get(r) for r in by_name} == by_name


# rig conventions with no public file in a registry package: their joint names for the
# long take's rig (left side; right side mirrored), so the real take walks under them
_LEFT = ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToe", "LeftShoulder", "LeftArm",
         "LeftForeArm", "LeftHand")
CONVENTIONS = {
    "Mixamo": dict(zip(("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head") + _LEFT, (
        "mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2",
        "mixamorig:Neck", "mixamorig:Head", "mixamorig:LeftUpLeg", "mixamorig:LeftLeg",
        "mixamorig:LeftFoot", "mixamorig:LeftToeBase", "mixamorig:LeftShoulder",
        "mixamorig:LeftArm", "mixamorig:LeftForeArm", "mixamorig:LeftHand"), strict=True)),
    "Mixamo without namespace": dict(zip(_LEFT, ("LeftUpLeg", "LeftLeg", "LeftFoot",
        "LeftToeBase", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"), strict=True)),
    "Xsens MVN": dict(zip(("Hips", "Spine", "Spine1", "Spine2") + _LEFT, (
        "Pelvis", "L5", "L3", "T8", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe",
        "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand"), strict=True)),
    "Rokoko": dict(zip(("Spine", "Spine1", "Spine2") + _LEFT, (
        "Spine1", "Spine2", "Spine3", "LeftThigh", "LeftShin", "LeftFoot", "LeftToe",
        "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"), strict=True)),
    "OptiTrack Motive": dict(zip(("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head") + _LEFT,
        tuple("Skeleton1_" + n for n in ("Hip", "Ab", "Chest", "UpperChest", "Neck", "Head",
              "LThigh", "LShin", "LFoot", "LToe", "LShoulder", "LUArm", "LFArm", "LHand")),
        strict=True)),
    "Blender Rigify": dict(zip(("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head") + _LEFT,
        ("DEF-spine", "DEF-spine.001", "DEF-spine.002", "DEF-spine.003", "DEF-spine.004",
         "DEF-spine.006", "DEF-thigh.L", "DEF-shin.L", "DEF-foot.L", "DEF-toe.L",
         "DEF-shoulder.L", "DEF-upper_arm.L", "DEF-forearm.L", "DEF-hand.L"), strict=True)),
    "SMPL / SMPL-X": dict(zip(("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head") + _LEFT,
        ("pelvis", "spine1", "spine2", "spine3", "neck", "head", "left_hip", "left_knee",
         "left_ankle", "left_foot", "left_collar", "left_shoulder", "left_elbow",
         "left_wrist"), strict=True)),
    "Vicon Plug-in Gait": dict(zip(("Hips", "Spine", "Spine1", "Spine2") + _LEFT,
        ("Pelvis", "Lumbar", "Thorax", "UpperThorax", "LFemur", "LTibia", "LFoot", "LToes",
         "LClavicle", "LHumerus", "LRadius", "LHand"), strict=True)),
    "3ds Max Biped": dict(zip(("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head") + _LEFT,
        ("Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Spine2", "Bip01 Neck",
         "Bip01 Head", "Bip01 L Thigh", "Bip01 L Calf", "Bip01 L Foot", "Bip01 L Toe0",
         "Bip01 L Clavicle", "Bip01 L UpperArm", "Bip01 L Forearm", "Bip01 L Hand"),
        strict=True)),
}


def _mirror(name: str) -> str:
    for a, b in (("mixamorig:Left", "mixamorig:Right"), ("Left", "Right"), ("left_", "right_"),
                 (".L", ".R"), (" L ", " R "), ("Skeleton1_L", "Skeleton1_R")):
        if a in name:
            return name.replace(a, b)
    return "R" + name[1:] if name[:1] == "L" and name[1:2].isupper() else name


def _renamed(motion, convention: dict[str, str]):
    table = dict(convention)
    table |= {_mirror(k): _mirror(v) for k, v in convention.items() if _mirror(k) != k}
    names = []
    for name in motion.skeleton.names:
        base, end = (name[:-4], "_end") if name.endswith("_end") else (name, "")
        names.append(table.get(base, base) + end)
    sk = replace(motion.skeleton, names=tuple(names), roles=None)
    return replace(motion, skeleton=sk, name=motion.name)


@pytest.fixture(scope="module")
def take(walk_take):
    motion = walk_take.slice(0, 1800)
    return attach_roles(motion), cycle_table({"take": motion})


@pytest.mark.parametrize("convention", list(CONVENTIONS))
def test_rig_names_on_a_real_take(take, convention):
    original, cycles = take
    motion = attach_roles(_renamed(original, CONVENTIONS[convention]))
    want = {r: original.skeleton.index(j) for r, j in _joints(original).items()}
    got = {r: motion.skeleton.index(j) for r, (j, m) in motion.skeleton.roles.items()
           if m == "name"}
    assert {r: got.get(r) for r in want} == want
    table = cycle_table({"take": motion})
    np.testing.assert_array_equal(table["start_s"], cycles["start_s"])
    np.testing.assert_allclose(table["knee_flexion_min_deg"], cycles["knee_flexion_min_deg"])
    assert point_light_set(motion.skeleton).joints.tolist() == point_light_set(
        original.skeleton).joints.tolist()


@pytest.mark.parametrize(
    "name, reading",
    [
        ("mixamorig:LeftUpLeg", ("left", "upleg")),
        ("lfemur", ("left", "femur")),
        ("LHipJoint", ("left", "hipjoint")),
        ("thigh.R", ("right", "thigh")),
        ("HipLeft", ("left", "hip")),
        ("r_knee", ("right", "knee")),
        ("lowerback", (None, "lowerback")),
        ("Radius", (None, "radius")),
    ],
)
def test_side_and_part_words(name, reading):
    assert split_side(_strip(name, ""))[0] == reading
