"""Stimulus sets that heal, manifests that stay inside their set, designs checked whole.

- A design's first run renders its stimulus set in a child process; stopping the run
  there (SIGTERM, or SIGKILL of the run) leaves a partial manifest, which the next run
  resumes with the batch's own resume before the session runs (real processes, a private
  cache, a 12-file set of 64x48 point-light clips).
- A run whose set another process is rendering waits for it, then renders what is left.
- A manifest row leading outside its set (``../../../../etc/passwd`` with a matching
  checksum, or a symlink out) and a non-video with a matching checksum are refused by
  ``synergy experiment check`` and ``run`` (exit 2, one line) before any trial.
- The hostile design values of the audit (issue 22) are refused by ``check`` with one line.
"""

from __future__ import annotations

import csv
import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from experiments_support import ROOT, SYNERGY, rating_design, read_tsv, synergy, video_set
from xvfb_display import xvfb_display  # noqa: F401

from stimuli.batchlock import LOCK_NAME, batch_lock, holder
from synergy_core.cli import main
from synergy_core.io.datasets import cache_dir

TINY = """
[experiment]
name = "tiny"
seed = 5
response = "rating"

[display]
window = "400x300"
stimulus_height_deg = 5.0

[stimuli]
batch = "naturalness"
design = { repetitions = 3 }
render = { width = 64, height = 48, fps = 30, duration_s = 0.5 }
factors = { source = ["original"], style = ["straight"], viewpoint = ["side", "front", "oblique", "back"], speed = [1.0], display = ["pointlight"] }

[factors]
viewpoint = ["side", "front"]

[timeline]
fixation_s = 0.05
blank_s = 0.05
response_window_s = 3.0

[observer.rating]
factor = "viewpoint"
means = { side = 4.0, front = 3.0 }
"""  # noqa: E501


def _manifest_rows(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except FileNotFoundError:
        return []


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL], ids=["sigterm", "sigkill"])
def test_render_stopped_in_the_first_run_resumes_in_the_next(tmp_path, xvfb_display, stop):  # noqa: F811
    cache = tmp_path / "cache"  # a private cache: the set is rendered here from nothing
    cache.mkdir()
    (cache / "deepmimic").symlink_to(cache_dir() / "deepmimic", target_is_directory=True)
    env = dict(os.environ, SYNERGY_DATA_DIR=str(cache))
    design = tmp_path / "tiny.toml"
    design.write_text(TINY)
    run = [*SYNERGY, "experiment", "run", str(design), "--participant", "01", "--out",
           str(tmp_path / "data"), "--simulate", "4"]  # fmt: skip
    first = subprocess.Popen(run, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    sets = cache / "experiments" / "stimuli"
    deadline = time.monotonic() + 300
    manifest = None
    while time.monotonic() < deadline and first.poll() is None:
        found = list(sets.glob("naturalness-*/manifest.csv")) if sets.is_dir() else []
        if found and _manifest_rows(found[0]):
            manifest = found[0]
            break
        time.sleep(0.02)
    assert manifest is not None, "the render never listed a file"
    first.send_signal(stop)  # the run, not its child: the run must stop the render
    out, err = first.communicate(timeout=120)
    folder = manifest.parent
    done = len(_manifest_rows(manifest))
    assert first.returncode == (130 if stop == signal.SIGTERM else -signal.SIGKILL), err
    assert 1 <= done < 12, "the render was not interrupted"
    kept = {r["path"]: (r["sha256"], (folder / r["path"]).stat().st_mtime_ns)
            for r in _manifest_rows(manifest)}  # fmt: skip
    # the render's own process is gone with the run, and with it the lock (a file may stay)
    deadline = time.monotonic() + 90
    while holder(folder) is not None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert holder(folder) is None
    assert not (tmp_path / "data").exists()  # stopped before the session began
    check = synergy("experiment", "check", design, env_extra={"SYNERGY_DATA_DIR": str(cache)})
    assert check.returncode == 0, check.stderr
    assert f"of 12 files rendered (interrupted); the next run resumes the render in {folder}" \
        in check.stdout  # fmt: skip
    second = subprocess.run(run, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "resuming the interrupted render of the stimulus set" in second.stdout
    rows = _manifest_rows(manifest)
    assert len(rows) == 12 and len({r["path"] for r in rows}) == 12
    assert not list(folder.glob(".*.mp4.*"))  # no temporaries left
    for r in rows:  # the files finished before the stop were kept, not rendered again
        if r["path"] in kept:
            assert (r["sha256"], (folder / r["path"]).stat().st_mtime_ns) == kept[r["path"]]
    tsv = next((tmp_path / "data" / "sub-01" / "ses-1" / "beh").glob("*_beh.tsv"))
    trials = read_tsv(tsv)
    assert [int(t["trial"]) for t in trials] == [1, 2]
    assert all(t["stimulus"] in {r["path"] for r in rows} for t in trials)
    check = synergy("experiment", "check", design, env_extra={"SYNERGY_DATA_DIR": str(cache)})
    assert check.returncode == 0 and "12 files in" in check.stdout, check.stderr


def test_a_lock_of_a_dead_batch_is_taken_over(tmp_path):
    code = ("import sys, time; from pathlib import Path; from stimuli.batchlock import "
            "batch_lock\nwith batch_lock(Path(sys.argv[1])):\n print('held', flush=True); "
            "time.sleep(600)")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert proc.stdout.readline().strip() == "held"
        assert holder(tmp_path).startswith(f"pid {proc.pid}, started ")
    finally:
        proc.kill()
        proc.wait()
    assert (tmp_path / LOCK_NAME).exists()  # the killed holder's file stays ...
    assert holder(tmp_path) is None  # ... but nobody holds it
    with batch_lock(tmp_path):
        assert holder(tmp_path).startswith(f"pid {os.getpid()}, started ")
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_run_waits_for_the_batch_that_renders_its_set(tmp_path, xvfb_display, monkeypatch):  # noqa: F811
    from experiments.design import load
    from experiments.stimset import generated_folder

    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "deepmimic").symlink_to(cache_dir() / "deepmimic", target_is_directory=True)
    monkeypatch.setenv("SYNERGY_DATA_DIR", str(cache))
    design = tmp_path / "tiny.toml"
    design.write_text(TINY)
    folder = generated_folder(load(design))[0]
    folder.mkdir(parents=True)
    code = ("import sys, time; from pathlib import Path; from stimuli.batchlock import "
            "batch_lock\nwith batch_lock(Path(sys.argv[1])):\n print('held', flush=True); "
            "time.sleep(600)")  # fmt: skip
    other = subprocess.Popen([sys.executable, "-c", code, str(folder)], cwd=ROOT,
                             stdout=subprocess.PIPE, text=True)  # fmt: skip
    run = subprocess.Popen([*SYNERGY, "experiment", "run", str(design), "--participant", "01",
                            "--out", str(tmp_path / "data"), "--simulate", "4"], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert other.stdout.readline().strip() == "held"
        line = run.stdout.readline()
        assert line.startswith(f"waiting for the batch that renders into {folder} (pid "
                               f"{other.pid}, started "), line  # fmt: skip
        time.sleep(1.0)
        assert run.poll() is None and not (folder / "manifest.csv").exists()  # it waits
    finally:
        other.kill()
        other.wait()
    out, err = run.communicate(timeout=600)
    assert run.returncode == 0, err[-3000:]
    assert len(_manifest_rows(folder / "manifest.csv")) == 12
    assert "2 trials run" in out


@pytest.fixture
def synth(tmp_path):
    manifest = video_set(tmp_path / "stim", {"source": ["original", "pca"],
                                             "display": ["avatar"]})  # fmt: skip
    return manifest, rating_design(tmp_path, manifest, repeats=1)


def _replace_row(manifest: Path, index: int, path: str, digest: str) -> None:
    with open(manifest, newline="") as f:
        rows = list(csv.DictReader(f))
    rows[index] |= {"path": path, "sha256": digest}
    with open(manifest, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_and_run(design: Path, out: Path, capsys) -> tuple[str, str]:
    """``check``, then ``run`` (simulated, in this process: refused before any window)."""
    assert main(["experiment", "check", str(design)]) == 2
    check = capsys.readouterr()
    assert main(["experiment", "run", str(design), "--participant", "01", "--out", str(out),
                 "--simulate", "1"]) == 2  # fmt: skip
    run = capsys.readouterr()
    assert not out.exists()  # nothing recorded
    for text in (check.err, run.err):
        assert text.count("\n") == 1 and "Traceback" not in text
    return check.err, run.err


def test_manifest_path_outside_the_set_is_refused(synth, tmp_path, capsys):
    manifest, design = synth
    _replace_row(manifest, 1, "../../../../etc/passwd", _sha(Path("/etc/passwd")))
    for err in _check_and_run(design, tmp_path / "data", capsys):
        assert f"{manifest} row 3: path '../../../../etc/passwd' leads outside" in err
    # a symlink inside the folder that leads out: resolved, refused alike
    (manifest.parent / "out.mp4").symlink_to("/etc/passwd")
    _replace_row(manifest, 1, "out.mp4", _sha(Path("/etc/passwd")))
    for err in _check_and_run(design, tmp_path / "data", capsys):
        assert f"{manifest} row 3: path 'out.mp4' leads outside" in err


def test_a_non_video_with_a_matching_checksum_is_refused(synth, tmp_path, capsys):
    manifest, design = synth
    fake = manifest.parent / "fake.mp4"
    fake.write_bytes(b"\x00\x00\x00\x18ftypmp42" + os.urandom(4000))  # an MP4 header only
    _replace_row(manifest, 1, "fake.mp4", _sha(fake))
    for err in _check_and_run(design, tmp_path / "data", capsys):
        assert f"{manifest} row 3: {fake} does not decode as a video (ffmpeg: " in err
        assert "ffmpeg version" not in err and len(err) < 400
    # a real video that is not the listed one: other frame count
    short = manifest.parent / "short.mp4"
    video_set(tmp_path / "other", {"source": ["pca"]}, seconds=0.25)
    short.write_bytes(next((tmp_path / "other").glob("*.mp4")).read_bytes())
    _replace_row(manifest, 1, "short.mp4", _sha(short))
    for err in _check_and_run(design, tmp_path / "data", capsys):
        assert f"{short} decodes to 15 frames, the manifest lists 30" in err


NATURALNESS = ROOT / "experiments" / "naturalness-rating.toml"


@pytest.mark.parametrize(("setting", "message"), [
    ('stimuli.batch="../../../../etc/passwd"', "[stimuli.batch] '../../../../etc/passwd' "
     "leads outside the design's folder"),
    ('stimuli.batch="passwd.toml"', "[stimuli.batch] 'passwd.toml' leads outside"),
    ('stimuli.batch="notes.toml"', "notes.toml is not a TOML stimulus design"),
    ('stimuli.dataset="/etc"', "[stimuli.dataset] '/etc' leads outside the design's folder"),
    ('stimuli.styles={"walker/0walk_forward"="walks/nothing.bvh"}',
     "[stimuli.styles.walker/0walk_forward] 'walks/nothing.bvh' is neither a dataset clip"),
    ('stimuli.styles={"walker/0walk_forward"="deepmimic:walker/nothing"}',
     "dataset 'deepmimic' has no clip 'walker/nothing'"),
    ('stimuli.dataset="empty"', "[stimuli.dataset] 'empty' is neither a dataset"),
    ('display.window="big"', "[display.window] 'big': use fullscreen or WIDTHxHEIGHT"),
    ('display.window="20x20"', "[display.window] '20x20': width and height must be"),
    ('response.keys=["1","1","1","1","1","1","1"]', "[response.keys] '1' given more than once"),
    ('response.keys=["escape","2","3","4","5","6","7"]', "[response.keys] 'escape' is reserved"),
    ('response.keys=["1","2","3","space","5","6","7"]', "[response.keys] 'space' is reserved"),
    ("order.max_run_length=0", "[order.max_run_length] 0: must be an integer from 1"),
    ("display.color=[0.5]", "[display.color] must be three numbers"),
    ("response.labels=5", "[response.labels] must be a list of texts"),
    ("participant.fields={hand=[]}", "[participant.fields.hand] must be a default value"),
    ("stimuli.render.width=17", "[stimuli] the stimulus design 'naturalness' with this "
     "design's overrides: [render.width] 17: must be even"),
])  # fmt: skip
def test_hostile_design_values_are_refused_by_check(tmp_path, capsys, setting, message):
    design = tmp_path / "design.toml"
    design.write_text(NATURALNESS.read_text())
    (tmp_path / "passwd.toml").symlink_to("/etc/passwd")
    (tmp_path / "notes.toml").write_text("not = toml = at all\n")
    (tmp_path / "empty").mkdir()
    proc = synergy("experiment", "check", design, "--set", setting, timeout=120)
    assert proc.returncode == 2, proc.stdout
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"synergy: error: {design}: ")
    assert message in proc.stderr
    # the shipped design itself passes
    assert main(["experiment", "check", str(design)]) == 0
    capsys.readouterr()
