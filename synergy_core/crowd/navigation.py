"""Navigation dynamics of walking avatars (thesis 5.2.1, DESIGN.md 5).

Each avatar i at floor position p_i steers its heading phi_i by

    dphi_i/dt = g_goal h_goal + g_avoid sum_j h_avoid(i, j) + g_pred sum_j h_pcoll(i, j)   (5.7)

    h_goal  = -sin(phi_i - phi_goal)                                                    (5.8)
    h_avoid = sin(phi_i - phi_ij) exp(-(phi_ij - phi_i)^2 / (2 s_phi^2))
                                  exp(-d_ij^2 / (2 s_d^2))                              (5.9)
    phi_ij  = bearing of d_ij = p_j - p_i                                               (5.10)
    h_pcoll = the same repeller at the predicted point of closest approach              (5.11)

The thesis combines the three terms linearly; the gains g are that linear
combination (all 1 in eq. 5.7 as printed). Obstacles j are the other avatars and
static columns (distance measured to the column surface). A repeller is zero where
the obstacle is behind (|phi_ij - phi_i| >= pi/2) or far (beyond 4 m for h_avoid,
8 m for h_pcoll). Neighbour pairs within the 8 m cut-off come from a compiled cell
search, each unordered pair once, and the pair terms are compiled loops over them
(:mod:`synergy_core.crowd.pair_kernels`; tests compare them with the array form).

Two additions make crowds collision- and deadlock-free (not in the thesis, which
steers only): a walking-speed control that slows an avatar with another avatar in
its lane ahead (:func:`speed_factor`), with the goal term weighted by that speed,
and sliding contact along columns (:meth:`Columns.slide`).

The heading the navigation dynamics produce is low-pass filtered with a time
constant of one step cycle before the avatar walks along it, and the filtered
turning rate ``dphi/dt`` drives the morph between straight and turning walks
(:func:`turn_morph`, DESIGN.md 3).

Conventions (those of :func:`synergy_core.body.gait.heading`): floor points are ``(x, z)``
in metres (y is up). A heading phi is the yaw about +y of a body that faces +x at
phi = 0; the walking direction is ``(cos phi, -sin phi)`` in ``(x, z)``, and a left
turn increases phi.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from synergy_core.errors import ConfigError


def _kernels():
    """:mod:`synergy_core.crowd.pair_kernels`, imported on first use (numba)."""
    from synergy_core.crowd import pair_kernels

    return pair_kernels


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles in radians into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def heading_vector(phi: np.ndarray) -> np.ndarray:
    """Unit walking direction ``(cos phi, -sin phi)`` in the ``(x, z)`` floor plane; (..., 2)."""
    phi = np.asarray(phi, dtype=float)
    return np.stack([np.cos(phi), -np.sin(phi)], axis=-1)


def bearing(d: np.ndarray) -> np.ndarray:
    """Heading angle (radians) that points along the floor vectors ``d`` (..., 2); eq. 5.10."""
    d = np.asarray(d, dtype=float)
    return np.arctan2(-d[..., 1], d[..., 0])


@dataclass(frozen=True)
class NavigationParams:
    """Constants of the navigation dynamics (thesis 5.2.1).

    Parameters
    ----------
    sigma_phi : float
        Angular width s_phi of a repeller, radians (thesis: pi/6).
    sigma_d : float
        Distance scale s_d of a repeller, metres (thesis: 1.5 to 2).
    avoid_range_m : float
        Distance beyond which h_avoid is zero (thesis: 4 m).
    predict_range_m : float
        Distance beyond which h_pcoll is zero, and the neighbour-search radius (8 m).
    gain_goal, gain_avoid, gain_predict : float
        Linear weights of the three terms of eq. 5.7, in rad/s.
    max_turn_rate : float
        Largest turning rate |dphi/dt| an avatar walks, rad/s; it gives the turning
        morph weight eta = 1 (DESIGN.md 3).
    body_radius_m : float
        Radius of an avatar's footprint, metres; column distances are measured from
        the column surface minus this radius.
    stop_distance_m, slow_distance_m : float
        Walking-speed control (not in eq. 5.7, which steers only): an avatar slows
        linearly from full speed when another avatar in its lane ahead (lateral
        offset below two body radii) is ``slow_distance_m`` ahead, to a stop at
        ``stop_distance_m``; near columns see :meth:`Columns.slide`.
        It also slows linearly within ``slow_distance_m`` of its goal, so that the
        lagging heading cannot orbit the goal.
    pass_bias : float
        Passing-side convention (not in the thesis), radians: an obstacle's bearing is
        taken as ``pass_bias`` further to the left, so two avatars meeting exactly
        head-on both turn right, and an avatar facing a column straight on passes it
        on the right, instead of deadlocking (the repeller is zero at zero offset).
    """

    sigma_phi: float = np.pi / 6
    sigma_d: float = 1.5
    avoid_range_m: float = 4.0
    predict_range_m: float = 8.0
    gain_goal: float = 3.0
    gain_avoid: float = 3.0
    gain_predict: float = 3.0
    max_turn_rate: float = 1.5
    body_radius_m: float = 0.25
    stop_distance_m: float = 0.7
    slow_distance_m: float = 2.0
    pass_bias: float = 0.15

    def __post_init__(self) -> None:
        for name in ("sigma_phi", "sigma_d", "avoid_range_m", "predict_range_m", "max_turn_rate"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"navigation.{name} must be a positive number, got {value!r}")
        if not self.slow_distance_m > self.stop_distance_m:
            raise ConfigError(
                f"navigation.slow_distance_m ({self.slow_distance_m!r}) must exceed "
                f"navigation.stop_distance_m ({self.stop_distance_m!r})"
            )
        for name in (
            "gain_goal",
            "gain_avoid",
            "gain_predict",
            "body_radius_m",
            "stop_distance_m",
            "pass_bias",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"navigation.{name} must be a non-negative number, got {value!r}")


def goal_term(phi: np.ndarray, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Goal-finding term h_goal = -sin(phi_i - phi_goal), eq. 5.8.

    Parameters
    ----------
    phi : ndarray, shape (N,)
        Headings, radians.
    positions, goals : ndarray, shape (N, 2)
        Floor positions and goals ``(x, z)`` in metres; a goal of NaN gives 0.

    Returns
    -------
    ndarray, shape (N,)
        Turning rate contribution, rad/s per unit gain.
    """
    h = -np.sin(phi - bearing(goals - positions))
    return np.where(np.isnan(h), 0.0, h)


def repeller(
    phi: np.ndarray,
    phi_obstacle: np.ndarray,
    distance: np.ndarray,
    params: NavigationParams,
    cutoff_m: float,
    half_width: np.ndarray | float = 0.0,
) -> np.ndarray:
    """The repeller of eqs. 5.9 and 5.11 for arrays of (avatar, obstacle) pairs.

    Parameters
    ----------
    phi : ndarray, shape (P,)
        Heading of the avatar of each pair, radians.
    phi_obstacle : ndarray, shape (P,)
        Bearing phi_ij of the obstacle from the avatar, radians.
    distance : ndarray, shape (P,)
        Distance d_ij, metres.
    params : NavigationParams
    cutoff_m : float
        Distance beyond which the repeller is zero.
    half_width : float or ndarray, shape (P,)
        Angular half-size of the obstacle seen from the avatar, radians, added to
        s_phi (the thesis treats obstacles as points; a wide column close by must
        repel over its whole width, else the goal term holds the avatar against it).

    Returns
    -------
    ndarray, shape (P,)
        ``sin(phi_i - phi_ij) exp(-(phi_ij-phi_i)^2/(2 s^2)) exp(-d^2/(2 s_d^2))`` with
        ``s = s_phi + half_width``, zero for ``|phi_ij - phi_i| >= pi/2`` or ``d > cutoff_m``.
    """
    delta = wrap_angle(phi_obstacle - phi)
    keep = (np.abs(delta) < np.pi / 2) & (distance <= cutoff_m)
    dk = delta[keep]
    width = params.sigma_phi + np.broadcast_to(half_width, delta.shape)[keep]
    h = np.zeros(delta.shape)
    h[keep] = (
        np.sin(-dk)
        * np.exp(-(dk**2) / (2.0 * width**2))
        * np.exp(-(distance[keep] ** 2) / (2.0 * params.sigma_d**2))
    )
    return h


def angular_half_width(radius: np.ndarray | float, distance: np.ndarray) -> np.ndarray:
    """Half the angle (radians) a disc of ``radius`` subtends at ``distance`` (centres, m)."""
    return np.arcsin(np.clip(radius / np.maximum(distance, 1e-9), 0.0, 1.0))


class Pairs:
    """Neighbouring avatars: every unordered pair (a, b) once, geometry on demand.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
        Floor positions the pairs were found at, metres.
    a, b : ndarray of int, shape (P,)
        The two avatars of each pair.
    nearest : float, optional
        The smallest distance of a pair, metres, if known (else computed on demand).
    cut : float, optional
        Metres: the pairs hold every pair closer than ``cut`` and may hold farther
        ones too (a neighbour list's, :mod:`synergy_core.crowd.neighbours`); the nearest
        distance is then that of the pairs within ``cut`` (``inf`` if none).
    close : tuple of (float, Pairs), optional
        ``(radius, pairs)``: a shorter list holding every pair closer than ``radius``.

    Attributes
    ----------
    i, j : ndarray of int, shape (2P,)
        Both orders of every pair, (a, b) then (b, a): the ordered pairs (i, j), i != j.
    d : ndarray, shape (2P, 2)
        ``p_j - p_i``, metres.
    dist : ndarray, shape (2P,)
        ``|d|``, metres.
    """

    def __init__(
        self,
        positions: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        nearest: float | None = None,
        cut: float | None = None,
        close: tuple[float, Pairs] | None = None,
    ) -> None:
        self.positions = positions
        self.a = a
        self.b = b
        self._nearest = nearest
        self.cut = cut
        self.close = close

    @cached_property
    def i(self) -> np.ndarray:
        return np.concatenate([self.a, self.b])

    @cached_property
    def j(self) -> np.ndarray:
        return np.concatenate([self.b, self.a])

    @cached_property
    def d(self) -> np.ndarray:
        return self.positions[self.j] - self.positions[self.i]

    @cached_property
    def dist(self) -> np.ndarray:
        return np.sqrt(np.einsum("pa,pa->p", self.d, self.d))

    def __len__(self) -> int:
        return len(self.a)

    def min_distance(self) -> float:
        """Smallest distance between the avatars of a pair, metres (inf without pairs)."""
        if self._nearest is None:
            near = self.near(0.0)
            if near is not self:  # the short list has it when it is within its radius
                d = near.min_distance()
                if d <= self.close[0]:
                    self._nearest = d
                    return d
            d = _kernels().nearest_pair_distance(self.positions, self.a, self.b)
            self._nearest = np.inf if self.cut is not None and d > self.cut else d
        return float(self._nearest)

    def near(self, radius: float) -> Pairs:
        """Pairs holding every pair closer than ``radius`` metres: the short list when
        there is one that reaches that far, else these."""
        if self.close is not None and radius <= self.close[0]:
            return self.close[1]
        return self

    def within(self, radius: float) -> Pairs:
        """The pairs closer than ``radius`` metres."""
        a, b = _kernels().pairs_within(self.positions, self.a, self.b, float(radius))
        return Pairs(self.positions, a, b)


def neighbour_pairs(positions: np.ndarray, radius: float) -> Pairs:
    """All pairs of avatars closer than ``radius`` metres (a compiled cell search).

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    radius : float
        Metres.

    Returns
    -------
    Pairs
    """
    positions = np.ascontiguousarray(positions, dtype=float)
    if len(positions) < 2:
        empty = np.zeros(0, np.int64)
        return Pairs(positions, empty, empty, np.inf)
    return Pairs(positions, *_kernels().unordered_pairs(positions, float(radius)))


def pair_repellers(
    phi: np.ndarray,
    velocities: np.ndarray,
    pairs: Pairs,
    params: NavigationParams,
    avoid: bool = True,
    predict: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The sums of :func:`avoid_avatars` and :func:`predict_collisions` in one pass.

    Returns
    -------
    avoid, predict : ndarray, shape (N,)
        Zero where switched off.
    """
    return _kernels().heading_terms(
        np.ascontiguousarray(phi, dtype=float),
        pairs.positions,
        np.ascontiguousarray(velocities, dtype=float),
        pairs.a,
        pairs.b,
        params.sigma_phi,
        params.sigma_d,
        params.avoid_range_m,
        params.predict_range_m,
        params.pass_bias,
        params.body_radius_m,
        avoid,
        predict,
    )


def avoid_avatars(phi: np.ndarray, pairs: Pairs, params: NavigationParams) -> np.ndarray:
    """sum_j h_avoid(i, j) over neighbour avatars, eq. 5.9 (with ``pass_bias``); shape (N,).

    The repeller of :func:`repeller` for the pairs within ``avoid_range_m``, with the
    angular half-width of two body radii (:func:`angular_half_width`), summed per
    avatar over both orders of each pair (compiled, :mod:`.pair_kernels`).
    """
    return pair_repellers(phi, np.zeros((len(phi), 2)), pairs, params, predict=False)[0]


def predict_collisions(
    phi: np.ndarray, velocities: np.ndarray, pairs: Pairs, params: NavigationParams
) -> np.ndarray:
    """sum_j h_pcoll(i, j), the predictive avoidance term of eq. 5.11; shape (N,).

    Straight-line prediction: with d_ij = p_j - p_i and v_ij = v_j - v_i the two
    approach only if ``v_ij . d_ij < 0``; the closest approach comes after
    ``tau = -(v_ij . d_ij) / (v_ij . v_ij)`` with miss distance ``|d_ij + v_ij tau|``.
    The repeller sits at j's predicted position ``p_j + v_j tau`` (its bearing from
    i, plus ``pass_bias``), weighted by the miss distance; zero for pairs not approaching.
    Each unordered pair is evaluated once for both avatars (compiled, :mod:`.pair_kernels`).
    """
    return pair_repellers(phi, velocities, pairs, params, avoid=False)[1]


def lane_clearance(phi: np.ndarray, d: np.ndarray, lane_half_width) -> np.ndarray:
    """Distance ahead to obstacles in the walking lane, for (avatar, obstacle) pairs.

    Parameters
    ----------
    phi : ndarray, shape (P,)
        Walked heading of the avatar, radians.
    d : ndarray, shape (P, 2)
        Obstacle position relative to the avatar, metres.
    lane_half_width : float or ndarray, shape (P,)
        Obstacles with a lateral offset beyond this are not in the lane, metres.

    Returns
    -------
    ndarray, shape (P,)
        Forward distance for obstacles ahead and in the lane, ``inf`` otherwise.
    """
    e = heading_vector(phi)
    ahead = np.einsum("pa,pa->p", d, e)
    lateral = np.abs(d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0])
    return np.where((ahead > 0) & (lateral < lane_half_width), ahead, np.inf)


def nearest_in_lane(
    heading: np.ndarray, pairs: Pairs, radius: float, lane_half_width: float
) -> np.ndarray:
    """Per avatar, the smallest :func:`lane_clearance` over the pairs closer than
    ``radius`` metres (both orders of each pair; compiled), ``inf`` if none; shape (N,)."""
    near = pairs.near(radius)
    return _kernels().lane_clearance_min(
        np.ascontiguousarray(heading, dtype=float), near.positions, near.a, near.b,
        float(radius), float(lane_half_width),
    )


def speed_factor(clearance: np.ndarray, params: NavigationParams) -> np.ndarray:
    """Walking-speed scale in [0, 1] from the clearance ahead (m): 1 beyond
    ``slow_distance_m``, 0 below ``stop_distance_m``, linear between."""
    span = params.slow_distance_m - params.stop_distance_m
    return np.clip((clearance - params.stop_distance_m) / span, 0.0, 1.0)


def turn_morph(turn_rate: np.ndarray, max_turn_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Turning morph weight and side from the heading rate (DESIGN.md 3, thesis 5.2.1.2).

    Parameters
    ----------
    turn_rate : ndarray, shape (N,)
        Filtered dphi/dt, rad/s.
    max_turn_rate : float
        Rate that gives eta = 1, rad/s.

    Returns
    -------
    eta : ndarray, shape (N,)
        ``|dphi/dt| / max_turn_rate`` clipped to [0, 1]: 0 walks straight, 1 is the
        turning walk.
    left : ndarray of bool, shape (N,)
        True where the avatar turns left (dphi/dt > 0), False for right.
    """
    return np.clip(np.abs(turn_rate) / max_turn_rate, 0.0, 1.0), turn_rate > 0
