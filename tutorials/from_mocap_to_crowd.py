"""Tutorial: from motion capture to a coupled crowd, in one page of Python.

Run it from the checkout (after ``bash bootstrap.sh setup``)::

    .venv/bin/python tutorials/from_mocap_to_crowd.py [OUT_DIR]

It fetches the DeepMimic clips, cuts the walk cycles, learns three anechoic synergies
(DESIGN.md 2), drives them online with Van der Pol oscillators for four walkers whose
first oscillators are coupled all-to-all (DESIGN.md 6), and renders the last frame
(when the ``render`` extra is installed). Each step prints what it found.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)

    # 1. Data: clips are Motion objects; gait cycles are resampled to T = 100 samples.
    from synergy_core.body import gait
    from synergy_core.demixing.learning import DEEPMIMIC_GAIT
    from synergy_core.io.datasets import load_dataset

    clips = load_dataset("deepmimic")
    cycles = gait.cycle_set({name: clips[name] for name in DEEPMIMIC_GAIT})
    print(cycles.table[["clip", "style", "period_s", "speed_m_s"]].round(2).to_string())

    # 2. Synergies: one row per (style, DOF), sources shared by all styles (eq. 4.1).
    from synergy_core import AnechoicDemixing, PCADemixing
    from synergy_core.demixing.datamatrix import StyleMatrix
    from synergy_core.demixing.evaluation import fit_matrix
    from synergy_core.demixing.model import SynergyModel

    matrix = StyleMatrix.from_cycle_set(cycles)
    anechoic = fit_matrix(AnechoicDemixing(n_sources=3, n_restarts=1, random_state=0), matrix)
    pca = fit_matrix(PCADemixing(n_sources=3), matrix)
    print(f"Q with 3 sources: anechoic {anechoic.q_:.3f}, PCA {pca.q_:.3f}")
    model = SynergyModel.from_estimator(anechoic, matrix, cycles.skeleton, "anechoic",
                                        {"dataset": "deepmimic", "purpose": "tutorial"})
    model.save(out / "tutorial-model")

    # 3. Online synthesis: four walkers, their first oscillators coupled all-to-all.
    from synergy_core.dynamics.contraction import analyse
    from synergy_core.dynamics.convergence import angular_dispersion
    from synergy_core.dynamics.coupling import CouplingGraph
    from synergy_core.dynamics.mapping import SynergyMapping
    from synergy_core.synthesis.generator import OnlineGenerator

    n, k, dt = 4, 1.0, 1 / 120
    print(analyse("all-to-all", n, k).as_dict()["holds"], "= contraction bound k*lambda2 > 1")
    rng = np.random.default_rng(1)
    mapping = SynergyMapping()
    mapping.fit(model.sources, model.periodic)
    start = np.stack([np.zeros(n), np.arange(n) * 1.5], axis=1)  # x, z (m): side by side
    walkers = OnlineGenerator(model, n, "straight", dt, mapping=mapping,
                              phase=rng.uniform(0, 1, n), positions=start)
    graph = CouplingGraph.from_topology("all-to-all", n, k)
    frames = []
    for step in range(int(10.0 / dt)):
        state = walkers.phase_state  # (N, 2): first oscillator (y, y')
        force = graph.force(state, None, step * dt)[:, 1]  # diffusive coupling on y'
        _, positions = walkers.step(coupling=force)
        if step % 4 == 0:
            frames.append(positions)
        if step % 240 == 0:  # phase of (y, y'/omega0) on the limit cycle
            R = angular_dispersion(np.arctan2(-state[:, 1] / walkers.omega0, state[:, 0]))
            print(f"t = {step * dt:4.1f} s   phase dispersion R = {R:.3f}")

    # 4. Render the last frame (optional extra).
    try:
        from stimuli.camera import CameraRig
        from stimuli.figures import Figures
        from stimuli.render import Look, render_frames
    except ImportError as err:  # the render extra is not installed
        print(f"rendering skipped ({err})")
        return
    from PIL import Image

    figures = Figures(np.stack(frames[-1:]), model.skeleton.parents, model.skeleton.names, 30.0)
    image = next(render_frames(figures, CameraRig("fixed"), 480, 320, Look("avatar")))
    Image.fromarray(image).save(out / "tutorial-crowd.png")
    print(f"wrote {out / 'tutorial-crowd.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
