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

from synergy_core.body.anatomy import CORE_ROLES, ROLES, name_roles, resolve, sample_frames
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


def attach_roles(motion, overrides: dict[str, str] | None = None):
    """The motion with its resolved joint map stored in ``motion.skeleton.roles``.

    Geometry (when names do not settle every role) uses the motion's own poses.
    """
    skeleton = replace(motion.skeleton, roles=None)
    names = name_roles(skeleton)
    positions = None
    if any(role not in names for role in CORE_ROLES):
        positions = sample_frames(motion.positions())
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
