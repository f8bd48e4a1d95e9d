"""Puppet figures: one capsule per bone, all avatars merged into one triangle mesh.

A capsule around the bone from joint a to joint b with radius r is a unit sphere
split at its equator: every template vertex u (|u| = 1) maps to

    v = a + r * R u + [u_z > 0] * (b - a),        normal n = R u

where R rotates +z onto the bone direction. So the vertices and normals of every
capsule of every avatar come out of one broadcast expression per frame, with no
per-limb meshes and no per-limb draw calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Capsule radius (metres) by substring of the joint name, checked in order.
RADIUS_RULES: tuple[tuple[str, float], ...] = (
    ("head", 0.095),
    ("neck", 0.05),
    ("spine", 0.10),
    ("chest", 0.10),
    ("abdomen", 0.10),
    ("torso", 0.10),
    ("pelvis", 0.09),
    ("root", 0.09),
    ("hip", 0.075),
    ("upleg", 0.07),
    ("thigh", 0.07),
    ("knee", 0.055),
    ("leg", 0.055),
    ("shin", 0.055),
    ("shoulder", 0.055),
    ("collar", 0.05),
    ("clavicle", 0.05),
    ("forearm", 0.04),
    ("elbow", 0.04),
    ("arm", 0.045),
    ("ankle", 0.045),
    ("foot", 0.045),
    ("toe", 0.035),
    ("wrist", 0.035),
    ("hand", 0.04),
)
DEFAULT_RADIUS = 0.045
MIN_BONE_LENGTH = 0.01


def bone_radius(parent_name: str, child_name: str) -> float:
    """Capsule radius in metres for the bone from ``parent_name`` to ``child_name``.

    The bone is named after its parent joint (the segment the joint moves), except for
    end sites and heads, which name the segment they close.
    """
    for name in (parent_name.lower(), child_name.lower()):
        if "head" in name:
            return RADIUS_RULES[0][1]
    key = parent_name.lower()
    for sub, r in RADIUS_RULES:
        if sub in key:
            return r
    return DEFAULT_RADIUS


def _capsule_template(n_segments: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit-sphere vertices (V, 3), top-half flags (V,) and faces (Fc, 3) of a capsule.

    A UV sphere whose equator ring is doubled (one copy per hemisphere), so the two
    halves can be pulled apart along z into a cylinder. Faces wind counter-clockwise
    seen from outside.
    """
    n_lat = n_segments // 2
    lon = 2.0 * np.pi * np.arange(n_segments) / n_segments
    top_lat = np.linspace(np.pi / 2, 0.0, n_lat + 1)[1:]  # below the north pole .. equator
    bottom_lat = np.linspace(0.0, -np.pi / 2, n_lat + 1)[:-1]  # equator .. above the south pole
    lat = np.concatenate([top_lat, bottom_lat])
    n_rings = len(lat)
    rings = np.stack(
        [
            np.cos(lat)[:, None] * np.cos(lon)[None, :],
            np.cos(lat)[:, None] * np.sin(lon)[None, :],
            np.broadcast_to(np.sin(lat)[:, None], (n_rings, n_segments)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    vertices = np.concatenate([rings, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    is_top = np.concatenate([np.repeat(np.arange(n_rings) < n_lat, n_segments), [True, False]])
    north, south = n_rings * n_segments, n_rings * n_segments + 1
    k = np.arange(n_segments)
    k1 = (k + 1) % n_segments
    r = np.arange(n_rings - 1)[:, None]
    a, b = r * n_segments + k, r * n_segments + k1
    c, d = a + n_segments, b + n_segments
    last = (n_rings - 1) * n_segments
    faces = np.concatenate(
        [
            np.stack([np.full(n_segments, north), k, k1], 1),
            np.stack([a, c, d], -1).reshape(-1, 3),
            np.stack([a, d, b], -1).reshape(-1, 3),
            np.stack([np.full(n_segments, south), last + k1, last + k], 1),
        ]
    )
    return vertices, is_top, faces.astype(np.uint32)


def bone_frames(direction: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) whose third column is the unit ``direction`` (..., 3)."""
    helper = np.zeros_like(direction)
    use_y = np.abs(direction[..., 0]) > 0.9
    helper[..., 0] = ~use_y
    helper[..., 1] = use_y
    e1 = np.cross(helper, direction)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(direction, e1)
    return np.stack([e1, e2, direction], axis=-1)


@dataclass(frozen=True)
class Puppet:
    """Capsule geometry of a figure, for any number of avatars at once.

    Parameters
    ----------
    bone_parent, bone_child : ndarray of int, shape (B,)
        Joint indices of the two ends of each bone.
    radii : ndarray, shape (B,)
        Capsule radius of each bone, metres.
    n_segments : int
        Subdivisions around each capsule (even).
    """

    bone_parent: np.ndarray
    bone_child: np.ndarray
    radii: np.ndarray
    n_segments: int = 12

    @classmethod
    def from_rest(
        cls,
        parents: np.ndarray,
        names: tuple[str, ...],
        rest_positions: np.ndarray,
        n_segments: int = 12,
    ) -> Puppet:
        """Build from the parent tree and one posture (J, 3); bones under 1 cm are dropped."""
        parents = np.asarray(parents, int)
        child = np.flatnonzero(parents >= 0)
        parent = parents[child]
        length = np.linalg.norm(rest_positions[child] - rest_positions[parent], axis=-1)
        keep = length >= MIN_BONE_LENGTH
        child, parent = child[keep], parent[keep]
        radii = np.array(
            [bone_radius(names[p], names[c]) for p, c in zip(parent, child, strict=True)]
        )
        # A bone never gets thicker than half its length, so short segments stay recognisable.
        radii = np.minimum(radii, 0.5 * length[keep])
        return cls(parent, child, radii, n_segments)

    @property
    def template(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _capsule_template(self.n_segments)

    @property
    def n_bones(self) -> int:
        return len(self.bone_parent)

    @property
    def n_vertices(self) -> int:
        """Vertices per avatar."""
        return self.n_bones * len(self.template[0])

    @property
    def max_radius(self) -> float:
        return float(self.radii.max())

    def faces(self, n_avatars: int) -> np.ndarray:
        """Triangle indices (n_avatars * B * Fc, 3) of the merged crowd mesh."""
        unit, _, faces = self.template
        V = len(unit)
        offsets = np.arange(n_avatars * self.n_bones, dtype=np.uint32) * V
        return (faces[None, :, :] + offsets[:, None, None]).reshape(-1, 3)

    def vertices(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and normals of every capsule of every avatar.

        Parameters
        ----------
        positions : ndarray, shape (N, J, 3)
            Joint positions of N avatars, metres.

        Returns
        -------
        vertices, normals : ndarray, shape (N * B * V, 3), float32
        """
        unit, is_top, _ = self.template
        a = positions[:, self.bone_parent, :]
        d = positions[:, self.bone_child, :] - a
        length = np.linalg.norm(d, axis=-1, keepdims=True)
        direction = np.where(length > 1e-9, d / np.maximum(length, 1e-12), [0.0, 1.0, 0.0])
        R = bone_frames(direction)  # (N, B, 3, 3)
        normals = np.einsum("nbij,vj->nbvi", R, unit)
        verts = a[:, :, None, :] + self.radii[None, :, None, None] * normals
        verts += is_top[None, None, :, None] * d[:, :, None, :]
        return verts.reshape(-1, 3).astype(np.float32), normals.reshape(-1, 3).astype(np.float32)
