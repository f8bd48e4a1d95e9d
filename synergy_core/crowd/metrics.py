"""What a crowd run is measured by, and whether it meets the scenario's expectations.

Sync time of the angular dispersion R (DESIGN.md 6), minimum distances, goals reached,
following gaps, partners falling back into step; :func:`agreement` checks the ``[expect]``
table of the scenario against them.
"""

from __future__ import annotations

import numpy as np

from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.phase_metrics import decay_rate, leader_windows
from synergy_core.crowd.scenario import FOLLOW_TOLERANCE_M, Scenario, couples_adjacency
from synergy_core.dynamics.contraction import analyse
from synergy_core.dynamics.convergence import sync_time as convergence_sync_time


def sync_time(dispersion: np.ndarray, dt: float, threshold: float, hold_s: float) -> float | None:
    """Start of the final stretch with R below ``threshold`` (s), if it lasts ``hold_s``.

    :func:`synergy_core.dynamics.convergence.sync_time` on the step start times, with the hold.

    Parameters
    ----------
    dispersion : ndarray, shape (F,)
        Angular dispersion after each step (step f ends at time (f + 1) dt).
    """
    start = convergence_sync_time(np.arange(len(dispersion)) * dt, dispersion, threshold)
    if np.isnan(start) or len(dispersion) * dt - start < hold_s:
        return None
    return start


def metrics(scenario: Scenario, crowd: Crowd) -> dict:
    """Outcome of a finished run (the ``run.json`` contents).

    Keys: synchronized, sync_time_s (None if never), final_dispersion, min_distance_m
    (over the steps), min_column_gap_m, goals_reached (fraction of the avatars with a
    fixed goal that reached it; None without such goals; waypoints and moving goals
    do not count), contraction (the report of :func:`synergy_core.dynamics.contraction.analyse`),
    contraction_bound_holds, decay_rate_per_s (exponential rate of R after the couplings
    start, :func:`~synergy_core.crowd.phase_metrics.decay_rate`), leader (windows of a
    leader scenario, :func:`~synergy_core.crowd.phase_metrics.leader_windows`), expect
    and agrees (the measured outcome against the scenario's stated prediction).
    """
    r = np.asarray(crowd.dispersion)
    t_sync = (
        sync_time(r, crowd.dt, scenario.sync_threshold, scenario.sync_hold_s) if len(r) else None
    )
    has_goal = ~np.isnan(crowd.navigator.goals[:, 0]) & ~crowd.navigator.passing
    if crowd.goal_velocity is not None:  # moving goals (formation slots) are not arrivals
        has_goal &= ~np.any(crowd.goal_velocity != 0, axis=1)
    c = scenario.coupling
    report = None
    if scenario.zone is not None:
        z = scenario.zone
        a = couples_adjacency(z["partners"], scenario.n)
        report = analyse(
            a,
            k=z["k"],
            alpha=z["alpha"] if z["drive_period_s"] else 0.0,
            oscillator=crowd.oscillator,
            params=crowd.oscillator_params(),
        )
    if c is not None:
        topology = c["topology"] if c["name"] == "custom" else c["name"]
        report = analyse(
            topology,
            len(c["members"]),
            c["k"],
            c["alpha"],
            oscillator=crowd.oscillator,
            params=crowd.oscillator_params(),
        )
    out = {
        "scenario": scenario.name,
        "n_avatars": crowd.n,
        "duration_s": crowd.t,
        "synchronized": t_sync is not None,
        "sync_time_s": t_sync,
        "sync_threshold": scenario.sync_threshold,
        "final_dispersion": float(r[-1]) if len(r) else None,
        "min_distance_m": crowd.min_distance_m if crowd.n > 1 else None,
        "min_column_gap_m": crowd.min_column_gap_m if len(scenario.columns) else None,
        "goals_reached": float(crowd.reached()[has_goal].mean()) if has_goal.any() else None,
        "contraction": None if report is None else report.as_dict(),
        "contraction_bound_holds": bool(report is not None and report.holds),
        "decay_rate_per_s": decay_rate(scenario, crowd) if c is not None else None,
        "leader": leader_windows(scenario, crowd),
    }
    if crowd.partners is not None:
        out.update(partner_metrics(crowd))
    if crowd.following is not None:
        out["following_gap_m"] = following_gap(crowd).tolist()
        out["following_contracting"] = np.atleast_1d(crowd.following.coupling.contracting).tolist()
        out["following_converged"] = bool(
            np.all(np.abs(out["following_gap_m"]) < FOLLOW_TOLERANCE_M)
        )
    out["expect"] = {k: v for k, v in scenario.expect.items() if v is not None}
    out["agrees"] = agreement(out, scenario.expect)
    return out


def following_gap(crowd: Crowd) -> np.ndarray:
    """Each follower's gap (m) averaged over the last gait cycle of the run (a body's
    root moves unevenly within a step, so the instant's gap swings by a decimetre)."""
    if not crowd.gap_history:
        return crowd.gap
    steps = max(1, int(round(float(np.max(crowd.period_s)) / crowd.dt)))
    return np.mean(crowd.gap_history[-steps:], axis=0)


#: Partners count as in step when their phases differ by less than this, radians.
PARTNER_SYNC_RAD = 0.1


def partner_metrics(crowd: Crowd) -> dict:
    """Re-synchronisation of partners on entering the zone (the folk dance's corridor).

    For every entry of a partner pair into the zone after t = 0 (both inside) after
    which both stay inside for at least one gait cycle (the longest style period), the
    time until their phase difference falls below :data:`PARTNER_SYNC_RAD`, if that
    happens before one of them leaves. Shorter stays (a pair grazing the zone's edge)
    are counted apart: no step is made in them.

    Returns
    -------
    dict
        ``partner_entries``, ``partner_phase_at_entry_rad`` (mean difference at entry),
        ``partner_resynced_fraction``, ``partner_resync_s_median`` (None if none),
        ``partner_grazes`` (entries shorter than a gait cycle, not judged).
    """
    diff = np.asarray(crowd.partner_phase)  # (F, P)
    inside = np.asarray(crowd.partner_inside)
    at_entry, times, resynced, grazes = [], [], 0, 0
    cycle = int(round(float(np.max(crowd.period_s)) / crowd.dt))
    for p in range(diff.shape[1]):
        entries = np.flatnonzero(inside[1:, p] & ~inside[:-1, p]) + 1
        for e in entries:
            stay = np.flatnonzero(~inside[e:, p])
            end = e + (stay[0] if len(stay) else len(inside) - e)
            if end == len(inside):
                continue  # still inside when the run ended: not judged
            if end - e < cycle:
                grazes += 1
                continue
            at_entry.append(diff[e, p])
            ok = np.flatnonzero(diff[e:end, p] < PARTNER_SYNC_RAD)
            if len(ok):
                resynced += 1
                times.append(ok[0] * crowd.dt)
    n = len(at_entry)
    return {
        "partner_entries": n,
        "partner_phase_at_entry_rad": float(np.mean(at_entry)) if n else None,
        "partner_resynced_fraction": resynced / n if n else None,
        "partner_resync_s_median": float(np.median(times)) if times else None,
        "partner_grazes": grazes,
    }


def agreement(result: dict, expect: dict) -> dict:
    """Per stated prediction, whether the run agrees (bool), and ``all``."""
    checks = {}
    if expect.get("synchronized") is not None:
        t = result["sync_time_s"]
        within = t is not None and t <= expect["synchronized_within_s"]
        checks["synchronized"] = within == expect["synchronized"]
    if expect.get("min_distance_m") is not None:
        d = result["min_distance_m"]
        checks["min_distance_m"] = d is not None and d >= expect["min_distance_m"]
    if expect.get("goals_reached") is not None:
        g = result["goals_reached"]
        checks["goals_reached"] = g is not None and g >= expect["goals_reached"]
    if expect.get("partners_resync") is not None:
        f = result.get("partner_resynced_fraction")
        checks["partners_resync"] = (f is not None and f >= 0.9) == expect["partners_resync"]
    if expect.get("decay_rate_below_per_s") is not None:
        rate = result.get("decay_rate_per_s")
        checks["decay_rate_below_per_s"] = rate is None or rate < expect["decay_rate_below_per_s"]
    if expect.get("locks_onto_leader") is not None:
        lead = result.get("leader")
        locked = lead is not None and lead["locked"]
        checks["locks_onto_leader"] = locked == expect["locks_onto_leader"]
    if expect.get("following_converges") is not None:
        checks["following_converges"] = (
            result.get("following_converged") == expect["following_converges"]
        )
    checks["all"] = all(checks.values())
    return checks
