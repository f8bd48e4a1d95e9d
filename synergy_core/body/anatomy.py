"""Find anatomical joints in any rig by joint-name rules.

Rigs name their joints differently (DeepMimic ``left_knee``, CMU/Mixamo style
``LeftLeg``, Blender style ``shin.L``). :func:`find_joint` maps an anatomical part
and side to a joint index with ordered rules, so that gait analysis and point-light
markers work on every supported rig.
"""

from __future__ import annotations

import re

from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import SynergyError

# part -> ordered name patterns (matched against the name with its side token removed,
# lower case, separators dropped); the first pattern that matches any joint wins.
PART_RULES: dict[str, tuple[str, ...]] = {
    "pelvis": (r"^(hips?|pelvis|root)$",),
    "hip": (r"^(upleg|upperleg|thigh|femur)$", r"^hip$"),
    "knee": (r"^(knee|leg|shin|calf|tibia|lowerleg)$",),
    "ankle": (r"^(ankle|foot)$",),
    "heel": (r"^heel$",),
    "toe": (r"^(toe|toes|toebase|ball)$",),
    "neck": (r"^neck\d*$",),
    "head": (r"^head$", r"^face$"),
    "shoulder": (r"^(arm|upperarm|humerus)$", r"^shoulder$"),
    "elbow": (r"^(elbow|forearm|lowerarm|radius)$",),
    "wrist": (r"^(wrist|hand)$",),
}
SIDED = {"hip", "knee", "ankle", "heel", "toe", "shoulder", "elbow", "wrist"}

_SIDE_PATTERNS = {
    "left": (r"^left", r"^l(?=[A-Z_.])", r"[._]l$", r"_left$"),
    "right": (r"^right", r"^r(?=[A-Z_.])", r"[._]r$", r"_right$"),
}


def split_side(name: str) -> tuple[str | None, str]:
    """Split a joint name into (side, bare part name).

    >>> split_side("LeftUpLeg")
    ('left', 'upleg')
    >>> split_side("shin.R")
    ('right', 'shin')
    """
    for side, patterns in _SIDE_PATTERNS.items():
        for pat in patterns:
            flags = 0 if "[A-Z" in pat else re.IGNORECASE
            if re.search(pat, name, flags):
                bare = re.sub(pat, "", name, count=1, flags=flags)
                return side, _normalise(bare)
    return None, _normalise(name)


def _normalise(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def find_joint(skeleton: Skeleton, part: str, side: str | None = None) -> int | None:
    """Index of the joint for an anatomical ``part`` (and ``side``), or None.

    Parameters
    ----------
    skeleton : Skeleton
    part : str
        One of ``PART_RULES``.
    side : {"left", "right"}, optional
        Required for sided parts.
    """
    if part not in PART_RULES:
        raise KeyError(f"unknown anatomical part {part!r}; parts are {', '.join(PART_RULES)}")
    if part == "pelvis":
        return 0
    parsed = [split_side(n) for n in skeleton.names]
    for pat in PART_RULES[part]:
        for j, (s, bare) in enumerate(parsed):
            if (part not in SIDED or s == side) and re.match(pat, bare):
                return j
    return None


def require_joints(skeleton: Skeleton, wanted: dict[str, tuple[str, str | None]], what: str):
    """Map several parts at once; raise one error naming every part not found.

    Parameters
    ----------
    wanted : dict
        Label -> (part, side).
    what : str
        What the joints are for (shown in the error).

    Returns
    -------
    dict
        Label -> joint index.
    """
    found = {label: find_joint(skeleton, part, side) for label, (part, side) in wanted.items()}
    missing = [label for label, j in found.items() if j is None]
    if missing:
        raise SynergyError(
            f"{what}: could not map {', '.join(missing)} to joints of this rig "
            f"(joints: {', '.join(skeleton.names)})"
        )
    return found
