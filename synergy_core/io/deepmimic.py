"""Reader for DeepMimic motion files (JSON with a ``"Frames"`` list).

Each frame holds 44 numbers (layout of pybullet's
``pybullet_envs/deep_mimic/env/humanoid_pose_interpolator.py``):

====== =====================================
index  content
====== =====================================
0      frame duration (s)
1-3    root position (m, y up)
4-7    root orientation quaternion (w, x, y, z)
8-11   chest quaternion     12-15 neck quaternion
16-19  right hip quaternion 20    right knee angle (rad, about z)
21-24  right ankle          25-28 right shoulder      29 right elbow angle
30-33  left hip             34    left knee angle
35-38  left ankle           39-42 left shoulder       43 left elbow angle
====== =====================================

The skeleton is the DeepMimic humanoid of ``pybullet_data/humanoid/humanoid.urdf``
loaded with pybullet's global scaling of 0.25 (offsets below in metres). End sites
are added for the head, wrists, heels and toes (from the URDF's collision shapes) so
that foot contact and point-light markers can be computed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from synergy_core.body.motion import Motion
from synergy_core.body.rotations import axis_angle_matrix, quat_to_matrix
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError
from synergy_core.io.plausible import check_positions

# name, parent, offset (m), end site
_JOINTS: list[tuple[str, str | None, tuple[float, float, float], bool]] = [
    ("root", None, (0.0, 0.0, 0.0), False),
    ("chest", "root", (0.0, 0.236151, 0.0), False),
    ("neck", "chest", (0.0, 0.223894, 0.0), False),
    ("head", "neck", (0.0, 0.175, 0.0), True),
    ("right_hip", "root", (0.0, 0.0, 0.084887), False),
    ("right_knee", "right_hip", (0.0, -0.421546, 0.0), False),
    ("right_ankle", "right_knee", (0.0, -0.40987, 0.0), False),
    ("right_heel", "right_ankle", (-0.0435, -0.05, 0.0), True),
    ("right_toe", "right_ankle", (0.1335, -0.05, 0.0), True),
    ("right_shoulder", "chest", (-0.02405, 0.2435, 0.18311), False),
    ("right_elbow", "right_shoulder", (0.0, -0.274788, 0.0), False),
    ("right_wrist", "right_elbow", (0.0, -0.258947, 0.0), True),
    ("left_hip", "root", (0.0, 0.0, -0.084887), False),
    ("left_knee", "left_hip", (0.0, -0.421546, 0.0), False),
    ("left_ankle", "left_knee", (0.0, -0.40987, 0.0), False),
    ("left_heel", "left_ankle", (-0.0435, -0.05, 0.0), True),
    ("left_toe", "left_ankle", (0.1335, -0.05, 0.0), True),
    ("left_shoulder", "chest", (-0.02405, 0.2435, -0.18311), False),
    ("left_elbow", "left_shoulder", (0.0, -0.274788, 0.0), False),
    ("left_wrist", "left_elbow", (0.0, -0.258947, 0.0), True),
]

# joint -> (first index in the frame, kind): kind 4 = quaternion, 1 = angle about z
_LAYOUT: dict[str, tuple[int, int]] = {
    "root": (4, 4),
    "chest": (8, 4),
    "neck": (12, 4),
    "right_hip": (16, 4),
    "right_knee": (20, 1),
    "right_ankle": (21, 4),
    "right_shoulder": (25, 4),
    "right_elbow": (29, 1),
    "left_hip": (30, 4),
    "left_knee": (34, 1),
    "left_ankle": (35, 4),
    "left_shoulder": (39, 4),
    "left_elbow": (43, 1),
}
FRAME_WIDTH = 44


def deepmimic_skeleton() -> Skeleton:
    """The DeepMimic humanoid rig (20 joints including 7 end sites)."""
    names = tuple(j[0] for j in _JOINTS)
    parents = np.array([-1 if p is None else names.index(p) for _, p, _, _ in _JOINTS])
    return Skeleton(
        names=names,
        parents=parents,
        offsets=np.array([j[2] for j in _JOINTS]),
        end_site=np.array([j[3] for j in _JOINTS]),
    )


def read_deepmimic(path: str | Path, name: str | None = None) -> Motion:
    """Read a DeepMimic motion file.

    Parameters
    ----------
    path : path-like
    name : str, optional
        Clip name; defaults to the file stem.

    Returns
    -------
    Motion
        With ``provenance["loop"]`` ``"wrap"`` (cyclic clip) or ``"none"``.

    Raises
    ------
    DataFormatError
        Naming the file and the frame when the layout is wrong.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DataFormatError(f"{path}: not a DeepMimic JSON motion file ({err})") from err
    if not isinstance(doc, dict) or "Frames" not in doc:
        raise DataFormatError(f"{path}: no 'Frames' list")
    frames = doc["Frames"]
    if not isinstance(frames, list) or len(frames) < 2:
        raise DataFormatError(f"{path}: 'Frames' must be a list of at least two frames")
    for n, frame in enumerate(frames):
        if not isinstance(frame, list) or len(frame) != FRAME_WIDTH:
            got = len(frame) if isinstance(frame, list) else type(frame).__name__
            raise DataFormatError(f"{path}: frame {n} has {got} values, expected {FRAME_WIDTH}")
    try:
        data = np.asarray(frames, dtype=float)
    except (TypeError, ValueError) as err:
        raise DataFormatError(f"{path}: non-numeric value in 'Frames' ({err})") from err
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        raise DataFormatError(f"{path}: frame {bad[0, 0]} value {bad[0, 1]} is not finite")

    durations = data[:-1, 0]
    if np.any(durations <= 0):
        raise DataFormatError(f"{path}: frame {int(np.argmax(durations <= 0))} has duration <= 0")
    fps = 1.0 / float(np.median(durations))
    if not 0.1 <= fps <= 1e4:
        raise DataFormatError(f"{path}: frame duration {1 / fps:g} s: expected 1e-4 to 10 s")
    if abs(fps - round(fps)) < 0.01:  # durations are written with 6 digits: 0.016666 is 60 fps
        fps = float(round(fps))

    skel = deepmimic_skeleton()
    F = data.shape[0]
    rot = np.broadcast_to(np.eye(3), (F, skel.n_joints, 3, 3)).copy()
    for joint, (start, kind) in _LAYOUT.items():
        j = skel.index(joint)
        if kind == 4:
            q = data[:, start : start + 4]
            if np.any(np.linalg.norm(q, axis=1) < 1e-6):
                frame = int(np.argmax(np.linalg.norm(q, axis=1) < 1e-6))
                raise DataFormatError(f"{path}: frame {frame}: zero quaternion for {joint}")
            rot[:, j] = quat_to_matrix(q)
        else:
            rot[:, j] = axis_angle_matrix("Z", data[:, start])
    return Motion(
        skeleton=skel,
        fps=fps,
        root_positions=check_positions(str(path), data[:, 1:4].copy(), fps, "the root"),
        rotations=rot,
        name=name or path.stem,
        provenance={
            "source": str(path),
            "format": "deepmimic",
            "loop": str(doc.get("Loop", "none")),
        },
    )
