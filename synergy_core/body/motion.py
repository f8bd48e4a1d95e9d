"""The central motion object."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from synergy_core.body.kinematics import (
    angles_to_rotations,
    forward_kinematics,
    rotations_to_angles,
)
from synergy_core.body.skeleton import Skeleton


class FrameTiming:
    """``duration`` and ``times`` of anything sampled at ``fps`` with ``n_frames``."""

    fps: float
    n_frames: int

    @property
    def duration(self) -> float:
        """Duration in seconds, ``n_frames / fps``."""
        return self.n_frames / self.fps

    @property
    def times(self) -> np.ndarray:
        """Frame times in seconds, shape (F,)."""
        return np.arange(self.n_frames) / self.fps


@dataclass(frozen=True)
class Motion(FrameTiming):
    """A skeletal motion: skeleton, root trajectory and local joint rotations.

    Coordinates are metres, y up, floor in the x-z plane.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
        Frame rate in Hz.
    root_positions : ndarray, shape (F, 3)
        Root translation per frame, metres (the root offset is added on top).
    rotations : ndarray, shape (F, J, 3, 3)
        Local rotation of every joint relative to its parent; the root's is its
        world orientation. End sites hold the identity.
    local_translations : ndarray, shape (F, J, 3), optional
        Per-frame local offsets for rigs with position channels on non-root joints.
    name : str
        Clip name.
    provenance : dict
        Where the data came from: ``source`` (file), ``dataset``, ``licence``, ...
    """

    skeleton: Skeleton
    fps: float
    root_positions: np.ndarray
    rotations: np.ndarray
    local_translations: np.ndarray | None = None
    name: str = "motion"
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        F = self.root_positions.shape[0]
        J = self.skeleton.n_joints
        if self.root_positions.shape != (F, 3):
            raise ValueError(f"root_positions must be (F, 3), got {self.root_positions.shape}")
        if self.rotations.shape != (F, J, 3, 3):
            raise ValueError(f"rotations must be ({F}, {J}, 3, 3), got {self.rotations.shape}")
        if self.local_translations is not None and self.local_translations.shape != (F, J, 3):
            raise ValueError("local_translations must be (F, J, 3)")
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")

    # -- sizes -----------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.root_positions.shape[0]

    # -- derived quantities -----------------------------------------------------
    def positions(self) -> np.ndarray:
        """World joint positions by forward kinematics, shape (F, J, 3), metres."""
        return forward_kinematics(
            self.skeleton, self.root_positions, self.rotations, self.local_translations
        )

    def angles(self) -> np.ndarray:
        """Joint angles as continuous rotation vectors, shape (F, J, 3), radians."""
        return rotations_to_angles(self.rotations, time_axis=0)

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_angles(
        cls,
        skeleton: Skeleton,
        fps: float,
        root_positions: np.ndarray,
        angles: np.ndarray,
        **kwargs,
    ) -> Motion:
        """Build a motion from rotation vectors of shape (F, J, 3)."""
        return cls(
            skeleton, fps, np.asarray(root_positions, float), angles_to_rotations(angles), **kwargs
        )

    def slice(self, start: int, stop: int) -> Motion:
        """Frames ``start:stop`` as a new motion."""
        lt = None if self.local_translations is None else self.local_translations[start:stop]
        return replace(
            self,
            root_positions=self.root_positions[start:stop],
            rotations=self.rotations[start:stop],
            local_translations=lt,
        )

    def __repr__(self) -> str:
        return (
            f"<Motion {self.name!r}: {self.n_frames} frames at {self.fps:g} fps "
            f"({self.duration:.2f} s), {self.skeleton.n_joints} joints>"
        )
