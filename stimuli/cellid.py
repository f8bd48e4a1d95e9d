"""Identity of a batch cell: a hash of everything that makes its file, and name collisions.

A cell's file depends on its factor levels and seed, on every render setting of the
design, and on the motion it shows (a clip, a model file, a scenario or run file). The
manifest stores :func:`spec_sha256` of all of these for each file; a resumed batch keeps
a file only if this hash and the file's own SHA-256 both still match, so changing the
size, duration, seed, a model or a clip re-makes exactly the cells it affects.

Two cells must never share a file: :func:`check_collisions` refuses a design whose cell
names coincide (e.g. styles ``slow_walk`` and ``slow-walk``, both written ``slow-walk``;
speeds 1.0000001 and 1.0000002, both written ``speed1``), or differ only in letter case
(one file on case-insensitive file systems), naming the cells.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from stimuli.design import Cell, Design
from synergy_core.errors import ConfigError

#: Version of the specification layout; bump it when what a file depends on changes.
SPEC_VERSION = 1
#: Design fields that choose which cells exist, not what a cell's file holds.
_NOT_CONTENT = {"path", "name", "repetitions", "factors", "styles", "models", "scenarios"}


def _file_identity(spec: str) -> dict:
    """A motion input by content: a file's SHA-256 (and its model sidecar's), else the name.

    ``dataset:clip`` names are kept as they are: dataset files are checked against
    pinned SHA-256 sums when fetched.
    """
    path = Path(spec)
    if not path.is_file():
        return {"name": spec}
    files = [path]
    if path.suffix == ".npz" and path.with_suffix(".json").is_file():
        files.append(path.with_suffix(".json"))  # a SynergyModel's header
    return {"name": spec, "sha256": [hashlib.sha256(f.read_bytes()).hexdigest() for f in files]}


def cell_spec(design: Design, cell: Cell) -> dict:
    """Everything a cell's file depends on, as a JSON-able dict."""
    motion: dict = {"source": cell.source}
    if cell.source == "original":
        motion["clip"] = _file_identity(design.styles[cell.style])
    elif cell.source == "run":
        motion["run"] = _file_identity(design.scenarios[cell.scenario])
    else:
        motion["model"] = _file_identity(design.models[cell.source])
    settings = {
        f.name: getattr(design, f.name)
        for f in dataclasses.fields(design)
        if f.name not in _NOT_CONTENT
    }
    return {
        "version": SPEC_VERSION,
        "cell": dataclasses.asdict(cell),
        "design": settings,
        "motion": motion,
    }


def spec_sha256(design: Design, cell: Cell) -> str:
    """Hex SHA-256 of the canonical JSON of :func:`cell_spec`."""
    text = json.dumps(cell_spec(design, cell), sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _levels(cell: Cell) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in cell.factors().items())


def check_collisions(design: Design) -> None:
    """Refuse a design in which two cells would write the same file.

    Raises
    ------
    ConfigError
        Naming the file and the factor levels of each pair of colliding cells.
    """
    seen: dict[str, Cell] = {}
    clashes = []
    for cell in design.cells():
        name = cell.filename(design.suffix)
        other = seen.setdefault(name.casefold(), cell)
        if other is not cell:
            clashes.append(f"{name}: ({_levels(other)}) and ({_levels(cell)})")
    if clashes:
        more = f"; and {len(clashes) - 3} more" if len(clashes) > 3 else ""
        shown = "; ".join(clashes[:3]) + more
        raise ConfigError(
            f"{design.path}: [factors] {len(clashes)} pair(s) of cells would write the same "
            f"file; make their levels differ in more than '_'/'-', case or the 7th digit: {shown}"
        )
