"""Sweeps of measured synchronisation rates over topologies, N, k and alpha (figure 6.11).

Each condition is one :func:`~synergy_core.dynamics.convergence.run` of many simulations;
the conditions run in parallel processes or on a Dask cluster. :func:`slopes` turns the
rates into ``d lambda_exp / dk`` per topology and N, beside the theory's ``lambda2``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import pandas as pd

from synergy_core.dynamics.contraction import analyse
from synergy_core.dynamics.convergence import (
    RATE_COLUMNS,
    SLOPE_COLUMNS,
    ConvergenceError,
    ConvergenceRun,
    run,
)
from synergy_core.errors import require


def _run_task(kwargs: dict) -> ConvergenceRun:
    """One sweep condition; a module-level function so that processes and Dask can pickle it."""
    return run(**kwargs)


def slopes(rates: pd.DataFrame) -> pd.DataFrame:
    """Slopes ``d rate / dk`` per topology, N and alpha (thesis figure 6.11 b).

    Parameters
    ----------
    rates : DataFrame
        The rates table (:data:`RATE_COLUMNS`).

    Returns
    -------
    DataFrame
        :data:`SLOPE_COLUMNS` plus ``alpha``: least-squares slopes of
        ``rate_measured`` and ``rate_theory`` against k over the conditions whose
        rate was measured (NaN with fewer than 2 such k), their ratio
        measured/theory, and ``n_k`` the number of k used.
    """
    rows = []
    for (topology, n, alpha), group in rates.groupby(["topology", "n", "alpha"], sort=True):
        ok = group[np.isfinite(group["rate_measured"])]
        if ok["k"].nunique() >= 2:
            measured = float(np.polyfit(ok["k"], ok["rate_measured"], 1)[0])
            theory = float(np.polyfit(ok["k"], ok["rate_theory"], 1)[0])
        else:
            measured = theory = float("nan")
        rows.append(
            {
                "topology": topology,
                "n": int(n),
                "alpha": float(alpha),
                "slope_measured": measured,
                "slope_theory": theory,
                "ratio": measured / theory if theory else float("nan"),
                "n_k": len(ok),
            }
        )
    return pd.DataFrame(rows, columns=[*SLOPE_COLUMNS, "alpha"])


@dataclass
class SweepResult:
    """Outcome of :func:`sweep`: the rates and slopes tables and every dispersion curve."""

    rates: pd.DataFrame
    slopes: pd.DataFrame
    runs: list[ConvergenceRun]

    def curves(self, max_points: int = 400) -> pd.DataFrame:
        """Tidy table of the mean dispersion curves (topology, n, k, alpha, t_s, mean_R).

        Each curve is thinned to at most ``max_points`` samples.
        """
        parts = []
        for r in self.runs:
            idx = np.unique(np.linspace(0, len(r.t) - 1, max_points).astype(int))
            parts.append(
                pd.DataFrame(
                    {
                        "topology": r.topology,
                        "n": r.n,
                        "k": r.k,
                        "alpha": r.alpha,
                        "t_s": r.t[idx],
                        "mean_R": r.mean_r[idx],
                    }
                )
            )
        return pd.concat(parts, ignore_index=True)


def sweep_conditions(
    topologies: Iterable[str],
    ns: Iterable[int],
    ks: Sequence[float],
    alpha: float = 0.0,
    k_mode: str = "absolute",
) -> list[tuple[str, int, float]]:
    """The (topology, N, k) conditions of a sweep.

    Parameters
    ----------
    topologies, ns : iterables
        Graphs and group sizes.
    ks : sequence of float
        ``k_mode="absolute"``: the gains themselves, 1/s. ``k_mode="bound"``:
        multiples of each condition's contraction bound (e.g. 1.1 .. 3), so that
        every graph and size is measured over the same range of ``k lambda2``.
    alpha : float
        Leader gain, 1/s.
    k_mode : {"absolute", "bound"}

    Returns
    -------
    list of (topology, n, k)
    """
    if k_mode not in ("absolute", "bound"):
        raise ConvergenceError(f"k_mode must be 'absolute' or 'bound', got {k_mode!r}")
    if len(ks) == 0:
        raise ConvergenceError("a sweep needs at least one k")
    out = []
    for topology in topologies:
        for n in ns:
            if k_mode == "absolute":
                out.extend((topology, int(n), float(k)) for k in ks)
                continue
            bound = analyse(topology, n, 1.0, alpha).bound
            if not (np.isfinite(bound) and bound > 0):
                raise ConvergenceError(
                    f"k_mode='bound' needs a positive finite bound; {topology} n={n} "
                    f"alpha={alpha} has bound {bound}"
                )
            out.extend((topology, int(n), float(c * bound)) for c in ks)
    return out


def sweep(
    topologies: Iterable[str],
    ns: Iterable[int],
    ks: Sequence[float],
    alpha: float = 0.0,
    k_mode: str = "absolute",
    n_sims: int = 100,
    processes: int | None = None,
    scheduler: str | None = None,
    seed: int = 0,
    **run_kwargs,
) -> SweepResult:
    """Measure convergence rates over graphs, group sizes and gains (thesis 6.1.4).

    Conditions (see :func:`sweep_conditions`) run in parallel: in local processes,
    or on a Dask cluster when ``scheduler`` is given (``distributed.Client``).

    Parameters
    ----------
    topologies, ns, ks, alpha, k_mode
        See :func:`sweep_conditions`.
    n_sims : int
        Simulations per condition.
    processes : int, optional
        Local worker processes (default: CPU count; 1 runs in this process).
    scheduler : str, optional
        Address of a Dask scheduler, e.g. ``"tcp://10.0.0.5:8786"``. Needs the
        ``distributed`` extra, and synergy-lab installed on the workers.
    seed : int
        Seed of the initial phases (shared by all conditions).
    **run_kwargs
        ``duration_s``, ``dt``, ``period_s`` for :func:`run`.

    Returns
    -------
    SweepResult
    """
    tasks = [
        dict(topology=t, n=n, k=k, alpha=alpha, n_sims=n_sims, seed=seed, **run_kwargs)
        for t, n, k in sweep_conditions(topologies, ns, ks, alpha, k_mode)
    ]
    if scheduler is not None:
        distributed = require("distributed", "distributed", "running a sweep on a Dask cluster")
        with distributed.Client(scheduler) as client:
            runs = client.gather(client.map(_run_task, tasks, pure=False))
    else:
        if processes is not None and processes < 1:
            raise ConvergenceError(f"processes must be >= 1, got {processes}")
        workers = processes or os.cpu_count() or 1
        if workers == 1 or len(tasks) == 1:
            runs = [_run_task(t) for t in tasks]
        else:
            with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
                runs = list(pool.map(_run_task, tasks))
    rates = pd.DataFrame([r.row() for r in runs], columns=RATE_COLUMNS)
    return SweepResult(rates=rates, slopes=slopes(rates), runs=list(runs))
