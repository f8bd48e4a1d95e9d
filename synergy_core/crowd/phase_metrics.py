"""Phase measurements of a crowd run: decay rate of R, and a leader's windows (thesis 6.1).

The contraction bound predicts a rate, so the examples that violate it (2 and 5) are
judged by the measured exponential rate of the angular dispersion R after the
couplings start (:func:`synergy_core.dynamics.convergence.fit_offset_rate`, thesis figure
6.10) against the rate at the bound (``k lambda2 = 1``), not by whether one run falls
into step within a time window. A leader's scenario (example 8) is cut into windows
at the coupling's switch-on and at every perturbation's start and end; each reports R
of the group alone and with the leader at its end, and how long after its start R
with the leader stayed below the threshold.
"""

from __future__ import annotations

import numpy as np

from synergy_core.dynamics.convergence import fit_offset_rate
from synergy_core.dynamics.convergence import sync_time as settle_time


def coupling_start_s(scenario) -> float:
    """When the scenario's couplings first switch on, seconds (0 without a schedule)."""
    c = scenario.coupling
    schedule = None if c is None else c["graph"].schedule
    return 0.0 if schedule is None else float(schedule[:, 0].min())


def decay_rate(scenario, crowd) -> float | None:
    """Exponential rate (1/s) of R from the couplings' start to the first perturbation.

    None when R shows no decay of a decade (:func:`fit_offset_rate` gives NaN).
    """
    r = np.asarray(crowd.dispersion)
    if not len(r):
        return None
    t = np.arange(1, len(r) + 1) * crowd.dt
    stop = min((p.t_on for p in scenario.perturbations), default=np.inf)
    window = (t >= coupling_start_s(scenario)) & (t < stop)
    if window.sum() < 5:
        return None
    rate = fit_offset_rate(t[window], r[window])[1]
    return float(rate) if np.isfinite(rate) else None


def leader_windows(scenario, crowd) -> dict | None:
    """Windows of a leader scenario and whether the group locks onto its leader.

    Returns
    -------
    dict or None
        ``windows``: one dict per window, ``event`` ("uncoupled", "coupled",
        "perturbed", "released"), ``from_s``, ``to_s``, ``r_group_end`` (members
        only), ``r_with_leader_end``, ``resync_s`` (from the window's start until R
        with the leader stays below the threshold to the window's end; None if it
        does not). ``locked``: the group has locked onto its leader by the end of the
        run (R with the leader below the threshold). None without a leader avatar.
    """
    if crowd.leader is None or not len(crowd.group_dispersion):
        return None
    r_all = np.asarray(crowd.dispersion)
    r_group = np.asarray(crowd.group_dispersion)
    t = np.arange(1, len(r_all) + 1) * crowd.dt
    on = coupling_start_s(scenario)
    cuts = {0.0, on, float(t[-1])}
    for p in scenario.perturbations:
        cuts.update(x for x in (p.t_on, p.t_off) if 0.0 < x < t[-1])
    edges = sorted(cuts)
    offs = {p.t_off for p in scenario.perturbations}
    windows = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inside = (t > a) & (t <= b)
        if not inside.any():
            continue
        if a < on:
            event = "uncoupled"
        elif any(p.t_on <= a < p.t_off for p in scenario.perturbations):
            event = "perturbed"
        elif a in offs:
            event = "released"
        else:
            event = "coupled"
        settled = settle_time(t[inside], r_all[inside], scenario.sync_threshold, after=a)
        windows.append({
            "event": event,
            "from_s": a,
            "to_s": b,
            "r_group_end": float(r_group[inside][-1]),
            "r_with_leader_end": float(r_all[inside][-1]),
            "resync_s": None if np.isnan(settled) else float(settled),
        })
    return {"windows": windows, "locked": bool(r_all[-1] < scenario.sync_threshold)}
