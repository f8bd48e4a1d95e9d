"""Batch generation of stimulus sets: ``synergy stimuli batch DESIGN.toml --out DIR``.

Every cell of the design (``stimuli.design``) is rendered to one file in ``DIR``;
``DIR/manifest.csv`` holds one row per finished file (path, sha256, frames, fps,
duration_s, seed, one column per factor, and ``spec_sha256``, the hash of everything
the file depends on: :mod:`stimuli.cellid`). Each file is written under a temporary
name, checked (:mod:`stimuli.outputs`), renamed by this process and listed at once
(the manifest is rewritten atomically after each file), so a file under a final name
is always complete and listed. An interrupted batch (killed, crashed, Ctrl-C, SIGTERM)
resumes by rendering only the cells whose file is not in the manifest with both its
checksum and its specification hash. One batch at a time writes into a folder
(:mod:`stimuli.batchlock`). Cells run in this process (``jobs=1``), in parallel
processes that stop within seconds when interrupted (:mod:`stimuli.workers`), or on a
Dask cluster.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli.batchlock import batch_lock
from stimuli.biofactors import BIOMOTION_FACTORS, apply_cell
from stimuli.camera import CameraRig, Projection
from stimuli.cellid import check_collisions, spec_sha256
from stimuli.design import DISPLAYS, FACTORS, Cell, Design
from stimuli.figures import Figures, load_figures
from stimuli.outputs import discard, os_error, publish
from stimuli.render import Look, render_frames
from stimuli.video import FILE_MODE, sha256_of, write_video_temp
from stimuli.workers import WorkerPool
from synergy_core.atomic import atomic_path
from synergy_core.cli import sigterm_as_interrupt
from synergy_core.errors import SynergyError

MANIFEST = "manifest.csv"
COLUMNS = ("path", "sha256", "frames", "fps", "duration_s", "seed", *FACTORS, "repetition",
           *BIOMOTION_FACTORS, "spec_sha256")  # fmt: skip
#: Factors added after manifests were first written (older manifests lack their column).
_LATER_FACTORS = ("occlusion",)
#: Key of a worker's row naming its checked, not yet renamed file (not a manifest column).
TEMPORARY = "temporary"
#: Largest integration step of the online generator, seconds (frames are sub-stepped).
MAX_ONLINE_DT = 1.0 / 120.0


class BatchError(SynergyError, RuntimeError):
    """Some cells of a batch failed; the message names each with its error."""


# -- motion of one cell --------------------------------------------------------------


def _played(clip: Figures, speed: float, fps: float, n_frames: int) -> Figures:
    """A periodic clip looped, played ``speed`` times faster, sampled at ``fps``."""
    needed = int(np.ceil(n_frames / fps * speed * clip.fps)) + 2
    looped = clip.repeated(needed)
    fast = Figures(looped.positions, looped.parents, looped.names, looped.fps * speed)
    return fast.resampled(fps).repeated(n_frames)


def _reconstruction(model, style: str, speed: float, fps: float, n_frames: int) -> Figures:
    """Offline reconstruction (4.1) of ``style``, looped, walking by foot planting.

    The style's cycle ``x_i(t) = m_i + sum_j w_ij s_j(t - tau_ij)`` is sampled
    circularly at ``fps`` with the gait period divided by ``speed``; the root is
    propagated without foot skating (:class:`synergy_core.synthesis.propagation.FootPlanter`,
    thesis 5.1.2), as the online generator does.
    """
    from synergy_core.body.gait import angles_to_motion
    from synergy_core.synthesis.propagation import FootPlanter

    dof = model.reconstruct(style)  # (T, D), radians
    T = dof.shape[0]
    period = float(model.period_s[model.style_index(style)]) / speed
    x = (np.arange(n_frames) / fps / period * T) % T  # fractional sample of the cycle
    i0 = np.floor(x).astype(int)
    frac = (x - i0)[:, None]
    dof_t = (1.0 - frac) * dof[i0] + frac * dof[(i0 + 1) % T]
    sk = model.skeleton
    local = angles_to_motion(dof_t, sk, fps, labels=list(model.dof_labels)).positions()
    planter = FootPlanter(sk, 1)
    world = np.stack([planter.step(local[f][None])[0] for f in range(n_frames)])
    return Figures(world[:, None], sk.parents, sk.names, fps)


def _online(model, style: str, speed: float, fps: float, n_frames: int, n: int) -> Figures:
    """Avatars of the online generator side by side (1 m apart), ``n_frames`` frames."""
    from synergy_core.synthesis.generator import OnlineGenerator

    substeps = int(np.ceil(1.0 / (fps * MAX_ONLINE_DT)))
    starts = np.stack([(np.arange(n) - (n - 1) / 2.0) * 1.0, np.zeros(n)], axis=1)
    gen = OnlineGenerator(
        model, n, style, 1.0 / (fps * substeps), positions=starts, headings=np.zeros(n)
    )
    gen.set_speed(speed)
    frames = []
    for _ in range(n_frames):
        for _ in range(substeps):
            _, positions = gen.step()
        frames.append(positions)
    sk = model.skeleton
    return Figures(np.stack(frames), sk.parents, sk.names, fps)


def _crowd_run(spec: str, duration_s: float) -> Figures:
    """A crowd run file, or a scenario (TOML or shipped name) simulated for ``duration_s``."""
    if spec.endswith(".npz"):
        return Figures.from_run(spec)
    from synergy_core import crowd as sc

    scen = sc.load(spec)
    crowd, record, _ = sc.run(scen, duration_s=duration_s)
    sk = crowd.skeleton  # synthesised walkers or replayed cycles; None for body = "none"
    if sk is None:
        raise BatchError(f"scenario {spec!r} has no body to render")
    return Figures(np.asarray(record.positions), sk.parents, sk.names, scen.record_fps)


def cell_figures(design: Design, cell: Cell) -> Figures:
    """Joint trajectories of one cell, at the design's frame rate and duration."""
    r = design.render
    fps = r["fps"]
    n_frames = int(round(r["duration_s"] * fps))
    if cell.source == "original":
        return _played(load_figures(design.styles[cell.style]), cell.speed, fps, n_frames)
    if cell.source == "run":
        run = _crowd_run(design.scenarios[cell.scenario], r["duration_s"]).resampled(fps)
        return Figures(run.positions[:n_frames], run.parents, run.names, fps)
    from synergy_core.demixing.model import SynergyModel

    model = SynergyModel.load(design.models[cell.source])
    if cell.source == "online":
        return _online(model, cell.style, cell.speed, fps, n_frames, r["n_avatars"])
    return _reconstruction(model, cell.style, cell.speed, fps, n_frames)


def render_cell(design: Design, cell: Cell, out_dir: str | Path, rename: bool = True) -> dict:
    """Render one cell to its file in ``out_dir``; return its manifest row.

    With ``rename=False`` the checked file stays under its temporary name, given in the
    row under :data:`TEMPORARY`, for the batch's own process to rename and list.
    """
    r = design.render
    mode, condition = DISPLAYS[cell.display]
    look = Look(
        mode=mode,
        condition=condition,
        dot_radius_px=r["dot_radius_px"],
        markers=tuple(r["markers"]) or None,
        floor=r["floor"],
        shadows=r["shadows"],
        antialias=r["antialias"],
    )
    view = float(cell.viewpoint) if _is_number(cell.viewpoint) else cell.viewpoint
    rig = CameraRig(
        r["camera"],
        viewpoint=view,
        elevation_deg=r["elevation_deg"],
        projection=Projection(r["projection"]),
    )
    figures = cell_figures(design, cell)
    name = cell.filename(design.suffix)
    figures, look, rig, extra = apply_cell(design, cell, figures, look, rig, Path(out_dir) / name)
    frames = render_frames(figures, rig, r["width"], r["height"], look, seed=cell.seed, **extra)
    info = write_video_temp(frames, Path(out_dir) / name, figures.fps)
    row = {
        "path": name,
        "sha256": info.sha256,
        "frames": info.frames,
        "fps": info.fps,
        "duration_s": info.duration_s,
        "seed": cell.seed,
        **cell.factors(),
        TEMPORARY: str(info.path),
    }
    if rename:
        _publish(Path(out_dir), row)
    return row


def _publish(out_dir: Path, row: dict) -> None:
    """Rename a worker's checked temporary to the row's final name."""
    tmp = Path(row.pop(TEMPORARY))
    try:
        publish(tmp, out_dir / row["path"], 0o755 if tmp.is_dir() else FILE_MODE)
    except BaseException:
        discard(tmp)
        raise


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# -- manifest and resume -------------------------------------------------------------


def read_manifest(out_dir: Path) -> pd.DataFrame:
    """The manifest of ``out_dir`` (empty if none)."""
    path = out_dir / MANIFEST
    if not path.exists():
        return pd.DataFrame(columns=list(COLUMNS))
    table = pd.read_csv(
        path, dtype={"path": str, "sha256": str, "viewpoint": str, "spec_sha256": str}
    )
    for key in _LATER_FACTORS:  # a manifest from before the factor existed: its default
        if key not in table.columns:
            table.insert(list(COLUMNS).index(key), key, BIOMOTION_FACTORS[key])
    missing = [c for c in COLUMNS if c not in table.columns and c != "spec_sha256"]
    if missing:
        raise BatchError(f"{path}: not a stimulus manifest (no column {', '.join(missing)})")
    return table


def write_manifest(out_dir: Path, rows: list[dict]) -> Path:
    """Write ``manifest.csv`` atomically, rows in the given order."""
    path = out_dir / MANIFEST
    try:
        with atomic_path(path) as tmp:
            pd.DataFrame(rows, columns=list(COLUMNS)).to_csv(tmp, index=False)
            os.chmod(tmp, FILE_MODE)
    except OSError as err:
        raise os_error(err, path) from None
    return path


def finished_rows(out_dir: Path, specs: dict[str, str]) -> dict[str, dict]:
    """Manifest rows still valid, by file name.

    A row is kept if its file is a cell of ``specs`` (file name -> specification hash,
    :func:`stimuli.cellid.spec_sha256`) with the same specification hash, and the file
    exists with the recorded SHA-256.
    """
    table = read_manifest(out_dir) if (out_dir / MANIFEST).exists() else None
    done = {}
    for row in [] if table is None else table.to_dict("records"):
        name = row["path"]
        target = out_dir / name
        if (
            name in specs
            and row.get("spec_sha256") == specs[name]
            and target.exists()
            and sha256_of(target) == row["sha256"]
        ):
            done[name] = row
    return done


def _refuse_foreign_rows(out_dir: Path, specs: dict[str, str], design: Design) -> None:
    """Refuse a folder whose manifest lists files of cells this design does not have
    (its factor levels changed): rewriting the manifest would leave them unlisted."""
    if not (out_dir / MANIFEST).exists():
        return
    foreign = [name for name in read_manifest(out_dir)["path"]
               if name not in specs and (out_dir / name).exists()]  # fmt: skip
    if foreign:
        raise BatchError(
            f"{out_dir}: holds {len(foreign)} file(s) of cells that are not in "
            f"{design.path.name} (e.g. {foreign[0]}); render into another --out, or move "
            "them and manifest.csv away"
        )


def _remove_stale_temporaries(out_dir: Path, cells: list[Cell], suffix: str) -> None:
    """Delete temporaries an interrupted run left (``.NAME.*`` beside each target, and
    the manifest's); called with the folder's batch lock held, so none is in use."""
    import shutil

    for name in [*(c.filename(suffix) for c in cells), MANIFEST]:
        for tmp in out_dir.glob(f".{name}.*"):
            shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()


# -- running -------------------------------------------------------------------------


def run_batch(
    design: Design,
    out_dir: str | Path,
    jobs: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
) -> Path:
    """Render every unfinished cell of ``design`` into ``out_dir``.

    Parameters
    ----------
    design : Design
    out_dir : path-like
    jobs : int
        1: render in this process; more: that many worker processes.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); cells become Dask tasks.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Path
        The manifest.

    Raises
    ------
    BatchError
        After every cell has been tried, naming the cells that failed; the manifest
        then holds all that succeeded, so running again renders only the rest.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise os_error(err, out) from None
    check_collisions(design)
    cells = design.cells()
    suffix = design.suffix
    specs = {c.filename(suffix): spec_sha256(design, c) for c in cells}
    order = {name: i for i, name in enumerate(specs)}
    with batch_lock(out), sigterm_as_interrupt():
        _refuse_foreign_rows(out, specs, design)
        done = finished_rows(out, specs)
        pending = [c for c in cells if c.filename(suffix) not in done]
        _remove_stale_temporaries(out, pending, suffix)
        failures: list[str] = []

        def record(cell: Cell, row: dict | BaseException) -> None:
            if isinstance(row, BaseException):
                failures.append(f"{cell.filename(suffix)}: {type(row).__name__}: {row}")
            else:
                if TEMPORARY in row:
                    _publish(out, row)
                done[row["path"]] = row | {"spec_sha256": specs[row["path"]]}
                write_manifest(out, sorted(done.values(), key=lambda r: order[r["path"]]))
            bar.update()

        bar = tqdm(total=len(cells), initial=len(cells) - len(pending), unit="file",
                   desc=design.name, disable=not progress)  # fmt: skip
        try:
            if not pending:
                write_manifest(out, sorted(done.values(), key=lambda r: order[r["path"]]))
            elif scheduler is not None:
                _run_dask(design, pending, out, scheduler, record)
            elif jobs > 1:
                _run_processes(design, pending, out, jobs, record)
            else:
                for cell in pending:
                    record(cell, render_cell(design, cell, out))
        finally:
            bar.close()
            left = [c for c in pending if c.filename(suffix) not in done]
            _remove_stale_temporaries(out, left, suffix)
    if failures:
        raise BatchError(
            f"{len(failures)} of {len(pending)} cells failed (finished files are in the "
            f"manifest; run again to resume):\n  " + "\n  ".join(failures)
        )
    return out / MANIFEST


def _outcome(fut) -> dict | BaseException:
    """A finished future's row, or its exception (reported per cell; the batch goes on)."""
    err = fut.exception()
    return fut.result() if err is None else err


def _run_processes(design: Design, cells: list[Cell], out: Path, jobs: int, record) -> None:
    """Render ``cells`` in ``jobs`` worker processes, calling ``record(cell, row or error)``.

    On an interruption (Ctrl-C, SIGTERM, an error while recording) the workers are
    stopped within seconds (:class:`stimuli.workers.WorkerPool`), cells already
    rendered and checked are still renamed and listed, and the interruption goes on.
    """
    with WorkerPool(jobs) as pool:
        futures = {pool.submit(render_cell, design, c, str(out), False): c for c in cells}
        recorded = set()
        try:
            for fut in cf.as_completed(futures):
                recorded.add(fut)
                record(futures[fut], _outcome(fut))
        except BaseException:
            pool.stop()
            for fut, cell in futures.items():
                if fut not in recorded and fut.done() and not fut.cancelled():
                    if fut.exception() is None:
                        record(cell, fut.result())
            raise


def _run_dask(design: Design, cells: list[Cell], out: Path, scheduler: str, record) -> None:
    """Render ``cells`` as tasks on a Dask cluster, calling ``record(cell, row or error)``."""
    from synergy_core.errors import require

    distributed = require("distributed", "distributed", "Running a batch on a Dask cluster")
    with distributed.Client(scheduler) as client:
        futures = {
            client.submit(render_cell, design, c, str(out), False, pure=False): c for c in cells
        }
        try:
            for fut in distributed.as_completed(futures):
                record(futures[fut], _outcome(fut))
        except BaseException:
            client.cancel(list(futures))
            raise
