"""The skeleton: joint names, the parent tree and rest offsets."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree.

    Parameters
    ----------
    names : tuple of str, length J
        Joint names. End sites (BVH ``End Site``) are joints too, flagged in
        ``end_site``; they carry no rotation of their own.
    parents : ndarray of int, shape (J,)
        Index of each joint's parent, ``-1`` for the root. Parents come before
        their children (topological order), so forward kinematics is one pass.
    offsets : ndarray, shape (J, 3)
        Rest offset of each joint from its parent, in metres, in the parent's frame.
        The root's offset is added to the root trajectory.
    end_site : ndarray of bool, shape (J,)
        True for end sites.
    channels : tuple of tuple of str, length J
        BVH channel names per joint (e.g. ``("Zrotation", "Xrotation", "Yrotation")``);
        empty for end sites. Kept so that a BVH file is written back as it was read.
    roles : dict, optional
        The rig's resolved joint map, anatomical role -> (joint name, method), set by
        :func:`synergy_core.body.jointmap.attach_roles`; read first by
        :func:`synergy_core.body.anatomy.find_joint`.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    end_site: np.ndarray = field(default=None)  # type: ignore[assignment]
    channels: tuple[tuple[str, ...], ...] = field(default=None)  # type: ignore[assignment]
    roles: dict | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        parents = np.asarray(self.parents, dtype=int)
        offsets = np.asarray(self.offsets, dtype=float)
        n = len(self.names)
        end_site = (
            np.zeros(n, dtype=bool) if self.end_site is None else np.asarray(self.end_site, bool)
        )
        channels = self.channels if self.channels is not None else tuple(() for _ in range(n))
        if parents.shape != (n,) or offsets.shape != (n, 3) or end_site.shape != (n,):
            raise ValueError("names, parents, offsets and end_site must have one entry per joint")
        if len(channels) != n:
            raise ValueError("channels must have one entry per joint")
        if n == 0 or parents[0] != -1:
            raise ValueError("joint 0 must be the root (parent -1)")
        if np.any(parents[1:] >= np.arange(1, n)) or np.any(parents[1:] < 0):
            raise ValueError("parents must precede their children (topological order)")
        if len(set(self.names)) != n:
            raise ValueError("joint names must be unique")
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "end_site", end_site)
        object.__setattr__(self, "channels", tuple(tuple(c) for c in channels))
        if self.roles:
            unknown = sorted({j for j, _ in self.roles.values()} - set(self.names))
            if unknown:
                raise ValueError(f"roles name joints the skeleton lacks: {', '.join(unknown)}")
            object.__setattr__(
                self, "roles", {r: (str(j), str(m)) for r, (j, m) in self.roles.items()}
            )

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def rotating(self) -> np.ndarray:
        """Indices of the joints that carry a rotation (not end sites)."""
        return np.flatnonzero(~self.end_site)

    def index(self, name: str) -> int:
        """Index of the joint called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints are {', '.join(self.names)}") from None

    def children(self, j: int) -> np.ndarray:
        return np.flatnonzero(self.parents == j)

    def to_dict(self) -> dict:
        """JSON-safe description (for model files)."""
        return {
            "names": list(self.names),
            "parents": self.parents.tolist(),
            "offsets": self.offsets.tolist(),
            "end_site": self.end_site.tolist(),
            "channels": [list(c) for c in self.channels],
            **({"roles": {r: list(v) for r, v in self.roles.items()}} if self.roles else {}),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        return cls(
            names=tuple(d["names"]),
            parents=np.asarray(d["parents"], int),
            offsets=np.asarray(d["offsets"], float),
            end_site=np.asarray(d["end_site"], bool),
            channels=tuple(tuple(c) for c in d["channels"]),
            roles={r: tuple(v) for r, v in d["roles"].items()} if d.get("roles") else None,
        )
