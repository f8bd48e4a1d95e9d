"""Conditions files: the trial conditions as rows of a CSV or XLSX file (PsychoPy style).

``[conditions] file = "conditions.csv"`` (a path relative to the design file, inside its
folder) replaces ``[factors]``: each row of the file is one condition, each column a
design factor (a manifest column). The file is read with PsychoPy's
``psychopy.data.importConditions``, the reader of PsychoPy's Builder loops, so a file a
PsychoPy user wrote works unchanged. Each factor's levels are its distinct values in the
order of the file; each block repeats every row ``repeats`` times.
"""

from __future__ import annotations

import math
from pathlib import Path

SUFFIXES = (".csv", ".xlsx")


def _plain(value):
    """A cell as a TOML-like level: str, int or float (numpy scalars unwrapped)."""
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def read(path: Path, raw: dict) -> tuple[dict, list[dict]] | None:
    """Read ``[conditions]``: ``(factors, rows)`` or None when the design has no file.

    Raises
    ------
    experiments.design.DesignError
        Naming the design and the key: a path outside the design's folder, a missing or
        unreadable file, an empty one, a blank or non-scalar cell.
    """
    from experiments.design import _typed, fail

    spec = raw.get("conditions")
    if spec is None:
        return None
    if "factors" in raw:
        fail(path, "conditions", "give either [factors] (crossed) or a conditions file, not both")
    name = _typed(path, "conditions.file", spec.get("file", ""), str)
    folder = path.parent.resolve()
    file = (folder / name).resolve()
    if not file.is_relative_to(folder):
        fail(path, "conditions.file", f"{name!r} is outside the design's folder {folder}")
    if file.suffix.lower() not in SUFFIXES:
        fail(path, "conditions.file", f"{name!r}: use a .csv or .xlsx file")
    if not file.is_file():
        fail(path, "conditions.file", f"{file}: no such file")
    from psychopy import data, logging

    level = logging.console.level
    logging.console.setLevel(logging.ERROR)
    try:
        rows, names = data.importConditions(str(file), returnFieldNames=True)
    except Exception as err:  # PsychoPy raises ImportError / ValueError / KeyError
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        fail(path, "conditions.file", f"{file}: cannot be read ({msg})")
    finally:
        logging.console.setLevel(level)
    if not rows or not names:
        fail(path, "conditions.file", f"{file}: no conditions (a header row, then one row each)")
    factors: dict = {n: [] for n in names}
    out = []
    for i, row in enumerate(rows, start=2):
        cond = {}
        for n in names:
            v = _plain(row.get(n))
            bad = v is None or isinstance(v, bool) or not isinstance(v, str | int | float)
            if bad or (isinstance(v, float) and not math.isfinite(v)) or v == "":
                fail(path, "conditions.file", f"{file}: row {i}, column {n!r}: {v!r} is not "
                     "a level (a non-empty string or a finite number)")  # fmt: skip
            cond[n] = v
            if v not in factors[n]:
                factors[n].append(v)
        out.append(cond)
    return factors, out


def used(design) -> list[dict]:
    """Every condition a session of ``design`` may show, with its target and staircase level.

    The blocks' conditions (all groups), all conditions when there are practice trials,
    each with every level of a staircase's factor; choices add the target condition.
    """
    conds = [c for b in design.blocks for c in design.block_conditions(b, None)]
    if design.practice_trials:
        conds += design.conditions()
    factor = design.staircase.get("factor")
    if factor:
        conds = [c | {factor: v} for c in conds for v in design.factors[factor]]
    target = design.response_opts.get("target") or {}
    if target:
        conds += [c | dict(target) for c in conds]
    out: list[dict] = []
    for c in conds:
        if c not in out:
            out.append(c)
    return out
