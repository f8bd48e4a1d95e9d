"""Following by distance-frequency coupling (thesis 2.5, 5.1.1.2; DESIGN.md 6).

A follower walks at the gait frequency of its Andronov-Hopf oscillator (2.16),
which is controlled by the distance to the leader along the path:

    omega(t) = omega0 + xi(z_leader(t) - z_follower(t))              (2.36, 2.46)

with ``xi(d) = m d`` (linear) or a sigmoid ``xi(d) = m d_sat tanh(d / d_sat)``
(same slope m at d = 0, saturating at ``+-m d_sat``). The follower advances by
``z' = phi' g(phi)`` (2.43), ``g`` the propagation per radian of gait phase: a
constant P for the linear kinematics (2.37), or measured over a real gait cycle
(the thesis's figure 2.17, :func:`propagation_profile`). The phase dynamics
``phi' = omega0 + xi(A(t) - G(phi) + c)`` has the symmetrised Jacobian
``-xi'(.) g(phi)``: contracting, so the follower catches up, when ``xi' > 0``
(m > 0), diverging (it walks away, or backwards) when m < 0. For constant g = P
and a leader at the matching speed ``P omega0`` the gap decays exactly as
``exp(-m P t)`` (2.41).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.body.motion import Motion
from synergy_core.dynamics.integrate import RK4_MAX_OMEGA_DT, check_step, rk4_step
from synergy_core.dynamics.primitives import hopf
from synergy_core.errors import SynergyError


class FollowingError(SynergyError, ValueError):
    """Bad parameters or data for a following simulation."""


@dataclass(frozen=True)
class DistanceFrequencyCoupling:
    """Gait frequency from the distance to the leader, ``omega0 + xi(d)`` (2.36, 2.46).

    Parameters
    ----------
    omega0 : float or ndarray, shape (N,)
        Gait frequency at zero distance, rad/s (the one that matches the leader's
        speed).
    m : float or ndarray, shape (N,)
        Gain, rad/s per metre; m > 0 contracts, m < 0 diverges.
    xi : {"linear", "sigmoid"}
        Shape of the coupling.
    d_sat : float
        Sigmoid saturation distance, m: ``xi(d) = m d_sat tanh(d / d_sat)``.
    """

    omega0: float | np.ndarray
    m: float | np.ndarray
    xi: str = "linear"
    d_sat: float = 1.0

    def __post_init__(self) -> None:
        if self.xi not in ("linear", "sigmoid"):
            raise FollowingError(f"xi must be 'linear' or 'sigmoid', got {self.xi!r}")
        if not (np.isfinite(self.d_sat) and self.d_sat > 0):
            raise FollowingError(f"d_sat must be a positive distance in metres, got {self.d_sat!r}")
        if not (np.all(np.isfinite(self.omega0)) and np.all(np.isfinite(self.m))):
            raise FollowingError("omega0 and m must be finite")

    def xi_of(self, gap: np.ndarray) -> np.ndarray:
        """``xi(d)``, rad/s, for gaps ``d = z_leader - z_follower`` (m)."""
        gap = np.asarray(gap, dtype=float)
        if self.xi == "linear":
            return self.m * gap
        return self.m * self.d_sat * np.tanh(gap / self.d_sat)

    def xi_slope(self, gap: np.ndarray) -> np.ndarray:
        """``xi'(d)``, rad/s per metre: the contraction rate per unit propagation ``g``."""
        gap = np.asarray(gap, dtype=float)
        if self.xi == "linear":
            return self.m * np.ones_like(gap)
        return self.m / np.cosh(gap / self.d_sat) ** 2

    def omega(self, gap: np.ndarray) -> np.ndarray:
        """Gait frequency ``omega0 + xi(d)``, rad/s, for gaps ``d`` (m), shape (N,)."""
        return self.omega0 + self.xi_of(gap)

    @property
    def contracting(self) -> np.ndarray | bool:
        """Whether ``xi' > 0`` everywhere (m > 0), per follower."""
        return np.asarray(self.m) > 0 if np.ndim(self.m) else bool(self.m > 0)


@dataclass(frozen=True)
class PropagationProfile:
    """Propagation per radian of gait phase, ``g(phi)`` (thesis figure 2.17), periodic.

    Parameters
    ----------
    phases : ndarray, shape (K,)
        Sample phases in [0, 2 pi), increasing, rad.
    values : ndarray, shape (K,)
        ``g`` at those phases, m/rad (positive).
    """

    phases: np.ndarray
    values: np.ndarray

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        """``g(phi)`` by periodic linear interpolation, m/rad."""
        return np.interp(np.mod(phi, 2 * np.pi), self.phases, self.values, period=2 * np.pi)

    @property
    def mean(self) -> float:
        """Mean propagation per radian over the cycle, m/rad (speed = mean * omega)."""
        return float(np.trapezoid(np.r_[self.values, self.values[0]],
                                  np.r_[self.phases, self.phases[0] + 2 * np.pi]) / (2 * np.pi))

    def scaled(self, factor: float) -> PropagationProfile:
        """The profile of a walker with ``factor`` times the stride (e.g. a child)."""
        return PropagationProfile(self.phases, self.values * factor)


def constant_profile(p: float) -> PropagationProfile:
    """``g(phi) = P``: the linear kinematics ``z' = P omega`` (2.37), P in m/rad."""
    if not (np.isfinite(p) and p > 0):
        raise FollowingError(f"propagation P must be positive (m/rad), got {p!r}")
    return PropagationProfile(np.array([0.0]), np.array([float(p)]))


def propagation_profile(motion: Motion, period_s: float | None = None) -> PropagationProfile:
    """Measure ``g(phi)`` from one recorded gait cycle (thesis figure 2.17).

    The root's horizontal speed along the net walking direction, per frame
    interval, divided by the gait frequency ``2 pi / period``.

    Parameters
    ----------
    motion : Motion
        Frames spanning exactly one gait cycle (e.g. DeepMimic
        ``walker/0walk_forward``), root positions in metres, y up.
    period_s : float, optional
        Cycle period, s; default ``(F - 1) / fps`` (first and last frame one cycle
        apart).

    Returns
    -------
    PropagationProfile
    """
    root = np.asarray(motion.root_positions, dtype=float)[:, [0, 2]]
    if len(root) < 4:
        raise FollowingError(f"a gait cycle needs at least 4 frames, got {len(root)}")
    period = (len(root) - 1) / motion.fps if period_s is None else float(period_s)
    if not (np.isfinite(period) and period > 0):
        raise FollowingError(f"period_s must be positive, got {period_s!r}")
    net = root[-1] - root[0]
    if np.linalg.norm(net) < 1e-6:
        raise FollowingError("the clip's root does not move: no propagation to measure")
    direction = net / np.linalg.norm(net)
    speed = (np.diff(root, axis=0) @ direction) * motion.fps  # m/s per interval
    phases = 2 * np.pi * (np.arange(len(speed)) + 0.5) / len(speed)
    return PropagationProfile(phases, speed * period / (2 * np.pi))


@dataclass
class FollowingRun:
    """Trajectories of a following simulation.

    Attributes
    ----------
    t : ndarray, shape (F,)
        s.
    leader_z : ndarray, shape (F,)
        Leader position along the path, m.
    follower_z : ndarray, shape (F, N)
        m.
    omega : ndarray, shape (F, N)
        Followers' gait frequency, rad/s.
    """

    t: np.ndarray
    leader_z: np.ndarray
    follower_z: np.ndarray
    omega: np.ndarray

    @property
    def gap(self) -> np.ndarray:
        """``z_leader - z_follower``, shape (F, N), m."""
        return self.leader_z[:, None] - self.follower_z

    def cycle_mean_gap(self, period_s: float) -> np.ndarray:
        """Gap averaged over the last full ``period_s`` window, shape (N,), m."""
        window = self.t >= self.t[-1] - period_s
        return self.gap[window].mean(axis=0)


def simulate_following(
    coupling: DistanceFrequencyCoupling,
    leader_omega: float,
    leader_profile: PropagationProfile,
    follower_profile: PropagationProfile,
    gap0: float | np.ndarray,
    duration_s: float,
    dt: float = 0.01,
    leader_phase0: float = 0.0,
    follower_phase0: float | np.ndarray = 0.0,
) -> FollowingRun:
    """Simulate N followers of one leader with distance-frequency coupling.

    Leader and followers are Hopf oscillators started on their limit cycles; the
    leader runs at a fixed ``leader_omega``, each follower at
    ``coupling.omega(z_leader - z_follower)``; each advances by
    ``z' = omega g(phi)``. All walkers are one state array of shape
    ``(1 + N, 3)`` holding ``(x, y, z)``, integrated with RK4.

    Parameters
    ----------
    coupling : DistanceFrequencyCoupling
        Its ``omega0`` and ``m`` broadcast over the N followers.
    leader_omega : float
        Leader's gait frequency, rad/s.
    leader_profile, follower_profile : PropagationProfile
        ``g(phi)`` of leader and followers, m/rad.
    gap0 : float or ndarray, shape (N,)
        Initial distance behind the leader, m.
    duration_s, dt : float
        Simulated time and RK4 step, s.
    leader_phase0, follower_phase0 : float or ndarray
        Initial gait phases, rad.

    Returns
    -------
    FollowingRun
    """
    gap0 = np.atleast_1d(np.asarray(gap0, dtype=float))
    n = len(gap0)
    phase0 = np.broadcast_to(np.asarray(follower_phase0, dtype=float), (n,))
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise FollowingError(f"duration_s must be positive, got {duration_s!r}")
    omega_max0 = float(np.max(np.abs(coupling.omega(gap0))))
    omega_max = abs(leader_omega) + 2.0 + omega_max0
    check_step(dt, omega_max)
    phases = np.r_[leader_phase0, phase0]
    state = np.column_stack((np.cos(phases), np.sin(phases), np.r_[0.0, -gap0]))

    def rhs(s: np.ndarray) -> np.ndarray:
        omega = np.r_[leader_omega, coupling.omega(s[0, 2] - s[1:, 2])]
        phi = np.arctan2(s[:, 1], s[:, 0])
        g = np.r_[leader_profile(phi[:1]), follower_profile(phi[1:])]
        return np.column_stack((hopf(s[:, :2], omega), omega * g))

    n_steps = int(np.ceil(duration_s / dt))
    z = np.empty((n_steps + 1, n + 1))
    z[0] = state[:, 2]
    for step in range(1, n_steps + 1):
        state = rk4_step(rhs, state, dt)
        z[step] = state[:, 2]
        fastest = float(np.max(np.abs(coupling.omega(state[0, 2] - state[1:, 2]))))
        if (fastest + omega_max - omega_max0) * dt > RK4_MAX_OMEGA_DT:
            raise FollowingError(
                f"at t = {step * dt:.3g} s a follower's gait frequency reached {fastest:.4g} "
                f"rad/s, too fast for dt = {dt:g} s: the following diverges (m < 0 with a "
                "linear xi grows without bound); shorten duration_s or use a sigmoid xi"
            )
    t = np.arange(n_steps + 1) * dt
    omega = coupling.omega(z[:, :1] - z[:, 1:])
    return FollowingRun(t=t, leader_z=z[:, 0], follower_z=z[:, 1:], omega=np.asarray(omega))


def father_son(
    father_cycle: Motion,
    son_scale: float = 0.65,
    m: float = 6.0,
    xi: str = "sigmoid",
    d_sat: float = 0.5,
    gap0: float = 2.0,
    duration_s: float = 20.0,
    dt: float = 0.01,
) -> tuple[FollowingRun, DistanceFrequencyCoupling]:
    """The thesis's father-son example (5.1.1.2): a child with shorter strides keeps up.

    The father walks the recorded gait cycle at its own cadence; the son's
    propagation is the father's scaled by ``son_scale``, so his ``omega0`` (the
    cadence that matches the father's speed, estimated by watching him) is the
    father's divided by ``son_scale``; the distance sets his cadence through a
    sigmoid (default) or linear ``xi``.

    Parameters
    ----------
    father_cycle : Motion
        One recorded gait cycle (see :func:`propagation_profile`).
    son_scale : float
        Son's stride relative to the father's.
    m, xi, d_sat
        Coupling (see :class:`DistanceFrequencyCoupling`).
    gap0 : float
        Son's initial distance behind the father, m.
    duration_s, dt : float
        s.

    Returns
    -------
    (FollowingRun, DistanceFrequencyCoupling)
    """
    if not (0 < son_scale):
        raise FollowingError(f"son_scale must be positive, got {son_scale!r}")
    father = propagation_profile(father_cycle)
    period = (len(father_cycle.root_positions) - 1) / father_cycle.fps
    omega_f = 2 * np.pi / period
    coupling = DistanceFrequencyCoupling(omega0=omega_f / son_scale, m=m, xi=xi, d_sat=d_sat)
    run = simulate_following(
        coupling, omega_f, father, father.scaled(son_scale), gap0, duration_s, dt
    )
    return run, coupling
