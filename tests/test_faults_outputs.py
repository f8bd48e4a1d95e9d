"""Fault injection, single outputs: existing folders and files, full disk, read-only
folder, file-size limit, frame rates a video cannot store, broken encoder output.

For each case: the expected one-line message, and the disk afterwards (nothing the
command did not create is deleted or changed, nothing truncated under a final name, no
temporary left).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from faults_support import one_line_error, snapshot, synergy, tmpfs

from stimuli.outputs import OutputError, exact_rate, verify_mp4
from stimuli.video import read_video, write_mp4
from synergy_core.cli import main

pytestmark = pytest.mark.render  # needs an OpenGL context

CLIP = "deepmimic:walker/0walk_forward"
SMALL = ["--size", "32x32", "--duration", "0.5", "--fps", "20", "--antialias", "none"]


def render(out: Path | str, *extra: str, capsys=None) -> tuple[int, str]:
    try:
        code = main(["stimuli", "render", CLIP, "--out", str(out), *SMALL, *extra])
    except SystemExit as stop:  # argparse refused an option
        code = stop.code
    err = capsys.readouterr().err.strip() if capsys is not None else ""
    return code, err


def test_existing_folder_is_never_emptied(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("years of work")
    (folder / "frame_000000.png").write_bytes(b"not mine either")
    before = snapshot(tmp_path)
    for force in ([], ["--force"]):
        code, err = render(folder, *force, capsys=capsys)
        assert code == 2 and "holds files this command did not write (thesis.tex)" in err
        assert snapshot(tmp_path) == before
    monkeypatch.chdir(folder)  # --out . is the working directory
    code, err = render(".", "--force", capsys=capsys)
    assert code == 2 and str(folder) in err and snapshot(tmp_path) == before


def test_frame_folder_replaced_only_with_force(tmp_path, capsys):
    seq = tmp_path / "seq"
    assert render(seq, capsys=capsys)[0] == 0
    first = snapshot(seq)
    assert sorted(first) == [f"frame_{i:06d}.png" for i in range(10)]
    code, err = render(seq, "--elevation", "30", capsys=capsys)
    assert code == 2 and "pass --force" in err and snapshot(seq) == first
    assert render(seq, "--elevation", "30", "--force", capsys=capsys)[0] == 0
    assert sorted(snapshot(seq)) == sorted(first) and snapshot(seq) != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]  # no temporaries


def test_existing_video_and_folder_named_like_a_video(tmp_path, capsys):
    video = tmp_path / "walk.mp4"
    video.write_bytes(b"someone's video")
    code, err = render(video, capsys=capsys)
    assert code == 2 and err.endswith("walk.mp4: exists; pass --force to replace it")
    assert video.read_bytes() == b"someone's video"
    folder = tmp_path / "clip.mp4"
    folder.mkdir()
    code, err = render(folder, "--force", capsys=capsys)
    assert code == 2 and "clip.mp4: is a folder; the output here is a file" in err
    assert render(video, "--force", capsys=capsys)[0] == 0
    assert read_video(video)[0].shape == (10, 32, 32, 3)


@pytest.mark.parametrize("out", ["walk.mp4", "seq"])
def test_full_disk(tmp_path, out, capsys):
    with tmpfs(tmp_path / "disk", size="8k", files={"keep.txt": b"k" * 3000}) as disk:
        before = snapshot(disk)
        code, err = render(disk / out, "--size", "96x64", capsys=capsys)
        assert code == 2, err
        assert err.startswith(f"synergy: error: {disk / out}") and "No space left on device" in err
        assert snapshot(disk) == before  # no truncated file, no temporary


def test_read_only_folder(tmp_path, capsys):
    with tmpfs(tmp_path / "ro", files={"keep.txt": b"k"}, readonly=True) as ro:
        code, err = render(ro / "walk.mp4", capsys=capsys)
        assert code == 2 and "Read-only file system" in err and str(ro) in err
        assert snapshot(ro) == {"keep.txt": snapshot(ro)["keep.txt"]}


def test_file_size_limit(tmp_path):
    proc = synergy("stimuli", "render", CLIP, "--out", str(tmp_path / "walk.mp4"), *SMALL,
                   limit_fsize=2048)  # fmt: skip
    one_line_error(proc, str(tmp_path / "walk.mp4"), "file-size limit")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "fps, message",
    [("1e6", "from 1 to 480"), ("0.001", "from 1 to 480"), ("7e9", "from 1 to 480"),
     ("nan", "from 1 to 480"), ("29.9700001", "cannot store exactly")],
)  # fmt: skip
def test_frame_rates_a_video_cannot_store_are_refused(tmp_path, fps, message, capsys):
    code, err = render(tmp_path / "walk.mp4", "--fps", fps, capsys=capsys)
    assert code == 2 and "--fps" in err and message in err, err
    assert list(tmp_path.iterdir()) == []


def test_exact_rates_are_kept():
    assert exact_rate(30000 / 1001).denominator == 1001 and exact_rate(25.0) == 25
    with pytest.raises(OutputError, match="cannot store exactly"):
        exact_rate(10 * np.pi)


def test_broken_encoder_output_is_never_accepted(tmp_path):
    frames = [np.full((32, 32, 3), 8 * i, np.uint8) for i in range(12)]
    good = write_mp4(frames, tmp_path / "good.mp4", fps=20.0).path
    rate = exact_rate(20.0)
    empty = tmp_path / "empty.mp4"
    empty.touch()
    with pytest.raises(OutputError, match="empty file"):
        verify_mp4(empty, 12, rate, frames[0], frames[-1])
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(OutputError, match="does not decode|frames"):
        verify_mp4(cut, 12, rate, frames[0], frames[-1])
    with pytest.raises(OutputError, match="decodes to 12 frames, 13 were written"):
        verify_mp4(good, 13, rate, frames[0], frames[-1])
    with pytest.raises(OutputError, match="last frame decodes"):
        verify_mp4(good, 12, rate, frames[0], 255 - frames[-1])
    with pytest.raises(OutputError, match="stored at 20"):
        verify_mp4(good, 12, exact_rate(25.0), frames[0], frames[-1])
