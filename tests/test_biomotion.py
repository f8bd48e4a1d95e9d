"""Biological-motion stimuli: treadmill, azimuth, limited lifetime, masks, visual angle,
Fourier walkers; pixel tests on the real DeepMimic walk."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from stimuli.camera import CameraRig
from stimuli.figures import Figures, load_figures
from stimuli.fourier import encode, figures_of, harmonic_errors, read_fourier
from stimuli.lifetime import LIMBS, LimitedLifetime
from stimuli.masks import Mask, mask_region
from stimuli.monitor import Monitor, load_monitor
from stimuli.placement import treadmill
from stimuli.render import Look, point_light_dots, point_light_markers, render_frames
from synergy_core.body.markers import point_light_set
from synergy_core.errors import ConfigError

pytestmark = pytest.mark.render

W, H = 200, 150


@pytest.fixture(scope="module")
def walk() -> Figures:
    """The DeepMimic straight walk, looped to three cycles (about 3.8 s, 4 m)."""
    fig = load_figures("deepmimic:walker/0walk_forward")
    return fig.repeated(3 * fig.period_frames())


@pytest.fixture(scope="module")
def labels(walk) -> tuple[str, ...]:
    return point_light_set(walk.skeleton()).labels


def _blobs(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroids (B, 2) in pixels (x, y) and coverage areas (B,) of the lit blobs."""
    lum = frame[..., 0].astype(float) / 255.0
    lab, n = ndimage.label(lum > 0)
    idx = np.arange(1, n + 1)
    cy, cx = np.array(ndimage.center_of_mass(lum, lab, idx)).T
    return np.stack([cx + 0.5, cy + 0.5], axis=1), ndimage.sum(lum, lab, idx)


def test_treadmill_pelvis_stays_while_the_feet_move(walk):
    in_place, belt = treadmill(walk.positions)
    tread = Figures(in_place, walk.parents, walk.names, walk.fps)
    rig = CameraRig("fixed", viewpoint="side", elevation_deg=0.0, framing="fit")
    look = Look(mode="pointlight", dot_radius_px=1.5)
    frames = np.stack(list(render_frames(tread, rig, W, H, look)))
    cams = rig.cameras(tread.positions, tread.fps, W, H)
    pelvis = np.array([c.project(p[0, 0]) for c, p in zip(cams, tread.positions, strict=True)])
    markers = point_light_markers(tread)[:, 0]
    hips = np.array([c.project(m[[7, 8]]).mean(0) for c, m in zip(cams, markers, strict=True)])
    ankles = np.array([c.project(m[[11, 12]]) for c, m in zip(cams, markers, strict=True)])
    assert np.ptp(pelvis[:, 0]) < 0.5  # the root is fixed: well under a pixel
    assert np.ptp(hips[:, 0]) < 4.0  # the hip dots sway a few pixels at most
    assert np.ptp(ankles[..., 0], axis=0).min() > 25.0  # each foot swings over 25 px
    # the picture shows it: hip and ankle dots are lit where they project
    for f in range(0, tread.n_frames, 9):
        for x, y in np.concatenate([hips[f : f + 1], ankles[f]]):
            patch = frames[f, int(y) - 2 : int(y) + 3, int(x) - 2 : int(x) + 3, 0]
            assert patch.max() > 200, (f, x, y)
    # seen from the ground (world minus belt), the motion is the original, turned
    heading = np.arctan2(*(walk.positions[-1, 0, 0] - walk.positions[0, 0, 0])[[0, 2]])
    c, s = np.cos(-heading), np.sin(-heading)
    ground = in_place - belt[:, None, None, :]
    rel = walk.positions - walk.positions[0, 0, 0] * [1, 0, 1]
    turned = np.stack([c * rel[..., 0] + s * rel[..., 2], rel[..., 1],
                       -s * rel[..., 0] + c * rel[..., 2]], axis=-1)  # fmt: skip
    np.testing.assert_allclose(ground - ground[0, 0, 0] * [1, 0, 1], turned, atol=1e-9)


@pytest.mark.parametrize("azimuth, direction", [(90.0, 1), (-90.0, -1)])
def test_azimuth_sets_the_walking_direction_on_screen(walk, azimuth, direction):
    from stimuli.options import place_camera

    rig = place_camera(CameraRig("fixed", elevation_deg=0.0), azimuth, None)
    cams = rig.cameras(walk.positions, walk.fps, W, H)
    x0 = cams[0].project(walk.positions[0, 0, 0])[0]
    x1 = cams[-1].project(walk.positions[-1, 0, 0])[0]
    assert direction * (x1 - x0) > 0.5 * W


def test_limited_lifetime_dots_lie_on_the_limbs_and_live_L_frames(walk, labels):
    L, n, radius = 4, 10, 2.0
    look = Look(mode="pointlight", dot_radius_px=radius, lifetime_frames=L, n_dots=n)
    rig = CameraRig("fixed", viewpoint="side", framing="fit")
    frames = list(render_frames(walk, rig, W, H, look, seed=11))
    cams = rig.cameras(walk.positions, walk.fps, W, H)
    markers = point_light_markers(walk)[:, 0]
    a = np.array([labels.index(p) for p, _ in LIMBS])
    b = np.array([labels.index(q) for _, q in LIMBS])
    for f in range(0, walk.n_frames, 7):
        px = cams[f].project(markers[f])
        p, q = px[a], px[b]  # limb ends (8, 2)
        centres, areas = _blobs(frames[f])
        assert 1 <= len(centres) <= n and abs(areas.sum() / (np.pi * radius**2) - n) < 0.5 * n
        d = q - p
        u = np.clip(np.einsum("bki,ki->bk", centres[:, None] - p, d) / np.sum(d * d, 1), 0, 1)
        dist = np.linalg.norm(centres[:, None] - (p + u[..., None] * d), axis=-1).min(axis=1)
        assert (dist < radius).all(), (f, dist)
    # every life that starts and ends inside the clip lasts exactly L frames, at one place
    life = LimitedLifetime(n, L, seed=11)
    lengths = np.array([np.linalg.norm(markers[:, j] - markers[:, i], axis=-1).mean()
                        for i, j in zip(a, b, strict=True)])  # fmt: skip
    seg, frac, lives = life.places(np.arange(walk.n_frames), lengths)
    for k in range(n):
        change = np.flatnonzero(np.diff(lives[:, 0, k])) + 1
        runs = np.diff(change)
        assert (runs == L).all() and len(runs) >= walk.n_frames // L - 2
        for start, stop in zip(change[:-1], change[1:], strict=True):
            assert len(set(seg[start:stop, 0, k])) == 1 and np.ptp(frac[start:stop, 0, k]) == 0
    # about n / L dots are reborn each frame (ages staggered), and any frame is computable
    reborn = (np.diff(lives[:, 0], axis=0) > 0).sum(axis=1)
    assert abs(reborn.mean() - n / L) < 0.5
    dots = point_light_dots(walk, look, seed=11)
    one = point_light_dots(walk, look, seed=11, frames=np.array([17]))
    np.testing.assert_allclose(one[0], dots[17], atol=1e-12)


def test_mask_dots_follow_marker_trajectories(walk):
    markers = point_light_markers(walk)
    mask = Mask("scrambled", 40, seed=5)
    xyz = mask.positions(markers, walk.fps)
    draws = mask.draws(markers.shape[2], 1)
    rel = markers[:, 0] - markers[:, 0].mean(axis=1, keepdims=True)
    for k in range(40):
        track = rel[:, draws["marker"][k]]
        np.testing.assert_allclose(xyz[:, k] - xyz[0, k], track - track[0], atol=1e-12)
    region = mask_region(markers)
    mean = xyz.mean(axis=0)
    assert ((mean >= region[0]) & (mean <= region[1])).all()
    # rendered: the walker's 13 dots plus the mask's, each lit where it projects
    look = Look(mode="pointlight", dot_radius_px=1.5, mask="scrambled", mask_dots=40)
    rig = CameraRig("fixed", viewpoint="side", framing="fit")
    frames = list(render_frames(walk, rig, W, H, look, seed=5))
    cams = rig.cameras(walk.positions, walk.fps, W, H)
    dots = point_light_dots(walk, look, seed=5)
    assert dots.shape == (walk.n_frames, 13 + 40, 3)
    np.testing.assert_allclose(dots[:, 13:], xyz, atol=1e-12)
    for f in (0, 30, 60):
        px = cams[f].project(dots[f])
        ok = (px[:, 0] >= 0) & (px[:, 0] < W) & (px[:, 1] >= 0) & (px[:, 1] < H)
        cols, rows = np.floor(px[ok]).astype(int).T
        assert (frames[f][rows, cols, 0] >= 128).all()
    # random-motion mask: straight lines at the dots' mean speed, reproducible by seed
    rnd = Mask("random", 30, seed=5).positions(markers, walk.fps)
    step = np.linalg.norm(np.diff(rnd, axis=0), axis=-1)
    speed = np.median(step) * walk.fps
    local = np.linalg.norm(np.diff(markers - markers.mean(2, keepdims=True), axis=0), axis=-1)
    assert speed == pytest.approx(local.mean() * walk.fps, rel=1e-6)
    np.testing.assert_array_equal(rnd, Mask("random", 30, seed=5).positions(markers, walk.fps))
    assert not np.array_equal(rnd, Mask("random", 30, seed=6).positions(markers, walk.fps))


@pytest.mark.parametrize("deg", [0.25, 1.0])
def test_dot_size_in_degrees_of_visual_angle(tmp_path, walk, deg):
    path = tmp_path / "monitor.toml"
    path.write_text("[monitor]\nwidth_cm = 53.0\ndistance_cm = 57.0\n"
                    "resolution = [1920, 1080]\ngamma = 2.2\nmax_luminance_cd_m2 = 120.0\n")
    monitor = load_monitor(path)
    assert monitor == Monitor(53.0, 57.0, (1920, 1080), 2.2, 120.0, 0.0, "monitor")
    look = Look(mode="pointlight", markers=("head",), dot_radius_px=monitor.deg_to_px(deg) / 2,
                dot_level=monitor.level_of(60.0))  # fmt: skip
    frame = next(render_frames(walk, CameraRig("fixed", viewpoint="side"), W, H, look))
    _, areas = _blobs(frame)
    assert len(areas) == 1
    level = frame.max()
    assert level == round(255 * 0.5 ** (1 / 2.2))  # 60 of 120 cd/m^2 through gamma 2.2
    diameter_px = 2.0 * np.sqrt(areas[0] * 255.0 / level / np.pi)
    size_cm = diameter_px / monitor.px_per_cm
    measured = np.degrees(2 * np.arctan(size_cm / (2 * monitor.distance_cm)))  # DESIGN.md 7
    assert measured == pytest.approx(deg, rel=0.04)


def test_monitor_errors_name_the_key(tmp_path):
    path = tmp_path / "m.toml"
    for body, key in [("width_cm = 0\ndistance_cm = 57\nresolution = [800, 600]", "width_cm"),
                      ("width_cm = 50\nresolution = [800, 600]", "distance_cm"),
                      ("width_cm = 50\ndistance_cm = 57\nresolution = [800]", "resolution"),
                      ("width_cm = 50\ndistance_cm = 57\nresolution = [8, 6]\nsize = 2", "size")]:
        path.write_text("[monitor]\n" + body + "\n")  # fmt: skip
        with pytest.raises(ConfigError, match=key):
            load_monitor(path)


def _synthesised_straight_markers():
    """One cycle of the straight walk reconstructed by a learned 3-synergy model, in place."""
    from synth_support import gait_model

    from synergy_core.body.gait import angles_to_motion

    model = gait_model()
    dof = model.reconstruct("straight")  # (T, D), one cycle
    period = float(model.period_s[model.style_index("straight")])
    fps = dof.shape[0] / period
    motion = angles_to_motion(dof, model.skeleton, fps, labels=list(model.dof_labels))
    fig = Figures.from_motions([motion])
    return point_light_markers(fig)[:, 0], fps, period, model.sources.shape[0]


def test_fourier_round_trip_and_error_table(tmp_path, labels):
    cycle = load_figures("deepmimic:walker/0walk_forward")  # one recorded cycle
    in_place = treadmill(cycle.positions)[0]
    recorded = point_light_markers(Figures(in_place, cycle.parents, cycle.names, cycle.fps))[:, 0]
    period = cycle.period_frames() / cycle.fps
    most = (cycle.period_frames() - 1) // 2
    table = harmonic_errors(recorded, cycle.fps, period, labels, [1, 2, 4, 8, most])
    assert table[-1]["max_mm"] < 1.0  # enough harmonics: within 1 mm
    assert [r["rms_mm"] for r in table] == sorted(r["rms_mm"] for r in table)[::-1]
    synth, fps, s_period, n_synergies = _synthesised_straight_markers()
    s_most = (synth.shape[0] - 1) // 2
    s_table = harmonic_errors(synth, fps, s_period, labels, [1, 2, 4, 8, s_most])
    assert s_table[-1]["max_mm"] < 1.0
    assert [r["rms_mm"] for r in s_table] == sorted(r["rms_mm"] for r in s_table)[::-1]
    assert n_synergies == 3
    # write, read back, play
    walker = encode(recorded, cycle.fps, period, most, labels)
    path = walker.write(tmp_path / "walk.bml")
    back = read_fourier(path)
    assert back.labels == labels and back.n_harmonics == most
    t = np.arange(cycle.period_frames()) / cycle.fps
    np.testing.assert_allclose(back.markers(t), recorded, atol=1e-3)
    played = load_figures(path)  # one period at 60 fps, markers as a stick figure
    assert played.n_frames == round(period * 60)
    np.testing.assert_allclose(point_light_markers(played)[:, 0],
                               back.markers(np.arange(played.n_frames) / 60.0), atol=1e-12)
    assert figures_of(back).names[:3] == ("pelvis", "neck", "head")
    frames = list(render_frames(played, CameraRig("fixed", viewpoint="side"), W, H,
                                Look(mode="pointlight", dot_radius_px=1.5)))  # fmt: skip
    assert len(_blobs(frames[0])[0]) >= 10


def test_occlusion_hides_far_side_dots_in_a_side_view(walk):
    look = Look(mode="pointlight", dot_radius_px=1.5, occlusion=True)
    rig = CameraRig("fixed", viewpoint="side", elevation_deg=0.0, framing="fit")
    dots = point_light_dots(walk, look, eyes=rig.poses(walk.positions, walk.fps, W, H)[:, :3, 3])
    hidden = np.isnan(dots[..., 0])  # (F, 13)
    assert 0.2 < hidden.any(axis=1).mean() and hidden.sum(axis=1).max() <= 6
    eye = rig.poses(walk.positions, walk.fps, W, H)[0, :3, 3]
    markers = point_light_markers(walk)[:, 0]
    root = np.linalg.norm(walk.positions[:, 0, :1] - eye, axis=-1)
    far = np.linalg.norm(markers - eye, axis=-1) > root
    assert far[hidden].mean() > 0.8  # mostly the far side (a near hip behind the near arm)
    frames = list(render_frames(walk, rig, W, H, look))
    plain = list(render_frames(walk, rig, W, H, Look(mode="pointlight", dot_radius_px=1.5)))
    f = int(np.argmax(hidden.sum(axis=1)))
    assert (frames[f][..., 0] > 128).sum() < (plain[f][..., 0] > 128).sum()


def test_fifteen_marker_set_on_the_real_walk(tmp_path, walk):
    """``--markers 15`` (Troje's 15): the 13 plus the neck between the shoulders and the
    head and the pelvis between the hips; rendered as 15 separate dots in a front view;
    the batch factor ``markers`` and the CLI name a bad set."""
    from stimuli.biofactors import biomotion_levels
    from synergy_core.body.markers import MARKER_SETS, MarkerError, marker_labels
    from synergy_core.cli import build_parser

    fifteen = marker_labels("15")
    assert marker_labels("13") is None and fifteen == MARKER_SETS["15"] and len(fifteen) == 15
    m15, m13 = point_light_markers(walk, fifteen)[:, 0], point_light_markers(walk)[:, 0]
    assert m15.shape == (walk.n_frames, 15, 3)
    keep = [i for i, label in enumerate(fifteen) if label not in ("neck", "pelvis")]
    np.testing.assert_array_equal(m15[:, keep], m13)  # the 13 unchanged, in order
    head, neck, pelvis = m15[:, 0], m15[:, 1], m15[:, 8]
    shoulders, hips = m15[:, 2:4].mean(axis=1), m15[:, 9:11].mean(axis=1)
    assert np.all((neck[:, 1] > shoulders[:, 1] - 0.05) & (neck[:, 1] < head[:, 1]))
    assert np.all(np.linalg.norm(neck - shoulders, axis=1) < 0.15)
    assert np.all(np.linalg.norm(pelvis - hips, axis=1) < 0.1)
    assert marker_labels("head,neck,pelvis") == ("head", "neck", "pelvis")
    with pytest.raises(MarkerError, match="tail"):
        marker_labels("head,tail")
    look = Look(mode="pointlight", dot_radius_px=1.0, markers=fifteen)
    rig = CameraRig("fixed", viewpoint="front", framing="fit")
    frame = next(render_frames(walk, rig, 2 * W, 2 * H, look))
    assert len(_blobs(frame)[0]) == 15
    assert point_light_dots(walk, look).shape == (walk.n_frames, 15, 3)
    args = build_parser().parse_args(["stimuli", "render", "x.npz", "--out", "x.mp4",
                                      "--markers", "15"])  # fmt: skip
    assert marker_labels(args.markers) == fifteen
    levels = biomotion_levels(tmp_path / "d.toml", {"markers": ["13", "15"]}, ["pointlight"])
    assert levels["markers"] == ["13", "15"]
    with pytest.raises(ConfigError, match=r"\[factors.markers\]"):
        biomotion_levels(tmp_path / "d.toml", {"markers": ["16"]}, ["pointlight"])
