"""One measurement of :mod:`benchmarks.side_by_side`, in whichever tree is on ``PYTHONPATH``.

    python benchmarks/probes.py crowd N BODY STEPS REPEATS
    python benchmarks/probes.py learn N REPEATS
    python benchmarks/probes.py bvh REPEATS
    python benchmarks/probes.py synth N STEPS REPEATS
    python benchmarks/probes.py startup

Prints one JSON object. Only APIs that the tree before the performance work (issue 15)
has as well are used, so that the same probe measures both trees; times are CPU time of
the measuring thread (one core, one BLAS thread).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np


def _cpu_median(run, repeats: int, per: int = 1) -> float:
    """Median CPU seconds of ``run()`` over ``repeats`` calls, divided by ``per``."""
    times = []
    for _ in range(repeats):
        t0 = time.thread_time()
        run()
        times.append((time.thread_time() - t0) / per)
    return float(np.median(times))


def _crowd(n: int, body: str):
    """The crowd of ``synergy bench crowd``: a jittered grid walking to the mirrored goals."""
    import synergy_core.dynamics.coupling as cpl
    from synergy_core.crowd import Crowd, GeneratorCrowd

    rng = np.random.default_rng(0)
    side = int(np.ceil(np.sqrt(n)))
    r, c = np.divmod(np.arange(n), side)
    pos = 2.0 * np.stack([c, r], axis=-1) + rng.normal(0, 0.1, (n, 2))
    goals = pos[::-1] + rng.normal(0, 0.5, (n, 2))
    headings = rng.uniform(-np.pi, np.pi, n)
    phase0 = rng.uniform(0, 2 * np.pi, n)
    if hasattr(cpl.CouplingGraph, "from_topology"):
        coupling = cpl.CouplingGraph.from_topology("all-to-all", n, 2.0 / n)
    else:  # the tree before: a dense adjacency matrix
        coupling = cpl.CouplingGraph(cpl.adjacency("all-to-all", n), 2.0 / n)
    if body == "none":
        return Crowd(positions=pos, headings=headings, goals=goals, style_weights=np.ones((n, 1)),
                     period_s=np.array([1.1]), speed_m_s=np.array([1.2]), dt=1 / 60,
                     phase0=phase0, coupling=coupling)  # fmt: skip
    from synergy_core.demixing.model_store import load_model
    from synergy_core.dynamics.mapping import SynergyMapping
    from synergy_core.synthesis.generator import OnlineGenerator

    model = load_model(None)
    if hasattr(GeneratorCrowd, "ZETA_RATIO"):  # the tree before: a crowd-specific damping
        mapping = SynergyMapping(zeta_ratio=GeneratorCrowd.ZETA_RATIO)
    else:
        mapping = SynergyMapping()
    gen = OnlineGenerator(model, n, "straight", 1 / 60,
                          mapping=mapping.fit(model.sources, model.periodic),
                          phase=phase0 / (2 * np.pi), positions=pos, headings=headings)  # fmt: skip
    w = np.zeros((n, len(model.styles)))
    w[:, model.style_index("straight")] = 1.0
    return GeneratorCrowd(gen, "straight", "turn-left", "turn-right", positions=pos,
                          headings=headings, goals=goals, style_weights=w,
                          period_s=np.asarray(model.period_s, float),
                          speed_m_s=np.ones(len(model.styles)), dt=1 / 60, phase0=phase0,
                          vdp={"a": mapping.a}, coupling=coupling)  # fmt: skip


def crowd(n: str, body: str, steps: str, repeats: str) -> dict:
    """CPU ms per 60 Hz crowd step at ``n`` avatars, and the set-up's CPU seconds."""
    import resource

    t0 = time.thread_time()
    c = _crowd(int(n), body)
    setup = time.thread_time() - t0
    for _ in range(3):
        c.step()

    def run():
        for _ in range(int(steps)):
            c.step()

    step = _cpu_median(run, int(repeats), int(steps))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"step_ms": 1e3 * step, "setup_s": setup, "peak_rss_mb": rss}


def synth(n: str, steps: str, repeats: str) -> dict:
    """CPU ms per 120 Hz step of ``n`` online-synthesised walkers (quick model)."""
    from synergy_core.demixing.model_store import load_model
    from synergy_core.synthesis.generator import OnlineGenerator

    gen = OnlineGenerator(load_model(None), int(n), "straight", 1 / 120)
    for _ in range(3):
        gen.step()

    def run():
        for _ in range(int(steps)):
            gen.step()

    return {"step_ms": 1e3 * _cpu_median(run, int(repeats), int(steps))}


def learn(n: str, repeats: str) -> dict:
    """CPU seconds of the anechoic fit (3 restarts) of the deepmimic gait matrix, and its Q."""
    from synergy_core.demixing.evaluation import make_estimator
    from synergy_core.demixing.learning import learning_data

    data = learning_data("deepmimic")
    X = data.gait.X[data.gait.active]
    make_estimator("anechoic", 1, 0, n_restarts=1).fit(X)  # compile once, outside the timing
    fits = []
    seconds = _cpu_median(
        lambda: fits.append(make_estimator("anechoic", int(n), 0, n_restarts=3).fit(X)),
        int(repeats),
    )
    return {"fit_s": seconds, "q": float(fits[-1].q_), "n_iter": int(fits[-1].n_iter_)}


def bvh(repeats: str) -> dict:
    """CPU ms of ``read_bvh`` and of a plain Python line parse of the long take."""
    from synergy_core.cli.bench_bvh import _python_lines
    from synergy_core.io.bvh import read_bvh
    from synergy_core.io.datasets import fetch

    path = fetch("walk-take")["test.bvh"]
    read_bvh(path)
    reads = _cpu_median(lambda: read_bvh(path), int(repeats))
    plain = _cpu_median(lambda: _python_lines(Path(path)), int(repeats))
    return {"read_bvh_ms": 1e3 * reads, "plain_parse_ms": 1e3 * plain, "ratio": plain / reads}


def startup() -> dict:
    """CPU seconds of ``import synergy_core`` and of building the ``synergy`` parser."""
    t0 = time.process_time()
    import synergy_core  # noqa: F401

    t1 = time.process_time()
    import synergy_core.cli as cli

    cli.build_parser()
    return {"import_s": t1 - t0, "parser_s": time.process_time() - t0}


PROBES = {"crowd": crowd, "synth": synth, "learn": learn, "bvh": bvh, "startup": startup}

if __name__ == "__main__":
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        result = PROBES[sys.argv[1]](*sys.argv[2:])
    import synergy_core

    print(json.dumps(result | {"tree": str(Path(synergy_core.__file__).parents[1])}))
