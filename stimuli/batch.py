"""Batch generation of stimulus sets: ``synergy stimuli batch DESIGN.toml --out DIR``.

Every cell of the design (``stimuli.design``) is rendered to one file in ``DIR``;
``DIR/manifest.csv`` holds one row per finished file (path, sha256, frames, fps,
duration_s, seed and one column per factor). The manifest is rewritten atomically
after each finished file, and each file is written under a temporary name and
renamed when complete, so an interrupted batch (killed, crashed, Ctrl-C) resumes by
rendering only the cells whose file is not in the manifest with its checksum.
Cells run in this process (``jobs=1``), in parallel processes, or on a Dask cluster.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli.biofactors import BIOMOTION_FACTORS, apply_cell
from stimuli.camera import CameraRig, Projection
from stimuli.design import DISPLAYS, FACTORS, Cell, Design
from stimuli.figures import Figures, load_figures
from stimuli.render import Look, render_frames
from stimuli.video import FILE_MODE, sha256_of, write_video
from synergy_core.atomic import atomic_path
from synergy_core.errors import SynergyError

MANIFEST = "manifest.csv"
COLUMNS = ("path", "sha256", "frames", "fps", "duration_s", "seed", *FACTORS, "repetition",
           *BIOMOTION_FACTORS)  # fmt: skip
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
    if crowd.body is None:
        raise BatchError(f"scenario {spec!r} has no body to render")
    sk = crowd.body.skeleton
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


def render_cell(design: Design, cell: Cell, out_dir: str | Path) -> dict:
    """Render one cell to its file in ``out_dir``; return its manifest row."""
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
    info = write_video(frames, Path(out_dir) / name, figures.fps)
    return {
        "path": name,
        "sha256": info.sha256,
        "frames": info.frames,
        "fps": info.fps,
        "duration_s": info.duration_s,
        "seed": cell.seed,
        **cell.factors(),
    }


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
    table = pd.read_csv(path, dtype={"path": str, "sha256": str, "viewpoint": str})
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise BatchError(f"{path}: not a stimulus manifest (no column {', '.join(missing)})")
    return table


def write_manifest(out_dir: Path, rows: list[dict]) -> Path:
    """Write ``manifest.csv`` atomically, rows in the given order."""
    path = out_dir / MANIFEST
    with atomic_path(path) as tmp:
        pd.DataFrame(rows, columns=list(COLUMNS)).to_csv(tmp, index=False)
        os.chmod(tmp, FILE_MODE)
    return path


def finished_rows(out_dir: Path, cells: list[Cell], suffix: str) -> dict[str, dict]:
    """Manifest rows of cells whose file exists with the recorded checksum, by file name."""
    table = read_manifest(out_dir)
    wanted = {c.filename(suffix) for c in cells}
    done = {}
    for row in table.to_dict("records"):
        name = row["path"]
        target = out_dir / name
        if name in wanted and target.exists() and sha256_of(target) == row["sha256"]:
            done[name] = row
    return done


def _remove_stale_temporaries(out_dir: Path, cells: list[Cell], suffix: str) -> None:
    """Delete temporaries an interrupted run left (``.NAME.*`` beside each target)."""
    import shutil

    for cell in cells:
        for tmp in out_dir.glob(f".{cell.filename(suffix)}.*"):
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
    out.mkdir(parents=True, exist_ok=True)
    cells = design.cells()
    suffix = design.suffix
    done = finished_rows(out, cells, suffix)
    pending = [c for c in cells if c.filename(suffix) not in done]
    _remove_stale_temporaries(out, pending, suffix)
    order = {c.filename(suffix): i for i, c in enumerate(cells)}

    def record(row: dict) -> None:
        done[row["path"]] = row
        write_manifest(out, sorted(done.values(), key=lambda r: order[r["path"]]))

    failures: list[str] = []
    bar = tqdm(total=len(cells), initial=len(cells) - len(pending), unit="file",
               desc=design.name, disable=not progress)  # fmt: skip
    try:
        if not pending:
            write_manifest(out, sorted(done.values(), key=lambda r: order[r["path"]]))
        elif scheduler is None and jobs <= 1:
            for cell in pending:
                record(render_cell(design, cell, out))
                bar.update()
        else:
            for cell, result in _parallel(design, pending, out, jobs, scheduler):
                if isinstance(result, BaseException):
                    failures.append(f"{cell.filename(suffix)}: {type(result).__name__}: {result}")
                else:
                    record(result)
                bar.update()
    finally:
        bar.close()
    if failures:
        raise BatchError(
            f"{len(failures)} of {len(pending)} cells failed (finished files are in the "
            f"manifest; run again to resume):\n  " + "\n  ".join(failures)
        )
    return out / MANIFEST


def _parallel(design: Design, cells: list[Cell], out: Path, jobs: int, scheduler: str | None):
    """Yield (cell, manifest row or exception) as cells finish, in processes or on Dask."""
    if scheduler is not None:
        from synergy_core.errors import require

        distributed = require("distributed", "distributed", "Running a batch on a Dask cluster")
        with distributed.Client(scheduler) as client:
            futures = {
                client.submit(render_cell, design, c, str(out), pure=False): c for c in cells
            }
            yield from _as_finished(futures, distributed.as_completed)
        return
    ctx = multiprocessing.get_context("spawn")  # no OpenGL state is inherited by fork
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(render_cell, design, c, str(out)): c for c in cells}
        yield from _as_finished(futures, cf.as_completed)


def _as_finished(futures: dict, as_completed):
    """(cell, result or exception) per future, in the order they finish."""
    for fut in as_completed(futures):
        try:
            yield futures[fut], fut.result()
        except Exception as err:  # reported per cell, the batch goes on
            yield futures[fut], err
