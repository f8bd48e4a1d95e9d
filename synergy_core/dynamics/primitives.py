"""Dynamic primitives: the dynamical systems that replace the learned sources online.

Right-hand sides are plain functions of the state, vectorised over every leading
axis (avatars, primitives), so one call evaluates a whole crowd (DESIGN.md 3).

* Van der Pol oscillator, one per periodic source (thesis 4.2, with the intra-avatar
  velocity coupling 4.9 and dynamic noise 4.8),
* Andronov-Hopf oscillator, circular limit cycle (thesis 2.16),
* logistic point attractor with a bell-shaped speed profile for one-shot
  movements (thesis 4.3).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from synergy_core.errors import SynergyError


class PrimitiveParameterError(SynergyError, ValueError):
    """Parameters for which a primitive has no stable limit cycle."""


def van_der_pol(
    state: np.ndarray,
    zeta: np.ndarray | float,
    a: np.ndarray | float,
    omega0: np.ndarray | float,
    k: np.ndarray | float = 0.0,
    noise: np.ndarray | float | None = None,
) -> np.ndarray:
    """Time derivative of Van der Pol oscillators (thesis 4.2, 4.8, 4.9).

    ``y'' + zeta (y^2 - a) y' + omega0^2 y = k sum_{m != l} (y_m' - y_l') + noise``

    Parameters
    ----------
    state : ndarray, shape (..., P, 2)
        ``(y, y')`` of every oscillator; axis -2 (P) runs over the primitives of
        one avatar, which the velocity coupling connects all-to-all.
    zeta : float or ndarray broadcasting against ``state[..., 0]``
        Amplitude-dependent damping, 1/s.
    a : float or ndarray
        Amplitude parameter (the limit cycle has ``max |y| ~= 2 sqrt(a)``).
    omega0 : float or ndarray
        Eigenfrequency, rad/s.
    k : float or ndarray
        Velocity-coupling gain between the oscillators of one avatar, 1/s (4.9).
        ``k * sum_{m != l}(y_m' - y_l') = k * (sum_m y_m' - P y_l')``.
    noise : float or ndarray, optional
        Extra acceleration (the dynamic noise upsilon of 4.8, or an external
        coupling term), rad/s^2, broadcasting against ``state[..., 0]``.

    Returns
    -------
    ndarray, shape (..., P, 2)
        ``(y', y'')``.
    """
    y = state[..., 0]
    v = state[..., 1]
    acc = -zeta * (y * y - a) * v - omega0 * omega0 * y
    if np.any(k):
        n = v.shape[-1]
        acc = acc + k * (v.sum(axis=-1, keepdims=True) - n * v)
    if noise is not None:
        acc = acc + noise
    return np.stack((v, acc), axis=-1)


def hopf(state: np.ndarray, omega: np.ndarray | float) -> np.ndarray:
    """Time derivative of Andronov-Hopf oscillators (thesis 2.16).

    ``x' = (1 - r^2) x - omega y``, ``y' = (1 - r^2) y + omega x``, ``r^2 = x^2 + y^2``;
    the limit cycle is the unit circle, run counter-clockwise at ``omega`` rad/s.

    Parameters
    ----------
    state : ndarray, shape (..., 2)
        ``(x, y)``.
    omega : float or ndarray broadcasting against ``state[..., 0]``
        Angular frequency, rad/s.

    Returns
    -------
    ndarray, shape (..., 2)
    """
    x = state[..., 0]
    y = state[..., 1]
    g = 1.0 - (x * x + y * y)
    return np.stack((g * x - omega * y, g * y + omega * x), axis=-1)


def point_attractor(
    y: np.ndarray | float, u: np.ndarray | float, pulse: np.ndarray | float = 0.0
) -> np.ndarray:
    """Time derivative of the logistic point attractor (thesis 4.3).

    ``y' = u y (1 - y) + pulse``; for ``u > 0`` y goes to 1, for ``u < 0`` to 0, with
    the bell-shaped speed ``u/4 (1 - tanh^2(u (t - t0) / 2))`` (4.5). A trigger
    flips the sign of ``u`` and applies a short ``pulse`` (1/s, signed like the new
    ``u``) that pushes y off the now unstable fixed point, so the movement starts
    at a well-defined time. Callers clip y to [0, 1].

    Parameters
    ----------
    y : float or ndarray, shape (...)
        State in [0, 1].
    u : float or ndarray broadcasting against y
        Rate, 1/s.
    pulse : float or ndarray
        Additive input, 1/s.

    Returns
    -------
    ndarray, shape (...)
    """
    y = np.asarray(y, dtype=float)
    return u * y * (1.0 - y) + pulse


def point_attractor_solution(t: np.ndarray, u: float, t0: float = 0.0) -> np.ndarray:
    """Closed-form solution of 4.3 through ``y(t0) = 1/2`` (thesis 4.4).

    Parameters
    ----------
    t : ndarray
        Times, s.
    u : float
        Rate, 1/s.
    t0 : float
        Time of the half-way point, s.

    Returns
    -------
    ndarray, same shape as ``t``
        ``(1 + tanh(u (t - t0) / 2)) / 2``.
    """
    return 0.5 * (1.0 + np.tanh(0.5 * u * (np.asarray(t, dtype=float) - t0)))


def _check_vdp(zeta: float, a: float, omega0: float) -> None:
    for name, value in (("zeta", zeta), ("a", a), ("omega0", omega0)):
        if not (np.isfinite(value) and value > 0):
            raise PrimitiveParameterError(
                f"Van der Pol parameter {name} must be positive for a stable limit cycle, "
                f"got {value!r}"
            )


@lru_cache(maxsize=64)
def _cycle(zeta: float, a: float, omega0: float) -> tuple[float, tuple[float, float]]:
    """Period (s) and the state at the maximum of y on the limit cycle."""
    _check_vdp(zeta, a, omega0)

    from scipy.integrate import solve_ivp  # loads SciPy's integrators (0.5 s) when used

    def rhs(_t: float, s: np.ndarray) -> list[float]:  # scalar form of 4.2, for solve_ivp
        return [s[1], -zeta * (s[0] * s[0] - a) * s[1] - omega0 * omega0 * s[0]]

    def at_max(_t: float, s: np.ndarray) -> float:  # y' = 0 while y' decreases: y is maximal
        return s[1]

    at_max.direction = -1.0
    # Relaxation towards the cycle takes ~ 1/(zeta a) seconds; a period ~ 2 pi / omega0
    # (longer for large zeta / omega0). Integrate well past both.
    # Start on the small-zeta cycle (amplitude 2 sqrt(a)); the error decays ~ exp(-zeta a t).
    t_relax = 16.0 / (zeta * a) + 4.0 * 2 * np.pi / omega0 * (1.0 + zeta * a / omega0)
    first = solve_ivp(
        rhs, (0.0, t_relax), [2.0 * np.sqrt(a), 0.0], rtol=1e-10, atol=1e-12, method="DOP853"
    )
    s0 = first.y[:, -1]
    t_period = 2.0 * 2 * np.pi / omega0 * (1.0 + zeta * a / omega0)
    sol = solve_ivp(
        rhs, (0.0, 3 * t_period), s0, events=at_max, rtol=1e-11, atol=1e-12, method="DOP853"
    )
    times = sol.t_events[0]
    if len(times) < 2:
        raise PrimitiveParameterError(
            f"no limit cycle found for zeta={zeta}, a={a}, omega0={omega0}"
        )
    y_max = sol.y_events[0][-1]
    return float(times[-1] - times[-2]), (float(y_max[0]), 0.0)


def limit_cycle_period(zeta: float, a: float, omega0: float) -> float:
    """Period of the Van der Pol limit cycle, in seconds.

    For a fixed ratio ``zeta / omega0`` the period is ``P(zeta/omega0, a) / omega0``
    (substitute ``t' = omega0 t`` in 4.2), so speed control through ``omega0`` (5.5)
    keeps the shape of the cycle when ``zeta`` is scaled with it.
    """
    return _cycle(float(zeta), float(a), float(omega0))[0]


def limit_cycle(zeta: float, a: float, omega0: float, n_samples: int) -> np.ndarray:
    """States of the uncoupled Van der Pol limit cycle, equidistant in time.

    Parameters
    ----------
    zeta, a, omega0 : float
        Parameters of 4.2 (1/s, -, rad/s).
    n_samples : int
        Samples over one period.

    Returns
    -------
    ndarray, shape (n_samples, 2)
        ``(y, y')`` at times ``k P / n_samples``, k = 0 .. n_samples-1, starting at the
        maximum of y (where ``y' = 0``).
    """
    if int(n_samples) < 2:
        raise PrimitiveParameterError(f"n_samples must be at least 2, got {n_samples}")
    period, s0 = _cycle(float(zeta), float(a), float(omega0))
    t = np.arange(int(n_samples)) * (period / int(n_samples))

    from scipy.integrate import solve_ivp  # loads SciPy's integrators (0.5 s) when used

    def rhs(_t: float, s: np.ndarray) -> list[float]:  # scalar form of 4.2, for solve_ivp
        return [s[1], -zeta * (s[0] * s[0] - a) * s[1] - omega0 * omega0 * s[0]]

    sol = solve_ivp(rhs, (0.0, period), s0, t_eval=t, rtol=1e-11, atol=1e-12, method="DOP853")
    return sol.y.T.copy()


def van_der_pol_rate(
    zeta: float, a: float, omega0: float, k: float = 0.0, n_coupled: int = 1
) -> float:
    """Fastest rate (rad/s) of coupled Van der Pol oscillators on their limit cycle.

    The largest eigenvalue magnitude of the Jacobian
    ``[[0, 1], [-2 zeta y y' - omega0^2, -zeta (y^2 - a)]]`` over the limit cycle, plus
    ``k * n_coupled``, the largest eigenvalue of the all-to-all velocity coupling of
    4.9 (its Laplacian has eigenvalue n). Use with
    :func:`synergy_core.dynamics.integrate.check_step`.
    """
    states = limit_cycle(zeta, a, omega0, 256)
    y, v = states[:, 0], states[:, 1]
    jac = np.zeros((len(y), 2, 2))
    jac[:, 0, 1] = 1.0
    jac[:, 1, 0] = -2.0 * zeta * y * v - omega0**2
    jac[:, 1, 1] = -zeta * (y * y - a)
    rate = np.abs(np.linalg.eigvals(jac)).max()
    return float(rate + abs(k) * (n_coupled if n_coupled > 1 else 0))
