"""Which joint of a rig plays which anatomical role: by name rules, then by geometry.

Rigs name their joints differently: DeepMimic ``left_knee``, Mixamo
``mixamorig:LeftLeg``, CMU ASF ``ltibia``, CMU BVH ``LeftLeg``, Vicon Plug-in Gait
``LTibia``, Xsens MVN ``LeftLowerLeg``, Rokoko ``LeftShin``, OptiTrack Motive
``Skeleton1_LShin``, Blender Rigify ``DEF-shin.L``, SMPL/SMPL-X ``left_knee``, 3ds Max
``Bip01 L Calf``. A joint name is split into a side and a bare part word after
dropping namespaces (``mixamorig:``, ``Armature|``), the prefix every joint of the rig
shares (``Skeleton1_``), rig prefixes (``DEF-``, ``Bip01``), separators and case; the
ordered rules of :data:`PART_RULES` then map the bare word to a part. Roles the names
do not settle are inferred from the skeleton's geometry
(:mod:`synergy_core.body.rig_geometry`). A role is named ``"<side>_<part>"`` for
sided parts (``"left_knee"``) and ``"<part>"`` otherwise (``"head"``), as the
point-light markers are.

A skeleton can carry its resolved map (``Skeleton.roles``: role -> (joint, method),
method ``"name"``, ``"geometry"`` or ``"override"``), set by
:func:`synergy_core.body.jointmap.attach_roles` from the motion itself and from a
user's ``--joint-map`` file; :func:`find_joint` reads it first.
"""

from __future__ import annotations

import re
from functools import lru_cache

import numpy as np

from synergy_core.body.rig_geometry import RigGeometryError, geometry_roles
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import ConfigError, SynergyError

# part -> ordered name patterns, matched against the bare part word (lower case,
# separators dropped); the first pattern that matches any joint of the right side wins.
PART_RULES: dict[str, tuple[str, ...]] = {
    "pelvis": (r"^(hips?|pelvis|root)$",),
    "hip": (r"^(upleg|upperleg|thigh|femur)$", r"^hip$"),
    "knee": (r"^(knee|leg|shin|calf|tibia|lowerleg|lleg)$",),
    "ankle": (r"^ankle$", r"^foot$"),
    "heel": (r"^heel\d*$",),
    "toe": (r"^(toes?|toebase|ball|toe0)$", r"^foot$"),  # SMPL: left_ankle, left_foot
    "neck": (r"^neck$", r"^(neck\d+|lowerneck|spine004)$"),
    "head": (r"^head$", r"^(face|spine006)$"),
    "shoulder": (r"^(arm|upperarm|uparm|uarm|humerus)$", r"^shoulder$"),
    "elbow": (r"^(elbow|forearm|lowerarm|farm|radius)$",),
    "wrist": (r"^wrist$", r"^hand$"),
}
SIDED = ("hip", "knee", "ankle", "heel", "toe", "shoulder", "elbow", "wrist")
SIDES = ("left", "right")
ROLES: tuple[str, ...] = ("pelvis", "neck", "head") + tuple(
    f"{side}_{part}" for part in SIDED for side in SIDES
)
# part words, for telling a glued one-letter side ("lfemur") from a word ("lowerback")
_WORDS = {w for pats in PART_RULES.values() for p in pats for w in re.findall(r"[a-z]+\d*", p)}
_WORDS |= {"clavicle", "collar", "hipjoint", "hand", "fingers", "thumb", "foot", "toes"}
_NAMESPACE = re.compile(r"^.*[:|]")
_RIG_PREFIX = re.compile(r"^(def|org|mch|bip0?\d)[-_ .]+", re.IGNORECASE)
_SEP = r"[-_. ]"

# roles gait analysis and point-light displays need; if names miss any, geometry decides
CORE_ROLES = tuple(
    f"{side}_{part}"
    for part in ("hip", "knee", "ankle", "shoulder", "elbow")
    for side in ("left", "right")
) + ("head",)
POSITION_FRAMES = 200  # frames of a motion used for directions (evenly spaced)


def role_name(part: str, side: str | None = None) -> str:
    """``"left_knee"`` for a sided part, ``"head"`` otherwise."""
    return f"{side}_{part}" if part in SIDED else part


def _normalise(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _common_prefix(names: tuple[str, ...]) -> str:
    """The prefix every joint name shares, up to and including its last separator."""
    if len(names) < 2:
        return ""
    first, last = min(names), max(names)
    n = 0
    while n < min(len(first), len(last)) and first[n] == last[n]:
        n += 1
    cut = max(first.rfind(c, 0, n) for c in "_-. :|")
    return first[: cut + 1] if cut >= 0 else ""


def _strip(name: str, prefix: str) -> str:
    name = name[len(prefix) :] if prefix and name.startswith(prefix) else name
    name = _NAMESPACE.sub("", name)
    return _RIG_PREFIX.sub("", name).strip()


def split_side(name: str) -> list[tuple[str | None, str]]:
    """Readings of a joint name (namespace and rig prefix already removed) as
    (side, bare part word), most likely first.

    >>> split_side("LeftUpLeg")[0]
    ('left', 'upleg')
    >>> split_side("shin.R")[0]
    ('right', 'shin')
    >>> split_side("lfemur")[0]
    ('left', 'femur')
    """
    out: list[tuple[str | None, str]] = []
    for side, word, letter in (("left", "left", "l"), ("right", "right", "r")):
        patterns = [
            (rf"^{word}{_SEP}?", re.IGNORECASE),  # LeftUpLeg, left_hip
            (rf"{_SEP}?{word}$", re.IGNORECASE),  # hip_left, HipLeft (Kinect)
            (rf"^{letter}(?={_SEP})", re.IGNORECASE),  # L_Hip, L Thigh
            (rf"^{letter.upper()}(?=[A-Z])", 0),  # LThigh, LHipJoint
            (rf"{_SEP}{letter}$", re.IGNORECASE),  # thigh.L, shin_R
            (rf"{_SEP}{letter}(?={_SEP}\d+$)", re.IGNORECASE),  # heel.L.001 style
            (rf"(?<=[a-z]){letter.upper()}$", 0),  # ThighL
        ]
        for pat, flags in patterns:
            if re.search(pat, name, flags):
                out.append((side, _normalise(re.sub(pat, "", name, count=1, flags=flags))))
        glued = re.match(rf"^{letter}([a-z]+\d*)$", name)  # CMU ASF: lfemur, rtibia
        if glued and glued.group(1) in _WORDS:
            out.append((side, glued.group(1)))
    out.append((None, _normalise(name)))
    return out


@lru_cache(maxsize=256)
def _parsed(names: tuple[str, ...]) -> tuple[list[tuple[str | None, str]], ...]:
    prefix = _common_prefix(names)
    return tuple(split_side(_strip(n, prefix)) for n in names)


def name_roles(skeleton: Skeleton) -> dict[str, int]:
    """Roles found by the name rules alone: role -> joint index.

    ``pelvis`` is the root. A joint takes at most one role.
    """
    return dict(_name_roles(tuple(skeleton.names)))


@lru_cache(maxsize=256)
def _name_roles(names: tuple[str, ...]) -> tuple[tuple[str, int], ...]:
    parsed = _parsed(names)
    out: dict[str, int] = {"pelvis": 0}
    taken = {0}
    for part, patterns in PART_RULES.items():
        if part == "pelvis":
            continue
        for side in SIDES if part in SIDED else (None,):
            for pat in patterns:
                hit = next(
                    (
                        j
                        for j, readings in enumerate(parsed)
                        if j not in taken
                        and any(s == side and re.match(pat, bare) for s, bare in readings)
                    ),
                    None,
                )
                if hit is not None:
                    out[role_name(part, side)] = hit
                    taken.add(hit)
                    break
    return tuple(out.items())


def sample_frames(positions: np.ndarray | None) -> np.ndarray | None:
    """At most ``POSITION_FRAMES`` evenly spaced frames of positions (F, J, 3)."""
    if positions is None or len(positions) <= POSITION_FRAMES:
        return positions
    idx = np.linspace(0, len(positions) - 1, POSITION_FRAMES).round().astype(int)
    return positions[idx]


def resolve(
    skeleton: Skeleton,
    positions: np.ndarray | None = None,
    overrides: dict[str, str] | None = None,
) -> dict[str, tuple[int, str]]:
    """Role -> (joint index, method) with method ``"name"``, ``"geometry"`` or ``"override"``.

    Parameters
    ----------
    skeleton : Skeleton
    positions : ndarray, shape (F, J, 3), optional
        World joint positions of the motion, for the directions of the geometry rules
        (default: the rest pose).
    overrides : dict, optional
        Role -> joint name; these win.

    Raises
    ------
    ConfigError
        When an override names a joint the rig does not have.
    """
    out = {role: (j, "name") for role, j in name_roles(skeleton).items()}
    if any(role not in out for role in CORE_ROLES):
        try:
            found = geometry_roles(skeleton, sample_frames(positions))["roles"]
        except RigGeometryError:
            found = {}
        taken = {j for j, _ in out.values()}
        for role, j in found.items():
            if role not in out and j not in taken:
                out[role] = (j, "geometry")
                taken.add(j)
    for role, joint in (overrides or {}).items():
        if joint not in skeleton.names:
            shown = ", ".join(skeleton.names[:40]) + (" ..." if skeleton.n_joints > 40 else "")
            raise ConfigError(
                f"joint map: roles.{role} = {joint!r}: no such joint; joints are {shown}"
            )
        out = {r: v for r, v in out.items() if skeleton.names[v[0]] != joint or r == role}
        out[role] = (skeleton.index(joint), "override")
    return {role: out[role] for role in ROLES if role in out}


def roles(skeleton: Skeleton) -> dict[str, tuple[int, str]]:
    """The resolved map: role -> (joint index, method).

    ``skeleton.roles`` (set from a motion or an override file) first; otherwise the
    name rules, and geometry (on the rest pose) for the roles they leave open.
    """
    if skeleton.roles:
        return {role: (skeleton.index(joint), method) for role, (joint, method) in
                skeleton.roles.items()}
    return resolve(skeleton)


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
    found = roles(skeleton).get(role_name(part, side))
    return None if found is None else found[0]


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
            f"{what}: could not map {', '.join(missing)} to joints of this rig by names or "
            f"geometry (joints: {', '.join(skeleton.names)}); give them in a --joint-map "
            "TOML file (role = \"joint name\")"
        )
    return found
