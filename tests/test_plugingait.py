"""Plug-in Gait markers -> joint centres -> gait cycles and point lights.

No Plug-in Gait C3D file is in any registry package, so the markers are placed on the
joints of the real long take (ground truth: the take's own joint centres), written to a
C3D file and read back as a user's folder would be.
"""

from __future__ import annotations

import numpy as np
import pytest

from synergy_core.body.gait import cycle_table
from synergy_core.body.jointmap import attach_roles
from synergy_core.body.markers import Markers, point_light_set
from synergy_core.errors import DataFormatError
from synergy_core.io import plugingait as pig
from synergy_core.io.c3d import write_c3d
from synergy_core.io.datasets import load_motions

ROLE_OF = {"LFemur": "left_hip", "RTibia": "right_knee", "LFoot": "left_ankle",
           "RHumerus": "right_shoulder", "LRadius": "left_elbow", "RHand": "right_wrist",
           "Head": "head", "LToes": "left_toe"}


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _across(v, axis):
    return _unit(v - np.sum(v * axis, -1, keepdims=True) * axis)


def place_markers(motion, leg_length: float) -> Markers:
    """Plug-in Gait markers whose joint centres (by the model's rules) are the motion's."""
    P = motion.positions()
    sk = motion.skeleton
    J = {role: P[:, sk.index(joint)] for role, (joint, _) in sk.roles.items()}
    r, L = pig.MARKER_RADIUS_M, leg_length
    left = _unit(J["left_hip"] - J["right_hip"])
    up = _across(J["neck"] - 0.5 * (J["left_hip"] + J["right_hip"]), left)
    fwd = np.cross(left, up)
    C = (0.115 * L * 1000 - 15.3) / 1000
    x_dis = (0.1288 * L * 1000 - 48.56) / 1000
    x = C * np.cos(0.5) * np.sin(0.314) - (x_dis + r) * np.cos(0.314)
    z = -C * np.cos(0.5) * np.cos(0.314) - (x_dis + r) * np.sin(0.314)
    half = np.linalg.norm(J["left_hip"] - J["right_hip"], axis=-1, keepdims=True) / 2
    origin = 0.5 * (J["left_hip"] + J["right_hip"]) - x * fwd - z * up
    aa = half + C * np.sin(0.5)
    m = {"LASI": origin + aa * left, "RASI": origin - aa * left,
         "LPSI": origin - 0.16 * fwd + 0.05 * left, "RPSI": origin - 0.16 * fwd - 0.05 * left}
    width = pig.WIDTH_PER_LEG_LENGTH
    for s, sign, side in (("L", 1.0, "left"), ("R", -1.0, "right")):
        hip, knee, ankle = J[f"{side}_hip"], J[f"{side}_knee"], J[f"{side}_ankle"]
        lat_k, lat_a = _across(sign * left, _unit(hip - knee)), _across(sign * left,
                                                                           _unit(knee - ankle))
        m[f"{s}KNE"] = knee + (width["knee"] * L / 2 + r) * lat_k
        m[f"{s}THI"] = hip + 0.6 * (knee - hip) + 0.09 * lat_k
        m[f"{s}ANK"] = ankle + (width["ankle"] * L / 2 + r) * lat_a
        m[f"{s}TIB"] = knee + 0.6 * (ankle - knee) + 0.08 * lat_a
        m[f"{s}TOE"] = J[f"{side}_toe"]
        m[f"{s}HEE"] = ankle - 0.08 * _unit(J[f"{side}_toe"] - ankle) - 0.03 * up
    thorax = J["neck"]
    m["C7"], m["CLAV"] = thorax - 0.07 * fwd, thorax + 0.07 * fwd
    for a, sa in (("F", 1.0), ("B", -1.0)):
        for s, sign in (("L", 1.0), ("R", -1.0)):
            m[f"{s}{a}HD"] = J["head"] + sa * 0.08 * fwd + sign * 0.07 * left
    trunk_up = _unit(thorax - origin)
    for s, side in (("L", "left"), ("R", "right")):
        sho, elb, wri = J[f"{side}_shoulder"], J[f"{side}_elbow"], J[f"{side}_wrist"]
        m[f"{s}SHO"] = sho + (pig.SHOULDER_OFFSET_M + r) * trunk_up
        m[f"{s}WRA"], m[f"{s}WRB"] = wri + 0.03 * fwd, wri - 0.03 * fwd
        medial = _across(thorax - elb, _unit(sho - wri))
        m[f"{s}ELB"] = elb - (width["elbow"] * L / 2 + r) * medial
    labels = tuple(m)
    return Markers(labels, np.stack([m[k] for k in labels], axis=1), motion.fps, name="walk")


@pytest.fixture(scope="module")
def take(walk_take):
    return attach_roles(walk_take.slice(0, 1800))


@pytest.fixture(scope="module")
def leg_length(take):
    P, sk = take.positions(), take.skeleton
    hip, knee, ankle = (P[:, sk.index(n)] for n in ("LeftUpLeg", "LeftLeg", "LeftFoot"))
    return float(np.median(np.linalg.norm(hip - knee, axis=-1)
                           + np.linalg.norm(knee - ankle, axis=-1))) + 0.08


def test_joint_centres_recover_the_take(take, leg_length):
    markers = place_markers(take, leg_length)
    assert pig.is_plug_in_gait(markers.labels)
    centres = pig.joint_centres(markers, leg_length_m=leg_length)
    estimated = pig.joint_centres(markers)  # leg length estimated from the markers
    P, sk = take.positions(), take.skeleton
    for joint, role in ROLE_OF.items():
        truth = P[:, sk.index(sk.roles[role][0])]
        np.testing.assert_allclose(centres[joint], truth, atol=1e-9)
        assert np.abs(estimated[joint] - truth).max() < 0.005


def test_c3d_folder_reaches_cycles_and_point_lights(take, leg_length, tmp_path):
    write_c3d(place_markers(take, leg_length), tmp_path / "walk.c3d")
    (motion,) = load_motions(tmp_path).values()
    assert motion.provenance["joint_centres"] == "plug-in gait"
    assert {m for _, m in motion.skeleton.roles.values()} == {"name"}
    want, got = cycle_table({"take": take}), cycle_table({"c3d": motion})
    # heel strikes from the heel marker, not the take's ankle: within one frame
    np.testing.assert_allclose(got["start_s"], want["start_s"], atol=1.01 / take.fps)
    np.testing.assert_array_equal(got["style"], want["style"])
    # speed of the pelvis origin (mid-ASIS), not of the take's hip joint
    np.testing.assert_allclose(got["speed_m_s"], want["speed_m_s"], rtol=0.08)
    np.testing.assert_allclose(got["knee_flexion_min_deg"], want["knee_flexion_min_deg"],
                               atol=6.0)
    dots = point_light_set(motion.skeleton).markers(motion).positions
    truth = point_light_set(take.skeleton).markers(take).positions
    assert np.abs(dots - truth).max() < 0.01


def test_incomplete_marker_set_is_refused(take, leg_length):
    markers = place_markers(take.slice(0, 10), leg_length)
    keep = [k for k, label in enumerate(markers.labels) if label != "LTHI"]
    cut = Markers(tuple(markers.labels[k] for k in keep), markers.positions[:, keep], 30.0,
                  name="cut")
    assert not pig.is_plug_in_gait(cut.labels)
    with pytest.raises(DataFormatError, match="cut: not a Plug-in Gait marker set; missing LTHI"):
        pig.markers_to_motion(cut)
