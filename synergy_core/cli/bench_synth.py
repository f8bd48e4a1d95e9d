"""``synergy bench synth``: real-time synthesis speed (angles + FK + propagation).

For each avatar count the generator steps all avatars ``--steps`` times,
``--repeats`` times; the median time per step gives steps per second. Time is the
CPU time of the synthesis thread (what one core spends), so that other processes
on a shared machine do not count; wall-clock rates and the load average are
reported beside it. An avatar count runs in real time at 120 Hz when one step takes
at most 1/120 s. After the listed counts a bisection between the largest real-time
count and the next one finds the largest real-time count by running it (every count
run is in the report). Everything runs on one core (BLAS and OpenMP pools limited
to one thread). A breakdown of one step into its stages shows where the time goes.
``growth_exponent`` is the slope of log step time over log N across the counts run
with N >= 256 (where the per-avatar work dominates). ``--kernels array`` times the
array form of the same synthesis (the compiled kernels' reference).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from synergy_core.config import option
from synergy_core.errors import SynergyError

RATE_HZ = 120.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="online synthesis speed: steps/s and real-time avatars")
    p.add_argument(
        "--model",
        metavar="PATH",
        help="SynergyModel (default: learn one quickly from the deepmimic gait cycles)",
    )
    p.add_argument("--avatars", default="1,16,256,4096", help="comma-separated avatar counts")
    p.add_argument("--steps", type=option(1, 10**6, integer=True),
                   default=30, help="steps per timed run")  # fmt: skip
    p.add_argument("--repeats", type=option(1, 1000, integer=True),
                   default=5, help="timed runs per count (median)")  # fmt: skip
    p.add_argument("--kernels", choices=("compiled", "array"), default="compiled",
                   help="compiled loops (default) or the array form of the same synthesis")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)


def _generator(model, mapping, n: int, kernels: str):
    from synergy_core.synthesis.generator import OnlineGenerator

    rng = np.random.default_rng(0)
    return OnlineGenerator(
        model, n, model.styles[0], 1.0 / RATE_HZ, mapping=mapping, phase=rng.uniform(size=n),
        kernels=kernels,
    )


def _median_step_s(
    model, mapping, n: int, steps: int, repeats: int, kernels: str = "compiled"
) -> tuple[float, float]:
    """Median seconds per step of n avatars: (CPU time of this thread, wall clock)."""
    gen = _generator(model, mapping, n, kernels)
    for _ in range(3):
        gen.step()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.thread_time(), time.perf_counter()
        for _ in range(steps):
            gen.step()
        cpu.append((time.thread_time() - c0) / steps)
        wall.append((time.perf_counter() - w0) / steps)
    return float(np.median(cpu)), float(np.median(wall))


def stage_breakdown(model, mapping, n: int, steps: int, kernels: str = "compiled") -> dict:
    """Median milliseconds per step of each stage for n avatars, and of the whole step.

    Each stage is timed alone, repeatedly (its data stay in cache), so the stages
    need not add up to the whole step exactly.
    """
    from synergy_core.dynamics.integrate import rk4_step
    from synergy_core.dynamics.primitives import van_der_pol
    from synergy_core.synthesis.kernels import vdp_rk4

    gen = _generator(model, mapping, n, kernels)
    gen.step()
    omega = gen.omega0[:, None]
    zeta = mapping.zeta_ratio * omega
    force = np.zeros(gen.osc.shape[:2])

    def oscillators():
        if kernels == "compiled":
            gen.osc = vdp_rk4(gen.osc, gen.dt, mapping.zeta_ratio, mapping.a, gen.omega0, gen.k,
                              force)
        else:
            gen.osc = rk4_step(van_der_pol, gen.osc, gen.dt, zeta, mapping.a, omega, gen.k, None)

    def kinematics():
        return gen._kinematics.positions_from_dofs(gen.angles)

    local = kinematics()
    stages = {
        "oscillators (RK4)": oscillators,
        "mapping + mixture (angles)": gen.joint_angles,
        "forward kinematics": kinematics,
        "propagation": lambda: gen.planter.step(local),
        "whole step": gen.step,
    }
    out = {}
    for name, fn in stages.items():
        times = []
        for _ in range(steps):
            t0 = time.thread_time()
            fn()
            times.append(time.thread_time() - t0)
        out[name] = 1e3 * float(np.median(times))
    return out


def _run(args) -> int:
    from threadpoolctl import threadpool_limits

    from synergy_core.demixing.model_store import load_model
    from synergy_core.dynamics.mapping import SynergyMapping

    try:
        counts = [int(c) for c in args.avatars.split(",")]
    except ValueError:
        raise SynergyError(
            f"--avatars must be comma-separated integers, got {args.avatars!r}"
        ) from None
    if not counts or min(counts) < 1:
        raise SynergyError("--avatars needs positive counts")
    model = load_model(args.model)
    mapping = SynergyMapping().fit(model.sources, model.periodic)
    load_before = os.getloadavg()[0]
    with threadpool_limits(1):
        cpu, wall = {}, {}
        for n in counts:
            cpu[n], wall[n] = _median_step_s(
                model, mapping, n, args.steps, args.repeats, args.kernels
            )
            if not args.json:
                print(
                    f"{n:6d} avatars: {1 / cpu[n]:9.1f} steps/s ({1 / wall[n]:9.1f} wall), "
                    f"{n / cpu[n]:11.0f} avatar-steps/s, real time at {RATE_HZ:g} Hz: "
                    f"{'yes' if cpu[n] <= 1 / RATE_HZ else 'no'}"
                )
        realtime = _largest_realtime(model, mapping, cpu, wall, args)
        breakdown = stage_breakdown(
            model, mapping, max(realtime, 1), args.steps * args.repeats, args.kernels
        )
    run = sorted(cpu)
    large = [n for n in run if n >= 256]
    growth = None
    if len(large) > 1:
        growth = float(np.polyfit(np.log(large), np.log([cpu[n] for n in large]), 1)[0])
    report = {
        "rate_hz": RATE_HZ,
        "clock": "CPU time of the synthesis thread (one core)",
        "kernels": args.kernels,
        "steps_per_second": {str(n): 1.0 / cpu[n] for n in counts},
        "avatar_steps_per_second": {str(n): n / cpu[n] for n in counts},
        "wall_steps_per_second": {str(n): 1.0 / wall[n] for n in counts},
        "step_ms": {str(n): 1e3 * cpu[n] for n in run},  # the listed counts and the bisection
        "wall_step_ms": {str(n): 1e3 * wall[n] for n in run},
        "growth_exponent": growth,
        "realtime_avatars_120hz": realtime,
        "breakdown_ms_at_realtime_count": breakdown,
        "load_average_1min": [load_before, os.getloadavg()[0]],
        "repeats": args.repeats,
        "steps": args.steps,
        "model_dofs": len(model.dof_labels),
        "model_sources": int(np.sum(model.periodic)),
        "joints": model.skeleton.n_joints,
    }
    if args.json:
        print(json.dumps(report))
    else:
        for n in run:
            if n not in counts:
                print(f"{n:6d} avatars: {1e3 * cpu[n]:7.3f} ms per step CPU "
                      f"({1e3 * wall[n]:7.3f} wall)  (bisection)")
        if growth is not None:
            print(f"step time grows as N^{growth:.2f} over N = {large[0]}..{large[-1]}")
        print(f"largest number of avatars in real time at {RATE_HZ:g} Hz on one core "
              f"(measured): {realtime}")
        print(f"where the time goes at {realtime} avatars (ms per step, CPU):")
        for name, ms in breakdown.items():
            print(f"  {name:28s} {ms:7.3f}")
        print(f"load average (1 min) before/after: {load_before:.2f} / {os.getloadavg()[0]:.2f}")
    return 0


def _largest_realtime(model, mapping, result: dict[int, float], wall: dict, args) -> int:
    """Bisection on N (to 2 %); every count run is added to ``result`` and ``wall``."""
    budget = 1.0 / RATE_HZ
    ok = [n for n, dt in result.items() if dt <= budget]
    lo = max(ok) if ok else 0
    above = [n for n, dt in result.items() if dt > budget and n > lo]
    hi = min(above) if above else None

    def realtime(n: int) -> bool:
        result[n], wall[n] = _median_step_s(
            model, mapping, n, args.steps, args.repeats, args.kernels
        )
        return result[n] <= budget

    if hi is None:  # every count is real time: grow until one is not
        hi = max(lo, 1) * 2
        while realtime(hi):
            lo, hi = hi, hi * 2
    while hi - lo > max(1, lo // 50):  # to 2 %
        mid = (lo + hi) // 2
        if realtime(mid):
            lo = mid
        else:
            hi = mid
    return lo
