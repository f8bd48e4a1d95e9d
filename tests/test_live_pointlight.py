"""Inversion and dot occlusion in live presentations (issue 16): ``stimuli.framedots``
gives, frame by frame, the dots ``point_light_dots`` gives offline for the same positions
and eye, and the live point-light drawer shows them (hidden dots transparent) under a
private Xvfb. The walk is the real DeepMimic straight walk; the live walker a small
anechoic model of the real gait cycles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from synth_support import gait_model

from stimuli.figures import Figures, load_figures
from stimuli.framedots import FrameDots
from stimuli.look import Look
from stimuli.pointlight import PointLightError
from stimuli.render import point_light_dots, point_light_markers


@pytest.fixture(scope="module")
def walk() -> Figures:
    fig = load_figures("deepmimic:walker/0walk_forward")
    return fig.repeated(2 * fig.period_frames())


def _frame_by_frame(walk: Figures, look: Look, eye=None) -> np.ndarray:
    dots = FrameDots(walk.skeleton(), look, seed=1, preview=walk.positions, fps=walk.fps,
                     eye=eye)  # fmt: skip
    return np.stack([dots.positions(walk.positions[k], k) for k in range(walk.n_frames)])


def test_live_inverted_and_occluded_dots_are_the_offline_dots(walk):
    inverted = Look(mode="pointlight", condition="inverted")
    live = _frame_by_frame(walk, inverted)
    np.testing.assert_allclose(live, point_light_dots(walk, inverted, seed=1), atol=1e-12)
    upright = point_light_markers(walk)[:, 0]
    head, ankles = live[:, 0, 1], live[:, -2:, 1].max(axis=1)
    assert np.all(head < ankles) and np.all(upright[:, 0, 1] > upright[:, -2:, 1].max(axis=1))
    # a side view from 3 m: the far arm and leg go behind the body
    centre = walk.positions[:, 0, 0].mean(axis=0)
    eye = centre + np.array([0.0, 0.0, 3.0])
    occluding = Look(mode="pointlight", occlusion=True)
    live = _frame_by_frame(walk, occluding, eye)
    offline = point_light_dots(walk, occluding, seed=1, eyes=np.tile(eye, (walk.n_frames, 1)))
    np.testing.assert_array_equal(np.isnan(live), np.isnan(offline))
    np.testing.assert_allclose(live, offline, atol=1e-12)
    hidden = np.isnan(live[..., 0])
    assert 0.2 < hidden.any(axis=1).mean() and hidden.sum(axis=1).max() <= 6
    # upside down, the body that hides the dots stands on its head with them: the same
    # dots are hidden (mirrored dots, body and eye height alike give the same sight lines
    # up to the eye's height above the walker's middle)
    both = Look(mode="pointlight", condition="inverted", occlusion=True)
    mid = upright[..., 1].mean()
    level = np.array([centre[0], mid, centre[2] + 3.0])  # an eye at the mirror's height
    live = _frame_by_frame(walk, both, level)
    offline = point_light_dots(walk, both, seed=1, eyes=np.tile(level, (walk.n_frames, 1)))
    np.testing.assert_allclose(live, offline, atol=1e-12)
    upright_hidden = np.isnan(point_light_dots(walk, occluding, seed=1,
                                               eyes=np.tile(level, (walk.n_frames, 1))))
    np.testing.assert_array_equal(np.isnan(live), upright_hidden)


def test_scrambled_conditions_stay_offline_and_occlusion_needs_an_eye(walk):
    with pytest.raises(PointLightError, match="'spatial' scrambles over the whole clip"):
        FrameDots(walk.skeleton(), Look(mode="pointlight", condition="spatial"))
    with pytest.raises(PointLightError, match="inversion: needs a preview"):
        FrameDots(walk.skeleton(), Look(mode="pointlight", condition="inverted"))
    with pytest.raises(PointLightError, match="occlusion needs the eye"):
        FrameDots(walk.skeleton(), Look(mode="pointlight", occlusion=True),
                  preview=walk.positions)  # fmt: skip


@pytest.mark.parametrize(
    ("table", "factors", "message"),
    [({"condition": "phase"}, {}, r"\[stimuli.live.condition\] 'phase': use one of upright"),
     ({"occlusion": 1}, {}, r"\[stimuli.live.occlusion\] must be true or false"),
     ({"occlusion": True, "display": "avatar"}, {}, r"\[stimuli.live.occlusion\] is point-light"),
     ({"condition": "inverted"}, {"display": ["pointlight", "avatar"]},
      r"\[stimuli.live.condition\] is point-light")],
)  # fmt: skip
def test_bad_live_condition_and_occlusion_name_the_key(tmp_path, table, factors, message):
    from experiments.live.design import LiveDesignError, check

    with pytest.raises(LiveDesignError, match=message):
        check(tmp_path / "d.toml", {"kind": "walker", **table}, factors)


def test_live_window_shows_inverted_walker_with_hidden_dots(tmp_path):
    from experiments.live.design import check, live_stimulus
    from experiments.xvfb import virtual_display

    gait_model().save(tmp_path / "anechoic")
    live = check(Path("d.toml"), {"kind": "walker", "model": str(tmp_path / "anechoic.json"),
                                  "condition": "inverted", "occlusion": True}, {})  # fmt: skip
    D, F = 1 / 60, 30
    with virtual_display():
        from psychopy import monitors, visual

        from experiments.live.draw import release_offscreen_context

        release_offscreen_context()  # earlier tests in this process may have rendered with EGL
        mon = monitors.Monitor("test-live-pl", width=53.0, distance=60.0, autoLog=False)
        mon.setSizePix([800, 600])
        win = visual.Window(size=(800, 600), units="pix", monitor=mon, color=(-1, -1, -1),
                            allowGUI=False, checkTiming=False, waitBlanking=False)  # fmt: skip
        try:
            stim = live_stimulus(live, {"source": "synthesised"}, seed=2)
            stim.interval_s, stim.record, stim.duration_s = D, True, (F - 1) * D
            stim.prepare(win)
            drawer = stim.drawers[0][1]
            shown, opacity = [], []
            for k in range(F):
                stim.draw(k, k * D)
                shown.append(np.array(drawer.stim.xys, float))
                opacity.append(np.array(drawer.stim.opacities, float).ravel())
                win.flip()
            stim.close()
        finally:
            win.close()
    trace = np.array([p for _, p in stim.trace])  # (F, 1, J, 3), the preview's frames
    skeleton = stim.synthesis.skeleton
    figures = Figures(trace, np.asarray(skeleton.parents), tuple(skeleton.names), 1 / D)
    offline = point_light_dots(figures, live["look"], seed=2,
                               eyes=np.tile(drawer.view.eye, (F, 1)))  # fmt: skip
    hidden = np.isnan(offline[..., 0])
    assert hidden.any() and not hidden.all(axis=1).any()
    np.testing.assert_array_equal(np.array(opacity) == 0.0, hidden)
    expected = drawer.view.to_degrees(np.where(hidden[..., None], 0.0, offline))
    np.testing.assert_allclose(np.array(shown)[~hidden], expected[~hidden], atol=1e-9)
