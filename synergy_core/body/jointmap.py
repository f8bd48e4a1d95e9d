"""The joint map of a rig: role -> joint, decided by names, geometry or the user.

:func:`synergy_core.body.anatomy.resolve` combines the name rules with the geometry
(:func:`synergy_core.body.rig_geometry.geometry_roles`) for the roles names leave
open, and a user's overrides on top. :func:`attach_roles` stores the
result in the motion's skeleton (``Skeleton.roles``), so that gait analysis,
point-light markers and rendering use it. A joint-map file is TOML with one
``role = "joint name"`` line per role to fix, under ``[roles]``::

    [roles]
    left_knee = "LeftShin"
    head = "HeadTop"

Roles are those of :data:`synergy_core.body.anatomy.ROLES`.
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from synergy_core.body.anatomy import CORE_ROLES, ROLES, name_roles, resolve, sample_frames
from synergy_core.body.kinematics import forward_kinematics
from synergy_core.body.rig_geometry import RigGeometryError, geometry_roles
from synergy_core.body.rotations import rotvec_to_matrix
from synergy_core.errors import ConfigError


def load_joint_map(path: str | Path) -> dict[str, str]:
    """Read a joint-map TOML file: role -> joint name.

    Raises
    ------
    ConfigError
        Naming the file and the key for a missing file, bad TOML, an unknown role or a
        value that is not a string.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"--joint-map {path}: cannot read ({err.strerror or err})") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"--joint-map {path}: not valid TOML ({err})") from err
    extra = sorted(set(doc) - {"roles"})
    if extra or not isinstance(doc.get("roles"), dict):
        raise ConfigError(
            f"--joint-map {path}: expected one table [roles] of role = \"joint name\""
            + (f"; unknown key(s) {', '.join(extra)}" if extra else "")
        )
    out = {}
    for role, joint in doc["roles"].items():
        if role not in ROLES:
            raise ConfigError(
                f"--joint-map {path}: roles.{role}: unknown role; roles are {', '.join(ROLES)}"
            )
        if not isinstance(joint, str) or not joint:
            raise ConfigError(f"--joint-map {path}: roles.{role}: must be a joint name string")
        out[role] = joint
    return out


AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def sampled_positions(motion) -> np.ndarray:
    """World joint positions (S, J, 3) of at most ``POSITION_FRAMES`` evenly spaced frames."""
    idx = sample_frames(np.arange(motion.n_frames))
    lt = None if motion.local_translations is None else motion.local_translations[idx]
    return forward_kinematics(motion.skeleton, motion.root_positions[idx],
                              motion.rotations[idx], lt)


def detect_up(motion) -> str:
    """The world axis the rig stands along: ``"y"``, ``"z"``, ``"-z"``, ... (legs point the
    other way, :func:`synergy_core.body.rig_geometry.geometry_roles`); ``"y"`` when the
    geometry finds no legs."""
    try:
        up = geometry_roles(motion.skeleton, sampled_positions(motion))["up"]
    except RigGeometryError:
        return "y"
    k = int(np.argmax(np.abs(up)))
    return ("" if up[k] > 0 else "-") + "xyz"[k]


def to_y_up(motion, up: str = "auto"):
    """The motion turned so that ``up`` becomes +y (the convention of :class:`Motion`).

    Parameters
    ----------
    motion : Motion
    up : {"auto", "x", "y", "z", "-x", "-y", "-z"}
        The file's up axis; ``"auto"`` detects it (:func:`detect_up`). The rotation is
        the smallest one taking ``up`` onto +y (half a turn about x for ``"-y"``);
        ``provenance["up"]`` records the axis.
    """
    axis = detect_up(motion) if up == "auto" else up
    if axis.lstrip("-") not in AXES:
        raise ConfigError(f"up axis must be auto, x, y, z, -x, -y or -z, got {up!r}")
    a = np.array(AXES[axis.lstrip("-")]) * (-1.0 if axis.startswith("-") else 1.0)
    y = np.array(AXES["y"])
    if axis == "y":
        return replace(motion, provenance={**motion.provenance, "up": "y"})
    R = np.diag([1.0, -1.0, -1.0]) if axis == "-y" else rotvec_to_matrix(
        np.cross(a, y) * np.pi / 2)
    off0 = motion.skeleton.offsets[0]
    rot = motion.rotations.copy()
    rot[:, 0] = R @ rot[:, 0]
    root = (motion.root_positions + off0) @ R.T - off0
    return replace(motion, rotations=rot, root_positions=root,
                   provenance={**motion.provenance, "up": axis})


def attach_roles(motion, overrides: dict[str, str] | None = None):
    """The motion with its resolved joint map stored in ``motion.skeleton.roles``.

    Geometry (when names do not settle every role) uses the motion's own poses.
    """
    skeleton = replace(motion.skeleton, roles=None)
    names = name_roles(skeleton)
    positions = None
    if any(role not in names for role in CORE_ROLES):
        positions = sampled_positions(motion)
    found = resolve(skeleton, positions, overrides)
    roles = {role: (skeleton.names[j], method) for role, (j, method) in found.items()}
    return replace(motion, skeleton=replace(skeleton, roles=roles))


def attach_all(clips: dict, overrides: dict[str, str] | None = None) -> dict:
    """:func:`attach_roles` on every motion of a clip dict (markers pass through).

    A joint map names the joints of one rig: its overrides apply to the clips whose rig
    has all the joints it names, and the others keep their own map.

    Raises
    ------
    ConfigError
        When overrides are given and no clip's rig has the joints they name.
    """
    from synergy_core.body.motion import Motion

    wanted = set((overrides or {}).values())
    out, applied, lacking = {}, False, set()
    for name, clip in clips.items():
        if isinstance(clip, Motion):
            fits = wanted <= set(clip.skeleton.names)
            applied |= fits and bool(wanted)
            lacking |= set() if fits else wanted - set(clip.skeleton.names)
            clip = attach_roles(clip, overrides if fits else None)
        out[name] = clip
    if wanted and not applied:
        raise ConfigError(
            f"joint map: no clip's rig has the joint(s) {', '.join(sorted(lacking))}"
        )
    return out
