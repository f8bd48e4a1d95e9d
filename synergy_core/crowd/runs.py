"""Running a scenario and saving the run (``run.npz`` for the renderer, ``run.json``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.crowd.build import build
from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.events import CrowdRecord
from synergy_core.crowd.metrics import metrics
from synergy_core.crowd.scenario import Scenario


def run(scenario: Scenario, duration_s: float | None = None) -> tuple[Crowd, CrowdRecord, dict]:
    """Simulate a scenario (optionally shortened) and measure it."""
    crowd = build(scenario)
    every = max(1, int(round(scenario.fps / scenario.record_fps)))
    record = crowd.run(scenario.duration_s if duration_s is None else duration_s, every)
    return crowd, record, metrics(scenario, crowd)


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def save(
    out: str | Path, scenario: Scenario, crowd: Crowd, record: CrowdRecord, result: dict
) -> tuple[Path, Path]:
    """Write ``out`` (.npz) and the metrics beside it (.json), both atomically.

    The npz holds ``times`` (F,), ``roots`` (F, N, 3), ``headings`` (F, N),
    ``phases`` (F, N), ``states`` (F, N, 2), ``style_weights`` (F, N, S) over
    ``styles`` (S,), ``fps`` (recorded frame rate) and, with
    a body, ``angles`` (F, N, D), ``positions`` (F, N, J, 3) float32, ``parents``
    (J,), ``joint_names`` (J,), ``dof_labels`` (D,).
    """
    out = Path(out)
    arrays = {
        "times": record.times,
        "roots": record.roots,
        "headings": record.headings,
        "phases": record.phases,
        "states": record.states,
        "style_weights": record.weights,
        "styles": np.asarray(crowd.styles),
        "fps": np.asarray(scenario.record_fps),
    }
    if crowd.skeleton is not None:
        arrays.update(
            angles=record.angles,
            positions=record.positions.astype(np.float32),
            parents=crowd.skeleton.parents,
            joint_names=np.asarray(crowd.skeleton.names),
            dof_labels=np.asarray(crowd.dof_labels),
        )
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    js = out.with_suffix(".json")
    with atomic_path(js) as tmp:
        tmp.write_text(json.dumps(_json_safe(result), indent=2) + "\n")
    return out, js
