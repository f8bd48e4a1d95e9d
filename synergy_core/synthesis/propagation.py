"""Propagation of the root without foot skating (thesis 5.1.2, DESIGN.md 4).

The synthesised joint angles say nothing about where the body is. Each step the
foot whose lowest point (heel or toe) is lower is the stance foot; its lower point is
the contact point. The root is translated in the floor plane and turned about the
vertical so that the contact point keeps its world position and, while the foot is
flat, the stance foot its horizontal direction (heel to toe); the pelvis height puts
the lowest foot point on the floor, so the pelvis rises and falls with the heels.
Vectorised over avatars.

Foot skating is measured on any motion (mocap or synthesised) as the horizontal
speed of the stance foot's centre (midway between heel and toe).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.body.anatomy import find_joint, require_joints
from synergy_core.body.motion import Motion
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import ConfigError


def foot_points(skeleton: Skeleton) -> np.ndarray:
    """Joint indices of heel and toe of each foot, shape (2 feet (left, right), 2 (heel, toe)).

    Rigs without heel or toe end sites use the ankle for the heel and the toe joint
    (or the ankle) for the toe.
    """
    legs = require_joints(
        skeleton,
        {"left ankle": ("ankle", "left"), "right ankle": ("ankle", "right")},
        "foot-planted propagation",
    )
    out = np.empty((2, 2), dtype=np.intp)
    for f, side in enumerate(("left", "right")):
        heel = find_joint(skeleton, "heel", side)
        toe = find_joint(skeleton, "toe", side)
        ankle = legs[f"{side} ankle"]
        out[f] = (ankle if heel is None else heel, ankle if toe is None else toe)
    return out


def _yaw(vec: np.ndarray) -> np.ndarray:
    """Horizontal angle of vectors (..., 3), from +x towards -z (counter-clockwise from above)."""
    return np.arctan2(-vec[..., 2], vec[..., 0])


def rotate_y(points: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate points (N, ..., 3) about the vertical by angle (N,), same sense as :func:`_yaw`."""
    c = np.cos(angle).reshape(angle.shape + (1,) * (points.ndim - 2))
    s = np.sin(angle).reshape(c.shape)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.stack((c * x + s * z, y, -s * x + c * z), axis=-1)


class FootPlanter:
    """Foot-planted propagation of N avatars (thesis 5.1.2).

    Parameters
    ----------
    skeleton : Skeleton
    n_avatars : int
    positions : ndarray, shape (N, 2), optional
        Start position of each root in the floor plane, ``(x, z)`` metres.
    headings : ndarray, shape (N,), optional
        Start headings, radians (from +x towards -z).
    flat_slope : float
        The stance foot turns the body only while it is flat: heel and toe heights
        differ by less than ``flat_slope`` times the heel-toe distance (0.25: about 14
        degrees of pitch).
    kernels : {"compiled", "array"}
        One compiled loop over the avatars (:func:`~synergy_core.synthesis.kernels.
        planter_step`), or the same step as array operations; the same positions.

    Attributes
    ----------
    heading : ndarray, shape (N,)
        Current heading, radians (unwrapped).
    translation : ndarray, shape (N, 3)
        World translation X of the heading frame: ``world = R_y(heading) local + X``.
    stance : ndarray of int, shape (N,)
        Current stance foot (0 left, 1 right).
    """

    def __init__(
        self,
        skeleton: Skeleton,
        n_avatars: int,
        positions: np.ndarray | None = None,
        headings: np.ndarray | None = None,
        flat_slope: float = 0.25,
        kernels: str = "compiled",
    ):
        if kernels not in ("compiled", "array"):
            raise ConfigError(f"kernels must be 'compiled' or 'array', got {kernels!r}")
        self.kernels = kernels
        self.skeleton = skeleton
        self.flat_slope = float(flat_slope)
        self.feet = foot_points(skeleton)
        N = int(n_avatars)
        self.heading = np.zeros(N) if headings is None else np.array(headings, float)
        self.translation = np.zeros((N, 3))
        if positions is not None:
            self.translation[:, [0, 2]] = positions
        self.stance = np.zeros(N, dtype=np.intp)
        self._anchor_world = np.zeros((N, 3))
        self._anchor_point = np.zeros(N, dtype=np.intp)  # 0 heel, 1 toe
        self._foot_yaw = np.zeros(N)
        self._flat = np.zeros(N, bool)
        self._started = False

    def state_dict(self) -> dict[str, np.ndarray]:
        """Copy of the propagation state (for saving and restoring)."""
        return {
            "heading": self.heading.copy(),
            "translation": self.translation.copy(),
            "stance": self.stance.copy(),
            "anchor_world": self._anchor_world.copy(),
            "anchor_point": self._anchor_point.copy(),
            "foot_yaw": self._foot_yaw.copy(),
            "flat": self._flat.copy(),
            "started": np.array(self._started),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`state_dict`."""
        self.heading = np.array(state["heading"], float)
        self.translation = np.array(state["translation"], float)
        self.stance = np.array(state["stance"], np.intp)
        self._anchor_world = np.array(state["anchor_world"], float)
        self._anchor_point = np.array(state["anchor_point"], np.intp)
        self._foot_yaw = np.array(state["foot_yaw"], float)
        self._flat = np.array(state["flat"], bool)
        self._started = bool(state["started"])

    def step(self, local: np.ndarray) -> np.ndarray:
        """Place this step's poses in the world.

        Parameters
        ----------
        local : ndarray, shape (N, J, 3)
            Joint positions in the heading frame (root rotation without heading, root
            translation zero), metres.

        Returns
        -------
        ndarray, shape (N, J, 3)
            World joint positions, metres.
        """
        if self.kernels == "compiled":
            return self._step_compiled(local)
        N = local.shape[0]
        idx = np.arange(N)
        pts = local[:, self.feet.reshape(-1)].reshape(N, 2, 2, 3)  # (N, foot, heel|toe, 3)
        heel_toe = pts[:, :, 1] - pts[:, :, 0]
        foot_yaw = _yaw(heel_toe)  # (N, 2)
        length = np.linalg.norm(heel_toe, axis=-1)
        flat_now = np.abs(heel_toe[..., 1]) < self.flat_slope * length
        if self._started:
            s = self.stance
            # keep the stance foot's horizontal direction (heading + local yaw constant)
            # while it is flat on the floor; a foot rolling over heel or toe, or a
            # running foot in flight, gives no reliable direction
            flat = self._flat & flat_now[idx, s]
            turn = _wrap(foot_yaw[idx, s] - self._foot_yaw)
            self.heading = self.heading - np.where(flat, turn, 0.0)
            anchor_local = pts[idx, s, self._anchor_point]
            moved = rotate_y(anchor_local[:, None], self.heading)[:, 0]
            self.translation[:, [0, 2]] = (self._anchor_world - moved)[:, [0, 2]]
        self.translation[:, 1] = -pts[..., 1].reshape(N, -1).min(axis=1)
        world = rotate_y(local, self.heading) + self.translation[:, None, :]
        # choose the stance foot and contact point for the next step from this pose
        lowest = pts[..., 1].argmin(axis=2)  # (N, 2): heel or toe, per foot
        height = pts[..., 1].min(axis=2)
        self.stance = height.argmin(axis=1)
        self._anchor_point = lowest[idx, self.stance]
        wpts = world[:, self.feet.reshape(-1)].reshape(N, 2, 2, 3)
        self._anchor_world = wpts[idx, self.stance, self._anchor_point]
        self._foot_yaw = foot_yaw[idx, self.stance]
        self._flat = flat_now[idx, self.stance]
        self._started = True
        return world

    def _step_compiled(self, local: np.ndarray) -> np.ndarray:
        from synergy_core.synthesis.kernels import planter_step

        # new state arrays each step, as the array form makes (callers may hold the old)
        self.heading, self.translation = self.heading.copy(), self.translation.copy()
        self.stance, self._anchor_world = self.stance.copy(), self._anchor_world.copy()
        self._anchor_point, self._foot_yaw = self._anchor_point.copy(), self._foot_yaw.copy()
        self._flat = self._flat.copy()
        world = planter_step(
            np.ascontiguousarray(local, dtype=float), self.feet, self.flat_slope, self._started,
            self.heading, self.translation, self.stance, self._anchor_world,
            self._anchor_point, self._foot_yaw, self._flat,
        )
        self._started = True
        return world


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.angle(np.exp(1j * angle))


@dataclass(frozen=True)
class FootSkate:
    """Foot skating of a motion: stance-foot horizontal speed, m/s."""

    mean_m_s: float
    p95_m_s: float


#: A foot whose lowest point is within this of the floor stands on it, metres.
CONTACT_M = 0.02


def foot_skate(positions: np.ndarray, skeleton: Skeleton, fps: float) -> FootSkate:
    """Horizontal speed of the stance foot's centre (DESIGN.md 4).

    At each frame the stance foot is the one whose lowest point (heel or toe) is
    lower; its centre (midway between heel and toe) is differenced to the next frame.
    Frames in flight (running: the lowest point more than ``CONTACT_M`` above the
    floor, the 1st percentile of the lowest point's height) are left out: no foot
    stands, so none can skate.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        World joint positions, metres.
    skeleton : Skeleton
    fps : float
        Frames per second.

    Returns
    -------
    FootSkate
        Mean and 95th percentile over the frame pairs that start on the floor.
    """
    feet = foot_points(skeleton)
    F = positions.shape[0]
    pts = positions[:, feet.reshape(-1)].reshape(F, 2, 2, 3)
    stance = pts[..., 1].min(axis=2).argmin(axis=1)
    lowest = pts[..., 1].min(axis=(1, 2))
    standing = lowest[:-1] - np.percentile(lowest, 1) <= CONTACT_M
    centre = pts.mean(axis=2)  # (F, 2, 3)
    frames = np.flatnonzero(standing)
    step = centre[frames + 1, stance[frames]] - centre[frames, stance[frames]]
    speed = np.hypot(step[:, 0], step[:, 2]) * fps
    return FootSkate(float(speed.mean()), float(np.percentile(speed, 95)))


def motion_foot_skate(motion: Motion) -> FootSkate:
    """:func:`foot_skate` of a :class:`Motion`."""
    return foot_skate(motion.positions(), motion.skeleton, motion.fps)


def pelvis_vertical(motion: Motion) -> float:
    """Peak-to-peak vertical motion of the root over the clip, metres."""
    return float(np.ptp(motion.positions()[:, 0, 1]))
