"""The picture matches the motion: rendered puppets cover the projected joints."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.backend import BackendError, missing_packages, select_platform
from stimuli.camera import CameraRig, Projection, look_at
from stimuli.figures import Figures, load_figures
from stimuli.render import Look, RenderError, render_frames

pytestmark = pytest.mark.render

W, H = 160, 120


@pytest.fixture(scope="module")
def walk() -> Figures:
    """The DeepMimic walk cycle, looped to two cycles."""
    fig = load_figures("deepmimic:humanoid3d_walk")
    return fig.repeated(2 * fig.n_frames - 1)


def _background(look: Look) -> np.ndarray:
    return np.round(np.asarray(look.background) * 255).astype(int)


@pytest.mark.parametrize("kind", ["perspective", "orthographic"])
def test_projection_matrix_is_pyrenders(kind):
    proj = Projection(kind, yfov=0.7, ymag=1.3)
    cam = proj.pyrender_camera(W, H)
    np.testing.assert_allclose(proj.matrix(W, H), cam.get_projection_matrix(W, H), atol=1e-12)


@pytest.mark.parametrize(
    "rig",
    [
        CameraRig("fixed", viewpoint="side"),
        CameraRig("orbit", viewpoint="front", orbit_period_s=1.0, elevation_deg=25),
        CameraRig("follow", viewpoint=30, projection=Projection("orthographic")),
    ],
    ids=["fixed", "orbit", "follow-ortho"],
)
def test_puppet_covers_projected_joints(walk, rig):
    look = Look(floor=False)
    frames = np.stack(list(render_frames(walk, rig, W, H, look)))
    assert frames.shape == (walk.n_frames, H, W, 3)
    cameras = rig.cameras(walk.positions, walk.fps, W, H)
    bg = _background(look)
    checked = 0
    for f in np.linspace(0, walk.n_frames - 1, 5).astype(int):
        px = cameras[f].project(walk.positions[f, 0])  # (J, 3) -> (J, 2)
        cols, rows = np.floor(px).astype(int).T
        inside = (cols >= 0) & (cols < W) & (rows >= 0) & (rows < H)
        assert inside.all(), "the rig must keep every joint in the picture"
        body = np.abs(frames[f, rows, cols].astype(int) - bg).max(axis=1)
        assert (body > 20).all(), f"frame {f}: joints {np.flatnonzero(body <= 20)} not covered"
        checked += len(rows)
        # far from every joint (more than the thickest capsule) the picture is background
        yy, xx = np.mgrid[0:H, 0:W]
        dist = np.min(np.hypot(xx[..., None] + 0.5 - px[:, 0], yy[..., None] + 0.5 - px[:, 1]), -1)
        scale = np.linalg.norm(px[walk.names.index("head")] - px[0])  # pixels per ~0.6 m
        far = dist > 0.6 * scale
        assert far.any()
        assert (np.abs(frames[f][far].astype(int) - bg).max(axis=1) <= 2).all()
    assert checked == 5 * walk.positions.shape[2]


def test_empty_view_is_background_only(walk):
    """A camera turned away from the figures sees the background and nothing else."""
    look = Look(floor=False)

    class Away(CameraRig):
        def poses(self, positions, fps, width, height):
            centre = positions[0, 0, 0]
            eye = centre + np.array([0.0, 0.0, 3.0])
            return np.broadcast_to(look_at(eye, eye + [0.0, 0.0, 1.0]), (len(positions), 4, 4))

    frames = np.stack(list(render_frames(walk.repeated(3), Away(), W, H, look)))
    assert (frames.astype(int) == _background(look)).all()


@pytest.mark.parametrize("antialias, supersample", [("none", 1), ("msaa", 2)])
def test_each_avatar_has_its_colour(walk, antialias, supersample):
    pos = np.concatenate([walk.positions, walk.positions + [0.0, 0.0, 1.2]], axis=1)
    crowd = Figures(pos, walk.parents, walk.names, walk.fps)
    look = Look(
        colours=((1.0, 0.1, 0.1), (0.1, 0.1, 1.0)),
        floor=False,
        antialias=antialias,
        supersample=supersample,
    )
    rig = CameraRig("fixed", viewpoint="front", elevation_deg=0.0)
    frames = list(render_frames(crowd, rig, W, H, look))
    cam = rig.cameras(crowd.positions, crowd.fps, W, H)[1]
    chest = walk.names.index("chest")
    for avatar, (strong, weak) in enumerate([(0, 2), (2, 0)]):
        col, row = np.floor(cam.project(crowd.positions[1, avatar, chest])).astype(int)
        rgb = frames[1][row, col].astype(int)
        assert rgb[strong] > rgb[weak] + 40, f"avatar {avatar} at ({col}, {row}) is {rgb}"


def test_bad_settings_name_the_problem():
    with pytest.raises(RenderError, match="spatial"):
        Look(mode="avatar", condition="spatial")
    with pytest.raises(RenderError, match="mode"):
        Look(mode="stick")
    with pytest.raises(BackendError, match="unknown OpenGL platform"):
        missing_packages("glx")


def test_backend_is_chosen_and_cannot_switch():
    assert select_platform() in ("egl", "osmesa")
    assert missing_packages(select_platform()) == []
    other = "osmesa" if select_platform() == "egl" else "egl"
    if missing_packages(other):
        with pytest.raises(BackendError, match="missing system packages"):
            select_platform(other)
    else:
        import OpenGL.GL  # noqa: F401  (bound to the chosen platform, whatever ran before)

        with pytest.raises(BackendError, match="already imported"):
            select_platform(other)


@pytest.mark.parametrize("clip", ["walker/0walk_forward", "walker/turn_left0", "humanoid3d_run"])
def test_looped_cycles_join_without_jumps(clip):
    fig = load_figures(f"deepmimic:{clip}")
    P = fig.period_frames()
    looped = fig.repeated(6 * P + 1)
    assert looped.n_frames == 6 * P + 1
    np.testing.assert_allclose(looped.positions[:P], fig.positions[:P], atol=1e-12)
    step = np.abs(np.diff(looped.positions[:, 0], axis=0)).max(axis=(1, 2))
    inside = np.abs(np.diff(fig.positions[:, 0], axis=0)).max()
    assert step[P - 1 :: P].max() <= 1.5 * inside  # the joins are ordinary frame steps
    # every cycle is the first one moved rigidly: equal chords, equal turns between them
    starts = looped.positions[::P, 0, 0][:, [0, 2]]
    chords = np.diff(starts, axis=0)
    np.testing.assert_allclose(np.linalg.norm(chords, axis=1), np.linalg.norm(chords[0]), rtol=1e-9)
    turns = np.diff(np.unwrap(np.arctan2(chords[:, 1], chords[:, 0])))
    np.testing.assert_allclose(turns, turns[0], atol=1e-9)
    assert (abs(turns[0]) > 0.3) == ("turn" in clip)  # a turning cycle walks a circle


def test_follow_camera_keeps_a_runner_centred():
    run = load_figures("deepmimic:humanoid3d_run")
    run = run.repeated(4 * run.period_frames())  # about 3 s, 7 m
    rig = CameraRig("follow", viewpoint="side", follow_smoothing_s=0.5)
    cams = rig.cameras(run.positions, run.fps, W, H)
    centre = run.positions.mean(axis=2)[:, 0]  # (F, 3)
    x = np.array([c.project(p)[0] for c, p in zip(cams, centre, strict=True)])
    assert np.abs(x - W / 2).max() < 0.1 * W
