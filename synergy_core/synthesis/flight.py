"""Foot-planted propagation with a flight phase (running; DESIGN.md 4, thesis 5.1.2).

:class:`~synergy_core.synthesis.propagation.FootPlanter` keeps the lowest foot on the
floor at every step. A running body leaves the floor: the ground can push but not
pull, so when keeping the lowest foot on the floor would need the root to accelerate
downwards faster than gravity, the body takes off. In flight the root follows the
ballistic path of its take-off velocity,

    X(t + dt) = X(t) + V dt,   V_y(t + dt) = V_y(t) - g dt,

with the heading frame's horizontal velocity held, until the lowest foot reaches the
floor again (landing), after which foot planting resumes from the landing foot.
The downward acceleration of the attached root is the second difference of its
support height over ``window_s`` (single-step differences are noisy where the contact
point switches between heel and toe); walking stays attached (its attached root never
falls faster than gravity), a run has a flight phase in every step. A body only takes
off while its root moves forwards (a morph between two styles can make the planted
root slide backwards for a moment; it does not leave the floor then).

A crowd controls the walking speed of a synthesised walker without touching its
cadence (which its pacemaker sets, DESIGN.md 6) through ``stride``: the horizontal
displacement of each step is scaled by it (1: foot planted; below 1 the stance foot
slides back by the missing part, e.g. an avatar that waits for a blocked lane marks
time on the spot).
"""

from __future__ import annotations

import numpy as np

from synergy_core.synthesis.propagation import FootPlanter, rotate_y

#: Gravitational acceleration, m/s^2.
GRAVITY = 9.81


class BallisticFootPlanter(FootPlanter):
    """:class:`FootPlanter` with a ballistic flight phase.

    Parameters
    ----------
    skeleton, n_avatars, positions, headings, flat_slope, kernels
        As :class:`FootPlanter`.
    dt : float
        Step of the calls to :meth:`step`, seconds.
    gravity : float
        m/s^2.
    window_s : float
        Spacing of the second difference that estimates the attached root's
        acceleration, seconds.

    Attributes
    ----------
    flying : ndarray of bool, shape (N,)
        No foot on the floor at the last step.
    velocity : ndarray, shape (N, 3)
        Root velocity of the last step, m/s.
    stride : ndarray, shape (N,)
        Factor on each step's horizontal displacement (1: planted feet), set by the caller.
    """

    def __init__(
        self,
        skeleton,
        n_avatars: int,
        positions: np.ndarray | None = None,
        headings: np.ndarray | None = None,
        flat_slope: float = 0.25,
        kernels: str = "compiled",
        *,
        dt: float,
        gravity: float = GRAVITY,
        window_s: float = 0.05,
    ):
        super().__init__(skeleton, n_avatars, positions, headings, flat_slope, kernels)
        self.dt = float(dt)
        self.gravity = float(gravity)
        self._w = max(1, int(round(window_s / self.dt)))
        N = int(n_avatars)
        self.flying = np.zeros(N, bool)
        self.velocity = np.zeros((N, 3))
        self._support = np.full((N, 2 * self._w), np.nan)  # support heights t-2w .. t-1
        self._recent = np.zeros((N, self._w + 1, 3))  # root translations t-w .. t
        self._attached_steps = np.zeros(N, np.intp)
        self.stride = np.ones(N)

    def state_dict(self) -> dict[str, np.ndarray]:
        state = super().state_dict()
        state.update(
            flying=self.flying.copy(),
            stride=self.stride.copy(),
            velocity=self.velocity.copy(),
            support=self._support.copy(),
            recent=self._recent.copy(),
            attached_steps=self._attached_steps.copy(),
        )
        return state

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        super().load_state_dict(state)
        self.flying = np.array(state["flying"], bool)
        self.stride = np.array(state["stride"], float)
        self.velocity = np.array(state["velocity"], float)
        self._support = np.array(state["support"], float)
        self._recent = np.array(state["recent"], float)
        self._attached_steps = np.array(state["attached_steps"], np.intp)

    def step(self, local: np.ndarray) -> np.ndarray:
        """Place this step's poses in the world, in flight where the floor lets go.

        Parameters
        ----------
        local : ndarray, shape (N, J, 3)
            Joint positions in the heading frame, metres.

        Returns
        -------
        ndarray, shape (N, J, 3)
            World joint positions, metres.
        """
        dt, g, w = self.dt, self.gravity, self._w
        before = self.translation.copy()
        support = -local[:, self.feet.reshape(-1), 1].min(axis=1)
        world = super().step(local)  # attached: self.translation[:, 1] == support
        acc = (support - 2.0 * self._support[:, w] + self._support[:, 0]) / (w * dt) ** 2
        ballistic_y = before[:, 1] + self.velocity[:, 1] * dt - 0.5 * g * dt * dt
        v = self.velocity
        forward = np.cos(self.heading) * v[:, 0] - np.sin(self.heading) * v[:, 2]
        take_off = ~self.flying & (self._attached_steps >= w) & (acc < -g) & (forward > 0)
        fly = (self.flying | take_off) & (ballistic_y > support)
        t = self.translation
        moved = fly | (self.stride != 1.0)
        if moved.any():
            f = np.flatnonzero(moved)
            step = np.where(fly[f, None], self.velocity[f] * dt, t[f] - before[f])
            t[f, 0] = before[f, 0] + self.stride[f] * step[:, 0]
            t[f, 2] = before[f, 2] + self.stride[f] * step[:, 2]
            t[f, 1] = np.where(fly[f], ballistic_y[f], t[f, 1])
            world[f] = rotate_y(local[f], self.heading[f]) + t[f, None, :]
            # the next step's contact point: where this step's pose puts it
            wpts = world[f][:, self.feet.reshape(-1)].reshape(len(f), 2, 2, 3)
            self._anchor_world[f] = wpts[np.arange(len(f)), self.stance[f], self._anchor_point[f]]
        self._recent = np.concatenate((self._recent[:, 1:], self.translation[:, None]), axis=1)
        # take-off velocity: the attached root's over the window (a stance-foot switch
        # moves the root unevenly within a step)
        attached_velocity = (self._recent[:, -1] - self._recent[:, 0]) / (w * dt)
        falling = self.velocity.copy()
        falling[:, 1] -= g * dt
        self.velocity = np.where(fly[:, None], falling, attached_velocity)
        self.flying = fly
        self._attached_steps = np.where(fly, 0, self._attached_steps + 1)
        self._support = np.column_stack((self._support[:, 1:], support))
        return world
