"""What the walkers walk in: a tiled ground that shows depth, columns, goals, corridors.

- Ground: a checkerboard of ``tile_m`` tiles around the figures, plain beyond (one mesh,
  per-vertex colours, drawn by the same lean shader as the bodies), so distance and speed
  over the ground can be seen;
  on a treadmill it moves with the belt (:func:`stimuli.placement.treadmill`).
- A scenario's layout (:class:`Layout`, from a scenario TOML or shipped name): its
  columns as cylinders standing on the floor, every avatar's goal as a disc in the
  avatar's colour, and zone rectangles (the folk dance's corridor) as outlines.

Every part is one pyrender mesh (one draw call), built once per clip.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GROUND_COLOURS = ((0.80, 0.80, 0.77), (0.60, 0.61, 0.60))
COLUMN_COLOUR = (0.72, 0.66, 0.58)
ZONE_COLOUR = (0.05, 0.05, 0.16)
COLUMN_HEIGHT_M = 3.0
GOAL_RADIUS_M = 0.3
FLOOR_COLOUR = (0.70, 0.705, 0.685)


@dataclass(frozen=True)
class Layout:
    """Static things of a scenario, in world metres (ground plane x, z).

    Parameters
    ----------
    columns : ndarray, shape (C, 2)
        Column centres (x, z).
    column_radii : ndarray, shape (C,)
    goals : ndarray, shape (N, 2)
        Goal of each avatar (x, z); NaN rows for avatars without a goal.
    zones : ndarray, shape (Z, 4)
        Rectangles ``[x_min, x_max, z_min, z_max]``.
    """

    columns: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    column_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    goals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    zones: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @classmethod
    def from_scenario(cls, spec: str) -> Layout:
        """Columns, goals and zone of a scenario (TOML path or shipped name)."""
        from synergy_core import crowd as sc

        scen = sc.load(spec)
        goals = np.concatenate([np.asarray(g.goals, float).reshape(-1, 2) for g in scen.groups])
        zones = np.zeros((0, 4)) if scen.zone is None else np.array([scen.zone["rect"]])
        zones = zones[:, [0, 1, 2, 3]]
        return cls(
            np.asarray(scen.columns.centres, float).reshape(-1, 2),
            np.asarray(scen.columns.radii, float).reshape(-1),
            goals,
            zones,
        )

    def points(self) -> np.ndarray:
        """Ground points (K, 3) the camera should keep in view (columns and goals)."""
        xz = np.concatenate([self.columns, self.goals[np.all(np.isfinite(self.goals), 1)]])
        return np.stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]], axis=1)


def _mesh(pyrender, positions, normals, colours, faces):
    """One pyrender mesh with per-vertex colours (drawn by the Lambert shader)."""
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=1.0
    )
    colour4 = np.concatenate([colours, np.ones((len(colours), 1))], axis=1)
    prim = pyrender.Primitive(
        positions=np.asarray(positions, np.float32),
        normals=np.asarray(normals, np.float32),
        color_0=colour4.astype(np.float32),
        indices=np.asarray(faces, np.uint32),
        material=material,
    )
    mesh = pyrender.Mesh([prim])
    mesh._bounds = np.stack([positions.min(axis=0), positions.max(axis=0)])  # pyrender 0.1.45
    return mesh


def _quads(x0, x1, z0, z1, y: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (4Q, 3) and upward-facing triangles (2Q, 3) of axis-aligned quads."""
    x0, x1, z0, z1 = (np.atleast_1d(np.asarray(v, float)) for v in (x0, x1, z0, z1))
    Q = len(x0)
    verts = np.stack([np.stack([x0, np.full(Q, y), z0], 1), np.stack([x0, np.full(Q, y), z1], 1),
                      np.stack([x1, np.full(Q, y), z1], 1), np.stack([x1, np.full(Q, y), z0], 1)],
                     axis=1).reshape(-1, 3)  # fmt: skip
    base = 4 * np.arange(Q)[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    return verts, faces


def ground_mesh(
    pyrender, bounds: np.ndarray, tile_m: float = 1.0, grid_m: float = 8.0, margin_m: float = 25.0
):
    """Floor at y = 0 under ``bounds`` (2, 3): a checkerboard out to ``grid_m`` beyond them,
    plain grey (``FLOOR_COLOUR``) from there out to ``margin_m``, as one mesh without overlap
    (one draw call, every floor pixel shaded once; far tiles would only add edges and
    moire). Tiles are aligned to multiples of ``2 tile_m``, so a belt shift of ``2 tile_m``
    looks the same."""
    period = 2.0 * tile_m
    lo = np.floor((bounds[0, [0, 2]] - grid_m) / period) * period
    hi = np.ceil((bounds[1, [0, 2]] + grid_m) / period) * period
    gx, gz = np.meshgrid(np.arange(lo[0], hi[0], tile_m), np.arange(lo[1], hi[1], tile_m),
                         indexing="ij")  # fmt: skip
    gx, gz = gx.ravel(), gz.ravel()
    parity = (np.round(gx / tile_m) + np.round(gz / tile_m)).astype(int) % 2
    (x0, z0), (x1, z1) = lo - margin_m, hi + margin_m
    # the plain border: four quads around the tiled square
    bx0, bx1 = [x0, x0, x0, hi[0]], [x1, x1, lo[0], x1]
    bz0, bz1 = [z0, hi[1], lo[1], lo[1]], [lo[1], z1, hi[1], hi[1]]
    verts, faces = _quads(np.concatenate([gx, bx0]), np.concatenate([gx + tile_m, bx1]),
                          np.concatenate([gz, bz0]), np.concatenate([gz + tile_m, bz1]), 0.0)
    colours = np.concatenate([np.asarray(GROUND_COLOURS)[parity], np.tile(FLOOR_COLOUR, (4, 1))])
    normals = np.tile([0.0, 1.0, 0.0], (len(verts), 1))
    return _mesh(pyrender, verts, normals, np.repeat(colours, 4, axis=0), faces)


def layout_mesh(pyrender, layout: Layout, palette, segments: int = 24):
    """Columns, goal discs and zone outlines of ``layout`` as one mesh, or None if empty."""
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    theta = 2.0 * np.pi * np.arange(segments) / segments
    ring = np.stack([np.cos(theta), np.zeros(segments), np.sin(theta)], axis=1)
    k = np.arange(segments)
    k1 = (k + 1) % segments
    for (x, z), r in zip(layout.columns, layout.column_radii, strict=True):
        base = np.array([x, 0.0, z]) + r * ring
        top = base + [0.0, COLUMN_HEIGHT_M, 0.0]
        verts = np.concatenate([base, top, top, [[x, COLUMN_HEIGHT_M, z]]])
        normals = np.concatenate([ring, ring, np.tile([0.0, 1.0, 0.0], (segments + 1, 1))])
        cap = 2 * segments
        faces = np.concatenate([np.stack([k, k + segments, k1 + segments], 1),
                                np.stack([k, k1 + segments, k1], 1),
                                np.stack([np.full(segments, 3 * segments), cap + k1, cap + k], 1)])
        parts.append((verts, normals, np.tile(COLUMN_COLOUR, (len(verts), 1)), faces))  # fmt: skip
    for i, (x, z) in enumerate(layout.goals):
        if not np.all(np.isfinite([x, z])):
            continue
        verts = np.concatenate([[[x, 0.006, z]], np.array([x, 0.006, z]) + GOAL_RADIUS_M * ring])
        faces = np.stack([np.zeros(segments, int), 1 + k1, 1 + k], 1)
        colour = np.tile(palette[i % len(palette)], (len(verts), 1))
        parts.append((verts, np.tile([0.0, 1.0, 0.0], (len(verts), 1)), colour, faces))
    w = 0.08
    for x0, x1, z0, z1 in layout.zones:
        verts, faces = _quads([x0, x0, x0, x1 - w], [x1, x1, x0 + w, x1],
                              [z0, z1 - w, z0, z0], [z0 + w, z1, z1, z1], 0.004)  # fmt: skip
        parts.append((verts, np.tile([0.0, 1.0, 0.0], (len(verts), 1)),
                      np.tile(ZONE_COLOUR, (len(verts), 1)), faces))  # fmt: skip
    if not parts:
        return None
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    return _mesh(
        pyrender,
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
        np.concatenate([p[3] + o for p, o in zip(parts, offsets, strict=True)]),
    )
