"""Saved synergy models on disk: find them in a folder, load one, or learn a quick one.

``synergy learn`` writes one model per method (``anechoic.{npz,json}``, ``pca.{npz,json}``);
:func:`load_model` takes a file or such a folder. :func:`quick_model` learns a 3-source
anechoic model of the DeepMimic gait cycles, for benchmarks and the main job's fallback.
"""

from __future__ import annotations

import json
from pathlib import Path

from synergy_core.errors import SynergyError

#: DeepMimic gait clips of the quick model that benchmarks use when given no model.
QUICK_CLIPS = ("walker/0walk_forward", "walker/turn_left0", "walker/turn_right0", "humanoid3d_run")


def model_files(folder: Path) -> dict[str, list[Path]]:
    """SynergyModel headers (``*.json``) in a folder, by method."""
    out: dict[str, list[Path]] = {}
    for meta in sorted(folder.glob("*.json")):
        try:
            header = json.loads(meta.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(header, dict) and header.get("format") == "synergy-lab model":
            out.setdefault(str(header.get("method")), []).append(meta)
    return out


def load_model(path, method: str = "anechoic"):
    """A SynergyModel from a file (stem, .npz or .json) or a folder of ``synergy learn``.

    In a folder the one model of ``method`` is taken. ``path=None`` learns a quick
    3-source anechoic model of the DeepMimic gait cycles (for benchmarks).
    """
    from synergy_core.demixing.model import SynergyModel

    if path is None:
        return quick_model()
    path = Path(path)
    if path.is_dir():
        found = model_files(path).get(method, [])
        if len(found) != 1:
            raise SynergyError(
                f"{path}: expected one {method} model file (*.json), found "
                f"{len(found)}: {', '.join(p.name for p in found) or 'none'}; name the file"
            )
        path = found[0]
    return SynergyModel.load(path)


def quick_model():
    """3 periodic anechoic sources from the DeepMimic walking, turning and running cycles."""
    from synergy_core.body import gait
    from synergy_core.demixing import AnechoicDemixing
    from synergy_core.demixing.datamatrix import StyleMatrix
    from synergy_core.demixing.evaluation import fit_matrix
    from synergy_core.demixing.model import SynergyModel
    from synergy_core.io.datasets import load_dataset

    clips = load_dataset("deepmimic")
    cycles = gait.cycle_set({c: clips[c] for c in QUICK_CLIPS})
    matrix = StyleMatrix.from_cycle_set(cycles)
    est = fit_matrix(AnechoicDemixing(n_sources=3, n_restarts=1, random_state=0), matrix)
    from synergy_core.demixing.learning import style_provenance

    provenance = {"dataset": "deepmimic", "clips": list(QUICK_CLIPS), "purpose": "benchmark"}
    provenance.update(style_provenance(cycles.table, "style"))
    return SynergyModel.from_estimator(est, matrix, cycles.skeleton, "anechoic", provenance)
