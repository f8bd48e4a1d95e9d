"""Fault injection, batches: cell identity on resume, colliding cells, a second batch on
the same folder, a full disk mid-batch, and SIGINT / SIGTERM / SIGKILL during serial and
parallel batches.

For each case: the expected message, and the folder afterwards (the manifest lists
exactly the files under final names with their checksums, no temporary file, no worker
process left).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from faults_support import CLI, check_batch_folder, live_group_members, snapshot, tmpfs
from timing_support import deadline, slowness, wait_for

import stimuli.batch as batch
from stimuli.batchlock import BatchLockedError, batch_lock
from stimuli.design import load_design
from stimuli.outputs import OutputError
from stimuli.video import read_video
from synergy_core.errors import ConfigError

pytestmark = pytest.mark.render  # needs an OpenGL context

DESIGN = """
[design]
name = "faults"
seed = 3

[render]
width = {width}
height = 32
fps = 20
duration_s = 0.5
shadows = false
antialias = "none"

[factors]
source = ["original"]
style = ["walk"]
speed = [1.0, 1.5]
viewpoint = ["front", "side", 90]
display = ["{display}"]

[styles]
walk = "deepmimic:walker/0walk_forward"
"""


def _design(tmp_path: Path, width: int = 32, display: str = "pointlight", **replace) -> Path:
    text = DESIGN.format(width=width, display=display)
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "design.toml"
    path.write_text(text)
    return path


@pytest.fixture
def counted(monkeypatch) -> list[str]:
    """File names of the cells rendered by in-process batches."""
    real, names = batch.render_cell, []

    def counting(design, cell, out_dir):
        names.append(cell.filename(design.suffix))
        return real(design, cell, out_dir)

    monkeypatch.setattr(batch, "render_cell", counting)
    return names


def test_resume_remakes_exactly_the_cells_whose_specification_changed(tmp_path, counted):
    out = tmp_path / "out"
    batch.run_batch(load_design(_design(tmp_path)), out, progress=False)
    first = check_batch_folder(out)
    assert len(counted) == len(first) == 6 and first["spec_sha256"].nunique() == 6
    counted.clear()
    batch.run_batch(load_design(_design(tmp_path)), out, progress=False)
    assert counted == []  # nothing changed, nothing re-made
    for change in ({"width": 48}, {"duration_s = 0.5": "duration_s = 0.6"},
                   {"seed = 3": "seed = 4"}, {"shadows = false": "shadows = true"}):  # fmt: skip
        width = change.pop("width", 32)
        before = check_batch_folder(out)
        counted.clear()
        batch.run_batch(load_design(_design(tmp_path, width, **change)), out, progress=False)
        after = check_batch_folder(out)
        assert len(counted) == 6, change
        assert not set(after["spec_sha256"]) & set(before["spec_sha256"]), change
    frames, _ = read_video(out / after["path"][0])
    assert frames.shape == (10, 32, 32, 3)


def test_a_changed_design_never_orphans_listed_files(tmp_path):
    out = tmp_path / "out"
    batch.run_batch(load_design(_design(tmp_path)), out, progress=False)
    before = snapshot(out)
    fewer = load_design(_design(tmp_path, **{"speed = [1.0, 1.5]": "speed = [1.0]"}))
    with pytest.raises(batch.BatchError, match=r"holds 3 file\(s\) of cells that are not in"):
        batch.run_batch(fewer, out, progress=False)
    assert snapshot(out) == before


def test_resume_remakes_damaged_and_unverified_files(tmp_path, counted):
    out = tmp_path / "out"
    design = load_design(_design(tmp_path))
    batch.run_batch(design, out, progress=False)
    table = check_batch_folder(out)
    victim = out / table["path"][2]
    victim.write_bytes(victim.read_bytes()[:100])  # truncated after the batch
    old = table.drop(columns="spec_sha256")  # a manifest of a version without the hash
    old.iloc[[0]].to_csv(out / "manifest.csv", index=False)
    counted.clear()
    batch.run_batch(design, out, progress=False)
    assert len(counted) == 6  # the one listed row cannot prove its specification
    check_batch_folder(out)
    victim.write_bytes(b"")
    counted.clear()
    batch.run_batch(design, out, progress=False)
    assert counted == [victim.name]
    assert read_video(victim)[0].shape[0] == 10


@pytest.mark.parametrize(
    "factor, levels, named",
    [("style", '["slow_walk", "slow-walk"]', "'slow_walk'"),
     ("speed", "[1.0000001, 1.0000002]", "speed=1.0000002"),
     ("style", '["Walk", "walk"]', "'Walk'")],
)  # fmt: skip
def test_designs_whose_cells_collide_are_refused(tmp_path, factor, levels, named):
    styles = {"slow_walk", "slow-walk", "Walk", "walk"}
    extra = "".join(f'\n{s} = "deepmimic:walker/0walk_forward"' for s in styles)
    text_old = 'style = ["walk"]' if factor == "style" else "speed = [1.0, 1.5]"
    path = _design(tmp_path, **{text_old: f"{factor} = {levels}",
                                'walk = "deepmimic:walker/0walk_forward"': extra})  # fmt: skip
    with pytest.raises(ConfigError, match="would write the same file") as err:
        load_design(path)
    assert named in str(err.value) and "design.toml" in str(err.value)


def test_a_second_batch_on_a_folder_in_use_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    design = load_design(_design(tmp_path))
    with batch_lock(out):
        with pytest.raises(BatchLockedError, match=f"pid {os.getpid()}, started"):
            batch.run_batch(design, out, progress=False)
        assert sorted(p.name for p in out.iterdir()) == [".synergy-batch.lock"]
    assert list(out.iterdir()) == []  # the lock goes with the batch


def test_full_disk_mid_batch_lists_only_complete_files_and_resumes(tmp_path):
    design = load_design(_design(tmp_path, display="avatar"))
    with tmpfs(tmp_path / "disk", size="12k") as disk:
        with pytest.raises(OutputError, match="No space left on device") as err:
            batch.run_batch(design, disk, progress=False)
        assert str(disk) in str(err.value)
        if (disk / "manifest.csv").exists():
            listed = check_batch_folder(disk)
            assert len(listed) < 6
        else:
            assert [p.name for p in disk.iterdir()] == []
        kept = {k: v for k, v in snapshot(disk).items() if k != "manifest.csv"}
        subprocess.run(["mount", "-o", "remount,size=4m", str(disk)], check=True)
        batch.run_batch(design, disk, progress=False)
        assert len(check_batch_folder(disk)) == 6
        assert {k: snapshot(disk)[k] for k in kept} == kept  # finished files untouched


def _start(design: Path, out: Path, jobs: int) -> subprocess.Popen:
    cmd = [sys.executable, "-c", CLI, "stimuli", "batch", str(design), "--out", str(out),
           "--jobs", str(jobs), "--no-progress"]  # fmt: skip
    return subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(proc: subprocess.Popen, out: Path, n: int) -> None:
    manifest = out / "manifest.csv"
    try:
        wait_for(lambda: manifest.exists() and len(pd.read_csv(manifest)) >= n, 600,
                 f"{n} finished files in {out}", poll_s=0.05,
                 alive=lambda: proc.poll() is None)  # fmt: skip
    except AssertionError as err:
        raise AssertionError(f"{err}: {proc.poll()} {proc.stderr.read()}") from None


def _no_process_left(pgid: int, within_s: float) -> None:
    try:
        wait_for(lambda: not live_group_members(pgid), within_s, "workers gone", poll_s=0.1)
    except AssertionError:
        pass
    left = live_group_members(pgid)
    if left:
        os.killpg(pgid, signal.SIGKILL)  # do not leave them running after the test
    assert not left, (left, within_s)


@pytest.mark.timing
@pytest.mark.parametrize(
    "sig, to_group, jobs",
    [(signal.SIGINT, True, 2), (signal.SIGTERM, False, 1), (signal.SIGKILL, False, 2)],
    ids=["ctrl-c-parallel", "sigterm-serial", "sigkill-parallel"],
)
def test_interrupted_batch_stops_within_seconds_and_keeps_what_it_finished(
    tmp_path, sig, to_group, jobs
):
    """Stops within 10 s (idle machine), workers gone within 10 s more; both bounds
    scaled by the slowness measured just before the signal (``timing_support``)."""
    reps = 1 if sig == signal.SIGKILL else 3  # enough cells that some are left to stop
    design = _design(tmp_path, display="avatar", **{"seed = 3": f"seed = 3\nrepetitions = {reps}"})
    n_cells = 6 * reps
    out = tmp_path / "out"
    proc = _start(design, out, jobs)
    _wait_for_rows(proc, out, 1)
    if jobs > 1:  # meanwhile a second batch into the same folder is refused, not crashed
        with pytest.raises(BatchLockedError, match=f"pid {proc.pid}"):
            batch.run_batch(load_design(design), out, progress=False)
    factor = slowness()
    assert proc.poll() is None, f"the batch ended before the signal: {proc.returncode}"
    (os.killpg if to_group else os.kill)(proc.pid, sig)
    start = time.monotonic()
    try:
        code = proc.wait(timeout=max(30.0, deadline(20.0, factor)))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    stopped_s = time.monotonic() - start
    # workers gone, even of a SIGKILLed parent
    _no_process_left(proc.pid, within_s=deadline(10.0, factor))
    err = proc.stderr.read()  # (a worker left alive would hold the pipe open)
    proc.stderr.close()
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
        listed = pd.read_csv(out / "manifest.csv")
        batch.run_batch(load_design(design), out, progress=False)  # resumes
        assert len(check_batch_folder(out)) == 6
        assert set(listed["path"]) <= set(pd.read_csv(out / "manifest.csv")["path"])
        return
    assert code == 130 and stopped_s < deadline(10.0, factor), (code, stopped_s, factor, err)
    assert "Traceback" not in err and "interrupted" in err and "run the same command" in err
    listed = check_batch_folder(out)
    assert 1 <= len(listed) < n_cells, (len(listed), err)
    assert f"{len(listed)} of {n_cells} files finished" in err, err
    for name in listed["path"]:
        assert read_video(out / name)[0].shape == (10, 32, 32, 3)


def test_shadowed_renders_are_bit_identical_across_worker_processes(tmp_path):
    """Repetitions of an avatar cell differ only by the seed, which avatars do not use:
    rendered with shadows by two worker processes, they must be the same bytes."""
    design = load_design(_design(tmp_path, display="avatar", **{
        "shadows = false": "shadows = true", 'antialias = "none"': 'antialias = "msaa"',
        "speed = [1.0, 1.5]": "speed = [1.0]", 'viewpoint = ["front", "side", 90]':
        'viewpoint = ["oblique"]', "seed = 3": "seed = 3\nrepetitions = 3"}))  # fmt: skip
    manifest = batch.run_batch(design, tmp_path / "out", jobs=2, progress=False)
    table = check_batch_folder(tmp_path / "out")
    assert manifest.name == "manifest.csv" and len(table) == 3
    assert table["sha256"].nunique() == 1 and table["seed"].nunique() == 3
