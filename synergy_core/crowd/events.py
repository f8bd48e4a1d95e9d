"""What happens to a crowd during a run: perturbations, style morphs, following, zones.

Frozen descriptions that :class:`~synergy_core.crowd.crowd.Crowd` applies each step
(thesis example 8, 5.4-5.6, 2.5), and :class:`CrowdRecord`, what a run recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from synergy_core.crowd.following import DistanceFrequencyCoupling
from synergy_core.dynamics.coupling import CouplingGraph, PeriodicDrive
from synergy_core.errors import ConfigError


@dataclass(frozen=True)
class Perturbation:
    """A temporary change of one avatar's oscillator frequency (thesis example 8).

    Parameters
    ----------
    avatar : int
    t_on, t_off : float
        Interval ``[t_on, t_off)`` in seconds.
    frequency_scale : float
        Factor on the avatar's gait frequency within the interval.
    """

    avatar: int
    t_on: float
    t_off: float
    frequency_scale: float


@dataclass(frozen=True)
class StyleMorph:
    """Distance-controlled style change near avatars of other groups (5.6).

    The weight of ``target`` is ``eta = 1 / (1 + exp(-gamma (distance_m - d)))`` with
    d the distance to the nearest avatar of another group, so that eta rises to 1
    as the others come closer than ``distance_m``.

    Parameters
    ----------
    avatars : ndarray of int
        Avatars that change style.
    target : int
        Style index they morph into.
    distance_m : float
    gamma : float
        Steepness, 1/m.
    """

    avatars: np.ndarray
    target: int
    distance_m: float
    gamma: float

    def eta(self, positions: np.ndarray, groups: np.ndarray) -> np.ndarray:
        """Weight of ``target`` for each of ``avatars`` (5.6), shape (len(avatars),).

        Parameters
        ----------
        positions : ndarray, shape (N, 2)
            Every avatar's floor position, metres.
        groups : ndarray of int, shape (N,)
            Group labels; with no other group the weight is 0.
        """
        others = np.flatnonzero(groups != groups[self.avatars[0]])
        if not len(others):
            return np.zeros(len(self.avatars))
        d, _ = cKDTree(positions[others]).query(positions[self.avatars])
        return 1.0 / (1.0 + np.exp(-self.gamma * (self.distance_m - d)))


@dataclass(frozen=True)
class Following:
    """Distance-frequency coupling of followers to a leader or to their own goal (2.5).

    Each follower's gait frequency is ``omega0 + xi(gap)`` (see
    :class:`synergy_core.crowd.following.DistanceFrequencyCoupling`) with ``gap`` the
    distance to its target along its heading minus ``distance_m``: the follower
    steps faster when it lags, slower when it is too close (m > 0), and so keeps
    ``distance_m`` behind its target; with m < 0 the gap grows.

    Parameters
    ----------
    followers : ndarray of int, shape (F,)
    leaders : ndarray of int, shape (F,)
        Avatar followed, or -1 to follow the follower's own (moving) goal.
    coupling : DistanceFrequencyCoupling
        ``omega0`` and ``m`` per follower (or shared).
    distance_m : ndarray, shape (F,)
        Distance kept behind the target, metres.
    control : {"frequency", "stride"}
        What the distance controls: the gait frequency (2.46), or, for marching in
        lock-step (thesis 5.2.2.1, "distance-to-step-size coupling"), the stride:
        the walking speed is scaled by ``(omega0 + xi(gap)) / omega0`` while the
        frequency stays free for the phase coupling.
    """

    followers: np.ndarray
    leaders: np.ndarray
    coupling: DistanceFrequencyCoupling
    distance_m: np.ndarray
    control: str = "frequency"

    def __post_init__(self) -> None:
        if self.control not in ("frequency", "stride"):
            raise ConfigError(
                f"following control must be 'frequency' or 'stride', got {self.control!r}"
            )


@dataclass(frozen=True)
class ZoneCoupling:
    """Couplings that hold only inside a zone (the folk dance's corridor, thesis 5.2.2.1).

    An edge ``A_ij`` of the base graph couples avatars i and j while both are inside
    the rectangle; the drive feeds (gain alpha) the avatars inside. Outside, the
    avatars run uncoupled with their gait frequency scaled by ``outside_scale``
    (they hurry back to the entrance).

    Parameters
    ----------
    rect : tuple of float
        ``(x_min, x_max, z_min, z_max)``, metres.
    adjacency : ndarray or scipy sparse matrix, shape (N, N)
        Base graph over all avatars (held sparse, or in closed form when complete).
    k, alpha : float
        Gains, 1/s.
    drive : PeriodicDrive, optional
        The beat (virtual leader) of the avatars inside.
    outside_scale : ndarray, shape (N,)
        Gait-frequency factor outside the zone.
    """

    rect: tuple[float, float, float, float]
    adjacency: np.ndarray
    k: float
    alpha: float
    drive: PeriodicDrive | None
    outside_scale: np.ndarray

    def inside(self, positions: np.ndarray) -> np.ndarray:
        """Bool (N,): avatars inside the zone."""
        x0, x1, z0, z1 = self.rect
        x, z = positions[:, 0], positions[:, 1]
        return (x >= x0) & (x <= x1) & (z >= z0) & (z <= z1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_base", CouplingGraph(self.adjacency, self.k))  # sparse

    def graph(self, inside: np.ndarray) -> CouplingGraph:
        """The coupling graph of the avatars inside (edges to outside switched off)."""
        return self._base.induced(
            inside, alpha=self.alpha if self.drive else 0.0, leader_mask=inside.copy()
        )


@dataclass
class CrowdRecord:
    """What a crowd simulation recorded (arrays per recorded frame).

    Attributes
    ----------
    times : ndarray, shape (F,)
        Seconds.
    roots : ndarray, shape (F, N, 3)
        Root floor positions ``(x, 0, z)``, metres.
    headings : ndarray, shape (F, N)
        Radians.
    phases : ndarray, shape (F, N)
        First-oscillator phases, radians.
    states : ndarray, shape (F, N, 2)
        First-oscillator states.
    weights : ndarray, shape (F, N, S)
        Style morph weights (base style, distance morphs, turning morph).
    angles : ndarray, shape (F, N, D) or None
        DOF angles, radians (None without a body).
    positions : ndarray, shape (F, N, J, 3), float32, or None
        World joint positions, metres.
    """

    times: list | np.ndarray = field(default_factory=list)
    roots: list | np.ndarray = field(default_factory=list)
    headings: list | np.ndarray = field(default_factory=list)
    phases: list | np.ndarray = field(default_factory=list)
    states: list | np.ndarray = field(default_factory=list)
    weights: list | np.ndarray = field(default_factory=list)
    angles: list | np.ndarray | None = field(default_factory=list)
    positions: list | np.ndarray | None = field(default_factory=list)
