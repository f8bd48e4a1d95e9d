"""The compiled online synthesis equals the array version (DESIGN.md 3, 4), to 1e-9."""

import numpy as np
import pytest

from synergy_core.demixing.model_store import load_model
from synergy_core.dynamics.mapping import SynergyMapping
from synergy_core.synthesis.generator import OnlineGenerator


@pytest.fixture(scope="module")
def model_and_mapping():
    model = load_model(None)  # the quick model of the DeepMimic gait cycles
    return model, SynergyMapping().fit(model.sources, model.periodic)


def test_compiled_synthesis_equals_array_version(model_and_mapping):
    model, mapping = model_and_mapping
    n = 48
    rng = np.random.default_rng(0)
    start = dict(
        phase=rng.uniform(size=n),
        positions=rng.uniform(-5, 5, (n, 2)),
        headings=rng.uniform(-np.pi, np.pi, n),
    )
    styles = [model.styles[s] for s in rng.integers(len(model.styles), size=n)]
    gens = [
        OnlineGenerator(model, n, styles, 1 / 120, mapping=mapping, kernels=kind, **start)
        for kind in ("compiled", "array")
    ]
    for step in range(360):
        if step == 90:
            for g in gens:
                g.set_morph(model.styles[0], model.styles[-1], np.linspace(0, 1, n))
        if step == 180:
            for g in gens:
                g.set_speed(np.linspace(0.5, 2.0, n))
        coupling = rng.normal(0, 0.5, n)
        noise = rng.normal(0, 0.2, (n, gens[0].osc.shape[1]))
        (a1, p1), (a2, p2) = (g.step(coupling=coupling, noise=noise) for g in gens)
        np.testing.assert_allclose(a1, a2, rtol=0, atol=1e-9)
        np.testing.assert_allclose(p1, p2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gens[0].planter.heading, gens[1].planter.heading, atol=1e-9)
    assert np.array_equal(gens[0].planter.stance, gens[1].planter.stance)
    walked = np.linalg.norm(gens[0].planter.translation[:, [0, 2]] - start["positions"], axis=1)
    assert np.median(walked) > 1.0  # the comparison covers whole strides of walking
