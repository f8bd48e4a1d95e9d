"""The smooth skinned body, the ground grid, a scenario's columns and goals, the
framing camera, and the biological-motion options of the render and batch commands."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import stimuli.batch as batch
from stimuli.bench import crowd_of
from stimuli.camera import CameraRig
from stimuli.design import load_design
from stimuli.figures import Figures, load_figures
from stimuli.render import Look, render_frames
from stimuli.scene import COLUMN_COLOUR, Layout
from stimuli.skin import SmoothBody, body_chains
from stimuli.video import read_video
from synergy_core.cli import main
from synergy_core.errors import ConfigError
from synergy_core.io.datasets import load_dataset

pytestmark = pytest.mark.render

W, H = 200, 150


@pytest.fixture(scope="module")
def rigs() -> dict[str, Figures]:
    """Three rigs: DeepMimic, the walk take's (end sites), and test3's (pelvis spurs)."""
    takes = load_dataset("walk-take", clips=["test", "test3"])
    out = {"deepmimic": load_figures("deepmimic:walker/0walk_forward")}
    for name in ("test", "test3"):
        fig = Figures.from_motions([takes[name]])
        out[name] = Figures(fig.positions[::10][:60], fig.parents, fig.names, fig.fps / 10)
    return out


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (P,) of points (P, 3) to the nearest of the segments a-b (S, 3)."""
    d = b - a
    u = np.einsum("psi,si->ps", points[:, None] - a, d) / np.maximum(np.sum(d * d, 1), 1e-12)
    near = a + np.clip(u, 0, 1)[..., None] * d
    return np.linalg.norm(points[:, None] - near, axis=-1).min(axis=1)


@pytest.mark.parametrize("rig", ["deepmimic", "test", "test3"])
def test_smooth_body_is_closed_outward_and_has_no_spurs(rigs, rig):
    fig = rigs[rig]
    rest = fig.positions[0, 0]
    chains = body_chains(fig.parents, fig.names, rest)
    used = {j for joints, _, _ in chains for j in joints}
    ignored = {fig.names[j] for j in range(len(fig.names)) if j not in used}
    # end sites that are not limbs (the pelvis spurs of test3) and zero-length end sites
    # are ignored; every anatomical limb joint is skinned
    expected = {"deepmimic": set(), "test3": {"spine", "pelvis.L", "pelvis.L_end", "pelvis.R",
                                              "pelvis.R_end"},
                "test": {"LeftToe_end", "RightToe_end", "Head_end", "LeftHand_end",
                         "RightHand_end"}}  # fmt: skip
    assert ignored == expected[rig]
    body = SmoothBody.from_rest(fig.parents, fig.names, rest)
    bones = [(j0, j1) for joints, _, _ in chains
             for j0, j1 in zip(joints[:-1], joints[1:], strict=True)]  # fmt: skip
    a, b = (np.array([bone[i] for bone in bones]) for i in (0, 1))
    faces = body.faces(1)
    for f in (0, fig.n_frames // 2):
        v, n = body.vertices(fig.positions[f])
        # nothing sticks out: every vertex is within the thickest radius of a skinned bone
        dist = _segment_distance(v.astype(float), fig.positions[f, 0, a], fig.positions[f, 0, b])
        assert dist.max() <= body.max_radius + 1e-5
        # closed: an edge used by one face only has zero length (the caps' poles)
        e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
        edges, count = np.unique(e, axis=0, return_counts=True)
        assert set(count) <= {1, 2}
        lone = edges[count == 1]
        assert np.linalg.norm(v[lone[:, 0]] - v[lone[:, 1]], axis=1).max() < 1e-6
        # faces wind outwards (area-weighted, the inside of sharply bent joints aside)
        p, q, r = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
        cross = np.cross(q - p, r - p)
        out = np.einsum("ij,ij->i", cross, n[faces].sum(axis=1)) > 0
        area = np.linalg.norm(cross, axis=1)
        assert area[out].sum() > 0.97 * area.sum()
    # proportions come from the skeleton: a rig at 0.6 scale is the same body at 0.6 scale
    small = SmoothBody.from_rest(fig.parents, fig.names, 0.6 * rest)
    np.testing.assert_allclose(small.vertices(0.6 * fig.positions[5])[0],
                               0.6 * body.vertices(fig.positions[5])[0], atol=1e-5)  # fmt: skip


def test_smooth_body_covers_the_limb_joints_of_every_rig(rigs):
    rig = CameraRig("fixed", viewpoint="side", framing="fit")
    look = Look(floor=False, body="smooth")
    bg = np.round(np.asarray(look.background) * 255).astype(int)
    for name, fig in rigs.items():
        frame = next(render_frames(fig, rig, W, H, look))
        cam = rig.cameras(fig.positions, fig.fps, W, H)[0]
        chains = body_chains(fig.parents, fig.names, fig.positions[0, 0])
        joints = sorted({j for c in chains for j in c[0]})
        cols, rows = np.floor(cam.project(fig.positions[0, 0, joints])).astype(int).T
        assert ((cols >= 0) & (cols < W) & (rows >= 0) & (rows < H)).all(), name
        assert (np.abs(frame[rows, cols].astype(int) - bg).max(axis=1) > 20).all(), name


def test_ground_grid_shows_two_tones_and_a_treadmill_belt_moves_it():
    walk = load_figures("deepmimic:walker/0walk_forward")
    rig = CameraRig("fixed", viewpoint="side", elevation_deg=20.0, framing="fit")
    plain = next(render_frames(walk, rig, W, H, Look(ground="plain")))
    grid = next(render_frames(walk, rig, W, H, Look(ground="grid")))
    floor = slice(int(0.85 * H), H)

    def spread(img):  # of the grey (floor) pixels
        px = img[floor].reshape(-1, 3).astype(int)
        grey = px[np.ptp(px, axis=1) < 12, 0]
        return np.percentile(grey, 90) - np.percentile(grey, 10)

    assert spread(plain) < 5 and spread(grid) > 25
    belt = np.zeros((walk.n_frames, 3))
    belt[:, 0] = 0.5  # half a tile
    moved = next(render_frames(walk, rig, W, H, Look(), belt=belt))
    assert np.abs(moved[floor].astype(int) - grid[floor]).max() > 25


def test_columns_goals_and_zone_are_drawn():
    walk = load_figures("deepmimic:walker/0walk_forward")
    layout = Layout(
        columns=np.array([[-2.0, 1.0], [2.0, 1.5]]),
        column_radii=np.array([0.4, 0.3]),
        goals=np.array([[0.5, -1.5]]),
        zones=np.array([[-3.0, 3.0, -3.0, 3.0]]),
    )
    rig = CameraRig("fixed", viewpoint="front", elevation_deg=35.0, distance=9.0)
    look = Look(colours=((0.1, 0.2, 0.9),))
    frame = next(render_frames(walk, rig, W, H, look, layout=layout))
    cam = rig.cameras(walk.positions, walk.fps, W, H)[0]
    for x, z in layout.columns:
        col, row = np.floor(cam.project(np.array([x, 1.6, z]))).astype(int)
        rgb = frame[row, col].astype(int)
        ratio = COLUMN_COLOUR[0] / COLUMN_COLOUR[2]
        assert rgb[0] > rgb[2] + 15 and abs(rgb[0] / rgb[2] - ratio) < 0.4
    col, row = np.floor(cam.project(np.array([0.5, 0.0, -1.5]))).astype(int)
    rgb = frame[row, col].astype(int)
    assert rgb[2] > rgb[0] + 60  # the goal disc in its avatar's colour
    col, row = np.floor(cam.project(np.array([-1.0, 0.0, 2.97]))).astype(int)
    rgb = frame[row, col].astype(int)
    assert rgb.max() < 150 and rgb[2] > rgb[0] + 10  # the zone's dark blue outline
    shipped = Layout.from_scenario("columns-50")
    assert shipped.columns.shape == (8, 2) and shipped.goals.shape == (50, 2)


def test_framing_camera_keeps_every_avatar_and_fills_half_the_width():
    crowd = crowd_of(load_figures("deepmimic:humanoid3d_walk"), 9, spacing_m=1.5)
    crowd = crowd.repeated(60)
    for kind in ("follow", "fixed"):
        rig = CameraRig(kind, viewpoint=30.0, elevation_deg=15.0, framing="fit")
        cams = rig.cameras(crowd.positions, crowd.fps, 320, 180)
        widths = []
        for f in range(crowd.n_frames):
            px = cams[f].project(crowd.positions[f].reshape(-1, 3))
            assert (px[:, 0] >= 0).all() and (px[:, 0] < 320).all(), (kind, f)
            assert (px[:, 1] >= 0).all() and (px[:, 1] < 180).all(), (kind, f)
            widths.append(np.ptp(px[:, 0]) / 320)
        if kind == "follow":  # a fixed camera frames the whole path instead
            assert min(widths) >= 0.5
        sphere = CameraRig(kind, viewpoint=30.0, elevation_deg=15.0).cameras(
            crowd.positions, crowd.fps, 320, 180)[0].project(crowd.positions[0].reshape(-1, 3))
        assert np.ptp(sphere[:, 0]) / 320 < min(widths)  # the old framing was farther


def test_render_command_options(tmp_path, capsys):
    monitor = tmp_path / "lab.toml"
    monitor.write_text("[monitor]\nwidth_cm = 40\ndistance_cm = 60\nresolution = [1280, 720]\n")
    base = ["stimuli", "render", "deepmimic:walker/0walk_forward", "--size", "96x64",
            "--fps", "20", "--duration", "0.5"]  # fmt: skip
    assert main([*base[:3], "--out", str(tmp_path / "cycle.mp4"), "--size", "96x64",
                 "--fourier-out", str(tmp_path / "w.bml")]) == 0  # fmt: skip
    assert "Fourier walker, 8 harmonics, period 1.2" in capsys.readouterr().out
    runs = {
        "tread.mp4": ["--treadmill", "--azimuth", "90"],
        "life.mp4": ["--mode", "pointlight", "--lifetime", "3", "--dots", "6",
                     "--monitor", str(monitor), "--dot-deg", "0.4", "--dot-luminance", "50"],
        "mask.mp4": ["--mode", "pointlight", "--mask", "random", "--mask-dots", "20",
                     "--treadmill"],
    }  # fmt: skip
    for name, extra in runs.items():
        assert main([*base, "--out", str(tmp_path / name), *extra]) == 0, name
        assert read_video(tmp_path / name)[0].shape == (10, 64, 96, 3)
    assert main([*base[:2], str(tmp_path / "w.bml"), "--out", str(tmp_path / "bml.mp4"),
                 "--size", "96x64", "--mode", "pointlight"]) == 0  # fmt: skip
    bad = [(["--lifetime", "3"], "--lifetime needs --mode pointlight"),
           (["--mode", "pointlight", "--dot-deg", "0.3"], "need --monitor")]  # fmt: skip
    for extra, message in bad:
        assert main([*base, "--out", str(tmp_path / "bad.mp4"), *extra]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "bad.mp4").exists()


DESIGN = """
[design]
name = "biomotion"
seed = 3

[render]
width = 96
height = 64
fps = 20
duration_s = 0.5
shadows = false
antialias = "none"

[factors]
source = ["original"]
style = ["walk"]
display = ["pointlight"]
treadmill = [false, true]
azimuth = [-90, 90]
lifetime = [0, 3]
mask = ["none", "scrambled"]
monitor = ["lab.toml"]
dot_deg = [0.5]

[styles]
walk = "deepmimic:walker/0walk_forward"
"""


def test_batch_crosses_the_biomotion_factors(tmp_path):
    (tmp_path / "lab.toml").write_text(
        "[monitor]\nwidth_cm = 40\ndistance_cm = 60\nresolution = [1280, 720]\n"
    )
    path = tmp_path / "design.toml"
    path.write_text(DESIGN)
    design = load_design(path)
    cells = design.cells()
    assert len(cells) == 16
    assert len({c.filename(".mp4") for c in cells}) == 16
    keep = [c for c in cells if c.azimuth == 90 and c.treadmill]  # render 4 of them
    out = tmp_path / "out"
    out.mkdir()
    rows = [batch.render_cell(design, c, out) for c in keep]
    manifest = pd.DataFrame(rows)
    for factor in ("treadmill", "azimuth", "lifetime", "mask", "monitor", "dot_deg"):
        assert factor in batch.COLUMNS and factor in manifest.columns
    assert set(manifest["lifetime"]) == {0, 3} and set(manifest["mask"]) == {"none", "scrambled"}
    for row in rows:
        frames, _ = read_video(out / row["path"])
        assert frames.shape == (10, 64, 96, 3)
    path.write_text(DESIGN.replace('display = ["pointlight"]', 'display = ["avatar"]'))
    with pytest.raises(ConfigError, match="factors.lifetime.*point-light"):
        load_design(path)
    path.write_text(DESIGN.replace('monitor = ["lab.toml"]\n', ""))
    with pytest.raises(ConfigError, match="factors.dot_deg.*monitor"):
        load_design(path)
