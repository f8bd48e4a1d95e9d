"""``synergy bench crowd``: avatars with navigation and coupling simulated in real time.

Each size N is a crowd on a 2 m grid (0.25 avatars per square metre, about 50
neighbours within the 8 m navigation radius) walking to goals across the square,
first oscillators coupled all-to-all (k = 2 / N, above the bound 1 / N, applied in
closed form). ``--body none`` (default): Hopf oscillators, no body (no joint angles
or forward kinematics). ``--body generator``: every avatar an online-synthesised
walker (:class:`~synergy_core.crowd.generator_crowd.GeneratorCrowd`, the quick
DeepMimic model, turning morph, foot planting, forward kinematics).

The step time is the median over ``--repeats`` runs of ``--steps`` steps each, in CPU
time of the stepping thread (one core, BLAS threads limited to 1), with the wall
clock beside it. ``realtime_avatars_60hz`` is measured: after the listed sizes a
bisection between the largest real-time size and the next runs crowds of the sizes
in between (doubling first if every size is real time) until the step of the
largest real-time crowd found is known to 2 %. ``growth_exponent`` is the slope of
log step time over log N across the listed sizes. ``peak_rss_mb`` is the peak
resident memory of a separate process that builds and steps a crowd of
``--rss-avatars``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from synergy_core.config import option

RATE_HZ = 60.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("crowd", help="crowd steps (navigation + coupling) per second vs N")
    p.add_argument("--avatars", default="1000,2000,5000,10000", help="comma-separated sizes")
    p.add_argument("--steps", type=option(1, 10**6, integer=True),
                   default=30, help="steps per timed run")  # fmt: skip
    p.add_argument("--repeats", type=option(1, 1000, integer=True),
                   default=3, help="timed runs per size (median)")  # fmt: skip
    p.add_argument("--body", choices=("none", "generator"), default="none",
                   help="no body (Hopf phases only) or online-synthesised walkers")
    p.add_argument("--rss-avatars", type=option(0, 10**6, integer=True), default=10000,
                   help="crowd size of the peak-memory measurement (0: skip)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_bench)


def make_crowd(n: int, body: str = "none", seed: int = 0):
    """The benchmark crowd of ``n`` avatars (see the module text)."""
    import numpy as np

    from synergy_core.crowd import Crowd, GeneratorCrowd
    from synergy_core.dynamics.coupling import CouplingGraph

    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    r, c = np.divmod(np.arange(n), side)
    pos = 2.0 * np.stack([c, r], axis=-1) + rng.normal(0, 0.1, (n, 2))
    goals = pos[::-1] + rng.normal(0, 0.5, (n, 2))
    headings = rng.uniform(-np.pi, np.pi, n)
    phase0 = rng.uniform(0, 2 * np.pi, n)
    coupling = CouplingGraph.from_topology("all-to-all", n, 2.0 / n)
    if body == "none":
        return Crowd(
            positions=pos, headings=headings, goals=goals, style_weights=np.ones((n, 1)),
            period_s=np.array([1.1]), speed_m_s=np.array([1.2]), dt=1 / RATE_HZ,
            phase0=phase0, coupling=coupling,
        )
    from synergy_core.demixing.model_store import load_model
    from synergy_core.dynamics.mapping import SynergyMapping
    from synergy_core.synthesis.generator import OnlineGenerator

    model = load_model(None)
    mapping = SynergyMapping()
    generator = OnlineGenerator(
        model, n, "straight", 1 / RATE_HZ, mapping=mapping.fit(model.sources, model.periodic),
        phase=phase0 / (2 * np.pi), positions=pos, headings=headings,
    )
    weights = np.zeros((n, len(model.styles)))
    weights[:, model.style_index("straight")] = 1.0
    return GeneratorCrowd(
        generator, "straight", "turn-left", "turn-right", positions=pos, headings=headings,
        goals=goals, style_weights=weights, period_s=np.asarray(model.period_s, float),
        speed_m_s=np.ones(len(model.styles)), dt=1 / RATE_HZ, phase0=phase0,
        vdp={"a": mapping.a}, coupling=coupling,
    )


def bench_crowd(n: int, steps: int, repeats: int, body: str = "none") -> dict:
    """Median CPU and wall time of one step of the ``n``-avatar benchmark crowd."""
    import numpy as np

    crowd = make_crowd(n, body)
    for _ in range(3):
        crowd.step()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.thread_time(), time.perf_counter()
        for _ in range(steps):
            crowd.step()
        cpu.append((time.thread_time() - c0) / steps)
        wall.append((time.perf_counter() - w0) / steps)
    step = float(np.median(cpu))
    return {
        "avatars": n,
        "step_ms": 1e3 * step,
        "wall_step_ms": 1e3 * float(np.median(wall)),
        "step_ms_runs": [1e3 * t for t in cpu],
        "realtime_factor_60hz": (1 / RATE_HZ) / step,
    }


def _largest_realtime(rows: dict[int, dict], args) -> int:
    """Bisection on N to 2 % for the largest crowd whose measured step fits in 1/60 s."""
    ok = [n for n, r in rows.items() if r["realtime_factor_60hz"] >= 1]
    lo = max(ok, default=0)
    above = [n for n, r in rows.items() if r["realtime_factor_60hz"] < 1 and n > lo]
    hi = min(above, default=None)

    def realtime(n: int) -> bool:
        rows[n] = bench_crowd(n, args.steps, args.repeats, args.body)
        return rows[n]["realtime_factor_60hz"] >= 1

    if hi is None:  # every size is real time: double until one is not
        hi = max(lo, 2) * 2
        while realtime(hi):
            lo, hi = hi, hi * 2
    while hi - lo > max(1, lo // 50):
        mid = (lo + hi) // 2
        if realtime(mid):
            lo = mid
        else:
            hi = mid
    return lo


def _peak_rss(n: int, steps: int, body: str) -> float:
    """Peak resident memory (MB) of a fresh process stepping the n-avatar crowd."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(_rss_child, (n, steps, body))


def _rss_child(n: int, steps: int, body: str) -> float:
    import resource

    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        crowd = make_crowd(n, body)
        for _ in range(steps):
            crowd.step()
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _bench(args) -> int:
    import numpy as np
    from threadpoolctl import threadpool_limits

    from synergy_core.errors import ConfigError

    try:
        sizes = sorted({int(s) for s in args.avatars.split(",")})
    except ValueError:
        raise ConfigError(
            f"--avatars must be comma-separated integers, got {args.avatars!r}"
        ) from None
    if min(sizes) < 2 or args.steps < 1 or args.repeats < 1 or args.rss_avatars < 0:
        raise ConfigError(
            "--avatars must be >= 2 each, --steps and --repeats >= 1, --rss-avatars >= 0"
        )
    load_before = os.getloadavg()[0]
    with threadpool_limits(limits=1):
        rows = {n: bench_crowd(n, args.steps, args.repeats, args.body) for n in sizes}
        listed = [rows[n] for n in sizes]
        realtime = _largest_realtime(rows, args)
    growth = None
    if len(sizes) > 1:
        growth = float(np.polyfit(np.log(sizes), np.log([r["step_ms"] for r in listed]), 1)[0])
    rss = _peak_rss(args.rss_avatars, args.steps, args.body) if args.rss_avatars else None
    result = {
        "benchmark": "crowd",
        "what": "navigation (eqs. 5.7-5.11, compiled pair work) + all-to-all coupling "
        "(closed form), RK4, 60 Hz"
        + ("; bodies: online synthesis (GeneratorCrowd)" if args.body == "generator" else ""),
        "body": args.body,
        "clock": "CPU time of the stepping thread (one core); wall clock beside",
        "cores": 1,
        "steps": args.steps,
        "repeats": args.repeats,
        "sizes": [rows[n] for n in sorted(rows)],
        "step_ms": {str(n): rows[n]["step_ms"] for n in sorted(rows)},
        "wall_step_ms": {str(n): rows[n]["wall_step_ms"] for n in sorted(rows)},
        "growth_exponent": growth,
        "realtime_avatars_60hz": realtime,
        "peak_rss_mb": rss,
        "rss_avatars": args.rss_avatars or None,
        "load_average_1min": [load_before, os.getloadavg()[0]],
    }
    if args.json:
        print(json.dumps(result))
        return 0
    for n in sorted(rows):
        r = rows[n]
        print(
            f"N = {n:6d}: {r['step_ms']:8.3f} ms per step CPU ({r['wall_step_ms']:8.3f} wall), "
            f"x{r['realtime_factor_60hz']:.2f} real time at 60 Hz"
            + ("" if n in sizes else "  (bisection)")
        )
    if growth is not None:
        print(f"step time grows as N^{growth:.2f} over N = {sizes[0]}..{sizes[-1]}")
    print(f"largest crowd run in real time at 60 Hz on one core (measured): {realtime}")
    if rss is not None:
        print(f"peak resident memory with {args.rss_avatars} avatars: {rss:.0f} MB")
    return 0
