"""Running a scenario and saving the run (``run.npz`` for the renderer, ``run.json``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.config import fits_in_memory
from synergy_core.crowd.build import build
from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.events import CrowdRecord
from synergy_core.crowd.metrics import metrics
from synergy_core.crowd.scenario import Scenario


def run(
    scenario: Scenario, duration_s: float | None = None, progress=None
) -> tuple[Crowd, CrowdRecord, dict]:
    """Simulate a scenario (optionally shortened) and measure it.

    The recording's memory is estimated first and a run that would not fit is refused
    (:func:`synergy_core.config.fits_in_memory`); ``progress(step, n_steps)`` is passed to
    :meth:`Crowd.run`.
    """
    crowd = build(scenario)
    every = max(1, int(round(scenario.fps / scenario.record_fps)))
    duration = scenario.duration_s if duration_s is None else duration_s
    frames = int(round(duration * scenario.fps)) // every + 1
    per_avatar = 8 * (7 + len(crowd.styles))  # roots, heading, phase, states, weights
    if crowd.skeleton is not None:
        per_avatar += 8 * (3 * len(crowd.skeleton.names) + len(crowd.dof_labels))
    # frames are stacked at the end of the run: the list and the arrays coexist
    what = f"{scenario.source}: recording {crowd.n} avatars for {frames} frames"
    fits_in_memory(2 * frames * crowd.n * per_avatar, what)
    record = crowd.run(duration, every, progress)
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
