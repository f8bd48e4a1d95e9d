"""The heading dynamics of every avatar, stepped as arrays (DESIGN.md 5, thesis 5.7-5.11).

:class:`Navigator` sums the goal term (5.8), the avoidance of avatars (5.9) and of their
predicted collisions (5.11) and of columns, low-pass filters the heading with a time
constant of one step cycle and slows avatars whose lane ahead is blocked.
"""

from __future__ import annotations

import numpy as np

from synergy_core.crowd.navigation import (
    NavigationParams,
    Pairs,
    goal_term,
    heading_vector,
    nearest_in_lane,
    neighbour_pairs,
    pair_repellers,
    speed_factor,
    wrap_angle,
)
from synergy_core.crowd.obstacles import Columns


class Navigator:
    """Heading dynamics of N avatars with goals, columns and each other (eqs. 5.7-5.11).

    Holds the navigation heading (the variable of eq. 5.7) and the walked heading
    (the navigation heading low-pass filtered over one step cycle). Positions are
    owned by the caller (:class:`synergy_core.crowd.crowd.Crowd`), which walks each avatar
    along its walked heading.

    Parameters
    ----------
    headings : ndarray, shape (N,)
        Initial headings, radians.
    goals : ndarray, shape (N, 2)
        Goal per avatar, ``(x, z)`` metres; NaN rows have no goal term.
    params : NavigationParams
    columns : Columns, optional
    goal_radius_m : float
        An avatar closer than this to its goal has reached it.

    Attributes
    ----------
    passing : ndarray of bool, shape (N,)
        Avatars whose goal is a waypoint to walk through (no slowing, no stop);
        the caller moves their goal on when it is reached.
    """

    def __init__(
        self,
        headings: np.ndarray,
        goals: np.ndarray,
        params: NavigationParams | None = None,
        columns: Columns | None = None,
        goal_radius_m: float = 0.5,
    ) -> None:
        self.params = params or NavigationParams()
        self.heading = np.array(headings, dtype=float)
        self.nav_heading = self.heading.copy()
        self.goals = np.array(goals, dtype=float).reshape(len(self.heading), 2)
        self.columns = columns or Columns(np.zeros((0, 2)), np.zeros(0))
        self.goal_radius_m = float(goal_radius_m)
        self.turn_rate = np.zeros_like(self.heading)
        self.speed = np.ones_like(self.heading)
        self.passing = np.zeros(len(self.heading), dtype=bool)

    def reached(self, positions: np.ndarray) -> np.ndarray:
        """Bool (N,): within ``goal_radius_m`` of the goal (False without a goal)."""
        dist = np.linalg.norm(self.goals - positions, axis=-1)
        return np.where(np.isnan(dist), False, dist < self.goal_radius_m)

    def heading_rate(
        self, positions: np.ndarray, velocities: np.ndarray, pairs: Pairs
    ) -> np.ndarray:
        """Right-hand side dphi/dt of eq. 5.7 at the navigation headings; (N,) rad/s.

        ``pairs`` are the neighbour pairs from :func:`neighbour_pairs`. The goal
        term is weighted by the avatar's last lane speed factor (:meth:`speed_scale`):
        an avatar stopped by another in its lane lets the repellers turn it aside
        instead of being held face to face by its goal (a standing deadlock).
        """
        p = self.params
        phi = self.nav_heading
        avoid, predict = pair_repellers(phi, velocities, pairs, p)  # 5.9, 5.11
        return (
            p.gain_goal * self.speed * goal_term(phi, positions, self.goals)
            + p.gain_avoid * (avoid + self.columns.avoid(phi, positions, p))
            + p.gain_predict * predict
        )

    def speed_scale(self, positions: np.ndarray, pairs: Pairs) -> np.ndarray:
        """Walking-speed factor in [0, 1] from the clearance ahead (:func:`speed_factor`)
        along the walked headings, slowed near the goal and 0 once it is reached; (N,)."""
        p = self.params
        clear = nearest_in_lane(self.heading, pairs, p.slow_distance_m, 2 * p.body_radius_m)
        self.speed = speed_factor(clear, p)
        to_goal = np.linalg.norm(self.goals - positions, axis=-1)
        arrive = np.clip(np.nan_to_num(to_goal, nan=np.inf) / p.slow_distance_m, 0.0, 1.0)
        arrive = np.where(self.passing, 1.0, arrive)
        stop = self.reached(positions) & ~self.passing
        return np.where(stop, 0.0, self.speed * arrive)

    def velocities(
        self, positions: np.ndarray, speed: np.ndarray | float, pairs: Pairs
    ) -> np.ndarray:
        """Floor velocities (N, 2), m/s: ``speed`` (m/s) along the walked headings,
        scaled by :meth:`speed_scale` and sliding along close columns."""
        v = (speed * self.speed_scale(positions, pairs))[:, None] * heading_vector(self.heading)
        return self.columns.slide(positions, v, self.params)

    def step(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        dt: float,
        step_period_s: np.ndarray | float,
        pairs: Pairs | None = None,
    ) -> np.ndarray:
        """Advance the headings by one step of ``dt`` seconds (forward Euler).

        Parameters
        ----------
        positions, velocities : ndarray, shape (N, 2)
            Current floor positions (m) and velocities (m/s).
        dt : float
            Seconds.
        step_period_s : ndarray, shape (N,) or float
            Time constant of the heading low-pass filter (one step cycle), seconds.
        pairs : Pairs, optional
            Neighbour pairs within ``predict_range_m``; searched here when omitted.

        Returns
        -------
        ndarray, shape (N,)
            Walked headings after the step, radians.
        """
        if pairs is None:
            pairs = neighbour_pairs(positions, self.params.predict_range_m)
        rate = self.heading_rate(positions, velocities, pairs)
        self.nav_heading = wrap_angle(self.nav_heading + dt * rate)
        lag = wrap_angle(self.nav_heading - self.heading)
        limit = self.params.max_turn_rate
        self.turn_rate = np.clip(lag / np.asarray(step_period_s, dtype=float), -limit, limit)
        self.heading = wrap_angle(self.heading + dt * self.turn_rate)
        return self.heading
