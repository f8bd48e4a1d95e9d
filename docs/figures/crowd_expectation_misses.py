"""Figures of the two shipped scenarios that missed an expectation with synthesised bodies
until their navigation was fixed (soldiers: no collision prediction between formation
neighbours; folk dance: a body radius covering the root's swing within a step).

Run from the repository root (about 30 s on one core)::

    .venv/bin/python docs/figures/crowd_expectation_misses.py docs/figures

writes ``soldiers-slot-gaps.png`` (each soldier's gap to its slot over time against the
``FOLLOW_TOLERANCE_M`` band) and ``folk-dance-distance.png`` (the closest pair of roots
over time against the expected minimum distance, and where it happened), and prints
the numbers the README's crowd table quotes, as JSON.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib
import numpy as np

from synergy_core import crowd as sc
from synergy_core.atomic import atomic_path
from synergy_core.crowd.scenario import FOLLOW_TOLERANCE_M

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def soldiers(out: Path) -> dict:
    """Slot gaps (m) over time: instant (grey) and averaged over a gait cycle (colour)."""
    crowd, _, result = sc.run(sc.load("soldiers"))
    gaps = np.asarray(crowd.gap_history)  # (steps, followers), metres
    t = np.arange(1, len(gaps) + 1) * crowd.dt
    steps = max(1, int(round(float(np.max(crowd.period_s)) / crowd.dt)))
    kernel = np.ones(steps) / steps
    cycle = np.stack([np.convolve(g, kernel, mode="valid") for g in gaps.T], axis=1)
    tc = t[steps - 1:]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(t[::6], gaps[::6], lw=0.4, alpha=0.35, color="0.5")
    ax.plot(tc, cycle, lw=1.0)
    ax.axhspan(-FOLLOW_TOLERANCE_M, FOLLOW_TOLERANCE_M, color="g", alpha=0.12,
               label=f"expected: within {FOLLOW_TOLERANCE_M} m")
    ax.set(xlabel="time (s)", ylabel="slot gap (m)", ylim=(-1.0, 1.5))
    ax.set_title("soldiers, synthesised bodies: gap to slot (grey: instant, colour: cycle mean)",
                 fontsize=8)
    ax.legend(fontsize=7, loc="upper right")
    _save(fig, out / "soldiers-slot-gaps.png")
    last = cycle[tc > tc[-1] - 10.0]
    final = np.asarray(result["following_gap_m"])
    return {
        "final_cycle_mean_gap_m": [float(final.min()), float(final.max())],
        "final_outside_tolerance": int(np.sum(np.abs(final) >= FOLLOW_TOLERANCE_M)),
        "last_10s_cycle_mean_gap_m": [float(last.min()), float(last.max())],
        "agrees": result["agrees"],
    }


def folk_dance(out: Path) -> dict:
    """Closest pair of roots (m) at each recorded frame, and the two paths at its minimum."""
    s = sc.load("folk-dance")
    _, rec, result = sc.run(s)
    roots = np.asarray(rec.roots)[..., [0, 2]]  # (F, N, 2): floor plane (x, z)
    times = np.asarray(rec.times)
    n = roots.shape[1]
    d = np.linalg.norm(roots[:, :, None] - roots[:, None], axis=-1)
    d[:, np.arange(n), np.arange(n)] = np.inf
    closest = d.reshape(len(d), -1).min(axis=1)
    f = int(np.argmin(closest))
    i, j = np.unravel_index(int(np.argmin(d[f])), d[f].shape)
    expected = s.expect["min_distance_m"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.2), gridspec_kw={"width_ratios": [1.4, 1]})
    a1.plot(times, closest, lw=0.8)
    a1.axhline(expected, color="r", ls="--", lw=0.8, label=f"expected >= {expected} m")
    a1.plot(times[f], closest[f], "rv")
    a1.set(xlabel="time (s)", ylabel="closest pair of roots (m)", ylim=(0, 2.0))
    a1.set_title("folk dance, synthesised bodies", fontsize=9)
    a1.legend(fontsize=7)
    x0, x1, z0, z1 = s.zone["rect"]
    a2.add_patch(plt.Rectangle((x0, z0), x1 - x0, z1 - z0, fill=False, ec="g", lw=0.8))
    a2.plot(roots[:, :, 0], roots[:, :, 1], lw=0.3, color="0.75")
    lo = max(0, f - int(round(2.0 * s.record_fps)))
    for k, colour in ((i, "C0"), (j, "C1")):
        a2.plot(roots[lo:f + 1, k, 0], roots[lo:f + 1, k, 1], color=colour, lw=1.2,
                label=f"avatar {k}")
        a2.plot(*roots[f, k], "o", color=colour, ms=3)
    a2.set(aspect="equal", xlabel="x (m)", ylabel="z (m)")
    a2.set_title(f"closest approach, t = {times[f]:.1f} s (last 2 s)", fontsize=8)
    a2.legend(fontsize=6)
    _save(fig, out / "folk-dance-distance.png")
    return {
        "min_distance_m": result["min_distance_m"],
        "closest_recorded_m": float(closest[f]),
        "at_s": float(times[f]),
        "pair": [int(i), int(j)],
        "recorded_frames_below_expected": int(np.sum(closest < expected)),
        "recorded_frames": len(closest),
        "agrees": result["agrees"],
    }


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/figures")
    print(json.dumps({"soldiers": soldiers(target), "folk-dance": folk_dance(target)}, indent=1))
