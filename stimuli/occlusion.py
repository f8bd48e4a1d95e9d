"""Point-light dot occlusion: a dot hidden where the walker's own body is in front of it.

The body is the smooth body's chains (``stimuli.skin.body_chains``): each bone a capsule
of the mean radius of its two joints. A marker dot at joint j is occluded in a frame when
the line of sight from the camera to the dot passes within a bone's radius of a bone that
does not touch j and does not hold the dot inside its capsule, at a point nearer to the
camera than the dot by more than that radius (so the far arm disappears behind the
trunk in a side view, as on a real walker). Pure
numpy, vectorised over frames, walkers, dots and bones; the same function serves a live
display (give it the frame's joints and camera position).
"""

from __future__ import annotations

import numpy as np


def _closest(p0, d0, p1, d1):
    """Parameters (s, t) in [0, 1] of the closest points of segments p0 + s d0 and
    p1 + t d1 (Ericson 2005, 5.1.9), elementwise over broadcast leading axes."""
    r = p0 - p1
    a = np.sum(d0 * d0, -1)
    e = np.sum(d1 * d1, -1)
    f = np.sum(d1 * r, -1)
    c = np.sum(d0 * r, -1)
    b = np.sum(d0 * d1, -1)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12, np.clip((b * f - c * e) / denom, 0, 1), 0.0)
        t = (b * s + f) / np.maximum(e, 1e-12)
        t = np.clip(t, 0, 1)
        s = np.clip((b * t - c) / np.maximum(a, 1e-12), 0, 1)
    return s, t


def occluded(
    markers: np.ndarray,
    joints: np.ndarray,
    marker_joints: np.ndarray,
    bones: np.ndarray,
    radii: np.ndarray,
    eyes: np.ndarray,
) -> np.ndarray:
    """Which marker dots the walker's body hides.

    Parameters
    ----------
    markers : ndarray, shape (F, N, M, 3)
        Dot positions, metres.
    joints : ndarray, shape (F, N, J, 3)
        Joint positions of the same walkers.
    marker_joints : ndarray of int, shape (M,)
        The joint each dot sits on.
    bones : ndarray of int, shape (B, 2)
        Joint pairs of the body's bones.
    radii : ndarray, shape (B,)
        Bone radii, metres.
    eyes : ndarray, shape (F, 3)
        Camera position per frame.

    Returns
    -------
    ndarray of bool, shape (F, N, M)
    """
    sight = markers - eyes[:, None, None, :]  # eye -> dot, (F, N, M, 3)
    a = joints[:, :, bones[:, 0]][:, :, None]  # (F, N, 1, B, 3)
    d = joints[:, :, bones[:, 1]][:, :, None] - a
    eye = np.broadcast_to(eyes[:, None, None, None, :], a.shape[:2] + (1, 1, 3))
    s, t = _closest(eye, sight[:, :, :, None], a, d)
    near = eye + s[..., None] * sight[:, :, :, None]  # on the line of sight
    gap = np.linalg.norm(near - (a + t[..., None] * d), axis=-1)
    length = np.linalg.norm(sight, axis=-1)[..., None]  # (F, N, M, 1)
    in_front = (1.0 - s) * length > radii
    # a dot inside a bone's capsule (a hip marker in the pelvis) sits on its surface
    dot = markers[:, :, :, None]
    u = np.clip(np.sum((dot - a) * d, -1) / np.maximum(np.sum(d * d, -1), 1e-12), 0, 1)
    outside = np.linalg.norm(dot - (a + u[..., None] * d), axis=-1) > radii
    touches = np.any(bones[None, :, :] == marker_joints[:, None, None], axis=-1)  # (M, B)
    return np.any((gap < radii) & in_front & outside & ~touches, axis=-1)


def body_capsules(figures) -> tuple[np.ndarray, np.ndarray]:
    """Bones (B, 2) and radii (B,) of the smooth body of ``figures``' rig (its first
    frame's first avatar as the rest posture)."""
    return capsules(figures.parents, figures.names, figures.positions[0, 0])


def capsules(parents, names, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bones (B, 2) and radii (B,) of the smooth body of a rig, from joint positions
    ``rest`` (J, 3), metres (``stimuli.skin.body_chains``)."""
    from stimuli.skin import body_chains

    bones, radii = [], []
    for chain, r, _ in body_chains(parents, names, rest):
        for i in range(len(chain) - 1):
            bones.append((chain[i], chain[i + 1]))
            radii.append(0.5 * (r[i] + r[i + 1]))
    return np.array(bones, int).reshape(-1, 2), np.array(radii)
