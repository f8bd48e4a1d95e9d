"""Measured synchronisation of coupled Hopf oscillators (thesis 6.1.4, DESIGN.md 6).

Many groups of N coupled Andronov-Hopf oscillators (2.16) start from random
phases on the limit cycle; the angular dispersion of their phases (Kuramoto)

    R = (1 - |(1/N) sum_j exp(1j phi_j)|)^(1/2)

is averaged over the simulations. ``log R`` stays near its initial level for an
offset time, then falls linearly; the slope of that fall is the measured rate
``lambda_exp``, compared with the contraction theory (:mod:`synergy_core.dynamics.contraction`):
the guaranteed rate ``k lambda2 - 1`` and its slope ``d lambda_exp / dk = lambda2``
(the thesis's figures 6.10 and 6.11). Near synchrony the phase differences of
Hopf oscillators decay exactly at ``k mu_q`` for each Laplacian eigenvalue
``mu_q``, so the slowest, measured rate is ``k lambda2``: the same slope as the
bound, which is conservative by ``sup lambda_max(J_s) = 1``.

All simulations of one condition run at once as one array of shape
``(n_sims, N, 2)``; sweeps over conditions run in parallel processes or on a Dask
cluster.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from synergy_core.dynamics.contraction import analyse
from synergy_core.dynamics.coupling import CouplingGraph, adjacency
from synergy_core.dynamics.integrate import check_step, rk4_step
from synergy_core.dynamics.primitives import hopf
from synergy_core.errors import SynergyError


class ConvergenceError(SynergyError, ValueError):
    """Bad input to a convergence measurement or sweep."""


#: Columns of the rates table (:func:`sweep`) and of the slopes table (:func:`slopes`).
RATE_COLUMNS = [
    "topology", "n", "k", "alpha", "rate_measured", "rate_theory", "rate_linear",
    "offset_time_s", "offset_cycles", "lambda2", "bound_holds", "synchronized_fraction",
]
SLOPE_COLUMNS = ["topology", "n", "slope_measured", "slope_theory", "ratio", "n_k"]

#: Dispersion below which a group counts as synchronised: a phase spread of about
#: 0.07 rad, 1 % of a gait cycle.
SYNC_R = 0.05


def angular_dispersion(phases: np.ndarray) -> np.ndarray:
    """Angular dispersion ``R = sqrt(1 - |mean_j exp(1j phi_j)|)`` (thesis 6.1.4).

    Parameters
    ----------
    phases : array_like, shape (..., N)
        Phases in radians; the last axis runs over the oscillators.

    Returns
    -------
    ndarray, shape (...)
        0 for identical phases; about ``std(phi) / sqrt(2)`` near synchrony.
    """
    phases = np.asarray(phases, dtype=float)
    if phases.ndim < 1 or phases.shape[-1] < 2:
        raise ConvergenceError(
            f"phases must have shape (..., N) with N >= 2 oscillators, got {phases.shape}"
        )
    order = np.abs(np.exp(1j * phases).mean(axis=-1))
    return np.sqrt(np.clip(1.0 - order, 0.0, None))


def fit_offset_rate(
    t: np.ndarray,
    mean_r: np.ndarray,
    start: float = 0.3,
    stop: float = 1e-4,
    floor: float = 1e-6,
) -> tuple[float, float]:
    """Offset time and exponential rate of a dispersion curve (thesis figure 6.10).

    A straight line is fitted to ``log R(t)`` over its decay, from the first time
    R falls below ``start * R(0)`` to the first time it falls below
    ``max(stop * R(0), floor)`` (``floor`` is above the rounding noise of R,
    about 1e-8) or the end of the data. The offset time is where that line crosses
    the initial level ``log R(0)`` (the thesis's "level R = 1" of a curve
    normalised to its start).

    Parameters
    ----------
    t : ndarray, shape (F,)
        Times, s, increasing.
    mean_r : ndarray, shape (F,)
        Dispersion averaged over simulations.
    start, stop : float
        Window limits relative to ``R(0)``.
    floor : float
        Absolute lower end of the window.

    Returns
    -------
    offset_time_s : float
        NaN when R has no decay window of at least 5 samples and one decade.
    rate : float
        ``-d log R / dt``, 1/s; NaN as above.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(mean_r, dtype=float)
    if t.ndim != 1 or r.shape != t.shape or len(t) < 2:
        raise ConvergenceError(
            f"t and mean_R must be 1-D of the same length >= 2, got {t.shape} and {r.shape}"
        )
    if np.any(~np.isfinite(r)) or np.any(r < 0) or r[0] <= 0:
        raise ConvergenceError("mean_R must be finite, non-negative and start above 0")
    if np.any(np.diff(t) <= 0):
        raise ConvergenceError("t must be strictly increasing")
    r0 = r[0]
    below_start = np.flatnonzero(r < start * r0)
    if len(below_start) == 0:
        return float("nan"), float("nan")
    i0 = below_start[0]
    below_stop = np.flatnonzero(r[i0:] < max(stop * r0, floor))
    i1 = i0 + below_stop[0] if len(below_stop) else len(r)
    if i1 - i0 < 5 or r[i0] < 10 * r[i1 - 1]:
        return float("nan"), float("nan")
    seg = slice(i0, i1)
    slope, intercept = np.polyfit(t[seg], np.log(r[seg]), 1)
    if slope >= 0:
        return float("nan"), float("nan")
    return float((np.log(r0) - intercept) / slope), float(-slope)


@dataclass
class ConvergenceRun:
    """Dispersion over time of ``n_sims`` simulations of one coupling condition.

    Attributes
    ----------
    topology : str
    n : int
        Coupled avatars (the leader, if ``alpha > 0``, comes on top).
    k, alpha : float
        Gains, 1/s.
    period_s : float
        Period of the uncoupled oscillators, s.
    t : ndarray, shape (F,)
        Times, s.
    mean_r : ndarray, shape (F,)
        Angular dispersion averaged over the simulations.
    offset_time_s, rate_measured : float
        From :func:`fit_offset_rate` (NaN when R does not decay).
    rate_theory : float
        ``mu - sup lambda_max(J_s)`` of the contraction bound, 1/s (the guaranteed
        rate when positive; no guarantee when <= 0).
    rate_linear : float
        Decay rate of the slowest phase mode linearised at synchrony, 1/s:
        ``k lambda2`` without a leader, ``lambda_min(k L + alpha B)`` with one.
    lambda2 : float
    bound_holds : bool
    synchronized_fraction : float
        Share of simulations whose final dispersion is below :data:`SYNC_R`.
    """

    topology: str
    n: int
    k: float
    alpha: float
    period_s: float
    t: np.ndarray
    mean_r: np.ndarray
    offset_time_s: float
    rate_measured: float
    rate_theory: float
    rate_linear: float
    lambda2: float
    bound_holds: bool
    synchronized_fraction: float

    def row(self) -> dict:
        """One row of the rates table (:data:`RATE_COLUMNS`)."""
        return {
            "topology": self.topology,
            "n": self.n,
            "k": self.k,
            "alpha": self.alpha,
            "rate_measured": self.rate_measured,
            "rate_theory": self.rate_theory,
            "rate_linear": self.rate_linear,
            "offset_time_s": self.offset_time_s,
            "offset_cycles": self.offset_time_s / self.period_s,
            "lambda2": self.lambda2,
            "bound_holds": self.bound_holds,
            "synchronized_fraction": self.synchronized_fraction,
        }


def _coupled_hopf(
    state: np.ndarray, omega: np.ndarray, graph: CouplingGraph, lead: int, t: float
) -> np.ndarray:
    """Right-hand side of the coupled network 2.13/2.33; index 0 is the leader if ``lead``."""
    d = hopf(state, omega)
    leader = state[..., 0, :] if lead else None
    d[..., lead:, :] += graph.force(state[..., lead:, :], leader, t)
    return d


def simulate_dispersion(
    graph: CouplingGraph,
    phases0: np.ndarray,
    omega: float | np.ndarray,
    duration_s: float,
    dt: float,
    perturbations: Sequence[tuple[float, float, int, float]] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate many coupled Hopf networks at once and record their dispersion.

    Parameters
    ----------
    graph : CouplingGraph
        Coupling of the N avatars; with ``graph.alpha > 0`` an extra oscillator,
        index 0, is the leader (uncoupled itself) and the avatars are 1..N.
    phases0 : ndarray, shape (S, M)
        Initial phases (rad) on the limit cycle of S independent simulations;
        M = N, or N + 1 with a leader.
    omega : float or ndarray, shape (M,)
        Angular frequencies, rad/s.
    duration_s, dt : float
        Simulated time and RK4 step, s (the caller checks the step). The
        couplings' schedule and the perturbations are held over each step.
    perturbations : sequence of (t_on, t_off, index, d_omega)
        Frequency changes ``d_omega`` (rad/s) of oscillator ``index`` during
        ``[t_on, t_off)`` (thesis example 8).

    Returns
    -------
    t : ndarray, shape (F,)
    r : ndarray, shape (F, S)
        Angular dispersion of all M oscillators in each simulation.
    """
    lead = int(graph.alpha > 0)
    phases0 = np.asarray(phases0, dtype=float)
    if phases0.ndim != 2 or phases0.shape[1] != graph.n + lead:
        raise ConvergenceError(
            f"phases0 must have shape (n_sims, {graph.n + lead}), got {phases0.shape}"
        )
    base = np.broadcast_to(np.asarray(omega, dtype=float), (phases0.shape[1],))
    for t_on, t_off, index, _ in perturbations:
        if not (0 <= index < phases0.shape[1]) or not t_off > t_on:
            raise ConvergenceError(f"bad perturbation ({t_on}, {t_off}, {index}, ...)")
    state = np.stack((np.cos(phases0), np.sin(phases0)), axis=-1)
    n_steps = int(np.ceil(duration_s / dt))
    r = np.empty((n_steps + 1, phases0.shape[0]))
    r[0] = angular_dispersion(phases0)
    for step in range(1, n_steps + 1):
        t = (step - 1) * dt
        w = base.copy()
        for t_on, t_off, index, d_omega in perturbations:
            if t_on <= t < t_off:
                w[index] += d_omega
        state = rk4_step(_coupled_hopf, state, dt, w, graph, lead, t)
        r[step] = angular_dispersion(np.arctan2(state[..., 1], state[..., 0]))
    return np.arange(n_steps + 1) * dt, r


def run(
    topology: str,
    n: int,
    k: float,
    alpha: float = 0.0,
    n_sims: int = 100,
    duration_s: float | None = None,
    dt: float | None = None,
    period_s: float = 1.0,
    seed: int = 0,
) -> ConvergenceRun:
    """Measure the synchronisation of N coupled Hopf oscillators over many simulations.

    All ``n_sims`` simulations advance together as one state array of shape
    ``(n_sims, N [+ 1 leader], 2)``, with fixed-step RK4. Initial states lie on the
    limit cycle with independent uniform random phases.

    Parameters
    ----------
    topology : {"all-to-all", "chain", "ring", "star"}
    n : int
        Coupled avatars (3..20 in the thesis).
    k : float
        Coupling gain, 1/s.
    alpha : float
        Gain of a leader feeding every avatar one way, 1/s (0: no leader).
    n_sims : int
        Simulations averaged (100 in the thesis).
    duration_s : float, optional
        Simulated time, s. Default: 25 time constants of the linearised rate
        ``rate_linear`` (at least 10 s, at most 300 s; 60 s if that rate is <= 0).
    dt : float, optional
        RK4 step, s. Default: ``min(0.01, 0.5 / omega_max)`` with ``omega_max`` the
        fastest rate ``omega + 2 + |k| lambda_max(L) + alpha``; checked with
        :func:`synergy_core.dynamics.integrate.check_step`.
    period_s : float
        Period of the uncoupled oscillators, s (omega = 2 pi / period_s).
    seed : int
        Seed of the random initial phases (equal seeds give equal phases for
        equal ``n_sims`` and N: common random numbers across a sweep).

    Returns
    -------
    ConvergenceRun
    """
    if int(n_sims) != n_sims or n_sims < 1:
        raise ConvergenceError(f"n_sims must be a positive integer, got {n_sims!r}")
    if not (np.isfinite(period_s) and period_s > 0):
        raise ConvergenceError(f"period_s must be a positive number of seconds, got {period_s!r}")
    report = analyse(topology, n, k, alpha)
    graph = CouplingGraph(adjacency(topology, n), k, alpha=alpha)
    lap = graph.laplacian_
    if alpha > 0:
        rate_linear = float(np.linalg.eigvalsh(k * lap + alpha * np.eye(n))[0])
    else:
        rate_linear = report.coupling_eigenvalue
    omega = 2.0 * np.pi / period_s
    omega_max = omega + 2.0 + abs(k) * float(np.linalg.eigvalsh(lap)[-1]) + alpha
    if dt is None:
        dt = min(0.01, 0.5 / omega_max)
    check_step(dt, omega_max)
    if duration_s is None:
        duration_s = float(np.clip(25.0 / rate_linear, 10.0, 300.0)) if rate_linear > 0 else 60.0
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ConvergenceError(
            f"duration_s must be a positive number of seconds, got {duration_s!r}"
        )
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0.0, 2.0 * np.pi, size=(int(n_sims), n + int(alpha > 0)))
    t, r = simulate_dispersion(graph, phi, omega, duration_s, dt)
    mean_r = r.mean(axis=1)
    offset, rate = fit_offset_rate(t, mean_r)
    return ConvergenceRun(
        topology=topology,
        n=int(n),
        k=float(k),
        alpha=float(alpha),
        period_s=float(period_s),
        t=t,
        mean_r=mean_r,
        offset_time_s=offset,
        rate_measured=rate,
        rate_theory=report.coupling_eigenvalue - report.sup_lambda_max,
        rate_linear=rate_linear,
        lambda2=report.lambda2,
        bound_holds=report.holds,
        synchronized_fraction=float(np.mean(r[-1] < SYNC_R)),
    )


def sync_time(t: np.ndarray, r: np.ndarray, threshold: float = SYNC_R, after: float = 0.0) -> float:
    """First time from which the dispersion stays below ``threshold`` to the end.

    Parameters
    ----------
    t : ndarray, shape (F,)
        Times, s.
    r : ndarray, shape (F,)
        Dispersion (e.g. averaged over simulations).
    threshold : float
        R below which the group counts as synchronised (:data:`SYNC_R`).
    after : float
        Only times >= ``after`` count (e.g. the end of a perturbation), s.

    Returns
    -------
    float
        Seconds after ``after``; NaN if R is not below the threshold at the end.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    sel = t >= after
    above = np.flatnonzero(r[sel] >= threshold)
    if len(above) and above[-1] == sel.sum() - 1:
        return float("nan")
    first = above[-1] + 1 if len(above) else 0
    return float(t[sel][first] - after)
