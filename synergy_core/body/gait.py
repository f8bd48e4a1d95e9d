"""Gait cycles: heading, heel strikes, cycle segmentation and resampling.

A periodic take is cut into gait cycles from one heel strike of the right foot to
the next (DESIGN.md 1) and each cycle is resampled to ``T`` samples. Heel strikes
are found with the method of Zeni et al. (2008): the heel is furthest in front of
the pelvis, along the walking direction, at heel strike. This works at every speed
and while turning, and needs no force plate or foot-height threshold.

Joint angles are the rotation-vector components of every rotating joint relative to
its parent (DESIGN.md 1); the root's orientation is taken relative to the walking
heading, so that a cycle does not depend on where the walker faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.ndimage import uniform_filter1d
from scipy.signal import find_peaks

from synergy_core.body.anatomy import require_joints
from synergy_core.body.kinematics import angles_to_rotations
from synergy_core.body.motion import Motion
from synergy_core.body.rotations import axis_angle_matrix, matrix_to_rotvec, unwrap_rotvec
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import SynergyError

T_DEFAULT = 100
_AXES = "xyz"

# style labels of the long take, from measured numbers (see :func:`label_style`)
TURN_RATE_DEG_S = 12.0  # |turn rate| above this: turning
RUN_SPEED_M_S = 2.0  # above this: running
FAST_SPEED_M_S = 1.15  # above this (and not turning): fast walking
CROUCH_KNEE_DEG = 25.0  # knee never straighter than this ...
CROUCH_SPEED_M_S = 0.85  # ... and slower than this: slow crouched walking


def _legs(skeleton: Skeleton) -> dict[str, int]:
    return require_joints(
        skeleton,
        {
            "left hip": ("hip", "left"),
            "right hip": ("hip", "right"),
            "left knee": ("knee", "left"),
            "right knee": ("knee", "right"),
            "left ankle": ("ankle", "left"),
            "right ankle": ("ankle", "right"),
        },
        "gait analysis",
    )


def _heel(skeleton: Skeleton, side: str) -> int:
    """The heel end site where the rig has one, else the ankle."""
    from synergy_core.body.anatomy import find_joint

    j = find_joint(skeleton, "heel", side)
    return j if j is not None else _legs(skeleton)[f"{side} ankle"]


def heading(
    motion: Motion, positions: np.ndarray | None = None, window_s: float = 1.0
) -> np.ndarray:
    """Walking heading per frame, radians, unwrapped, shape (F,).

    The body's forward direction is ``cross(left_hip - right_hip, up)`` projected on
    the floor; its angle is measured from +x towards -z (counter-clockwise seen from
    above, so a left turn increases it). It is smoothed with a centred moving average
    over ``window_s`` seconds (about one gait cycle) to remove the pelvis's own
    rotation within a step.
    """
    p = motion.positions() if positions is None else positions
    legs = _legs(motion.skeleton)
    lateral = p[:, legs["left hip"]] - p[:, legs["right hip"]]
    forward = np.cross(lateral, np.array([0.0, 1.0, 0.0]))
    h = np.unwrap(np.arctan2(-forward[:, 2], forward[:, 0]))
    n = max(1, int(round(window_s * motion.fps)))
    if motion.provenance.get("loop") == "wrap":
        return h  # one cycle: the trend over the clip is the heading
    return uniform_filter1d(h, size=min(n, len(h)), mode="nearest")


def dof_labels(skeleton: Skeleton) -> list[str]:
    """Labels ``"joint.x"``, ``"joint.y"``, ``"joint.z"`` of every rotating joint."""
    return [f"{skeleton.names[j]}.{a}" for j in skeleton.rotating for a in _AXES]


def dof_angles(
    motion: Motion,
    labels: list[str] | None = None,
    positions: np.ndarray | None = None,
    headings: np.ndarray | None = None,
) -> np.ndarray:
    """Joint angles per frame as degrees of freedom, radians, shape (F, D).

    Parameters
    ----------
    motion : Motion
    labels : list of str, optional
        Which DOFs (``"joint.axis"``); default: all of :func:`dof_labels`.
    positions, headings : ndarray, optional
        Joint positions (F, J, 3) and :func:`heading` (F,), when already computed.

    Notes
    -----
    The root's orientation is expressed relative to the heading (rotation about y by
    ``-heading``), so straight and turning walking share one frame of reference.
    """
    rot = motion.rotations.copy()
    h = heading(motion, positions) if headings is None else headings
    rot[:, 0] = axis_angle_matrix("Y", -h) @ rot[:, 0]
    rv = unwrap_rotvec(matrix_to_rotvec(rot[:, motion.skeleton.rotating]), axis=0)
    full = rv.reshape(motion.n_frames, -1)
    if labels is None:
        return full
    index = {lab: n for n, lab in enumerate(dof_labels(motion.skeleton))}
    try:
        return full[:, [index[lab] for lab in labels]]
    except KeyError as err:
        raise SynergyError(f"DOF {err.args[0]!r} is not a joint axis of this rig") from None


def angles_to_motion(
    dof: np.ndarray,
    skeleton: Skeleton,
    fps: float,
    labels: list[str] | None = None,
    root_positions: np.ndarray | None = None,
    headings: np.ndarray | None = None,
    name: str = "synthesised",
) -> Motion:
    """Inverse of :func:`dof_angles`: DOF angles (F, D) back to a :class:`Motion`.

    DOFs not in ``labels`` are zero. ``headings`` (F,) rotate the root about y
    (default 0); ``root_positions`` (F, 3) default to the rest height.
    """
    dof = np.asarray(dof, dtype=float)
    F = dof.shape[0]
    all_labels = dof_labels(skeleton)
    labels = all_labels if labels is None else labels
    full = np.zeros((F, len(all_labels)))
    index = {lab: n for n, lab in enumerate(all_labels)}
    full[:, [index[lab] for lab in labels]] = dof
    angles = np.zeros((F, skeleton.n_joints, 3))
    angles[:, skeleton.rotating] = full.reshape(F, -1, 3)
    rot = angles_to_rotations(angles)
    rot[:, skeleton.end_site] = np.eye(3)
    if headings is not None:
        rot[:, 0] = axis_angle_matrix("Y", np.asarray(headings, float)) @ rot[:, 0]
    if root_positions is None:
        root_positions = np.zeros((F, 3))
    return Motion(
        skeleton,
        fps,
        np.asarray(root_positions, float),
        rot,
        name=name,
        provenance={"source": "synthesised"},
    )


def _is_cyclic(motion: Motion) -> bool:
    return motion.provenance.get("loop") == "wrap"


def _period_frames(motion: Motion, dof: np.ndarray) -> int:
    """Frames per cycle of a cyclic clip: F, or F - 1 when the last frame repeats the first."""
    steps = np.linalg.norm(np.diff(dof, axis=0), axis=1)
    closing = np.linalg.norm(dof[-1] - dof[0])
    return motion.n_frames - 1 if closing < 0.5 * np.median(steps) else motion.n_frames


def _zeni_signal(motion: Motion, positions: np.ndarray, h: np.ndarray, side: str) -> np.ndarray:
    """Heel position in front of the pelvis along the heading ``h`` (F,), metres, (F,)."""
    fwd = np.stack([np.cos(h), np.zeros_like(h), -np.sin(h)], axis=1)
    rel = positions[:, _heel(motion.skeleton, side)] - positions[:, 0]
    return np.sum(rel * fwd, axis=1)


MIN_SPEED_M_S = 0.3  # slower than this: not walking
MIN_PROGRESS = 0.5  # fraction of the path along the heading (curved walking included)
MAX_FOOT_CORRELATION = -0.5  # the two heels must move in anti-phase
MIN_UPRIGHT = 0.75  # pelvis height above the feet / leg length: upright, not crawling


def _upright(motion: Motion, positions: np.ndarray, a: int, b: int) -> bool:
    """Whether the pelvis stays high above the feet (walking, not crawling) in a..b."""
    legs = _legs(motion.skeleton)
    off = motion.skeleton.offsets
    leg = np.linalg.norm(off[legs["right knee"]]) + np.linalg.norm(off[legs["right ankle"]])
    feet = np.minimum(positions[a:b, legs["left ankle"], 1], positions[a:b, legs["right ankle"], 1])
    return bool(np.median(positions[a:b, 0, 1] - feet) > MIN_UPRIGHT * leg)


def _progress(motion: Motion, h: np.ndarray, a: int, b: int) -> tuple[float, float]:
    """(speed m/s, fraction of the root path along the heading) over frames a..b."""
    disp = np.diff(motion.root_positions[a : b + 1][:, [0, 2]], axis=0)
    fwd = np.stack([np.cos(h[a:b]), -np.sin(h[a:b])], axis=1)
    path = np.linalg.norm(disp, axis=1).sum()
    if path == 0:
        return 0.0, 0.0
    return float(path * motion.fps / (b - a)), float(np.sum(disp * fwd) / path)


def detect_cycles(
    motion: Motion,
    side: str = "right",
    positions: np.ndarray | None = None,
    min_period_s: float = 0.5,
    max_period_s: float = 2.0,
    headings: np.ndarray | None = None,
) -> list[tuple[int, int]]:
    """Gait cycles as (start_frame, stop_frame), heel strike to heel strike.

    For a cyclic clip (``provenance["loop"] == "wrap"``, e.g. DeepMimic walk cycles)
    the clip is one cycle: the result is ``[(s, s + P)]`` with ``s`` the heel strike
    and ``P`` the period in frames; frame indices past the end wrap around.
    For a take, cycles whose period lies outside [min_period_s, max_period_s] or in
    which the other foot does not strike exactly once are dropped (starts, stops,
    standing), and so are isolated cycles (walking bouts need at least two; a short
    clip whose only cycle of this foot a cycle of the other foot overlaps, such as a
    gait-lab walkway trial with one stride per foot, keeps it) and
    stretches that are not walking or running: slower than
    ``MIN_SPEED_M_S`` or pelvis lower than ``MIN_UPRIGHT`` leg lengths above the feet;
    a cyclic clip must also travel ``MIN_PROGRESS`` of its path along the heading with
    the heels in anti-phase. Dance, crawl, cartwheel, punch or kick clips give none.
    """
    p = motion.positions() if positions is None else positions
    h = heading(motion, p) if headings is None else headings
    z = _zeni_signal(motion, p, h, side)
    z_other = _zeni_signal(motion, p, h, "left" if side == "right" else "right")
    if _is_cyclic(motion):
        speed, progress = _progress(motion, h, 0, motion.n_frames - 1)
        anti = np.corrcoef(z, z_other)[0, 1] < MAX_FOOT_CORRELATION
        upright = _upright(motion, p, 0, motion.n_frames)
        if not (anti and upright and speed >= MIN_SPEED_M_S and progress >= MIN_PROGRESS):
            return []
        P = _period_frames(motion, dof_angles(motion, positions=p, headings=h))
        return [(int(np.argmax(z[:P])), int(np.argmax(z[:P])) + P)]
    cycles = _walking_cycles(motion, p, h, z, z_other, min_period_s, max_period_s)
    other = _walking_cycles(motion, p, h, z_other, z, min_period_s, max_period_s)
    # keep walking bouts of at least two consecutive cycles (a single step, as in a
    # punch or a kick, is no gait); a short clip (a gait-lab walkway trial, a 2.5 s
    # walk) may hold only one stride of this foot: the clip's only cycle is kept when
    # a cycle of the other foot overlaps it
    if len(cycles) == 1 and other:
        (a, b) = cycles[0]
        return cycles if any(c < b and a < d for c, d in other) else []
    starts = {a for a, _ in cycles}
    stops = {b for _, b in cycles}
    return [(a, b) for a, b in cycles if a in stops or b in starts]


def _walking_cycles(
    motion: Motion,
    p: np.ndarray,
    h: np.ndarray,
    z: np.ndarray,
    z_other: np.ndarray,
    min_period_s: float,
    max_period_s: float,
) -> list[tuple[int, int]]:
    """Heel strike to heel strike of the foot with Zeni signal ``z`` (F,) whose period
    lies in [min_period_s, max_period_s] s, in which the other foot (``z_other``)
    strikes exactly once, while walking or running (see :func:`detect_cycles`)."""
    fps = motion.fps
    distance = max(1, int(0.8 * min_period_s * fps))
    strikes, _ = find_peaks(z, distance=distance, prominence=0.05)
    other_strikes, _ = find_peaks(z_other, distance=distance, prominence=0.05)
    cycles = []
    for a, b in zip(strikes[:-1], strikes[1:], strict=True):
        period = (b - a) / fps
        n_other = np.count_nonzero((other_strikes > a) & (other_strikes < b))
        # no path-along-heading test here: in takes the pelvis often faces away from
        # the path (side steps, tight turns) while the stance foot stays planted
        speed, _ = _progress(motion, h, a, b)
        walking = speed >= MIN_SPEED_M_S and _upright(motion, p, a, b)
        if min_period_s <= period <= max_period_s and n_other == 1 and walking:
            cycles.append((int(a), int(b)))
    return cycles


def _resample(values: np.ndarray, start: int, stop: int, T: int, cyclic_period: int | None):
    """Linear resampling of frames [start, stop) to T samples (stop excluded).

    ``values`` (F, ...). For a cyclic clip, indices wrap with ``cyclic_period``.
    """
    t = start + (stop - start) * np.arange(T) / T
    i0 = np.floor(t).astype(int)
    frac = (t - i0).reshape((-1,) + (1,) * (values.ndim - 1))
    i1 = i0 + 1
    if cyclic_period is not None:
        i0, i1 = i0 % cyclic_period, i1 % cyclic_period
    return values[i0] * (1 - frac) + values[i1] * frac


def knee_flexion_deg(motion: Motion) -> np.ndarray:
    """Knee flexion angle (rotation angle of the knee joint) per frame, degrees, (F, 2)."""
    legs = _legs(motion.skeleton)
    knees = [legs["left knee"], legs["right knee"]]
    return np.degrees(np.linalg.norm(matrix_to_rotvec(motion.rotations[:, knees]), axis=-1))


def label_style(speed_m_s: float, turn_rate_deg_s: float, knee_flexion_min_deg: float) -> str:
    """Style label of a cycle from its measured numbers.

    turn-left / turn-right if ``|turn rate| > TURN_RATE_DEG_S`` (positive = left);
    otherwise run if faster than ``RUN_SPEED_M_S``; slow-crouched if the knee never
    straightens beyond ``CROUCH_KNEE_DEG`` and slower than ``CROUCH_SPEED_M_S``;
    fast above ``FAST_SPEED_M_S``; straight otherwise.
    """
    if turn_rate_deg_s > TURN_RATE_DEG_S:
        return "turn-left"
    if turn_rate_deg_s < -TURN_RATE_DEG_S:
        return "turn-right"
    if speed_m_s > RUN_SPEED_M_S:
        return "run"
    if knee_flexion_min_deg > CROUCH_KNEE_DEG and speed_m_s < CROUCH_SPEED_M_S:
        return "slow-crouched"
    if speed_m_s > FAST_SPEED_M_S:
        return "fast"
    return "straight"


@dataclass
class CycleSet:
    """Gait cycles of several clips, resampled to a common length.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per cycle: clip, style, start_s, period_s, speed_m_s,
        turn_rate_deg_s, knee_flexion_min_deg (plus start_frame, stop_frame).
    angles : ndarray, shape (n_cycles, T, D)
        DOF angles (radians) resampled to T samples per cycle.
    dof_labels : list of str
        The D DOFs (``"joint.axis"``); axes that never move in any clip (e.g. the
        two locked axes of a hinge knee) are left out.
    skeleton : Skeleton
    T : int
    """

    table: pd.DataFrame
    angles: np.ndarray
    dof_labels: list[str]
    skeleton: Skeleton
    T: int

    def style_means(self) -> tuple[list[str], np.ndarray]:
        """Average cycle per style: (styles, array (S, T, D))."""
        styles = list(dict.fromkeys(self.table["style"]))
        means = np.stack(
            [self.angles[(self.table["style"] == s).to_numpy()].mean(0) for s in styles]
        )
        return styles, means


CYCLE_COLUMNS = [
    "clip",
    "style",
    "start_s",
    "period_s",
    "speed_m_s",
    "turn_rate_deg_s",
    "knee_flexion_min_deg",
]


def _clip_cycles(clip: str, motion: Motion, T: int, side: str) -> tuple[list[dict], list]:
    """Measured rows and resampled DOF arrays (T, D_all) of one clip's cycles."""
    p = motion.positions()
    h = heading(motion, p)
    dof = dof_angles(motion, positions=p, headings=h)
    knee = knee_flexion_deg(motion)
    cyclic = _is_cyclic(motion)
    P = _period_frames(motion, dof) if cyclic else None
    rows, arrays = [], []
    for a, b in detect_cycles(motion, side, positions=p, headings=h):
        period = (b - a) / motion.fps
        if cyclic:
            # one cycle: displacement and turn are the clip's trend per frame times P
            per_frame = 1.0 / (motion.n_frames - 1)
            disp = (motion.root_positions[-1] - motion.root_positions[0]) * per_frame * P
            turn = (h[-1] - h[0]) * per_frame * P
            knee_min = knee[:P].min(axis=0).mean()
        else:
            disp = motion.root_positions[b] - motion.root_positions[a]
            turn = h[b] - h[a]
            knee_min = knee[a:b].min(axis=0).mean()
        speed = float(np.hypot(disp[0], disp[2]) / period)
        turn_rate = float(np.degrees(turn) / period)
        rows.append(
            {
                "clip": clip,
                "style": label_style(speed, turn_rate, float(knee_min)),
                "start_s": a / motion.fps,
                "period_s": period,
                "speed_m_s": speed,
                "turn_rate_deg_s": turn_rate,
                "knee_flexion_min_deg": float(knee_min),
                "start_frame": a,
                "stop_frame": b,
            }
        )
        arrays.append(_resample(dof, a, b, T, P))
    return rows, arrays


def cycle_table(motions: dict[str, Motion], side: str = "right") -> pd.DataFrame:
    """The measured cycles of clips on any rigs (no resampling), one row per cycle."""
    rows = [r for clip, m in motions.items() for r in _clip_cycles(clip, m, 2, side)[0]]
    if not rows:
        raise SynergyError(f"no gait cycle found in {', '.join(motions) or 'no clips'}")
    return pd.DataFrame(rows)


def cycle_set(motions: dict[str, Motion], T: int = T_DEFAULT, side: str = "right") -> CycleSet:
    """Detect, measure, label and resample the gait cycles of several clips.

    Parameters
    ----------
    motions : dict
        Clip name -> Motion. Clips in which no cycle is found are skipped; clips
        with cycles must share one skeleton.
    T : int
        Samples per cycle.

    Raises
    ------
    SynergyError
        If the clips with cycles use different skeletons, or no cycle is found.
    """
    rows, arrays = [], []
    skeleton = None
    for clip, motion in motions.items():
        clip_rows, clip_arrays = _clip_cycles(clip, motion, T, side)
        if not clip_rows:
            continue
        if skeleton is None:
            skeleton = motion.skeleton
        elif motion.skeleton.names != skeleton.names:
            raise SynergyError(f"clip {clip!r} uses another skeleton than the clips before it")
        rows += clip_rows
        arrays += clip_arrays
    if not rows:
        raise SynergyError(f"no gait cycle found in {', '.join(motions) or 'no clips'}")
    angles = np.stack(arrays)
    labels = dof_labels(skeleton)
    moving = np.ptp(angles.reshape(-1, angles.shape[-1]), axis=0) > 1e-9
    return CycleSet(
        table=pd.DataFrame(rows),
        angles=angles[:, :, moving],
        dof_labels=[lab for lab, m in zip(labels, moving, strict=True) if m],
        skeleton=skeleton,
        T=T,
    )


def one_shot_trial(motion: Motion, T: int, labels: list[str] | None = None) -> np.ndarray:
    """A non-periodic clip (punch, kick) resampled whole to T samples, (T, D).

    Keeps its start and end posture (DESIGN.md 1); ``labels`` selects DOFs as in
    :func:`dof_angles` (pass ``CycleSet.dof_labels`` to match a gait matrix).
    """
    dof = dof_angles(motion, labels)
    t = np.linspace(0, motion.n_frames - 1, T)
    i0 = np.minimum(np.floor(t).astype(int), motion.n_frames - 2)
    frac = (t - i0)[:, None]
    return dof[i0] * (1 - frac) + dof[i0 + 1] * frac
