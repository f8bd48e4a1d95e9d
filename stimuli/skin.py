"""A smooth, continuous body: one tube-skinned mesh per avatar, whatever the rig.

The body is chains of the skeleton found by anatomy (``find_joint``): the trunk
(pelvis to head), two legs (pelvis to toe, and the heel where the rig has one) and two
arms (from the trunk to the wrist).
Each chain is one tube: rings of ``S`` vertices at every joint and at two places inside
every bone, closed by hemispherical caps at both ends. A ring inside a bone is
perpendicular to the bone; a ring at a joint is perpendicular to the bisector of the
two bones meeting there (mitre), so neighbouring bones share the ring and the surface
bends without seams or gaps. Ring frames are carried from ring to ring along each
chain (each ring's first axis is the previous one's projected onto its plane), so
tubes do not twist. Vertices are the skinning of the rings by the joints:

    v = c + r (cos(phi) (cos(theta) e1 + sin(theta) e2) + sin(phi) t),  n = (v - c) / r

with ``c = (1 - s) p_a + s p_b`` on the bone (a, b), ``t`` the ring's axis and ``phi``
nonzero only on the caps.

Joints that belong to no chain are not drawn: end sites that are not limbs (eyes,
fingers, the pelvis "spurs" of some rigs) and side branches. A chain that ends in a
joint with a single end-site child (``Head_end``, ``Hand_end``, ``Toe_end``) is
extended to it, tapering; the trunk only half way, so that the head is a ball between
the skull's base and its top. Radii are fractions of the body height estimated from the
skeleton's leg length (thigh plus shank = 0.49 of stature, Winter 2009), so a child's
rig gets a child's proportions. The mesh uses the renderer's one merged buffer and the
lean Lambert shader (``stimuli.render.AvatarRenderer``), like the capsule puppet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.errors import SynergyError

#: Radius / stature at the chains' anatomical joints.
RADIUS = {
    "trunk": {"pelvis": 0.068, "middle": 0.076, "neck": 0.03, "head": 0.062, "end": 0.062},
    "leg": {"pelvis": 0.05, "hip": 0.05, "knee": 0.032, "ankle": 0.024, "toe": 0.019,
            "heel": 0.02, "end": 0.015},
    "arm": {"start": 0.034, "shoulder": 0.033, "elbow": 0.025, "wrist": 0.02, "end": 0.019},
}  # fmt: skip
#: Thigh plus shank length as a fraction of stature (Winter 2009, table 4.1).
LEG_OF_STATURE = 0.49
MIN_BONE_LENGTH = 0.01
CAP_ANGLES = np.deg2rad([90.0, 60.0, 30.0])
INNER_RINGS = (1.0 / 3.0, 2.0 / 3.0)


class SkinError(SynergyError, ValueError):
    """The rig lacks what a smooth body needs (a head and a leg)."""


def _path(parents: np.ndarray, top: int, bottom: int) -> list[int]:
    """Joints from ``top`` down to its descendant ``bottom`` (inclusive)."""
    out = [bottom]
    while out[-1] != top:
        if out[-1] < 0:
            raise SkinError(f"joint {bottom} does not hang below joint {top}")
        out.append(int(parents[out[-1]]))
    return out[::-1]


def _extend(parents: np.ndarray, joint: int) -> list[int]:
    """The single end-site child of ``joint`` (a leaf), if it has exactly one child."""
    children = np.flatnonzero(parents == joint)
    if len(children) == 1 and not np.any(parents == children[0]):
        return [int(children[0])]
    return []


def body_chains(parents, names, rest) -> list[tuple[list[int], list[float], float]]:
    """Chains of joints and their radii (metres) for a rig.

    Parameters
    ----------
    parents : ndarray of int, shape (J,)
    names : tuple of str
    rest : ndarray, shape (J, 3)
        A posture (metres), for the bone lengths.

    Returns
    -------
    list of (joints, radii, end)
        Trunk, legs and arms found in the rig; joints closer than 1 cm to the previous
        joint of their chain are merged into it. ``end``: the fraction of the last bone
        the tube covers (0.5 for a trunk that ends in the head's end site, else 1).
    """
    from synergy_core.body.anatomy import find_joint
    from synergy_core.body.skeleton import Skeleton

    parents = np.asarray(parents, int)
    offsets = np.zeros_like(rest)
    offsets[1:] = rest[1:] - rest[parents[1:]]
    sk = Skeleton(tuple(names), parents, offsets)
    head = find_joint(sk, "head")
    if head is None:
        raise SkinError("a smooth body needs a head joint; use the capsule body")

    def first(*parts, side=None):
        for part in parts:
            j = find_joint(sk, part, side)
            if j is not None:
                return part, j
        return None, None

    length = {}
    for side in ("left", "right"):
        _, hip = first("hip", side=side)
        _, ankle = first("ankle", side=side)
        if hip is not None and ankle is not None:
            p = _path(parents, hip, ankle)
            length[side] = float(np.linalg.norm(np.diff(rest[p], axis=0), axis=1).sum())
    if not length:
        raise SkinError("a smooth body needs a leg (hip to ankle); use the capsule body")
    stature = max(length.values()) / LEG_OF_STATURE

    chains = []
    top = _extend(parents, head)
    trunk = _path(parents, 0, head) + top
    neck = find_joint(sk, "neck")
    keys = {0: "pelvis", head: "head", neck: "neck"}
    chains.append(_radii(trunk, keys, RADIUS["trunk"], "middle", rest, stature, 0.5 if top else 1))
    for side in ("left", "right"):
        part, distal = first("toe", "ankle", "knee", side=side)
        if distal is not None:
            joints = _path(parents, 0, distal) + _extend(parents, distal)
            keys = {0: "pelvis"}
            for p in ("hip", "knee", "ankle", "toe"):
                j = find_joint(sk, p, side)
                if j is not None:
                    keys[j] = p
            chains.append(_radii(joints, keys, RADIUS["leg"], None, rest, stature))
            heel, ankle = find_joint(sk, "heel", side), find_joint(sk, "ankle", side)
            if heel is not None and ankle is not None and parents[heel] == ankle:
                keys = {ankle: "ankle", heel: "heel"}
                chains.append(_radii([ankle, heel], keys, RADIUS["leg"], None, rest, stature))
        part, distal = first("wrist", "elbow", side=side)
        if distal is not None:
            down = _path(parents, 0, distal)
            start = max(i for i, j in enumerate(down) if j in trunk)
            joints = down[start:] + _extend(parents, distal)
            keys = {joints[0]: "start"}
            for p in ("shoulder", "elbow", "wrist"):
                j = find_joint(sk, p, side)
                if j is not None:
                    keys[j] = p
            chains.append(_radii(joints, keys, RADIUS["arm"], None, rest, stature))
    return chains


def _radii(joints, keys, table, middle, rest, stature, end=1.0):
    """Merge joints under 1 cm apart; radius per joint from its anatomical key, the chain's
    end site, or interpolated along the chain between known ones."""
    kept = [joints[0]]
    for j in joints[1:]:
        if np.linalg.norm(rest[j] - rest[kept[-1]]) >= MIN_BONE_LENGTH:
            kept.append(j)
    radius = np.full(len(kept), np.nan)
    for i, j in enumerate(kept):
        if j in keys:
            radius[i] = table[keys[j]]
        elif i == len(kept) - 1:
            radius[i] = table["end"]
        elif middle is not None:
            radius[i] = table[middle]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rest[kept], axis=0), axis=1))])
    known = np.isfinite(radius)
    radius = np.interp(arc, arc[known], radius[known])
    return kept, list(radius * stature), end


@dataclass(frozen=True)
class SmoothBody:
    """Ring layout of the skinned tubes, for any number of avatars of one rig.

    Build with :meth:`from_rest`. Arrays have one entry per ring (R rings in all).
    """

    c0: np.ndarray
    c1: np.ndarray
    s: np.ndarray
    q: np.ndarray  # (R, 4): tangent = unit(unit(p[q1] - p[q0]) + unit(p[q3] - p[q2]))
    radius: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    prev: np.ndarray  # previous ring of the chain, -1 at a chain's first ring
    levels: tuple[np.ndarray, ...]
    ring_faces: np.ndarray  # (Q, 2): consecutive rings joined by a band of quads
    n_segments: int = 12

    @classmethod
    def from_rest(cls, parents, names, rest, n_segments: int = 12) -> SmoothBody:
        """Rings of the trunk, legs and arms of a rig (see :func:`body_chains`)."""
        cols = {k: [] for k in ("c0", "c1", "s", "q", "radius", "cos", "sin", "prev", "level")}

        def ring(c0, c1, s, q, r, phi, level):
            for key, value in zip(("c0", "c1", "s", "q", "radius", "cos", "sin", "level"),
                                  (c0, c1, s, q, r, np.cos(phi), np.sin(phi), level),
                                  strict=True):  # fmt: skip
                cols[key].append(value)
            cols["prev"].append(len(cols["prev"]) - 1 if level > 0 else -1)

        bands = []
        for joints, radii, reach in body_chains(parents, names, np.asarray(rest, float)):
            if len(joints) < 2:
                continue
            start = len(cols["c0"])
            a, b = joints[0], joints[1]
            level = 0
            for phi in CAP_ANGLES:  # start cap, from its pole
                ring(a, a, 0.0, (a, b, a, b), radii[0], -phi, level)
                level += 1
            last = len(joints) - 2
            for i in range(last + 1):
                a, b = joints[i], joints[i + 1]
                q_joint = (joints[i - 1], a, a, b) if i > 0 else (a, b, a, b)
                ring(a, a, 0.0, q_joint, radii[i], 0.0, level)
                level += 1
                for s in INNER_RINGS:
                    s = s * (reach if i == last else 1.0)
                    r = (1 - s) * radii[i] + s * radii[i + 1]
                    ring(a, b, s, (a, b, a, b), r, 0.0, level)
                    level += 1
            for phi in (0.0, *CAP_ANGLES[::-1]):  # end ring, end cap to its pole
                ring(a, b, reach, (a, b, a, b), radii[-1], phi, level)
                level += 1
            n = len(cols["c0"]) - start
            bands.append(np.stack([np.arange(start, start + n - 1),
                                   np.arange(start + 1, start + n)], axis=1))  # fmt: skip
        if not bands:
            raise SkinError("the rig has no chain of two joints to skin")
        level = np.array(cols["level"])
        return cls(
            np.array(cols["c0"]), np.array(cols["c1"]), np.array(cols["s"]),
            np.array(cols["q"]), np.array(cols["radius"]), np.array(cols["cos"]),
            np.array(cols["sin"]), np.array(cols["prev"]),
            tuple(np.flatnonzero(level == k) for k in range(level.max() + 1)),
            np.concatenate(bands), n_segments,
        )  # fmt: skip

    @property
    def n_rings(self) -> int:
        return len(self.c0)

    @property
    def n_vertices(self) -> int:
        """Vertices per avatar."""
        return self.n_rings * self.n_segments

    @property
    def max_radius(self) -> float:
        return float(self.radius.max())

    def faces(self, n_avatars: int) -> np.ndarray:
        """Triangles (n_avatars * 2 * Q * S, 3), counter-clockwise seen from outside."""
        S = self.n_segments
        k = np.arange(S)
        k1 = (k + 1) % S
        lo = self.ring_faces[:, 0:1] * S
        hi = self.ring_faces[:, 1:2] * S
        a, b, c, d = lo + k, lo + k1, hi + k1, hi + k
        one = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
        offsets = np.arange(n_avatars, dtype=np.int64)[:, None, None] * self.n_vertices
        return (one[None] + offsets).reshape(-1, 3).astype(np.uint32)

    def vertices(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and normals of every avatar's body.

        Parameters
        ----------
        positions : ndarray, shape (N, J, 3)
            Joint positions, metres.

        Returns
        -------
        vertices, normals : ndarray, shape (N * R * S, 3), float32
        """
        p = np.asarray(positions, float)
        s = self.s[None, :, None]
        centre = (1.0 - s) * p[:, self.c0] + s * p[:, self.c1]
        q = self.q
        t = _unit(_unit(p[:, q[:, 1]] - p[:, q[:, 0]]) + _unit(p[:, q[:, 3]] - p[:, q[:, 2]]))
        e1 = np.empty_like(t)
        for k, rings in enumerate(self.levels):
            tk = t[:, rings]
            if k == 0:
                guess = np.where(np.abs(tk[..., 1:2]) < 0.9, [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
            else:
                guess = e1[:, self.prev[rings]]
            guess = guess - np.sum(guess * tk, axis=-1, keepdims=True) * tk
            e1[:, rings] = _unit(guess)
        e2 = np.cross(t, e1)
        theta = 2.0 * np.pi * np.arange(self.n_segments) / self.n_segments
        around = np.cos(theta)[:, None] * e1[:, :, None] + np.sin(theta)[:, None] * e2[:, :, None]
        normals = (self.cos_phi[None, :, None, None] * around
                   + self.sin_phi[None, :, None, None] * t[:, :, None])  # fmt: skip
        verts = centre[:, :, None] + self.radius[None, :, None, None] * normals
        return verts.reshape(-1, 3).astype(np.float32), normals.reshape(-1, 3).astype(np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` (..., 3) scaled to unit length (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)
