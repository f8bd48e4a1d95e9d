"""One small interface between the analyses and the report: :class:`AnalysisResult`.

Every analysis of a study (ratings, signal detection, psychometric functions,
staircase reversals, Bradley-Terry, emotion recognition, ...) returns one
``AnalysisResult``; :mod:`analysis.study` collects them and :mod:`analysis.report`
turns each into one section of a results section: the paragraph, its figures, its
warnings beside it, its tables. ``results.json`` holds the same numbers for scripts.

Fields (what an analysis puts where):

``name``
    Short key, also the ``results.json`` key (``"detection"``, ``"ratings"``).
``title``
    Heading of the report section.
``paragraph``
    Results text in APA style (built with :mod:`analysis.apa`): statistic, df, p,
    effect size with its 95 % interval. Plain text; the report escapes it.
``tables``
    ``{stem: DataFrame}``; each is written to ``STEM.csv`` and shown in the section.
``models``
    Rows for ``models.csv`` with the columns of
    :data:`analysis.ratings.MODEL_COLUMNS` (``model, term, estimate, se, ci_low,
    ci_high, p``); ``model`` names the analysis's model (``lmm``, ``ordinal``,
    ``sdt-pooled``, ``psignifit``, ``reversals``, ``logit-cluster`` ...).
``figures``
    PNG/SVG paths under ``OUT/figures`` (:func:`analysis.figures.save`).
``warnings``
    One-line warnings concerning this result (boundary fits, non-convergence,
    exclusions, splits that could not be made); shown beside it.
``numbers``
    JSON-able dict of the headline numbers (the same that the paragraph prints).
``texts``
    ``{heading: text}`` of model summaries shown preformatted.
``headline``
    One line for the terminal.
``ran``
    False for an analysis that the data could not support: then ``reason`` says
    why in one line and the other fields are empty.

A neighbouring analysis adapts to this by returning an ``AnalysisResult`` (or by
letting :mod:`analysis.study` wrap its tables, as it does for :mod:`analysis.ratings`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from synergy_core.atomic import atomic_path


@dataclass
class AnalysisResult:
    """What one analysis contributes to the report and to ``results.json``."""

    name: str
    title: str
    paragraph: str = ""
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    models: pd.DataFrame | None = None
    figures: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    numbers: dict[str, Any] = field(default_factory=dict)
    texts: dict[str, str] = field(default_factory=dict)
    headline: str = ""
    ran: bool = True
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        """The JSON-able summary (``results.json`` entry)."""
        if not self.ran:
            return {"ran": False, "title": self.title, "reason": self.reason}
        return {"ran": True, "title": self.title, "paragraph": self.paragraph,
                "headline": self.headline, "warnings": list(self.warnings),
                "numbers": _clean(self.numbers),
                "figures": [f"figures/{Path(p).name}" for p in self.figures],
                "tables": sorted(f"{stem}.csv" for stem in self.tables)}


def not_run(name: str, title: str, reason: str) -> AnalysisResult:
    """An analysis the data cannot support: one line says why."""
    return AnalysisResult(name=name, title=title, ran=False, reason=reason,
                          headline=f"{name}: not analysed: {reason}")


def _clean(value: Any) -> Any:
    """Numbers as JSON allows them (NaN and infinities as null, numpy as Python)."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, pd.DataFrame):
        return _clean(value.to_dict(orient="records"))
    if value is pd.NA or value is pd.NaT:
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(results: list[AnalysisResult], extra: dict[str, Any], path: Path) -> Path:
    """Write ``results.json``: ``extra`` (study facts) plus ``analyses`` by name."""
    doc = {**_clean(extra), "analyses": {r.name: r.to_json() for r in results}}
    text = json.dumps(doc, indent=2, allow_nan=False, default=str)
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
    return path
