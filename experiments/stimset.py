"""The stimulus set of a design: a ``synergy stimuli batch`` manifest, checked file by file.

``[stimuli] manifest = "PATH"`` names an existing manifest (relative to the design file;
the files it lists must stay inside its own folder). ``[stimuli] batch = "NAME"`` names
a stimulus design (a shipped ``stimuli/designs/NAME.toml`` or a TOML file inside the
design's folder), with optional ``render`` / ``factors`` / ``styles`` / ``design``
tables that replace those of the batch design (style clips are ``dataset:clip`` names or
files inside the experiment design's folder); the set is generated on first use into the cache
(``<cache>/experiments/stimuli/<name>-<hash>/``), the synergy models its sources need
too (``synergy learn --sources 3`` on ``[stimuli] dataset``: a dataset name, default
``deepmimic``, or a folder of one's own motion files inside the design's folder, whose
models are kept apart by the files' SHA-256).

A set is complete when its manifest lists every cell of its stimulus design with the
cell's specification hash (:mod:`stimuli.cellid`). A render that was interrupted
(SIGTERM, SIGKILL, Ctrl-C, a crash) leaves a partial manifest; the next run resumes it
with the batch's own resume (``synergy stimuli batch`` renders only the missing cells),
after waiting for a batch that still renders into the folder; a lock file of a dead
process is taken over (:mod:`stimuli.batchlock`). Before a session every file the design
uses is checked (:mod:`experiments.stimfiles`): inside the set's folder, the manifest's
SHA-256, and decodes as a video of the listed size, frames and rate.
"""

from __future__ import annotations

import csv
import hashlib
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

from experiments.design import ExperimentDesign, fail
from experiments.stimfiles import StimulusError, check_row
from synergy_core import SynergyError

__all__ = ["StimulusError", "StimulusSet", "check_factors", "resolve", "verify"]

MODEL_FILES = {"offline": "anechoic.npz", "online": "anechoic.npz", "pca": "pca.npz"}
#: A shipped stimulus design's name (``stimuli/designs/NAME.toml``).
_SHIPPED = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
#: Seconds a child ``synergy`` process is given to stop after SIGTERM, then SIGKILL.
STOP_GRACE_S = 60.0


@dataclass(frozen=True)
class StimulusSet:
    """Rows of a manifest (column -> text), the folder its paths are relative to and,
    for a generated set, the frame size of its render settings (width, height)."""

    root: Path
    rows: list
    manifest: Path | None
    size: tuple | None = None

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


def read_manifest(path: Path, size: tuple | None = None) -> StimulusSet:
    """Read a ``manifest.csv`` (columns path, sha256, frames, fps, duration_s, factors)."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise StimulusError(f"{path}: cannot be read as a stimulus manifest ({err})") from None
    need = {"path", "sha256", "fps", "duration_s"}
    if rows and not need <= set(rows[0]):
        raise StimulusError(f"{path}: not a stimulus manifest (needs {', '.join(sorted(need))})")
    for i, row in enumerate(rows, start=2):  # line numbers of the file (1: the header)
        try:
            float(row["duration_s"])
        except (TypeError, ValueError):
            raise StimulusError(f"{path} row {i}: duration_s {row['duration_s']!r} is not "
                                "a number") from None  # fmt: skip
    return StimulusSet(path.parent, rows, path, size)


def _inside(design: ExperimentDesign, key: str, name, what: str) -> Path:
    """``name`` (relative to the design file) resolved; it must stay inside the design's
    folder (symlinks included)."""
    if not isinstance(name, str) or not name or "\0" in name:
        fail(design.path, key, f"must be a non-empty text naming {what}, got {name!r}")
    base = design.path.parent.resolve()
    target = (design.path.parent / name).resolve()
    if not target.is_relative_to(base):
        fail(design.path, key, f"{name!r} leads outside the design's folder {base}; "
             f"{what} must be inside it")  # fmt: skip
    return target


def _batch_file(design: ExperimentDesign) -> Path:
    """The batch design file ``[stimuli] batch`` names."""
    import stimuli

    name = design.stimuli["batch"]
    if isinstance(name, str) and _SHIPPED.fullmatch(name):
        shipped = Path(stimuli.__file__).parent / "designs" / f"{name}.toml"
        if shipped.is_file():
            return shipped
    path = _inside(design, "stimuli.batch", name, "a stimulus design file")
    if not path.is_file():
        fail(design.path, "stimuli.batch", f"{name!r} is no shipped stimulus design "
             f"({', '.join(shipped_designs())}) nor a file")  # fmt: skip
    return path


def shipped_designs() -> list[str]:
    """Names of the shipped stimulus designs."""
    import stimuli

    return sorted(p.stem for p in (Path(stimuli.__file__).parent / "designs").glob("*.toml"))


def _style_clip(design: ExperimentDesign, key: str, clip) -> str:
    """A style clip as the batch reads it: ``dataset:clip`` (the clip must exist) or a
    motion file inside the folder of ``design`` (the file that names the clip)."""
    from synergy_core.io.datasets import clip_name, registry

    if not isinstance(clip, str) or not clip:
        fail(design.path, key, f"must be a clip name or a motion file, got {clip!r}")
    dataset, sep, name = clip.partition(":")
    if sep and dataset in registry():
        clips = {clip_name(m) for m in registry()[dataset].files}
        if name not in clips:
            fail(design.path, key, f"dataset {dataset!r} has no clip {name!r}")
        return clip
    path = _inside(design, key, clip, "a style clip")
    if not path.exists():
        fail(design.path, key, f"{clip!r} is neither a dataset clip "
             f"({', '.join(sorted(registry()))}:CLIP) nor an existing motion file")  # fmt: skip
    return str(path)


def batch_toml(design: ExperimentDesign) -> tuple[dict, Path]:
    """The batch design (with the design's overrides) as TOML data, and its own file.

    Style clips are checked (a dataset's clip, or an existing file inside the folder of
    the file that names it) and made absolute.
    """
    path = _batch_file(design)
    try:
        raw = tomllib.loads(path.read_bytes().decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        fail(design.path, "stimuli.batch", f"{path} is not a TOML stimulus design ({err})")
    except OSError as err:
        fail(design.path, "stimuli.batch", f"{path} cannot be read ({err.strerror})")
    for table in ("render", "factors", "styles", "design", "models", "scenarios"):
        if not isinstance(raw.get(table, {}), dict):
            fail(design.path, "stimuli.batch", f"{path}: [{table}] must be a table")
    for table in ("render", "factors", "styles", "design"):
        if table in design.stimuli:
            raw[table] = {**raw.get(table, {}), **design.stimuli[table]}
    own = design.stimuli.get("styles", {})
    for style, clip in list(raw.get("styles", {}).items()):
        if style in own:  # the experiment design's clip, relative to it
            raw["styles"][style] = _style_clip(design, f"stimuli.styles.{style}", clip)
        else:  # the batch file's own, relative to that file
            raw["styles"][style] = _style_clip(_as_design(design, path), f"styles.{style}", clip)
    for name, spec in list(raw.get("scenarios", {}).items()):
        if isinstance(spec, str) and spec.endswith((".npz", ".toml")):
            raw["scenarios"][name] = str((path.parent / spec).resolve())
    return raw, path


def _as_design(design: ExperimentDesign, path: Path) -> ExperimentDesign:
    """``design`` with another path: messages about the batch file's own keys."""
    import dataclasses

    return dataclasses.replace(design, path=path)


def dataset_of(design: ExperimentDesign) -> str:
    """``[stimuli] dataset``: a dataset name, or a folder (or file) of one's own motion
    files inside the design's folder, as an absolute path."""
    from synergy_core.io.datasets import DEFAULT_DATASET, registry

    name = design.stimuli.get("dataset", DEFAULT_DATASET)
    if isinstance(name, str) and name in registry():
        return name
    own = _inside(design, "stimuli.dataset", name, "a folder of one's own motion files")
    from synergy_core.io.readers import MARKER_SUFFIXES, MOTION_SUFFIXES

    suffixes = MOTION_SUFFIXES | MARKER_SUFFIXES
    files = [own] if own.is_file() else list(own.rglob("*")) if own.is_dir() else []
    if not any(p.suffix.lower() in suffixes and p.is_file() for p in files):
        fail(design.path, "stimuli.dataset", f"{name!r} is neither a dataset "
             f"({', '.join(sorted(registry()))}) nor a folder or file of motion files "
             f"({', '.join(sorted(suffixes))})")  # fmt: skip
    return str(own)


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
    """Cache folder of a batch design's set and the TOML text that defines it.

    Only the models of the sources the set uses are named (and learned).
    """
    models = Path(models_dir) if models_dir else models_folder(dataset_of(design))
    raw, _ = batch_toml(design)
    sources = raw.get("factors", {}).get("source", [])
    used = [k for k in MODEL_FILES if isinstance(sources, list) and k in sources]
    raw["models"] = {k: str(models / MODEL_FILES[k]) for k in used}
    text = _toml_text(raw)
    key = hashlib.sha256(text.encode()).hexdigest()[:12]
    return _cache() / "stimuli" / f"{design.stimuli['batch']}-{key}", text


def check_generated(design: ExperimentDesign, text: str):
    """Validate the stimulus design a batch set is rendered from (the batch file with the
    design's overrides) as ``synergy stimuli batch`` will; return it (``stimuli.design.Design``).

    Raises
    ------
    experiments.design.DesignError
        Naming the experiment design, ``[stimuli]`` and the stimulus design's key.
    """
    from stimuli.design import load_design

    with tempfile.TemporaryDirectory(prefix="synergy-stimset-") as tmp:
        path = Path(tmp) / "design.toml"
        path.write_text(text)
        try:
            return load_design(path)
        except SynergyError as err:
            problem = str(err).replace(f"{path}: ", "").replace(str(path), "the stimulus design")
            fail(design.path, "stimuli", f"the stimulus design {design.stimuli['batch']!r} "
                 f"with this design's overrides: {problem}")  # fmt: skip


def progress(folder: Path) -> tuple[int, int] | None:
    """(cells listed with their current specification hash, cells) of a generated set's
    folder; None when its stimulus design has not been written (nothing rendered)."""
    from stimuli.cellid import spec_sha256
    from stimuli.design import load_design

    try:
        spec = load_design(folder / "design.toml")
    except SynergyError:
        return None
    cells = spec.cells()
    specs = {c.filename(spec.suffix): spec_sha256(spec, c) for c in cells}
    try:
        with open(folder / "manifest.csv", newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error):
        rows = []
    listed = {r.get("path"): r.get("spec_sha256") for r in rows}
    return sum(listed.get(name) == h for name, h in specs.items()), len(specs)


def resolve(design: ExperimentDesign, generate: bool = True,
            models_dir: Path | None = None) -> StimulusSet | None:  # fmt: skip
    """The design's stimulus set; a batch set is generated (or its interrupted render
    resumed) when incomplete and ``generate``.

    Returns None for a batch set that is not complete yet and ``generate`` is False,
    and for live stimuli.
    """
    if "live" in design.stimuli:
        return None
    if "manifest" in design.stimuli:
        name = design.stimuli["manifest"]
        if not isinstance(name, str) or not name or "\0" in name:
            fail(design.path, "stimuli.manifest", f"must name a manifest.csv, got {name!r}")
        path = design.path.parent / name  # may be anywhere; its rows stay inside its folder
        if not path.is_file():
            raise StimulusError(f"{design.path}: [stimuli.manifest] {path} does not exist")
        return read_manifest(path)
    folder, text = generated_folder(design, models_dir)
    spec = check_generated(design, text)
    size = (spec.render["width"], spec.render["height"])
    state = progress(folder)
    if state is None or state[0] < state[1]:
        if not generate:
            return None
        note = f"rendering the stimulus set into {folder} (once)"
        if state is not None:
            note = (f"resuming the interrupted render of the stimulus set in {folder} "
                    f"({state[0]} of {state[1]} files done)")  # fmt: skip
        _generate(folder, text, dataset_of(design), note)
        state = progress(folder)
        if state is None or state[0] < state[1]:
            done = 0 if state is None else state[0]
            raise StimulusError(f"{folder}: the stimulus set is incomplete after rendering "
                                f"({done} of {len(spec.cells())} files); run again to resume")
    return read_manifest(folder / "manifest.csv", size)


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: the child gets SIGTERM when its parent dies (even by SIGKILL)."""
    import ctypes

    parent = os.getppid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (AttributeError, OSError):
        return
    if os.getppid() != parent:  # the parent died before the call
        os.kill(os.getpid(), signal.SIGTERM)


def _synergy(argv: list[str]) -> None:
    """Run a ``synergy`` command in a child process (pyrender's OpenGL context stays there,
    away from the PsychoPy window of this process).

    When this process is interrupted (Ctrl-C, SIGTERM) the child is stopped with SIGTERM,
    so that the batch keeps what it finished and removes its temporaries, and waited for;
    when this process is killed the child gets SIGTERM from the kernel (Linux).
    """
    code = "import sys; from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"
    linux = sys.platform.startswith("linux")
    proc = subprocess.Popen([sys.executable, "-c", code, *argv],
                            preexec_fn=_die_with_parent if linux else None)  # fmt: skip
    try:
        rc = proc.wait()
    except BaseException:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise
    if rc != 0:
        raise StimulusError(f"synergy {' '.join(argv)} failed")


def _generate(folder: Path, text: str, dataset: str, note: str) -> None:
    """Learn the models the set needs (if missing), then render (or resume) the set with
    ``synergy stimuli batch`` in a child process, after any batch still rendering there."""
    from stimuli.batchlock import holder
    from synergy_core.atomic import atomic_path

    raw = tomllib.loads(text)
    needed = {Path(p) for p in raw.get("models", {}).values()}
    if any(not p.is_file() for p in needed):
        out = next(iter(needed)).parent
        print(f"learning the synergy models of the stimulus set into {out} (once)", flush=True)
        _synergy(["learn", "--dataset", dataset, "--sources", "3", "--no-heldout-style",
                  "--processes", "1", "--out", str(out)])  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    who = holder(folder)
    if who is not None:
        print(f"waiting for the batch that renders into {folder} ({who})", flush=True)
        while holder(folder) is not None:
            time.sleep(0.5)
    design_toml = folder / "design.toml"
    if not design_toml.is_file() or design_toml.read_text(errors="replace") != text:
        with atomic_path(design_toml) as tmp:
            tmp.write_text(text)
    print(note, flush=True)
    _synergy(["stimuli", "batch", str(design_toml), "--out", str(folder), "--no-progress"])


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


def check_conditions(design: ExperimentDesign, stimset: StimulusSet | None) -> None:
    """Every condition the session can show (with the target level, for forced choices and
    staircases, and every staircase level) has a file in the manifest."""
    if stimset is None:
        return
    target = design.response_opts.get("target") or {}
    conditions = design.conditions()
    if design.response == "staircase":
        factor = design.staircase["factor"]
        conditions = [c | {factor: v} for c in conditions for v in design.factors[factor]]
    for cond in conditions:
        wanted = [cond] + ([cond | target] if design.response in ("2afc", "staircase") else [])
        for c in wanted:
            if not stimset.matching(c):
                levels = ", ".join(f"{k} = {v!r}" for k, v in c.items())
                fail(design.path, "factors", f"no file of {stimset.manifest} shows {levels}")


def verify(stimset: StimulusSet, rows: list[dict]) -> None:
    """Check each row's file (:func:`experiments.stimfiles.check_row`): inside the set's
    folder, present with the manifest's SHA-256, and a video of the listed size, frames
    and rate (decoded once per process).

    Raises
    ------
    StimulusError
    """
    index = {id(r): i for i, r in enumerate(stimset.rows, start=2)}
    for row in {r["path"]: r for r in rows}.values():
        check_row(stimset.root, stimset.manifest, row, index.get(id(row)), stimset.size)
