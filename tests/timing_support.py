"""Deadlines for timing-dependent tests (marked ``timing``) that hold on a loaded machine.

A bound such as "stops within 5 s" is what the product needs on a machine of its own.
When other work shares the cores, the same work takes longer by the factor the test's
process is slowed down: :func:`slowness` measures that factor now, as the wall-clock
time of a CPU-bound piece of work over the CPU time it used (1 on an idle machine, about
3 with two cores shared by six busy processes). :func:`deadline` scales a bound by it,
so a test gives the machine time under load, and still fails when the product itself is
slow (a stop that waits for the trial to end, a hang) because the bound stays that of
an idle machine times the measured slowdown, never a fixed generous number.

Conditions are waited for with :func:`wait_for` (polling, with a generous deadline and
a clear message), never with fixed sleeps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

MAX_SLOWNESS = 20.0  # beyond this the machine is too busy for any timing claim


def _work(n: int = 60_000) -> float:
    """A CPU-bound piece of pure-Python work (about 10 ms on one idle core)."""
    x = 0.0
    for i in range(1, n):
        x += math.sqrt(i) * 1e-9
    return x


def slowness(samples: int = 5) -> float:
    """How much slower than on an idle machine this process runs now (>= 1).

    The median over ``samples`` of wall-clock / CPU time of :func:`_work`; capped at
    :data:`MAX_SLOWNESS`.
    """
    ratios = []
    for _ in range(samples):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        _work()
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        ratios.append(wall / max(cpu, 1e-4))
    ratios.sort()
    return float(min(max(1.0, ratios[len(ratios) // 2]), MAX_SLOWNESS))


def deadline(idle_s: float, factor: float | None = None) -> float:
    """``idle_s`` (the bound on an idle machine) scaled by the measured slowness."""
    return idle_s * (slowness() if factor is None else factor)


def wait_for(condition: Callable[[], bool], within_s: float, what: str,
             poll_s: float = 0.02, alive: Callable[[], bool] | None = None) -> float:  # fmt: skip
    """Poll ``condition`` until it holds; the seconds it took.

    Raises
    ------
    AssertionError
        Naming ``what`` when ``within_s`` passes, or when ``alive`` (the process that
        should make the condition true) says it has ended first.
    """
    start = time.monotonic()
    while True:
        if condition():
            return time.monotonic() - start
        if alive is not None and not alive():
            if condition():
                return time.monotonic() - start
            raise AssertionError(f"{what}: the process ended first")
        if time.monotonic() - start > within_s:
            raise AssertionError(f"{what}: not within {within_s:.0f} s")
        time.sleep(poll_s)
