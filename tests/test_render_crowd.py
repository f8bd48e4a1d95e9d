"""The main-job stage's crowd videos, and the render/markers commands."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.camera import CameraRig
from stimuli.figures import Figures, load_figures
from stimuli.pipeline import crowd_videos
from stimuli.render import PALETTE, point_light_markers
from stimuli.video import read_video
from synergy_core.cli import main
from synergy_core.io.c3d import read_c3d

pytestmark = pytest.mark.render  # needs an OpenGL context


def test_crowd_videos_show_every_walker(tmp_path):
    result = crowd_videos(tmp_path, duration_s=2.0, size=(320, 192), fps=30.0)
    figures = Figures.from_run(result["run"]).resampled(30.0)
    assert figures.n_avatars == 3
    rig = CameraRig("follow", viewpoint=70.0, elevation_deg=15.0, follow_smoothing_s=1.0)
    cameras = rig.cameras(figures.positions, figures.fps, 320, 192)
    avatar, _ = read_video(result["avatar_mp4"])
    dots, _ = read_video(result["pointlight_mp4"])
    assert avatar.shape == dots.shape == (figures.n_frames, 192, 320, 3)
    chest = figures.names.index("chest")  # the synthesised walkers have the DeepMimic rig
    markers = point_light_markers(figures)
    for f in (0, figures.n_frames // 2, figures.n_frames - 1):
        for n in range(3):
            col, row = np.floor(cameras[f].project(figures.positions[f, n, chest])).astype(int)
            # the puppet's torso has its avatar's hue, unlike the grey floor and sky
            rgb = avatar[f, row, col].astype(int)
            assert rgb.argmax() == np.argmax(PALETTE[n]), (f, n, rgb)
            assert rgb.max() - rgb.min() > 25, (f, n, rgb)
        px = np.floor(cameras[f].project(markers[f].reshape(-1, 3))).astype(int)
        assert (dots[f, px[:, 1], px[:, 0], 0] > 150).mean() > 0.9  # lossy video


def test_render_and_markers_commands(tmp_path, capsys):
    out = tmp_path / "walk.mp4"
    assert main(["stimuli", "render", "deepmimic:humanoid3d_walk", "--out", str(out),
                 "--size", "96x64", "--fps", "20", "--duration", "0.5"]) == 0  # fmt: skip
    assert "10 frames, 96x64" in capsys.readouterr().out
    assert read_video(out)[0].shape == (10, 64, 96, 3)
    c3d = tmp_path / "walk.c3d"
    assert main(["stimuli", "markers", "deepmimic:humanoid3d_walk", "--out", str(c3d)]) == 0
    markers = read_c3d(c3d)
    expected = point_light_markers(load_figures("deepmimic:humanoid3d_walk"))[:, 0]
    np.testing.assert_allclose(markers.positions, expected, atol=1e-3)  # millimetres
    assert (
        main(["stimuli", "markers", "deepmimic:humanoid3d_walk", "--out", str(tmp_path / "m.txt")])
        == 2
    )
    assert "use a .c3d or .csv" in capsys.readouterr().err
