"""The thesis's crowd examples (6.1.1-6.1.3) as coupling graphs, measured.

The examples are defined once, by the shipped scenario files ``thesis-1-...`` to
``thesis-8-...``; :func:`synergy_core.crowd.phase_example.thesis_crowd_examples` reads
them into :class:`ThesisExample` (dynamics does not import crowd) and
:func:`thesis_examples` measures their phase dynamics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from synergy_core.dynamics.contraction import analyse
from synergy_core.dynamics.convergence import (
    SYNC_R,
    fit_offset_rate,
    simulate_dispersion,
    sync_time,
)
from synergy_core.dynamics.coupling import CouplingGraph, adjacency, laplacian
from synergy_core.dynamics.integrate import check_step


@dataclass(frozen=True)
class ThesisExample:
    """One of the thesis's crowd examples (6.1.1-6.1.3, DESIGN.md 6).

    ``n`` counts the group; with ``leader`` an extra oscillator, index 0, feeds
    the group one way with gain ``alpha`` (``alpha = 0``: present but uncoupled).
    ``schedule``: intervals when the couplings are on; ``perturbations``:
    ``(t_on, t_off, index, d_omega / omega)`` frequency changes.
    """

    name: str
    topology: str
    n: int
    k: float
    alpha: float = 0.0
    leader: bool = False
    schedule: tuple[tuple[float, float], ...] | None = None
    perturbations: tuple[tuple[float, float, int, float], ...] = ()


def _example_graph(ex: ThesisExample) -> CouplingGraph:
    """The coupling of an example; an uncoupled leader is an isolated node 0."""
    a = adjacency(ex.topology, ex.n)
    if ex.leader and ex.alpha == 0:
        a = np.pad(a, ((1, 0), (1, 0)))
    return CouplingGraph(a, ex.k, alpha=ex.alpha if ex.leader else 0.0, schedule=ex.schedule)


def thesis_examples(
    examples: Sequence[ThesisExample],
    n_sims: int = 100,
    duration_s: float = 40.0,
    threshold: float = SYNC_R,
    period_s: float = 1.0,
    dt: float = 0.01,
    seed: int = 0,
) -> pd.DataFrame:
    """Measured outcome of the thesis examples against the contraction prediction.

    Each example runs ``n_sims`` times from random phases, all at once. A leader
    is included in the dispersion, so "synchronised" means group and leader
    together.

    Returns
    -------
    DataFrame
        One row per example: ``example, topology, n, k, alpha, bound_holds,
        guaranteed_rate, rate_linear`` (slowest phase mode at synchrony),
        ``rate_measured`` (fit of mean R after the couplings start),
        ``sync_time_s`` (from the start of the couplings until mean R stays below
        ``threshold`` up to the first perturbation or the end; NaN if never),
        ``resync_time_s`` (the same after the end of the last perturbation),
        ``synchronized_fraction`` (simulations with final R < threshold),
        ``final_mean_R``.
    """
    omega = 2 * np.pi / period_s
    rng = np.random.default_rng(seed)
    rows = []
    for ex in examples:
        report = analyse(ex.topology, ex.n, ex.k, ex.alpha)
        graph = _example_graph(ex)
        m = graph.n + int(graph.alpha > 0)
        lap_max = float(np.linalg.eigvalsh(graph.laplacian_)[-1])
        fastest = max(abs(1 + d) for *_, d in ex.perturbations) if ex.perturbations else 1.0
        check_step(dt, omega * fastest + 2.0 + abs(ex.k) * lap_max + ex.alpha)
        phases0 = rng.uniform(0.0, 2 * np.pi, size=(n_sims, m))
        perturbations = [(a, b, i, d * omega) for a, b, i, d in ex.perturbations]
        t, r = simulate_dispersion(graph, phases0, omega, duration_s, dt, perturbations)
        mean_r = r.mean(axis=1)
        start = ex.schedule[0][0] if ex.schedule else 0.0
        stop = min((p[0] for p in ex.perturbations), default=np.inf)
        first = (t >= start) & (t < stop)
        if ex.alpha > 0:
            group = laplacian(adjacency(ex.topology, ex.n))
            lin = float(np.linalg.eigvalsh(ex.k * group + ex.alpha * np.eye(ex.n))[0])
        else:
            lin = report.coupling_eigenvalue
        end = max((p[1] for p in ex.perturbations), default=None)
        rows.append({
            "example": ex.name,
            "topology": ex.topology,
            "n": ex.n,
            "k": ex.k,
            "alpha": ex.alpha,
            "bound_holds": report.holds,
            "guaranteed_rate": report.guaranteed_rate,
            "rate_linear": lin,
            "rate_measured": fit_offset_rate(t[first], mean_r[first])[1],
            "sync_time_s": sync_time(t[first], mean_r[first], threshold, after=start),
            "resync_time_s": (sync_time(t, mean_r, threshold, after=end)
                              if end is not None else float("nan")),
            "synchronized_fraction": float(np.mean(r[-1] < threshold)),
            "final_mean_R": float(mean_r[-1]),
        })
    return pd.DataFrame(rows)
