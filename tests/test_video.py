"""Video files: exact frame count and size, atomic writes, identical decoded frames."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.camera import CameraRig
from stimuli.figures import load_figures
from stimuli.render import Look, render_frames
from stimuli.video import VideoError, read_video, sha256_of, write_mp4, write_png_sequence

pytestmark = pytest.mark.render  # needs an OpenGL context


@pytest.fixture(scope="module")
def walk_frames() -> list[np.ndarray]:
    fig = load_figures("deepmimic:humanoid3d_walk").resampled(25.0)
    return list(render_frames(fig, CameraRig("fixed", viewpoint="side"), 160, 120, Look()))


def test_mp4_read_back_has_the_frames_and_size_written(tmp_path, walk_frames):
    frames = walk_frames[:23]
    info = write_mp4(frames, tmp_path / "walk.mp4", fps=25.0)
    assert (info.frames, info.width, info.height) == (23, 160, 120)
    assert info.duration_s == pytest.approx(23 / 25.0)
    decoded, fps = read_video(info.path)
    assert decoded.shape == (23, 120, 160, 3)
    assert fps == pytest.approx(25.0)
    # lossy, but close to what was rendered
    err = np.abs(decoded.astype(float) - np.stack(frames).astype(float)).mean()
    assert err < 3.0
    assert [p.name for p in tmp_path.iterdir()] == ["walk.mp4"]


def test_identical_inputs_give_identical_files_and_frames(tmp_path, walk_frames):
    a = write_mp4(walk_frames, tmp_path / "a.mp4", fps=25.0)
    b = write_mp4(walk_frames, tmp_path / "b.mp4", fps=25.0)
    assert a.sha256 == b.sha256 == sha256_of(b.path)
    np.testing.assert_array_equal(read_video(a.path)[0], read_video(b.path)[0])
    other = write_mp4(walk_frames[::-1], tmp_path / "c.mp4", fps=25.0)
    assert other.sha256 != a.sha256


def test_rendering_is_deterministic(walk_frames):
    fig = load_figures("deepmimic:humanoid3d_walk").resampled(25.0)
    again = list(render_frames(fig, CameraRig("fixed", viewpoint="side"), 160, 120, Look()))
    np.testing.assert_array_equal(np.stack(again), np.stack(walk_frames))


def test_png_sequence_round_trip(tmp_path, walk_frames):
    info = write_png_sequence(walk_frames[:5], tmp_path / "seq", fps=25.0)
    frames, _ = read_video(info.path)
    np.testing.assert_array_equal(frames, np.stack(walk_frames[:5]))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]


def test_failed_write_leaves_no_file(tmp_path, walk_frames):
    def broken():
        yield from walk_frames[:3]
        raise RuntimeError("renderer crashed")

    with pytest.raises(RuntimeError, match="crashed"):
        write_mp4(broken(), tmp_path / "x.mp4", fps=25.0)
    with pytest.raises(RuntimeError, match="crashed"):
        write_png_sequence(broken(), tmp_path / "seq", fps=25.0)
    assert list(tmp_path.iterdir()) == []


def test_bad_frames_are_refused(tmp_path, walk_frames):
    with pytest.raises(VideoError, match="even width and height"):
        write_mp4([np.zeros((121, 160, 3), np.uint8)], tmp_path / "odd.mp4", fps=25.0)
    with pytest.raises(VideoError, match="frame 1 is 80x60"):
        write_mp4([walk_frames[0], walk_frames[0][:60, :80]], tmp_path / "mixed.mp4", fps=25.0)
    with pytest.raises(VideoError, match="no frames"):
        write_mp4([], tmp_path / "none.mp4", fps=25.0)
    assert list(tmp_path.iterdir()) == []
