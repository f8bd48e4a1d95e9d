"""Live walkers in the frame loop (issue 12), under a private Xvfb.

Time-locking (content time k D, 60 vs 120 Hz, stalls), the recorded-synthesised morph,
visual angle, both avatar paths, and interactive input through the real keyboard path
(keys typed with xdotool, received by PsychoPy's ptb Keyboard). The walkers come from
a small anechoic model of the real DeepMimic gait cycles (few iterations).
"""

from __future__ import annotations

import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from experiments.live.selftest import crowd_scenario, show
from experiments.live.stimulus import Field, Interaction, LiveCrowdStimulus, LiveWalkerStimulus
from experiments.live.synthesis import MorphedGenerator, TimeLock, WalkerSynthesis, substeps

W, H = 800, 600
WIDTH_CM, DISTANCE_CM = 53.0, 60.0


@pytest.fixture(scope="module")
def win():
    from experiments.xvfb import virtual_display

    with virtual_display():
        from psychopy import monitors, visual

        from experiments.live.draw import release_offscreen_context

        release_offscreen_context()  # earlier tests in this process may have rendered with EGL
        mon = monitors.Monitor("test-live", width=WIDTH_CM, distance=DISTANCE_CM, autoLog=False)
        mon.setSizePix([W, H])
        window = visual.Window(size=(W, H), units="pix", monitor=mon, color=(-1, -1, -1),
                               allowGUI=False, checkTiming=False, waitBlanking=False)  # fmt: skip
        yield window
        window.close()


@pytest.fixture(scope="module")
def live_model(tmp_path_factory):
    """(model, saved file): 3 anechoic sources of the DeepMimic walking, turning, running."""
    from synergy_core.body import gait
    from synergy_core.demixing import AnechoicDemixing
    from synergy_core.demixing.datamatrix import StyleMatrix
    from synergy_core.demixing.evaluation import fit_matrix
    from synergy_core.demixing.model import SynergyModel
    from synergy_core.demixing.model_store import QUICK_CLIPS
    from synergy_core.io.datasets import load_dataset

    clips = load_dataset("deepmimic")
    cycles = gait.cycle_set({c: clips[c] for c in QUICK_CLIPS})
    matrix = StyleMatrix.from_cycle_set(cycles)
    est = AnechoicDemixing(n_sources=3, n_restarts=1, max_iter=50, random_state=0)
    fit_matrix(est, matrix)
    prov = {"dataset": "deepmimic", "clips": list(QUICK_CLIPS)}
    model = SynergyModel.from_estimator(est, matrix, cycles.skeleton, "anechoic", prov)
    path = tmp_path_factory.mktemp("model") / "anechoic"
    model.save(path)
    return model, path.with_suffix(".json")


def _by_time(trace, D):
    """Shown positions keyed by the refresh count of their content time."""
    return {int(round(t / D)): p for t, p in trace}


def test_substeps_keep_content_on_the_step_grid():
    assert substeps(1 / 60) == 2 and substeps(1 / 120) == 1
    assert substeps(1 / 59.94) == 2 and substeps(1 / 50) == 3
    assert substeps(1 / 144, 1 / 240) == 2


def test_time_lock_runs_the_missed_steps(live_model):
    model, _ = live_model
    D = 1 / 60
    walker = WalkerSynthesis(model, D / substeps(D), 1)
    lock = TimeLock(walker, D)
    lock.advance(3 * D)
    assert lock.steps == 6
    lock.advance(9 * D)  # refreshes 4..8 were missed: content skips ahead
    assert lock.steps == 18 and math.isclose(lock.time_s, 9 * D)
    assert math.isclose(walker.generator.time, 9 * D)


def test_morph_between_recorded_and_synthesised(live_model):
    """eta = 1 is the online synthesis exactly; eta = 0 replays the recorded cycle, which
    the synthesis approximates at the same phase (the angle-to-cycle-time map is right)."""
    from experiments.live.synthesis import recorded_cycles
    from synergy_core.synthesis.generator import OnlineGenerator

    model, _ = live_model
    rec = recorded_cycles(model)
    dt = 1 / 120
    plain = OnlineGenerator(model, 1, "straight", dt)
    morph = MorphedGenerator(model, 3, "straight", dt, recorded=rec, eta=[1.0, 0.0, 0.5])
    synth, recorded = [], []
    for _ in range(int(round(float(model.period_s[0]) / dt))):
        a_plain, _ = plain.step()
        a, _ = morph.step()
        np.testing.assert_allclose(a[0], a_plain[0], atol=1e-12)
        np.testing.assert_allclose(a[1], morph.recorded_angles()[1], atol=1e-12)
        np.testing.assert_allclose(a[2], 0.5 * (a[0] + a[1]), atol=1e-12)
        synth.append(a[0])
        recorded.append(a[1])
    synth, recorded = np.array(synth), np.array(recorded)
    err = np.sqrt(np.mean((synth - recorded) ** 2))
    shifted = np.sqrt(np.mean((synth - np.roll(recorded, len(recorded) // 2, axis=0)) ** 2))
    assert err < 0.5 * shifted  # aligned in phase, not just the same range


def test_pixels_per_degree_and_dot_size(win):
    """A 1-degree dot is 2 d tan(0.5 deg) (cm) times pixels/cm wide in the window."""
    from experiments.live.draw import FieldView, PointLightDrawer, pixels_per_degree

    ppd = pixels_per_degree(win)
    expected = 2 * DISTANCE_CM * math.tan(math.radians(0.5)) * W / WIDTH_CM
    assert ppd == pytest.approx(expected, rel=1e-3)

    class OneMarker:
        def n_dots(self, n_walkers):
            return n_walkers

        def positions(self, joints, frame):
            return joints[:, 0]

    view = FieldView(np.array([[-1.0, 0, -1], [1, 2, 1]]), size_deg=(10.0, 10.0))
    drawer = PointLightDrawer(win, view, OneMarker(), 1, dot_deg=1.0)
    drawer.draw(np.array([[[0.0, 1.0, 0.0]]]))
    frame = np.asarray(win._getFrame(buffer="back"))[..., 0]
    win.flip()
    rows, cols = np.nonzero(frame > 128)
    assert cols.max() - cols.min() + 1 == pytest.approx(ppd, abs=2)
    assert rows.max() - rows.min() + 1 == pytest.approx(ppd, abs=2)
    assert np.mean(cols) == pytest.approx(W / 2, abs=1.5)  # centre of the box at the centre


def test_sixty_and_hundred_twenty_hz_trace_the_same_path(win, live_model):
    model, _ = live_model
    traces = {}
    for hz in (60, 120):
        D = 1 / hz
        stim = LiveWalkerStimulus(model, duration_s=1.0, record=True)
        flips = show(win, stim, D, vsync=False)
        stim.close()
        ks = [round(content / D) for _, content in flips]
        assert ks[0] == 0 and all(b > a for a, b in zip(ks, ks[1:], strict=False))
        assert ks[-1] * D < 1.0  # never past the duration
        for i, (_, content) in enumerate(flips):
            assert content == pytest.approx(ks[i] * D, abs=1e-12)  # k D
            assert stim.content_times[i] == pytest.approx(content, abs=1e-9)  # what it shows
        traces[hz] = {round(t * 120): p for t, p in stim.trace}
    common = sorted(set(traces[60]) & set(traces[120]))
    assert len(common) >= 15  # (drops under load leave fewer)
    diff = max(np.abs(traces[60][c] - traces[120][c]).max() for c in common)
    assert diff < 1e-3  # metres


@pytest.mark.timing
def test_stall_skips_content_ahead(win, live_model):
    """A flip 0.1 s late (6 refreshes): the next flip shows the content of its own time,
    never slowed. Under load other flips come late too, so the test does not count on
    one frame's index or the load's jitter: it checks that no flip shows content behind
    the time of the flip before it (the product's rule), whatever the machine did."""
    from experiments.timing import missed_refreshes

    model, _ = live_model
    D = 1 / 60
    stalled = LiveWalkerStimulus(model, duration_s=1.5, record=True)
    flips = show(win, stalled, D, vsync=False, stall=(10, 0.1))
    clean = LiveWalkerStimulus(model, duration_s=1.5, record=True)
    show(win, clean, D, vsync=False)
    stalled.close(), clean.close()
    assert len(flips) > 11, len(flips)
    flip_s = np.array([t for t, _ in flips])
    content_s = np.array([c for _, c in flips])
    ks = np.round(content_s / D)
    assert np.allclose(content_s, ks * D, atol=1e-12) and np.all(np.diff(ks) >= 1)
    missed = missed_refreshes(flip_s[10] - flip_s[9], D)  # the stalled flip came late
    assert missed >= 5
    # the grid origin: no flip is shown before its content time (the loop waits for it),
    # so the earliest flip relative to its content is at most 0.5 ms before the origin
    origin = float(np.min(flip_s - content_s))
    behind = (flip_s[:-1] - origin) - content_s[1:]  # s the content lags the last flip
    # exact: <= 0.5 ms (the flip's lead); a product that did not skip would lag the
    # stall's 0.1 s after it; a loaded machine makes flips late, never content behind
    assert behind.max() < D / 2, (behind.max(), int(np.argmax(behind)))
    jump = int(ks[11] - ks[10])  # the flip after the stall skips the content ahead
    assert jump >= missed, (jump, missed)
    a, b = _by_time(stalled.trace, D), _by_time(clean.trace, D)
    assert len(set(a) & set(b)) >= 5
    for k in set(a) & set(b):  # the content of each time is the same, never slowed
        np.testing.assert_allclose(a[k], b[k], atol=1e-12)


@pytest.mark.parametrize("render", ["offscreen", "direct"])
def test_avatars_drawn_inside_their_field(win, live_model, render):
    from stimuli.render import Look

    model, _ = live_model
    field = Field(centre_deg=(-4.0, 0.0), size_deg=(12.0, 14.0))
    stim = LiveWalkerStimulus(model, duration_s=0.2, mode="avatar", render=render,
                              fields=(field,), look=Look(antialias="none", floor=False),
                              interval_s=1 / 60)  # fmt: skip
    stim.prepare(win)
    stim.draw(0, 0.0)
    frame = np.asarray(win._getFrame(buffer="back")).astype(int)
    win.flip()
    stim.close()
    from experiments.live.draw import _field_pixels

    x0, y0, w, h = _field_pixels(win, stim.views[0])
    img = frame[::-1]  # rows bottom-up like GL
    inside = img[y0 : y0 + h, x0 : x0 + w]
    background = np.round(np.array(Look().background) * 255)
    figure = np.abs(inside - background).sum(axis=-1) > 30
    assert 0.01 < figure.mean() < 0.5  # a walker, not an empty or a filled field
    outside = img.copy()
    outside[y0 : y0 + h, x0 : x0 + w] = 0
    assert outside.max() == 0  # nothing drawn outside the field (black window)


def test_key_perturbs_a_crowd_from_the_next_refresh(win, live_model, tmp_path):
    """A key typed by xdotool at a known time changes the walkers from the next refresh on;
    the logged latency is under 1.5 intervals plus the input delay."""
    from psychopy import core
    from psychopy.hardware import keyboard

    _, model_path = live_model
    scenario = crowd_scenario(3, tmp_path, str(model_path))
    D = 1 / 60
    kb = keyboard.Keyboard(backend="ptb")
    key = Interaction("space", "perturb", avatar=0, frequency_scale=2.0)
    stims = [LiveCrowdStimulus(scenario, duration_s=1.0, interactions=(key,), record=True)
             for _ in range(2)]  # fmt: skip
    show(win, stims[1], D, vsync=False, kb=kb)  # the twin: no key typed
    win.monitorFramePeriod = D
    stims[0].prepare(win)
    kb.clearEvents()
    t_inject = core.getTime() + 0.5
    subprocess.Popen(["xdotool", "sleep", "0.5", "key", "space"])
    flips = show(win, stims[0], D, vsync=False, kb=kb, prepare=False)
    for s in stims:
        s.close()
    cols = stims[0].extra_columns()
    assert cols["key"] == "space" and stims[1].extra_columns()["key"] is None
    assert cols["effect_frame"] == cols["key_frame"]  # drawn in the refresh after the poll
    effect_t = stims[0].content_times[cols["effect_frame"]]
    a, b = _by_time(stims[0].trace, D), _by_time(stims[1].trace, D)
    k_effect = round(effect_t / D)
    for k in set(a) & set(b):
        moved = np.abs(a[k] - b[k]).max()
        assert (moved > 1e-5) if k >= k_effect else (moved == 0.0)
    input_delay_ms = 1e3 * (cols["key_time_s"] - t_inject)
    # "1.5 intervals": the interval that refresh really took (on a busy machine a refresh can
    # come late; that is a dropped frame, counted as such, not input latency)
    before = max(f for f, _ in flips if f < cols["effect_flip_s"] - 1e-6)
    interval = max(D, cols["effect_flip_s"] - before)
    assert 0 < cols["input_latency_ms"] < 1.5 * interval * 1e3 + max(input_delay_ms, 0.0)


@pytest.mark.parametrize(
    ("table", "factors", "named"),
    [
        ({"kind": "walker", "colour": "red"}, {}, "stimuli.live.colour"),
        ({"kind": "robot"}, {}, "stimuli.live.kind"),
        ({"kind": "walker", "duration_s": -1}, {}, "stimuli.live.duration_s"),
        ({"kind": "walker"}, {"display": ["pointlight", "stick"]}, "stimuli.live.display"),
        ({"kind": "crowd", "scenario": "thesis-1-all-to-all-fulfils",
          "coupling_levels": {"below": 0.3}}, {"coupling": ["below", "above"]},
         "stimuli.live.coupling_levels"),
        ({"kind": "crowd", "scenario": "x", "interaction": [{"key": "space", "action": "jump"}]},
         {}, "stimuli.live.interaction[0]"),
    ],
)  # fmt: skip
def test_bad_live_tables_name_the_key(tmp_path, table, factors, named):
    from experiments.live.design import LiveDesignError, check

    with pytest.raises(LiveDesignError, match=re.escape(named)):
        check(tmp_path / "design.toml", table, factors)


def test_live_table_defaults_and_trial_stimuli(live_model):
    from experiments.live.design import check, live_stimulus

    live = check(Path("d.toml"), {"kind": "walker", "model": str(live_model[1])}, {"eta": [0.5]})
    pair = live_stimulus(live, {"source": "synthesised"}, intensity=0.4, target_side="right")
    assert pair.eta == (0.4, 0.0) and [f.avatars for f in pair.fields] == [(0,), (1,)]
    assert pair.noise_avatars == [0]  # only the synthesised walker would get noise
    single = live_stimulus(live, {"source": "recorded"})
    assert single.eta == (0.0,) and len(single.fields) == 1


def test_trigger_and_steer_change_the_walker_from_the_next_step():
    """The one-shot movement (4.3) and steering (5.12) act on the step after the key."""
    from synth_support import one_shot_model

    model = one_shot_model()
    dt = 1 / 120
    pair = [WalkerSynthesis(model, dt, 1, one_shot_style="punch",
                            steer_styles=("straight", "turn-left", "turn-left"))
            for _ in range(2)]  # fmt: skip
    for _ in range(30):
        assert np.array_equal(pair[0].step(), pair[1].step())
    pair[0].trigger()
    n = int(model.period_s[model.style_index("punch")] / dt)
    moved = [np.abs(pair[0].step() - pair[1].step()).max() for _ in range(n)]
    assert moved[0] > 0 and max(moved) > 0.1, max(moved)  # metres: the punch
    steer = [WalkerSynthesis(model, dt, 1, steer_styles=("straight", "turn-left", "turn-left"))
             for _ in range(2)]  # fmt: skip
    steer[0].steer("left")
    heading = []
    for _ in range(240):
        steer[0].step(), steer[1].step()
        h = [s.generator.planter.heading[0] for s in steer]
        heading.append(h[0] - h[1])
    assert heading[0] != 0 and abs(heading[-1]) > 0.2  # radians turned in 2 s


def _live_dots(win, stim, n_frames, D):
    """Window positions (degrees) of every dot of the first field, refresh by refresh."""
    stim.prepare(win)
    drawer = stim.drawers[0][1]
    shown = []
    for k in range(n_frames):
        stim.draw(k, k * D)
        shown.append(np.array(drawer.stim.xys, float))
        win.flip()
    stim.close()
    return drawer, np.array(shown)


def test_live_lifetime_dots_are_the_offline_dots(win, live_model):
    """A live walker's limited-lifetime dots are ``point_light_dots``' for the same seed
    and content frames: each lies on a limb and lives exactly L refreshes."""
    from stimuli.figures import Figures
    from stimuli.lifetime import LIMBS
    from stimuli.look import Look
    from stimuli.render import point_light_dots, point_light_markers

    model, _ = live_model
    D, L, n, F = 1 / 60, 4, 6, 40
    look = Look(mode="pointlight", lifetime_frames=L, n_dots=n)
    stim = LiveWalkerStimulus(model, duration_s=F * D, look=look, seed=5, interval_s=D,
                              record=True)  # fmt: skip
    drawer, shown = _live_dots(win, stim, F, D)
    assert shown.shape == (F, n, 2)
    trace = _by_time(stim.trace, D)
    assert sorted(trace) == list(range(F))
    skeleton = stim.synthesis.skeleton
    figures = Figures(np.array([trace[k] for k in range(F)]), np.asarray(skeleton.parents),
                      tuple(skeleton.names), 1 / D)  # fmt: skip
    offline = point_light_dots(figures, look, seed=5)  # (F, n, 3)
    np.testing.assert_allclose(shown, drawer.view.to_degrees(offline), atol=1e-9)
    # on a limb: the dot is (1 - u) a + u b of one limb (a, b), u in [0, 1]
    labels = ("head", *(f"{s}_{p}" for p in ("shoulder", "elbow", "wrist", "hip", "knee",
                                              "ankle") for s in ("left", "right")))  # fmt: skip
    markers = point_light_markers(figures)[:, 0]  # (F, 13, 3)
    a = markers[:, [labels.index(p) for p, _ in LIMBS]]  # (F, 8, 3)
    b = markers[:, [labels.index(q) for _, q in LIMBS]]
    ab = b - a
    u = np.einsum("fksx,fsx->fks", offline[:, :, None] - a[:, None], ab) / np.einsum(
        "fsx,fsx->fs", ab, ab)[:, None]  # fmt: skip
    u = np.clip(u, 0, 1)
    nearest = a[:, None] + u[..., None] * ab[:, None]  # (F, n, 8, 3)
    dist = np.linalg.norm(nearest - offline[:, :, None], axis=-1)
    limb = dist.argmin(axis=-1)
    assert dist.min(axis=-1).max() < 1e-9
    place = np.round(np.take_along_axis(u, limb[..., None], -1)[..., 0], 9) + limb  # (F, n)
    for k in range(n):  # runs of one place: L refreshes each (the first and last cut)
        change = np.flatnonzero(np.diff(place[:, k]) != 0) + 1
        runs = np.diff(np.concatenate([[0], change, [F]]))
        assert len(runs) >= F // L and np.all(runs[1:-1] == L) and runs.max() == L


def test_live_fifteen_markers_and_scrambled_mask(win, live_model):
    """markers = "15" adds the neck and the pelvis to the 13; a scrambled mask's dots
    follow the offline mask of the same preview (``stimuli.masks.Mask``)."""
    from experiments.live.design import check, live_stimulus
    from stimuli.masks import Mask
    from synergy_core.body.markers import MARKER_SETS, point_light_selection

    model, path = live_model
    live = check(Path("d.toml"), {"kind": "walker", "model": str(path), "markers": "15",
                                  "mask": "scrambled", "mask_dots": 20, "treadmill": True,
                                  "azimuth": 90.0}, {})  # fmt: skip
    stim = live_stimulus(live, {"source": "synthesised"}, seed=3)
    D, F = 1 / 60, 13  # the mask's preview holds frames 0..ceil(duration / D)
    stim.interval_s, stim.record, stim.duration_s = D, True, (F - 1) * D
    drawer, shown = _live_dots(win, stim, F, D)
    assert shown.shape == (F, 15 + 20, 2) and stim.in_place
    selection = point_light_selection(stim.synthesis.skeleton, MARKER_SETS["15"])
    assert selection.labels == MARKER_SETS["15"]
    trace = np.array([p for _, p in stim.trace])  # (F, 1, J, 3)
    markers = selection.positions(trace)
    np.testing.assert_allclose(shown[:, :15], drawer.view.to_degrees(markers[:, 0]), atol=1e-9)
    neck, pelvis = markers[:, 0, 1], markers[:, 0, 8]
    shoulders, hips = markers[:, 0, 2:4].mean(axis=1), markers[:, 0, 9:11].mean(axis=1)
    assert np.all(np.linalg.norm(neck - shoulders, axis=-1) < 0.15)
    assert np.all(np.linalg.norm(pelvis - hips, axis=-1) < 0.1)
    mask = Mask("scrambled", 20, 3).positions(markers, 1 / D)  # the preview is the trace
    np.testing.assert_allclose(shown[:, 15:], drawer.view.to_degrees(mask), atol=1e-9)
    # azimuth 90: the walking direction (at onset) points to the viewer's right
    heading = stim._heading(np.arange(1))  # the synthesis is now at its end: same gait
    right = drawer.view.view[:3, :3] @ np.array([math.sin(heading), 0.0, math.cos(heading)])
    assert right[0] > 0.95


@pytest.mark.parametrize(
    ("table", "named"),
    [({"markers": "13,tail"}, "stimuli.live.markers"), ({"lifetime": -1}, "stimuli.live.lifetime"),
     ({"lifetime": 4, "dots": 0}, "stimuli.live.dots"), ({"mask": "fog"}, "stimuli.live.mask"),
     ({"mask_dots": 2.5}, "stimuli.live.mask_dots"),
     ({"treadmill": True, "in_place": False}, "stimuli.live.treadmill"),
     ({"azimuth": 90, "azimuth_deg": 10}, "stimuli.live.azimuth")],
)  # fmt: skip
def test_bad_live_pointlight_keys_name_the_key(tmp_path, table, named):
    from experiments.live.design import LiveDesignError, check

    with pytest.raises(LiveDesignError, match=re.escape(named)):
        check(tmp_path / "design.toml", {"kind": "walker", **table}, {})
