"""Static obstacles of a scene: cylindrical columns standing on the floor (DESIGN.md 5).

Columns repel the heading like avatars do (5.9) and, in contact, walkers slide along
them (:meth:`Columns.slide`) instead of stopping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from synergy_core.crowd.navigation import NavigationParams, angular_half_width, bearing, repeller
from synergy_core.errors import ConfigError


@dataclass(frozen=True)
class Columns:
    """Static cylindrical obstacles standing on the floor.

    Parameters
    ----------
    centres : ndarray, shape (C, 2)
        ``(x, z)`` in metres.
    radii : ndarray, shape (C,)
        Metres.
    """

    centres: np.ndarray
    radii: np.ndarray

    def __post_init__(self) -> None:
        centres = np.asarray(self.centres, dtype=float).reshape(-1, 2)
        radii = np.broadcast_to(np.asarray(self.radii, dtype=float), (len(centres),)).copy()
        if np.any(radii <= 0):
            raise ConfigError("column radii must be positive")
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "_tree", cKDTree(centres) if len(centres) else None)

    def __len__(self) -> int:
        return len(self.centres)

    def surface_distance(self, positions: np.ndarray) -> np.ndarray:
        """Distance from each point (N, 2) to the nearest column surface, metres; (N,)."""
        if not len(self):
            return np.full(len(positions), np.inf)
        d = np.linalg.norm(positions[:, None, :] - self.centres[None], axis=-1) - self.radii
        return d.min(axis=1)

    def near(
        self, positions: np.ndarray, params: NavigationParams
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(avatar, column) pairs within the avoidance range of the surface.

        Returns
        -------
        i, c : ndarray of int, shape (P,)
            Avatar and column index.
        d : ndarray, shape (P, 2)
            Column centre relative to the avatar, metres.
        gap : ndarray, shape (P,)
            Distance from the avatar's footprint to the column surface, metres (>= 0).
        """
        if not len(self):
            return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2)), np.zeros(0)
        reach = params.avoid_range_m + params.body_radius_m + float(self.radii.max())
        pairs = cKDTree(positions).sparse_distance_matrix(self._tree, reach, output_type="ndarray")
        i, c = pairs["i"].astype(int), pairs["j"].astype(int)
        d = self.centres[c] - positions[i]
        gap = np.maximum(np.linalg.norm(d, axis=-1) - self.radii[c] - params.body_radius_m, 0.0)
        return i, c, d, gap

    def avoid(self, phi: np.ndarray, positions: np.ndarray, params: NavigationParams) -> np.ndarray:
        """sum over columns of h_avoid, eq. 5.9, with d = distance to the surface; (N,)."""
        i, c, d, gap = self.near(positions, params)
        reach = self.radii[c] + params.body_radius_m
        h = repeller(
            phi[i],
            bearing(d) + params.pass_bias,
            gap,
            params,
            params.avoid_range_m,
            angular_half_width(reach, np.linalg.norm(d, axis=-1)),
        )
        return np.bincount(i, weights=h, minlength=len(phi))

    def slide(
        self, positions: np.ndarray, velocities: np.ndarray, params: NavigationParams
    ) -> np.ndarray:
        """Velocities with the part towards a close column removed (sliding contact).

        The heading dynamics alone have a local minimum where a goal lies behind a
        column: the goal term holds the avatar against the column while the repeller,
        cut off at pi/2, cannot turn it past tangential. Within ``stop_distance_m`` of
        a surface the inward velocity component is scaled down linearly, to zero at
        contact, so the avatar slides around the column instead of entering it.

        Parameters
        ----------
        positions, velocities : ndarray, shape (N, 2)
            Metres and m/s.
        params : NavigationParams

        Returns
        -------
        ndarray, shape (N, 2)
        """
        i, c, d, gap = self.near(positions, params)
        close = gap < params.stop_distance_m
        i, d, gap = i[close], d[close], gap[close]
        n = d / np.linalg.norm(d, axis=-1, keepdims=True)
        inward = np.maximum(np.einsum("pa,pa->p", velocities[i], n), 0.0)
        block = inward * (1.0 - gap / params.stop_distance_m)
        out = velocities.copy()
        np.add.at(out, i, -block[:, None] * n)
        return out
