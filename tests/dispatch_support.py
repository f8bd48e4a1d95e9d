"""Key numerical results computed in a child process at a chosen numpy dispatch level.

numpy picks the vector code of its ufuncs (exp, sin, arctan2, ...) at start-up from the
CPU's features: an AVX-512 machine, an AVX2-only one and the baseline (SSE3) give
results that differ in the last bits, and a simulation can grow those bits. The child
(``python tests/dispatch_support.py OUT.npz``, under ``NPY_DISABLE_CPU_FEATURES`` or
not) writes the results of the key paths on fixed inputs; the test compares the levels
within stated tolerances (``tests/test_dispatch_levels.py``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def dispatch_features() -> list[str]:
    """The CPU features above numpy's baseline that this numpy dispatches to here."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]


def run_child(out: Path, baseline: bool, model: Path) -> dict[str, np.ndarray]:
    """Compute :func:`results` in a child process; with ``baseline``, every dispatched
    feature disabled (numpy's baseline code paths, as on the oldest x86-64 CPU).

    The synthesis runs from the SynergyModel file ``model``; a child that finds none
    learns the quick model and writes it there first (so that the synthesis of both
    levels starts from the same model, and the learning is compared on its own)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    env.pop("NPY_ENABLE_CPU_FEATURES", None)
    if baseline:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(dispatch_features())
    done = subprocess.run([sys.executable, __file__, str(out), str(model)], env=env,
                          capture_output=True, text=True, timeout=1200)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    with np.load(out) as data:
        return {k: data[k] for k in data.files}


def _navigation() -> dict[str, np.ndarray]:
    from synergy_core.crowd.navigation import (
        NavigationParams,
        angular_half_width,
        bearing,
        heading_vector,
        repeller,
    )

    rng = np.random.default_rng(0)
    p = NavigationParams()
    d = rng.uniform(-4, 4, (20_000, 2))
    dist = np.linalg.norm(d, axis=-1)
    phi = rng.uniform(-np.pi, np.pi, len(d))
    h = repeller(phi, bearing(d) + p.pass_bias, dist, p, p.avoid_range_m,
                 angular_half_width(2 * p.body_radius_m, dist))  # fmt: skip
    return {"nav_repeller": h, "nav_heading": heading_vector(phi)}


def _crowds() -> dict[str, np.ndarray]:
    from synergy_core import crowd as sc

    out = {}
    for name, seconds in (("father-son", 15.0), ("columns-50", 3.0)):
        _, record, result = sc.run(sc.load(name), duration_s=seconds)
        out[f"crowd_{name}_roots"] = np.asarray(record.roots)
        out[f"crowd_{name}_phases"] = np.asarray(record.phases)
        out[f"crowd_{name}_min_distance"] = np.asarray(result["min_distance_m"])
        if "following_gap_m" in result:
            out[f"crowd_{name}_gap"] = np.asarray(result["following_gap_m"])
    return out


def _learning(model: Path) -> dict[str, np.ndarray]:
    """The quick model's anechoic demixing of the real DeepMimic gait cycles."""
    from synergy_core.demixing.model_store import quick_model

    learned = quick_model()
    if not model.with_suffix(".json").exists():
        learned.save(model)
    styles = sorted(learned.styles)
    return {"learn_sources": np.asarray(learned.sources),
            "learn_styles": np.stack([learned.reconstruct(s) for s in styles])}  # fmt: skip


def _synthesis(model_path: Path) -> dict[str, np.ndarray]:
    from synergy_core.demixing.model import SynergyModel
    from synergy_core.dynamics.mapping import SynergyMapping
    from synergy_core.synthesis.generator import OnlineGenerator

    model = SynergyModel.load(model_path.with_suffix(".json"))
    mapping = SynergyMapping().fit(model.sources, model.periodic)
    out = {}
    for kind in ("compiled", "array"):
        n = 24
        rng = np.random.default_rng(0)
        styles = [model.styles[s] for s in rng.integers(len(model.styles), size=n)]
        gen = OnlineGenerator(model, n, styles, 1 / 120, mapping=mapping, kernels=kind,
                              phase=rng.uniform(size=n), positions=rng.uniform(-5, 5, (n, 2)),
                              headings=rng.uniform(-np.pi, np.pi, n))  # fmt: skip
        angles = []
        for step in range(240):
            if step == 60:
                gen.set_morph(model.styles[0], model.styles[-1], np.linspace(0, 1, n))
            a, _ = gen.step(coupling=rng.normal(0, 0.5, n),
                            noise=rng.normal(0, 0.2, (n, gen.osc.shape[1])))  # fmt: skip
            angles.append(a)
        out[f"synth_{kind}_angles"] = np.asarray(angles)
        out[f"synth_{kind}_translation"] = np.asarray(gen.planter.translation)
    return out


def _demixing() -> dict[str, np.ndarray]:
    from synergy_core.demixing import AnechoicDemixing
    from synergy_core.demixing.shifts import mix

    T, rng = 100, np.random.default_rng(0)
    t = np.arange(T)

    def bump(centre: float, width: float) -> np.ndarray:
        return np.exp(-0.5 * (((t - centre + T / 2) % T - T / 2) / width) ** 2)

    sources = np.stack([bump(20, 8) - 0.7 * bump(55, 12), bump(30, 4) + 0.5 * bump(70, 6)])
    weights = rng.uniform(0.5, 2.0, (40, 2)) * rng.choice([-1.0, 1.0], (40, 2))
    delays = rng.uniform(-15, 15, (40, 2))
    clean = mix(sources, weights, delays, [True, True])
    X = clean + 0.01 * clean.std() * rng.normal(size=clean.shape)
    est = AnechoicDemixing(2, n_restarts=2, random_state=0).fit(X)
    return {"demix_sources": est.sources_, "demix_delays": est.delays_,
            "demix_reconstruction": est.inverse_transform(est.transform(X)),
            "demix_q": np.asarray(est.q_)}  # fmt: skip


def results(model: Path) -> dict[str, np.ndarray]:
    """Every key path's result on fixed inputs, and the features numpy saw."""
    out = {**_navigation(), **_learning(model), **_synthesis(model), **_demixing(),
           **_crowds()}
    out["features"] = np.asarray(dispatch_features() or ["(none)"])
    return out


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    target = Path(sys.argv[1])
    np.savez(target, **results(Path(sys.argv[2])))
