"""``synergy bench crowd``: avatars with navigation and coupling simulated in real time.

Each size N is a crowd on a 2 m grid (0.25 avatars per square metre, about 50
neighbours within the 8 m navigation radius) walking to goals across the square,
Hopf first oscillators coupled all-to-all (k = 2 / N, above the bound 1 / N), no
body (joint angles and forward kinematics are not included). The step time is the
median over ``--repeats`` runs of ``--steps`` steps each, on one core (BLAS
threads limited to 1). ``realtime_avatars_60hz`` is the largest N whose step fits
in 1/60 s, from a straight-line fit of step time against N over the sizes run.
"""

from __future__ import annotations

import argparse
import json
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("crowd", help="crowd steps (navigation + coupling) per second vs N")
    p.add_argument("--avatars", default="16,256,1024", help="comma-separated crowd sizes")
    p.add_argument("--steps", type=int, default=60, help="steps per timed run")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per size (median)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_bench)


def bench_crowd(n: int, steps: int, repeats: int, seed: int = 0) -> dict:
    """Median wall time of one crowd step for ``n`` avatars (see the module text)."""
    import numpy as np

    from synergy_core.crowd.crowd import Crowd
    from synergy_core.dynamics.coupling import CouplingGraph, adjacency

    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    r, c = np.divmod(np.arange(n), side)
    pos = 2.0 * np.stack([c, r], axis=-1) + rng.normal(0, 0.1, (n, 2))
    goals = pos[::-1] + rng.normal(0, 0.5, (n, 2))
    crowd = Crowd(
        positions=pos,
        headings=rng.uniform(-np.pi, np.pi, n),
        goals=goals,
        style_weights=np.ones((n, 1)),
        period_s=np.array([1.1]),
        speed_m_s=np.array([1.2]),
        dt=1 / 60,
        phase0=rng.uniform(0, 2 * np.pi, n),
        coupling=CouplingGraph(adjacency("all-to-all", n), 2.0 / n),
    )
    for _ in range(5):
        crowd.step()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            crowd.step()
        times.append((time.perf_counter() - t0) / steps)
    return {
        "avatars": n,
        "step_ms_median": 1e3 * float(np.median(times)),
        "step_ms_runs": [1e3 * t for t in times],
        "realtime_factor_60hz": float((1 / 60) / np.median(times)),
    }


def _bench(args) -> int:
    import numpy as np
    from threadpoolctl import threadpool_limits

    from synergy_core.errors import ConfigError

    try:
        sizes = [int(s) for s in args.avatars.split(",")]
    except ValueError:
        raise ConfigError(
            f"--avatars must be comma-separated integers, got {args.avatars!r}"
        ) from None
    if min(sizes) < 2 or args.steps < 1 or args.repeats < 1:
        raise ConfigError("--avatars must be >= 2 each, --steps and --repeats >= 1")
    with threadpool_limits(limits=1):
        rows = [bench_crowd(n, args.steps, args.repeats) for n in sizes]
    n = np.array([r["avatars"] for r in rows], float)
    t = np.array([r["step_ms_median"] for r in rows]) / 1e3
    if len(rows) > 1:
        slope, intercept = np.polyfit(n, t, 1)
        realtime = int((1 / 60 - intercept) / slope) if slope > 0 else None
    else:
        realtime = int(n[0] * (1 / 60) / t[0])
    result = {
        "benchmark": "crowd",
        "what": "navigation (eqs. 5.7-5.11, cKDTree) + all-to-all Hopf coupling, RK4, 60 Hz",
        "cores": 1,
        "sizes": rows,
        "realtime_avatars_60hz": realtime,
        "realtime_measured_max": int(
            max([r["avatars"] for r in rows if r["realtime_factor_60hz"] >= 1], default=0)
        ),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    for r in rows:
        print(
            f"N = {r['avatars']:6d}: {r['step_ms_median']:8.3f} ms per step "
            f"(x{r['realtime_factor_60hz']:.1f} real time at 60 Hz)"
        )
    print(
        f"about {realtime} avatars in real time at 60 Hz on one core (linear fit); "
        f"largest size run in real time: {result['realtime_measured_max']}"
    )
    return 0
