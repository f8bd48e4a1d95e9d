"""The stimulus set of a design: a ``synergy stimuli batch`` manifest, checked file by file.

``[stimuli] manifest = "PATH"`` names an existing manifest (relative to the design file).
``[stimuli] batch = "NAME"`` names a stimulus design (``stimuli/designs/NAME.toml`` or a
path), with optional ``render`` / ``factors`` / ``styles`` / ``design`` tables that
replace those of the batch design (style clips that are files are relative to the
experiment design); the set is generated on first use into the cache
(``<cache>/experiments/stimuli/<name>-<hash>/``), the synergy models it needs too
(``synergy learn --sources 3`` on ``[stimuli] dataset``: a dataset name, default
``deepmimic``, or a folder of one's own motion files relative to the design, whose
models are kept apart by the files' SHA-256). Before a session, every file the design
uses is checked against the manifest's SHA-256.
"""

from __future__ import annotations

import csv
import hashlib
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from experiments.design import ExperimentDesign, fail
from synergy_core import SynergyError

MODEL_FILES = {"offline": "anechoic.npz", "online": "anechoic.npz", "pca": "pca.npz"}


class StimulusError(SynergyError, RuntimeError):
    """A stimulus file is missing or differs from its manifest checksum."""


@dataclass(frozen=True)
class StimulusSet:
    """Rows of a manifest (column -> text) and the folder its paths are relative to."""

    root: Path
    rows: list
    manifest: Path | None

    def matching(self, condition: dict) -> list[dict]:
        """Manifest rows whose factor columns equal the condition's levels."""
        return [r for r in self.rows if all(_same(r.get(f), v) for f, v in condition.items())]

    def duration_s(self) -> float:
        return max((float(r["duration_s"]) for r in self.rows), default=0.0)


def _same(text, level) -> bool:
    if text is None:
        return False
    if isinstance(level, int | float):
        try:
            return float(text) == float(level)
        except ValueError:
            return False
    return str(text) == str(level)


def read_manifest(path: Path) -> StimulusSet:
    """Read a ``manifest.csv`` (columns path, sha256, frames, fps, duration_s, factors)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    need = {"path", "sha256", "fps", "duration_s"}
    if rows and not need <= set(rows[0]):
        raise StimulusError(f"{path}: not a stimulus manifest (needs {', '.join(sorted(need))})")
    return StimulusSet(path.parent, rows, path)


def batch_toml(design: ExperimentDesign) -> tuple[dict, Path]:
    """The batch design (with the design's overrides) as TOML data, and its own file."""
    name = design.stimuli["batch"]
    import stimuli

    shipped = Path(stimuli.__file__).parent / "designs" / f"{name}.toml"
    path = shipped if shipped.is_file() else (design.path.parent / name)
    if not path.is_file():
        fail(design.path, "stimuli.batch", f"{name!r} is no shipped stimulus design or file")
    raw = tomllib.loads(path.read_text())
    for table in ("render", "factors", "styles", "design"):
        if table in design.stimuli:
            raw[table] = {**raw.get(table, {}), **design.stimuli[table]}
    for style, clip in design.stimuli.get("styles", {}).items():
        own = design.path.parent / str(clip)
        if own.is_file():  # one's own clip file, relative to the experiment design
            raw["styles"][style] = str(own.resolve())
    return raw, path


def dataset_of(design: ExperimentDesign) -> str:
    """``[stimuli] dataset``: a dataset name, or a folder (or file) of one's own motion
    files as an absolute path (given relative to the design file)."""
    from synergy_core.io.datasets import DEFAULT_DATASET, registry

    name = str(design.stimuli.get("dataset", DEFAULT_DATASET))
    if name in registry():
        return name
    own = design.path.parent / name
    if not own.exists():
        fail(design.path, "stimuli.dataset", f"{name!r} is neither a dataset "
             f"({', '.join(sorted(registry()))}) nor a folder or file of motion files")
    return str(own.resolve())


def _cache() -> Path:
    from synergy_core.io.datasets import cache_dir

    return cache_dir() / "experiments"


def models_folder(dataset: str | None = None) -> Path:
    """Where the synergy models learned on ``dataset`` (default ``deepmimic``) are kept:
    ``models-NAME`` for a dataset, ``models-own-HASH`` for one's own files, ``HASH`` the
    SHA-256 of their relative paths and contents (changed files, new models)."""
    from synergy_core.io.datasets import DEFAULT_DATASET, registry, sha256

    dataset = dataset or DEFAULT_DATASET
    if dataset in registry():
        return _cache() / f"models-{dataset}"
    root = Path(dataset)
    files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
    h = hashlib.sha256()
    for p in files:
        h.update(f"{p.relative_to(root) if root.is_dir() else p.name}\0{sha256(p)}\n".encode())
    return _cache() / f"models-own-{h.hexdigest()[:12]}"


def _toml_text(raw: dict) -> str:
    """Write the small subset of TOML a stimulus design uses (tables of scalars/lists)."""

    def value(v) -> str:
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    out = []
    for table, body in raw.items():
        out.append(f"[{table}]")
        out += [f"{value(k)} = {value(v)}" for k, v in body.items()]
    return "\n".join(out) + "\n"


def generated_folder(design: ExperimentDesign, models_dir: Path | None = None) -> tuple[Path, str]:
    """Cache folder of a batch design's set and the TOML text that defines it."""
    raw, _ = batch_toml(design)
    models = Path(models_dir) if models_dir else models_folder(dataset_of(design))
    raw["models"] = {k: str(models / MODEL_FILES[k]) for k in raw.get("models", {})}
    text = _toml_text(raw)
    key = hashlib.sha256(text.encode()).hexdigest()[:12]
    return _cache() / "stimuli" / f"{design.stimuli['batch']}-{key}", text


def resolve(design: ExperimentDesign, generate: bool = True,
            models_dir: Path | None = None) -> StimulusSet | None:  # fmt: skip
    """The design's stimulus set; a batch set is generated when missing and ``generate``.

    Returns None for a batch set that does not exist yet and ``generate`` is False,
    and for live stimuli.
    """
    if "live" in design.stimuli:
        return None
    if "manifest" in design.stimuli:
        path = design.path.parent / design.stimuli["manifest"]
        if not path.is_file():
            raise StimulusError(f"{design.path}: [stimuli.manifest] {path} does not exist")
        return read_manifest(path)
    folder, text = generated_folder(design, models_dir)
    manifest = folder / "manifest.csv"
    if not manifest.is_file():
        if not generate:
            return None
        _generate(folder, text, dataset_of(design))
    return read_manifest(manifest)


def _synergy(argv: list[str]) -> None:
    """Run a ``synergy`` command in a child process (pyrender's OpenGL context stays there,
    away from the PsychoPy window of this process)."""
    code = "import sys; from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"
    if subprocess.run([sys.executable, "-c", code, *argv]).returncode != 0:
        raise StimulusError(f"synergy {' '.join(argv)} failed")


def _generate(folder: Path, text: str, dataset: str) -> None:
    raw = tomllib.loads(text)
    needed = {Path(p) for p in raw.get("models", {}).values()}
    if any(not p.is_file() for p in needed):
        out = next(iter(needed)).parent
        print(f"learning the synergy models of the stimulus set into {out} (once)", flush=True)
        _synergy(["learn", "--dataset", dataset, "--sources", "3", "--no-heldout-style",
                  "--processes", "1", "--out", str(out)])  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "design.toml").write_text(text)
    print(f"rendering the stimulus set into {folder} (once)", flush=True)
    _synergy(["stimuli", "batch", str(folder / "design.toml"), "--out", str(folder),
              "--no-progress"])  # fmt: skip


def check_factors(design: ExperimentDesign, stimset: StimulusSet | None) -> None:
    """Every design factor is a manifest column (or batch factor) holding every level."""
    if "live" in design.stimuli:
        return  # live factors are synthesis parameters, checked with the design
    if stimset is None:
        raw, _ = batch_toml(design)
        columns = {k: [str(v) for v in vs] for k, vs in raw.get("factors", {}).items()}
        where = "the stimulus design's factors"
    else:
        columns = {}
        for row in stimset.rows:
            for k, v in row.items():
                columns.setdefault(k, []).append(v)
        where = str(stimset.manifest)
    target = design.response_opts.get("target") or {}
    for factor, levels in design.factors.items():
        if factor not in columns:
            fail(design.path, f"factors.{factor}", f"is no column of {where}")
        for level in list(levels) + [v for f, v in target.items() if f == factor]:
            if not any(_same(t, level) for t in columns[factor]):
                fail(design.path, f"factors.{factor}", f"level {level!r} is not in {where}")
    if stimset is not None:  # each level is there; now each condition shown (issue 20)
        from experiments.conditions import used

        for cond in used(design):
            if not stimset.matching(cond):
                key = "conditions.file" if design.condition_rows is not None else "factors"
                fail(design.path, key, f"no stimulus in {where} for the condition {cond}")


def verify(stimset: StimulusSet, rows: list[dict]) -> None:
    """Check that each row's file exists and has the manifest's SHA-256."""
    from stimuli.video import sha256_of

    for row in {r["path"]: r for r in rows}.values():
        path = stimset.root / row["path"]
        if not path.exists():
            raise StimulusError(f"{stimset.manifest}: stimulus file {path} is missing")
        digest = sha256_of(path)
        if digest != row["sha256"]:
            raise StimulusError(
                f"{path}: SHA-256 {digest[:12]}... differs from the manifest's "
                f"{row['sha256'][:12]}... (file changed or corrupt)"
            )

