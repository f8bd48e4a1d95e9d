"""Marker trajectories and point-light marker sets derived from any rig.

A point-light display (Johansson 1973) shows a walker as a few dots on the major
joints. :func:`point_light_set` finds those joints in any supported rig by
joint-name rules (:mod:`synergy_core.body.anatomy`), so that the same 13 markers come
out of the DeepMimic humanoid, the ``walk-take`` BVH rigs or a user's own file;
:meth:`MarkerSet.positions` then reads them off forward-kinematics positions,
vectorised over frames and avatars.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from synergy_core.body.anatomy import find_joint
from synergy_core.body.motion import FrameTiming, Motion
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import SynergyError

# marker label -> (anatomical part, side); the classic 13-dot point-light walker
POINT_LIGHT_MARKERS: dict[str, tuple[str, str | None]] = {
    "head": ("head", None),
    **{
        f"{side}_{part}": (part, side)
        for part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
        for side in ("left", "right")
    },
}
# the 15-marker set of Troje's BML walkers (Troje 2002; the BioMotion toolbox's 15
# points): the classic 13 plus the neck (sternum, centre of the clavicles) and the
# pelvis (centre of the hips), in this order
POINT_LIGHT_15: dict[str, tuple[str, str | None]] = {
    "head": ("head", None),
    "neck": ("neck", None),
    **{label: v for label, v in POINT_LIGHT_MARKERS.items() if v[0] in ("shoulder", "elbow",
                                                                          "wrist")},
    "pelvis": ("pelvis", None),
    **{label: v for label, v in POINT_LIGHT_MARKERS.items() if v[0] in ("hip", "knee", "ankle")},
}
#: Named marker sets of ``--markers`` (and batch factor / live key ``markers``).
MARKER_SETS: dict[str, tuple[str, ...]] = {"13": tuple(POINT_LIGHT_MARKERS),
                                           "15": tuple(POINT_LIGHT_15)}  # fmt: skip
# the markers of a lower-body rig (a gait lab's legs-only marker set): hips, knees, ankles
LEG_MARKERS = tuple(f"{side}_{part}" for part in ("hip", "knee", "ankle")
                    for side in ("left", "right"))
# a marker whose own joint has no recognisable name sits at the distal end of the
# segment before it: e.g. a rig whose forearm ends in an End Site has its wrist there
_DISTAL_OF = {"wrist": "elbow", "elbow": "shoulder", "ankle": "knee", "knee": "hip"}


class MarkerError(SynergyError, ValueError):
    """Marker data are inconsistent, or markers cannot be mapped to a rig's joints."""


@dataclass(frozen=True)
class Markers(FrameTiming):
    """Marker trajectories.

    Parameters
    ----------
    labels : tuple of str, length M
        Marker names, unique.
    positions : ndarray, shape (F, M, 3)
        Positions in metres, y up; NaN where a marker is missing (a gap).
    fps : float
        Frame rate in Hz.
    name : str
        Clip name.
    provenance : dict
        Where the data came from (``source``, ``format``, ...).
    """

    labels: tuple[str, ...]
    positions: np.ndarray
    fps: float
    name: str = "markers"
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        labels = tuple(str(label) for label in self.labels)
        positions = np.asarray(self.positions, dtype=float)
        if positions.ndim != 3 or positions.shape[1:] != (len(labels), 3):
            raise MarkerError(
                f"marker positions must have shape (F, {len(labels)}, 3) for {len(labels)} "
                f"labels, got {positions.shape}"
            )
        if len(set(labels)) != len(labels):
            dup = sorted({label for label in labels if labels.count(label) > 1})
            raise MarkerError(f"marker labels must be unique; repeated: {', '.join(dup)}")
        if not self.fps > 0:
            raise MarkerError(f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "positions", positions)

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_markers(self) -> int:
        return self.positions.shape[1]

    @property
    def gaps(self) -> dict[str, int]:
        """Number of frames in which each marker is missing (NaN), by label."""
        missing = np.isnan(self.positions).any(axis=2).sum(axis=0)
        return dict(zip(self.labels, missing.tolist(), strict=True))

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker, shape (F, 3)."""
        try:
            return self.positions[:, self.labels.index(label)]
        except ValueError:
            raise KeyError(f"no marker {label!r}; markers are {', '.join(self.labels)}") from None

    def __repr__(self) -> str:
        return (
            f"<Markers {self.name!r}: {self.n_markers} markers, {self.n_frames} frames at "
            f"{self.fps:g} fps ({self.duration:.2f} s)>"
        )


@dataclass(frozen=True)
class MarkerSet:
    """Markers placed on joints of one skeleton.

    Parameters
    ----------
    labels : tuple of str, length M
        Marker names (e.g. ``"left_knee"``).
    joints : ndarray of int, shape (M,)
        Index of the joint each marker sits on.
    joint_names : tuple of str, length M
        Names of those joints (for reports).
    """

    labels: tuple[str, ...]
    joints: np.ndarray
    joint_names: tuple[str, ...]

    def positions(self, joint_positions: np.ndarray) -> np.ndarray:
        """Marker positions from joint positions.

        Parameters
        ----------
        joint_positions : ndarray, shape (..., J, 3)
            World joint positions (e.g. :meth:`Motion.positions`), any leading axes
            (frames, avatars).

        Returns
        -------
        ndarray, shape (..., M, 3)
        """
        return np.asarray(joint_positions)[..., self.joints, :]

    def markers(self, motion: Motion) -> Markers:
        """The markers of a whole motion, by forward kinematics."""
        return Markers(
            labels=self.labels,
            positions=self.positions(motion.positions()),
            fps=motion.fps,
            name=motion.name,
            provenance={**motion.provenance, "markers_from": dict(zip(self.labels, self.joint_names,
                                                                     strict=True))},
        )


def _legs_only(skeleton: Skeleton, found: dict[str, int | None]) -> bool:
    """Whether the rig is a pelvis with two mapped legs and nothing else: every joint but
    the root lies in the subtree of a hip, and every leg marker is mapped."""
    if any(found[label] is None for label in LEG_MARKERS):
        return False
    legs, todo = set(), [found["left_hip"], found["right_hip"]]
    while todo:
        j = todo.pop()
        legs.add(j)
        todo.extend(int(c) for c in skeleton.children(j))
    return legs | {0} == set(range(skeleton.n_joints))


def point_light_set(skeleton: Skeleton, overrides: dict[str, str] | None = None,
                    n_markers: int = 13) -> MarkerSet:  # fmt: skip
    """The 13-marker point-light set (head, shoulders, elbows, wrists, hips, knees, ankles).

    With ``n_markers=15``, Troje's 15 (:data:`POINT_LIGHT_15`: also neck and pelvis).

    A lower-body rig (a pelvis and two legs only, as from a gait lab's legs-only marker
    set) gets the six leg markers (:data:`LEG_MARKERS`).

    Each marker is mapped to a joint by the name rules of :mod:`synergy_core.body.anatomy`
    (DeepMimic ``left_knee``, BVH ``LeftLeg``, Blender ``shin.L``, ...). A marker whose
    joint is not recognised sits on the only child of the joint of the segment before
    it (e.g. the wrist on the End Site that ends the forearm).

    Parameters
    ----------
    skeleton : Skeleton
    overrides : dict, optional
        Marker label -> joint name, for rigs the rules do not cover.

    Returns
    -------
    MarkerSet

    Raises
    ------
    MarkerError
        Naming every marker that could not be mapped (and the rig's joints).
    """
    if n_markers not in (13, 15):
        raise MarkerError(f"point-light sets have 13 or 15 markers, not {n_markers}")
    table = POINT_LIGHT_15 if n_markers == 15 else POINT_LIGHT_MARKERS
    overrides = overrides or {}
    unknown = sorted(set(overrides) - set(table))
    if unknown:
        raise MarkerError(
            f"overrides name unknown markers {', '.join(unknown)}; markers are "
            f"{', '.join(table)}"
        )
    found: dict[str, int | None] = {}
    for label, (part, side) in table.items():
        if label in overrides:
            try:
                found[label] = skeleton.index(overrides[label])
            except KeyError as err:
                raise MarkerError(f"override for marker {label!r}: {err.args[0]}") from None
        else:
            found[label] = find_joint(skeleton, part, side)
    for label, (part, side) in table.items():
        if found[label] is None and part in _DISTAL_OF:
            proximal = found.get(f"{side}_{_DISTAL_OF[part]}")
            children = [] if proximal is None else skeleton.children(proximal)
            if len(children) == 1:
                found[label] = int(children[0])
    missing = [label for label, j in found.items() if j is None]
    if missing and _legs_only(skeleton, found):
        found = {label: j for label, j in found.items() if label in LEG_MARKERS}
        missing = []
    if missing:
        raise MarkerError(
            f"point-light set: could not map marker(s) {', '.join(missing)} to joints of this "
            f"rig (joints: {', '.join(skeleton.names)}); pass overrides={{marker: joint}}"
        )
    joints = np.array(list(found.values()), dtype=int)
    return MarkerSet(
        labels=tuple(found),
        joints=joints,
        joint_names=tuple(skeleton.names[j] for j in joints),
    )


def marker_labels(spec: str) -> tuple[str, ...] | None:
    """Marker labels of a ``--markers`` value: ``"13"`` (None: the default set), ``"15"``,
    or comma-separated labels of the 15-marker set (e.g. ``"head,left_ankle"``).

    Raises
    ------
    MarkerError
        Naming the unknown labels.
    """
    spec = str(spec).strip()
    if spec == "13":
        return None
    if spec in MARKER_SETS:
        return MARKER_SETS[spec]
    labels = tuple(m.strip() for m in spec.split(",") if m.strip())
    unknown = sorted(set(labels) - set(POINT_LIGHT_15))
    if unknown or not labels:
        raise MarkerError(
            f"unknown point-light marker(s) {', '.join(unknown) or '(none given)'}: use 13, "
            f"15 or labels of {', '.join(POINT_LIGHT_15)}"
        )
    return labels


def point_light_selection(skeleton: Skeleton, labels: tuple[str, ...] | None = None
                          ) -> MarkerSet:  # fmt: skip
    """The markers ``labels`` (None: the 13) of the rig, in the order of the 15-marker set.

    Labels other than neck and pelvis use the 13-marker set's mapping (legs-only rigs
    keep their six leg markers).
    """
    extended = labels is not None and bool({"neck", "pelvis"} & set(labels))
    full = point_light_set(skeleton, n_markers=15 if extended else 13)
    if labels is None:
        return full
    unknown = sorted(set(labels) - set(full.labels))
    if unknown or not labels:
        raise MarkerError(
            f"unknown point-light marker(s) {', '.join(unknown) or '(none given)'}; "
            f"markers are {', '.join(full.labels)}"
        )
    keep = [i for i, label in enumerate(full.labels) if label in labels]
    return MarkerSet(labels=tuple(full.labels[i] for i in keep), joints=full.joints[keep],
                     joint_names=tuple(full.joint_names[i] for i in keep))  # fmt: skip
