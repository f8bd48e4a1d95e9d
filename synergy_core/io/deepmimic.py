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
from synergy_core.io.plausible import check_angles, check_positions
from synergy_core.io.syntax import MAX_DEPTH, read_bytes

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
#: Longest integer read (digits): a frame value is a float; 18 digits fit a double's range.
MAX_INT_DIGITS = 18
#: Largest norm of a quaternion read (normalised on reading; the clips' lie in 0.58..1.12).
MAX_QUAT_NORM = 100.0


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


def read_deepmimic(path: str | Path, name: str | None = None, repair: bool = False) -> Motion:
    """Read a DeepMimic motion file.

    Parameters
    ----------
    path : path-like
    name : str, optional
        Clip name; defaults to the file stem.
    repair : bool
        Interpolate impossible frames (a root kilometres away, an absurd knee or elbow
        angle) and warn, instead of refusing the file (also inside
        :func:`synergy_core.io.plausible.repairing`, the commands' ``--repair``).

    Returns
    -------
    Motion
        With ``provenance["loop"]`` ``"wrap"`` (cyclic clip) or ``"none"``. Frames whose
        durations differ (``humanoid3d_roll`` has one frame of 0.032666 s among frames of
        0.016666 s) are resampled to the median duration's rate, linearly (quaternions
        normalised), and ``provenance["resampled_from"]`` holds the file's frame count.

    Raises
    ------
    DataFormatError
        Naming the file and the frame when the layout is wrong.
    """
    path = Path(path)
    doc = _load(path)
    if not isinstance(doc, dict) or "Frames" not in doc:
        raise DataFormatError(f"{path}: no 'Frames' list")
    frames = doc["Frames"]
    if not isinstance(frames, list) or len(frames) < 2:
        raise DataFormatError(f"{path}: 'Frames' must be a list of at least two frames")
    loop = doc.get("Loop", "none")
    if not isinstance(loop, str) or len(loop) > 40:
        raise DataFormatError(f"{path}: 'Loop' must be a name such as \"wrap\" or \"none\"")
    for n, frame in enumerate(frames):
        if not isinstance(frame, list) or len(frame) != FRAME_WIDTH:
            got = len(frame) if isinstance(frame, list) else type(frame).__name__
            raise DataFormatError(f"{path}: frame {n} has {got} values, expected {FRAME_WIDTH}")
        if not all(type(v) is float or type(v) is int for v in frame):  # no bool, str, list
            k, v = next((k, v) for k, v in enumerate(frame) if type(v) not in (float, int))
            shown = json.dumps(v)[:40]
            raise DataFormatError(f"{path}: frame {n} value {k} is {shown} "
                                  f"({type(v).__name__}); expected a number")  # fmt: skip
    data = np.asarray(frames, dtype=float)
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        raise DataFormatError(f"{path}: frame {bad[0, 0]} value {bad[0, 1]} is not finite")

    durations = data[:-1, 0]
    wrong = np.flatnonzero(~((durations >= 1e-4) & (durations <= 10.0)))
    if wrong.size:
        raise DataFormatError(f"{path}: frame {wrong[0]} has duration {durations[wrong[0]]:g} "
                              "s; expected 1e-4 to 10 s")  # fmt: skip
    step = float(np.median(durations))
    resampled = None
    if np.abs(durations / step - 1.0).max() > 0.01:  # frames of different durations
        resampled = data.shape[0]
        data = _resample(path, data, step)
    fps = 1.0 / step
    if abs(fps - round(fps)) < 0.01:  # durations are written with 6 digits: 0.016666 is 60 fps
        fps = float(round(fps))
    skel = deepmimic_skeleton()
    F = data.shape[0]
    hinges = [start for start, kind in _LAYOUT.values() if kind == 1]
    data[:, hinges] = np.deg2rad(check_angles(str(path), np.rad2deg(data[:, hinges]), fps,
                                              np.array(hinges), repair))  # fmt: skip
    rot = np.broadcast_to(np.eye(3), (F, skel.n_joints, 3, 3)).copy()
    for joint, (start, kind) in _LAYOUT.items():
        j = skel.index(joint)
        if kind == 4:
            q = data[:, start : start + 4]
            with np.errstate(over="ignore"):
                norm = np.linalg.norm(q, axis=1)
            if np.any(norm < 1e-6):
                frame = int(np.argmax(norm < 1e-6))
                raise DataFormatError(f"{path}: frame {frame}: zero quaternion for {joint}")
            big = np.abs(q).max(axis=1) > MAX_QUAT_NORM
            if big.any():
                frame = int(np.argmax(big))
                raise DataFormatError(f"{path}: frame {frame}: quaternion for {joint} has a "
                                      f"component of {np.abs(q[frame]).max():g}; a rotation's "
                                      f"norm is 1 (accepted up to {MAX_QUAT_NORM:g})")  # fmt: skip
            rot[:, j] = quat_to_matrix(q)
        else:
            rot[:, j] = axis_angle_matrix("Z", data[:, start])
    return Motion(
        skeleton=skel,
        fps=fps,
        root_positions=check_positions(str(path), data[:, 1:4].copy(), fps, "the root",
                                       repair=repair),
        rotations=rot,
        name=name or path.stem,
        provenance={
            "source": str(path),
            "format": "deepmimic",
            "loop": loop,
            **({} if resampled is None else {"resampled_from": resampled}),
        },
    )


def _load(path: Path):
    """The JSON document, its nesting checked before it is parsed and no int of more than
    :data:`MAX_INT_DIGITS` digits (Python's int of 5000 digits fails, of 400 overflows)."""
    raw = read_bytes(path)
    b = np.frombuffer(raw, dtype=np.uint8)
    opens = (b == ord("[")) | (b == ord("{"))
    closes = (b == ord("]")) | (b == ord("}"))
    depth = int(np.cumsum(opens.astype(np.int64) - closes).max()) if b.size else 0
    if depth > MAX_DEPTH:
        raise DataFormatError(f"{path}: brackets nested {depth} deep; a DeepMimic file nests "
                              f"3 (accepted up to {MAX_DEPTH})")  # fmt: skip

    def whole(token: str) -> int:
        if len(token.lstrip("-")) > MAX_INT_DIGITS:
            raise DataFormatError(f"{path}: an integer of {len(token)} digits ({token[:20]}"
                                  f"...); accepted up to {MAX_INT_DIGITS}")  # fmt: skip
        return int(token)

    try:
        return json.loads(raw.decode("utf-8"), parse_int=whole)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise DataFormatError(f"{path}: not a DeepMimic JSON motion file ({err})") from None


def _resample(path: Path, data: np.ndarray, step: float) -> np.ndarray:
    """Frames (F, 44) of varying durations, resampled every ``step`` seconds: linear
    interpolation in time, quaternions sign-aligned and normalised (nlerp)."""
    times = np.concatenate([[0.0], np.cumsum(data[:-1, 0])])
    n = int(np.floor(times[-1] / step + 1e-6)) + 1
    if n > 4 * len(data):
        raise DataFormatError(f"{path}: frame durations vary from {data[:-1, 0].min():g} to "
                              f"{data[:-1, 0].max():g} s: more than 4 frames at the median "
                              "rate per frame of the file")  # fmt: skip
    t = np.arange(n) * step
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    a = np.clip((t - times[k]) / (times[k + 1] - times[k]), 0.0, 1.0)[:, None]
    out = data[k] * (1 - a) + data[k + 1] * a
    for start, kind in _LAYOUT.values():
        if kind == 4:
            q0, q1 = data[k, start : start + 4], data[k + 1, start : start + 4]
            q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
            q = q0 * (1 - a) + q1 * a
            out[:, start : start + 4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    out[:, 0] = step
    return out
