"""Walker placement: translating along the path, or in place on a treadmill; azimuth.

Treadmill walking (as in the BioMotion toolbox and Troje's BML walker): the root's
horizontal motion is removed, so the pelvis stays where it started while the limbs
move as recorded; the ground is a belt that moves backwards under the walker at the
root's speed, so a stance foot stays planted relative to the moving ground.

The whole crowd is first turned about the vertical through its starting centre so
that its mean walking direction becomes +z. A treadmill walker then faces +z, which is
the direction :func:`stimuli.camera.heading_of` reports for figures that do not
travel, so camera viewpoints keep their meaning (``front`` sees the face).

Azimuth (facing direction relative to the viewer, degrees): 0 walks towards the
viewer, +90 to the viewer's right, -90 to the left, 180 away. The camera rigs place
the camera at ``viewpoint`` degrees about the walking direction, and a walker seen from
viewpoint ``a`` walks to the viewer's right by ``-sin(a)``; so azimuth ``alpha`` is the
viewpoint ``-alpha`` (:func:`viewpoint_of_azimuth`).

Live presentation uses the same functions: ``treadmill(positions)`` on the frames of
a clip (or on each chunk of live synthesis, with the chunk's first root as origin)
gives the in-place joint positions and the belt offset of the ground per frame.
"""

from __future__ import annotations

import numpy as np

from stimuli.camera import heading_of


def yaw_rotation(angle: float) -> np.ndarray:
    """Rotation (3, 3) about +y by ``angle`` radians (+z turns towards +x)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def face_plus_z(positions: np.ndarray) -> np.ndarray:
    """Turn a crowd about the vertical through its start so that it walks along +z.

    Parameters
    ----------
    positions : ndarray, shape (F, N, J, 3)
        Joint positions, metres; joint 0 is each avatar's root.

    Returns
    -------
    ndarray, shape (F, N, J, 3)
        Rotated by ``-heading_of(positions)`` about the vertical through the mean root
        position of the first frame.
    """
    heading = heading_of(positions)
    if heading == 0.0:
        return positions
    pivot = positions[0, :, 0].mean(axis=0) * np.array([1.0, 0.0, 1.0])
    R = yaw_rotation(-heading)
    return (positions - pivot) @ R.T + pivot


def treadmill(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Walk in place: remove each root's horizontal motion; return the belt offset.

    Parameters
    ----------
    positions : ndarray, shape (F, N, J, 3)
        Joint positions, metres, y up; joint 0 is each avatar's root.

    Returns
    -------
    in_place : ndarray, shape (F, N, J, 3)
        The crowd turned to walk along +z (:func:`face_plus_z`), then every joint of
        avatar n shifted by ``-(root_n(t) - root_n(0))`` in x and z: each root stays at
        its first horizontal position, its height is kept.
    belt : ndarray, shape (F, 3)
        Ground offset per frame (metres, y = 0): minus the crowd's mean horizontal root
        displacement, so the ground moves as the walkers' feet push it.
    """
    turned = face_plus_z(np.asarray(positions, float))
    roots = turned[:, :, 0, :]
    drift = roots - roots[:1]
    drift[..., 1] = 0.0
    in_place = turned - drift[:, :, None, :]
    return in_place, -drift.mean(axis=1)


def viewpoint_of_azimuth(azimuth_deg: float) -> float:
    """Camera viewpoint (degrees about the walking direction) that shows a walker at
    ``azimuth_deg`` (0 towards the viewer, +90 walking to the viewer's right)."""
    return float(-azimuth_deg)
