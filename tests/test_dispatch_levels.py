"""The key numerical paths give the same results at numpy's default dispatch level
(here AVX2) and at its baseline (every dispatched CPU feature disabled with
``NPY_DISABLE_CPU_FEATURES``, as on the oldest x86-64 CPU), within stated tolerances.

Measured on an AMD EPYC with AVX2 and no AVX-512 (default vs baseline, both in child
processes of one run; docs/reliability.md): the navigation repeller and headings 0 (exact),
the quick model's learning from the real DeepMimic cycles 3.1e-9 (sources) and 1.2e-8 rad
(reconstructed styles), the synthesis from one model file 0 (both kernels), the synthetic
anechoic demixing 3.9e-10 (sources), 1.6e-7 samples (delays), 3.1e-8 (reconstruction),
1.2e-12 (q). The tolerances below are 100 to 1000 times these, for CPUs with AVX-512
(whose exp, sin and arctan2 have their own vector code). Crowds differ more: their
walkers' mapping is an epsilon-SVR solved to libsvm's tolerance 1e-3, so a 3e-9 change
in the sources moves its table by 1.3e-4 and the roots by up to 0.27 m over 15 s
(father-son) and 0.75 m over 3 s (columns-50); there the science is compared.
"""

from __future__ import annotations

import numpy as np
import pytest
from dispatch_support import dispatch_features, run_child

from synergy_core.crowd.scenario import FOLLOW_TOLERANCE_M

TOLERANCES = {  # key: absolute tolerance (measured difference in the module text)
    "nav_repeller": 1e-12, "nav_heading": 1e-12,
    "learn_sources": 1e-6, "learn_styles": 1e-6,
    "synth_compiled_angles": 1e-9, "synth_compiled_translation": 1e-9,
    "synth_array_angles": 1e-9, "synth_array_translation": 1e-9,
    "demix_sources": 1e-6, "demix_delays": 1e-4, "demix_reconstruction": 1e-6, "demix_q": 1e-9,
    "crowd_father-son_roots": 0.5, "crowd_columns-50_roots": 1.5,
}  # fmt: skip


@pytest.fixture(scope="module")
def levels(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dispatch")
    model = folder / "model" / "anechoic"
    model.parent.mkdir()
    default = run_child(folder / "default.npz", baseline=False, model=model)
    baseline = run_child(folder / "baseline.npz", baseline=True, model=model)
    return default, baseline


@pytest.mark.slow
def test_baseline_dispatch_is_really_forced(levels):
    default, baseline = levels
    assert list(default["features"]) == (dispatch_features() or ["(none)"])
    assert list(baseline["features"]) == ["(none)"]


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(TOLERANCES))
def test_results_agree_across_dispatch_levels(levels, key):
    default, baseline = levels
    a, b = default[key], baseline[key]
    assert a.shape == b.shape and np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    np.testing.assert_allclose(a, b, rtol=0, atol=TOLERANCES[key])


@pytest.mark.slow
def test_crowd_science_holds_at_both_levels(levels):
    for result in levels:
        assert abs(float(result["crowd_father-son_gap"][0])) < FOLLOW_TOLERANCE_M
        assert float(result["crowd_columns-50_min_distance"]) >= 0.5
        phases = result["crowd_columns-50_phases"]
        assert np.all(np.isfinite(phases)) and np.abs(phases).max() <= np.pi + 1e-9
