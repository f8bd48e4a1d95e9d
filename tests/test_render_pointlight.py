"""Point-light displays: dots where the markers project, and the control conditions."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.camera import CameraRig
from stimuli.figures import load_figures
from stimuli.pointlight import (
    PointLightError,
    apply_condition,
    draw_dots,
    estimate_period,
    invert,
    phase_scramble,
    spatial_scramble,
)
from stimuli.render import Look, RenderError, point_light_markers, render_frames

W, H = 160, 120


@pytest.fixture(scope="module")
def walk():
    fig = load_figures("deepmimic:humanoid3d_walk")
    return fig.repeated(3 * (fig.n_frames - 1) + 1)


def test_dots_cover_projected_markers_and_nothing_else(walk):
    rig = CameraRig("orbit", viewpoint="front", orbit_period_s=2.0)
    look = Look(mode="pointlight", dot_radius_px=2.0)
    frames = np.stack(list(render_frames(walk, rig, W, H, look)))
    markers = point_light_markers(walk)
    assert markers.shape == (walk.n_frames, 1, 13, 3)
    cameras = rig.cameras(walk.positions, walk.fps, W, H)
    yy, xx = np.mgrid[0:H, 0:W]
    for f in np.linspace(0, walk.n_frames - 1, 6).astype(int):
        px = cameras[f].project(markers[f, 0])
        cols, rows = np.floor(px).astype(int).T
        assert (frames[f, rows, cols] >= 250).all()
        dist = np.min(np.hypot(xx[..., None] + 0.5 - px[:, 0], yy[..., None] + 0.5 - px[:, 1]), -1)
        assert (frames[f][dist > 2.0 + 1.0] == 0).all()
        assert frames[f][dist <= 2.0 - 0.5].min() == 255


def test_no_dots_is_black():
    img = draw_dots(np.empty((0, 2)), W, H, 3.0)
    assert img.shape == (H, W, 3) and not img.any()
    # dots off the picture or behind the camera (NaN) draw nothing
    img = draw_dots(np.array([[-50.0, 10.0], [np.nan, np.nan], [W + 9.0, H + 9.0]]), W, H, 3.0)
    assert not img.any()


def test_inverted_is_a_vertical_mirror(walk):
    m = point_light_markers(walk)
    inv = invert(m)
    np.testing.assert_allclose(inv[..., [0, 2]], m[..., [0, 2]])
    np.testing.assert_allclose(inv[..., 1] + m[..., 1], 2 * m[..., 1].mean())
    head, ankle = 0, -1  # labels start with the head and end with an ankle
    assert (inv[:, 0, head, 1] < inv[:, 0, ankle, 1]).all()


def test_spatial_scramble_keeps_local_motion_and_box(walk):
    m = point_light_markers(walk)
    s = spatial_scramble(m, np.random.default_rng(1))
    rel = m - m.mean(axis=2, keepdims=True)
    rel_s = s - m.mean(axis=2, keepdims=True)
    # each dot moves exactly as before, only its mean place changed
    np.testing.assert_allclose(rel_s - rel_s.mean(0), rel - rel.mean(0), atol=1e-12)
    off, off_s = rel.mean(0), rel_s.mean(0)
    assert (off_s >= off.min(axis=1, keepdims=True) - 1e-12).all()
    assert (off_s <= off.max(axis=1, keepdims=True) + 1e-12).all()
    assert np.abs(off_s - off).max() > 0.1


def test_phase_scramble_shifts_each_dot_in_time():
    """Ground truth: dots on sinusoids of known period; the scrambled dot is the same
    sinusoid, advanced by its own lag."""
    fps, P, F = 30.0, 24.0, 80
    rng = np.random.default_rng(5)
    amp, phi = rng.random((1, 1, 6, 3)), 2 * np.pi * rng.random((1, 1, 6, 3))
    drift = np.array([1.0, 0.0, 0.3])

    def markers(t):  # (T,) frames -> (T, 1, 6, 3)
        t = np.asarray(t, float)[:, None, None, None]
        return t / fps * drift + amp * np.sin(2 * np.pi * t / P + phi)

    m = markers(np.arange(F))
    s = phase_scramble(m, np.random.default_rng(9), P)
    lag = np.random.default_rng(9).random((1, 6)) * P
    centre = m.mean(axis=2, keepdims=True)
    for k in range(6):
        tk = np.arange(F) + lag[0, k]
        ahead = markers(tk)
        expected = ahead[:, 0, k] - ahead[:, 0].mean(axis=1) + centre[:, 0, 0]
        np.testing.assert_allclose(s[:, 0, k], expected, atol=0.02)
    assert estimate_period(m, fps) == pytest.approx(P / fps, abs=1.5 / fps)
    with pytest.raises(PointLightError, match="at least one gait cycle"):
        phase_scramble(m[:20], rng, P)


def test_period_of_the_real_walk(walk):
    cycle_s = (walk.n_frames - 1) / 3 / walk.fps
    assert estimate_period(point_light_markers(walk), walk.fps) == pytest.approx(cycle_s, rel=0.05)


@pytest.mark.parametrize("condition", ["upright", "inverted", "spatial", "phase"])
def test_conditions_render_thirteen_dots_reproducibly(walk, condition):
    look = Look(mode="pointlight", condition=condition, dot_radius_px=1.5)
    rig = CameraRig("fixed", viewpoint="side")
    a = np.stack(list(render_frames(walk, rig, W, H, look, seed=3)))
    b = np.stack(list(render_frames(walk, rig, W, H, look, seed=3)))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (walk.n_frames, H, W, 3)
    assert 13 * 4 <= (a[0, ..., 0] > 128).sum() <= 13 * 16  # 13 dots of about 7 pixels
    if condition in ("spatial", "phase"):
        c = np.stack(list(render_frames(walk, rig, W, H, look, seed=4)))
        assert not np.array_equal(a, c)


def test_marker_subset(walk):
    three = ("head", "left_ankle", "right_ankle")
    m = point_light_markers(walk, three)
    full = point_light_markers(walk)
    assert m.shape == (walk.n_frames, 1, 3, 3)
    np.testing.assert_array_equal(m[:, :, 0], full[:, :, 0])  # the head comes first
    look = Look(mode="pointlight", markers=three, dot_radius_px=1.5)
    frame = next(render_frames(walk, CameraRig("fixed", viewpoint="side"), W, H, look))
    assert 3 * 4 <= (frame[..., 0] > 128).sum() <= 3 * 16
    with pytest.raises(RenderError, match="unknown point-light marker.*nose"):
        point_light_markers(walk, ("head", "nose"))


def test_unknown_condition():
    with pytest.raises(PointLightError, match="unknown point-light condition"):
        apply_condition(np.zeros((5, 1, 3, 3)), "blurred", np.random.default_rng(), 30.0)
