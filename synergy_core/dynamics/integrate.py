"""Fixed-step integration for real-time synthesis.

The classical fourth-order Runge-Kutta step (RK4) costs four right-hand-side
evaluations per step, each vectorised over every avatar and primitive, so one call
advances a whole crowd. A fixed step keeps the frame clock and the simulation
clock locked, which an online animation needs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from synergy_core.errors import SynergyError

#: Largest ``|lambda| * dt`` on the imaginary axis inside the RK4 stability region
#: is 2*sqrt(2) ~ 2.83. We accept at most 1.0: an oscillator sampled at least
#: 2*pi ~ 6 steps per radian-period keeps its amplitude and phase to about 1e-3
#: per period, well inside the region.
RK4_MAX_OMEGA_DT = 1.0


class StepSizeError(SynergyError, ValueError):
    """The integration step is too large (or not positive) for the dynamics."""


def rk4_step(rhs: Callable[..., np.ndarray], state: np.ndarray, dt: float, *args) -> np.ndarray:
    """Advance ``state' = rhs(state, *args)`` by one classical RK4 step.

    Parameters
    ----------
    rhs : callable
        Right-hand side ``rhs(state, *args) -> derivative`` of the same shape as
        ``state``; vectorised over all leading axes (avatars, primitives).
    state : ndarray, shape (..., S)
        State at time t (e.g. ``(y, y')`` of every oscillator, S = 2).
    dt : float
        Step in seconds.
    *args
        Extra parameters passed unchanged to ``rhs`` at every stage (held constant
        over the step, as for a zero-order-hold input).

    Returns
    -------
    ndarray, same shape as ``state``
        State at time t + dt.
    """
    k1 = rhs(state, *args)
    k2 = rhs(state + (0.5 * dt) * k1, *args)
    k3 = rhs(state + (0.5 * dt) * k2, *args)
    k4 = rhs(state + dt * k3, *args)
    return state + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def check_step(dt: float, omega_max: float, limit: float = RK4_MAX_OMEGA_DT) -> float:
    """Validate a fixed RK4 step against the fastest rate of the dynamics.

    Parameters
    ----------
    dt : float
        Step in seconds.
    omega_max : float
        Largest magnitude of a Jacobian eigenvalue over the states that occur, in
        rad/s (for a Van der Pol oscillator see
        :func:`synergy_core.dynamics.primitives.van_der_pol_rate`).
    limit : float
        Largest accepted ``omega_max * dt`` (dimensionless).

    Returns
    -------
    float
        ``omega_max * dt``, for reporting.

    Raises
    ------
    StepSizeError
        If ``dt`` is not positive and finite, or ``omega_max * dt > limit``; the
        message gives the largest stable step.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise StepSizeError(f"integration step dt must be a positive number of seconds, got {dt!r}")
    if not (np.isfinite(omega_max) and omega_max >= 0):
        raise StepSizeError(f"omega_max must be a non-negative rate in rad/s, got {omega_max!r}")
    ratio = float(omega_max * dt)
    if ratio > limit:
        raise StepSizeError(
            f"integration step dt = {dt:.6g} s is too large for dynamics with rate "
            f"{omega_max:.6g} rad/s (omega_max * dt = {ratio:.3g} > {limit:.3g}); "
            f"use dt <= {limit / omega_max:.6g} s or slower/less stiff primitives"
        )
    return ratio
