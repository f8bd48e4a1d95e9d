"""Batch generation: manifest, resume after an interruption, no half-written files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import stimuli.batch as batch
from stimuli.design import load_design
from stimuli.video import read_video, sha256_of
from synergy_core.errors import ConfigError

pytestmark = pytest.mark.render  # needs an OpenGL context

DESIGN = """
[design]
name = "tiny"
seed = 7
repetitions = {reps}

[render]
width = 96
height = 64
fps = 20
duration_s = 0.5
camera = "follow"
shadows = false
antialias = "none"

[factors]
source = ["original"]
style = ["walk"]
speed = [1.0, 1.5]
viewpoint = ["front", 90]
display = ["avatar", "pointlight-spatial"]

[styles]
walk = "deepmimic:walker/0walk_forward"
"""


def _design(tmp_path: Path, reps: int = 1, text: str = DESIGN) -> Path:
    path = tmp_path / "design.toml"
    path.write_text(text.format(reps=reps))
    return path


def _final_files(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.name != "manifest.csv")


def _check_complete(out: Path, manifest: pd.DataFrame) -> None:
    """Every file under a final name decodes to its full length; the manifest is right."""
    for f in _final_files(out):
        assert not f.name.startswith("."), f"temporary file left: {f.name}"
        frames, _ = read_video(f)
        assert frames.shape == (10, 64, 96, 3)
    for row in manifest.to_dict("records"):
        assert sha256_of(out / row["path"]) == row["sha256"]
        assert (row["frames"], row["fps"], row["duration_s"]) == (10, 20.0, 0.5)


ONE_SPEED = DESIGN.replace("speed = [1.0, 1.5]", "speed = [1.0]")


def test_manifest_has_a_row_per_file_and_every_factor(tmp_path):
    design = load_design(_design(tmp_path, reps=2, text=ONE_SPEED))
    out = tmp_path / "out"
    manifest = pd.read_csv(batch.run_batch(design, out, progress=False))
    assert len(manifest) == len(design.cells()) == 8
    assert list(manifest.columns) == [
        "path", "sha256", "frames", "fps", "duration_s", "seed",
        "source", "style", "speed", "scenario", "viewpoint", "display", "repetition",
        "treadmill", "azimuth", "lifetime", "dots", "mask", "mask_dots", "monitor", "dot_deg",
        "markers", "occlusion", "spec_sha256",
    ]  # fmt: skip
    assert sorted(manifest["path"]) == [f.name for f in _final_files(out)]
    assert manifest["seed"].nunique() == 8
    assert set(manifest["viewpoint"].astype(str)) == {"front", "90"}
    _check_complete(out, manifest)
    # repetitions differ only by the seed: the puppet is identical, scrambled dots are not
    by = manifest.set_index(["speed", "viewpoint", "display", "repetition"])["sha256"]
    assert by[(1.0, "front", "avatar", 0)] == by[(1.0, "front", "avatar", 1)]
    spatial = "pointlight-spatial"
    assert by[(1.0, "front", spatial, 0)] != by[(1.0, "front", spatial, 1)]


def test_resume_after_a_crash_redoes_nothing_finished(tmp_path, monkeypatch):
    design = load_design(_design(tmp_path))
    out = tmp_path / "out"
    real = batch.render_cell
    calls: list[str] = []

    def crashing(design, cell, out_dir):
        if len(calls) == 3:
            raise RuntimeError("worker died")
        calls.append(cell.filename(".mp4"))
        return real(design, cell, out_dir)

    monkeypatch.setattr(batch, "render_cell", crashing)
    with pytest.raises(RuntimeError, match="worker died"):
        batch.run_batch(design, out, progress=False)
    first = pd.read_csv(out / "manifest.csv")
    assert list(first["path"]) == calls
    _check_complete(out, first)
    stamps = {p: (out / p).stat().st_mtime_ns for p in calls}

    redone: list[str] = []

    def counting(design, cell, out_dir):
        redone.append(cell.filename(".mp4"))
        return real(design, cell, out_dir)

    monkeypatch.setattr(batch, "render_cell", counting)
    manifest = pd.read_csv(batch.run_batch(design, out, progress=False))
    assert len(manifest) == 8 and not set(redone) & set(calls) and len(redone) == 5
    assert {p: (out / p).stat().st_mtime_ns for p in calls} == stamps
    _check_complete(out, manifest)
    # a damaged file is detected by its checksum and rendered again
    victim = out / calls[0]
    victim.write_bytes(b"truncated")
    redone.clear()
    batch.run_batch(design, out, progress=False)
    assert redone == [calls[0]]


def test_killed_batch_leaves_no_half_written_file_and_resumes(tmp_path):
    design_path = _design(tmp_path)
    out = tmp_path / "out"
    main = "import sys; from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", main, "stimuli", "batch", str(design_path),
           "--out", str(out), "--jobs", "2", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.PIPE)
    manifest = out / "manifest.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if manifest.exists() and len(pd.read_csv(manifest)) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()
    os.killpg(proc.pid, signal.SIGKILL)  # the batch and its workers, mid-way
    proc.wait()
    proc.stderr.close()
    before = pd.read_csv(manifest)
    assert 2 <= len(before) < 8
    # files under final names are complete (temporaries may remain, hidden)
    for f in out.iterdir():
        if not f.name.startswith(".") and f.name != "manifest.csv":
            assert read_video(f)[0].shape[0] == 10
    stamps = {p: (out / p).stat().st_mtime_ns for p in before["path"]}
    after = pd.read_csv(batch.run_batch(load_design(design_path), out, progress=False))
    assert len(after) == 8
    assert {p: (out / p).stat().st_mtime_ns for p in before["path"]} == stamps
    assert not [f.name for f in out.iterdir() if f.name.startswith(".")]
    _check_complete(out, after)


def test_dask_cluster_gives_the_same_files(tmp_path):
    import distributed

    design = load_design(_design(tmp_path, text=ONE_SPEED))
    serial = pd.read_csv(batch.run_batch(design, tmp_path / "serial", progress=False))
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        path = batch.run_batch(
            design, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    pd.testing.assert_frame_equal(pd.read_csv(path), serial)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('display = ["avatar", "pointlight-spatial"]', 'display = ["stick"]', "factors.display"),
        ("width = 96", "width = 97", "render.width"),
        ("fps = 20", 'fps = "fast"', "render.fps"),
        ('style = ["walk"]', 'style = ["walk", "run"]', "styles.run"),
        ('source = ["original"]', 'source = ["offline"]', "models.offline"),
        ("[styles]", "[style]", "unknown table"),
        ("seed = 7", "seed = -1", "design.seed"),
        ("repetitions = {reps}", "repetitions = 1000000000000", "design.repetitions"),
        ('viewpoint = ["front", 90]', 'viewpoint = ["above"]', "factors.viewpoint"),
    ],
)
def test_design_errors_name_the_key(tmp_path, old, new, message):
    assert old in DESIGN
    with pytest.raises(ConfigError, match=message):
        load_design(_design(tmp_path, text=DESIGN.replace(old, new)))


@pytest.mark.parametrize(
    "name, n_cells", [("example", 2 * 2 * 2 * 5 * 2), ("naturalness", 4 * 2 * 2 * 2 * 3)]
)
def test_shipped_designs_load(name, n_cells):
    design = load_design(Path(batch.__file__).parent / "designs" / f"{name}.toml")
    assert len(design.cells()) == n_cells


MODEL_DESIGN = """
[render]
width = 96
height = 64
fps = 20
duration_s = 1.0
camera = "follow"
shadows = false

[factors]
source = ["offline", "online", "pca", "run"]
style = ["straight"]
speed = [1.2]
scenario = ["none", "fulfils"]
display = ["pointlight"]

[models]
offline = "anechoic.npz"
online = "anechoic.npz"
pca = "pca.npz"

[scenarios]
fulfils = "thesis-1-all-to-all-fulfils"
"""


def test_model_sources_and_a_coupling_scenario_walk(tmp_path):
    """Offline, online and PCA models learned from the real gait, and a crowd scenario:
    every cell is a walker (or crowd) that moves forward with 13 dots per avatar."""
    from synth_support import gait_model, pca_model

    gait_model().save(tmp_path / "anechoic.npz")
    pca_model(6).save(tmp_path / "pca.npz")
    design = load_design(_design(tmp_path, text=MODEL_DESIGN))
    cells = design.cells()
    assert [(c.source, c.scenario) for c in cells] == [
        ("offline", "none"), ("online", "none"), ("pca", "none"), ("run", "fulfils"),
    ]  # fmt: skip
    for cell in cells:
        fig = batch.cell_figures(design, cell)
        assert fig.positions.shape[:2] == (20, 3 if cell.source == "run" else 1)
        d = fig.positions[-1, :, 0] - fig.positions[0, :, 0]  # root displacement (N, 3)
        assert (np.hypot(d[:, 0], d[:, 2]) > 0.5).all(), cell.source  # > 0.5 m in 1 s
        feet = fig.positions[..., 1].min(axis=2)
        assert abs(feet).max() < 0.1, f"{cell.source}: the lowest joint leaves the floor"
    manifest = pd.read_csv(batch.run_batch(design, tmp_path / "out", progress=False))
    assert list(manifest["source"]) == ["offline", "online", "pca", "run"]
    for row in manifest.to_dict("records"):
        frames, _ = read_video(tmp_path / "out" / row["path"])
        lit = (frames[0, ..., 0] > 128).sum()
        n = 3 if row["source"] == "run" else 1
        assert 13 * n * 4 <= lit <= 13 * n * 60, (row["source"], lit)
