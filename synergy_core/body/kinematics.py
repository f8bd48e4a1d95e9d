"""Forward kinematics and joint angles, vectorised over frames and avatars."""

from __future__ import annotations

import numpy as np

from synergy_core.body.rotations import matrix_to_rotvec, rotvec_to_matrix, unwrap_rotvec
from synergy_core.body.skeleton import Skeleton


def forward_kinematics(
    skeleton: Skeleton,
    root_positions: np.ndarray,
    rotations: np.ndarray,
    local_translations: np.ndarray | None = None,
    return_global_rotations: bool = False,
):
    """World positions of every joint.

    One pass over the joints in topological order; every step is vectorised over
    all leading axes (frames, avatars), so N avatars x F frames cost J matrix
    products of shape (..., 3, 3).

    Parameters
    ----------
    skeleton : Skeleton
    root_positions : ndarray, shape (..., 3)
        Root translation in metres (world frame), added to the root's offset.
    rotations : ndarray, shape (..., J, 3, 3)
        Local rotation of each joint relative to its parent (identity for end sites).
    local_translations : ndarray, shape (..., J, 3), optional
        Per-frame local offsets, for rigs with position channels on non-root joints;
        defaults to the skeleton's rest offsets.
    return_global_rotations : bool
        Also return the world rotation of each joint.

    Returns
    -------
    positions : ndarray, shape (..., J, 3)
    global_rotations : ndarray, shape (..., J, 3, 3), only if requested
    """
    rotations = np.asarray(rotations, dtype=float)
    lead = rotations.shape[:-3]
    J = skeleton.n_joints
    offsets = skeleton.offsets if local_translations is None else local_translations
    offsets = np.broadcast_to(offsets, lead + (J, 3))
    pos = np.empty(lead + (J, 3))
    glob = np.empty(lead + (J, 3, 3))
    glob[..., 0, :, :] = rotations[..., 0, :, :]
    pos[..., 0, :] = root_positions + offsets[..., 0, :]
    for j in range(1, J):
        p = skeleton.parents[j]
        pos[..., j, :] = pos[..., p, :] + np.einsum(
            "...ab,...b->...a", glob[..., p, :, :], offsets[..., j, :]
        )
        glob[..., j, :, :] = glob[..., p, :, :] @ rotations[..., j, :, :]
    if return_global_rotations:
        return pos, glob
    return pos


def rotations_to_angles(rotations: np.ndarray, time_axis: int = 0) -> np.ndarray:
    """Local rotations (..., J, 3, 3) to continuous rotation vectors (..., J, 3).

    The 2*pi ambiguity is resolved along ``time_axis`` (DESIGN.md 1).
    """
    return unwrap_rotvec(matrix_to_rotvec(rotations), axis=time_axis)


def angles_to_rotations(angles: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., J, 3) to local rotation matrices (..., J, 3, 3)."""
    return rotvec_to_matrix(angles)
