"""Online generator on a model learned from real DeepMimic gait."""

import json

import numpy as np
import pandas as pd
import pytest
from synth_support import gait_matrix, gait_model, one_shot_model, pca_model

from synergy_core.body.kinematics import forward_kinematics
from synergy_core.body.rotations import rotvec_to_matrix
from synergy_core.cli import main
from synergy_core.demixing.model import SynergyModel
from synergy_core.dynamics.mapping import SynergyMapping
from synergy_core.errors import SynergyError
from synergy_core.io.bvh import read_bvh
from synergy_core.synthesis.cycle_terms import HeadingFrameKinematics, gait_cycle_terms
from synergy_core.synthesis.generator import OnlineGenerator
from synergy_core.synthesis.morphing import (
    StyleSchedule,
    blend_styles,
    distance_eta,
    smoothstep,
    turning_eta,
)
from synergy_core.synthesis.reconstruction import (
    align_phase,
    online_cycle,
    reconstruction_table,
    unexplained_variance_pct,
)
from synergy_core.synthesis.sequences import continuity, morph_sequence

DT = 1 / 120


@pytest.fixture(scope="module")
def model():
    return gait_model()


@pytest.fixture(scope="module")
def mapping(model):
    return SynergyMapping().fit(model.sources, model.periodic)


def test_fast_kinematics_equal_core_forward_kinematics(model):
    rng = np.random.default_rng(0)
    sk = model.skeleton
    angles = rng.normal(scale=0.7, size=(7, sk.n_joints, 3))
    angles[:, sk.end_site] = 0.0
    ref = forward_kinematics(sk, np.zeros((7, 3)), rotvec_to_matrix(angles))
    np.testing.assert_allclose(HeadingFrameKinematics(sk).positions(angles), ref, atol=1e-12)


def test_online_cycle_matches_offline_model_and_mocap(model, mapping):
    matrix = gait_matrix()
    original = matrix.trials[matrix.style_index("straight")]
    off = model.reconstruct("straight")
    on = align_phase(online_cycle(model, "straight", DT, mapping=mapping), original)
    uv_off = unexplained_variance_pct(original, off)
    uv_on = unexplained_variance_pct(original, on)
    # the online model adds little to the offline model's error (thesis: 6.89 -> 8.62 %)
    assert uv_on < uv_off + 2.0, (uv_off, uv_on)
    assert unexplained_variance_pct(off, align_phase(on, off)) < 2.0
    # and an online cycle in the wrong phase is much worse: the alignment is doing work
    assert unexplained_variance_pct(original, np.roll(on, 25, axis=0)) > 10 * uv_on


def test_reconstruction_table_rows_and_pca_driven_model(model):
    matrix = gait_matrix()
    original = matrix.trials[matrix.style_index("straight")]
    table = reconstruction_table(original, "straight", model, pca_model(6))
    assert list(table.columns) == ["model", "sources", "evaluation", "unexplained_variance_pct"]
    assert list(table["model"]) == [
        "original mocap",
        "offline anechoic",
        "online oscillators + SVR",
        "offline pca",
        "online PCA-driven oscillators",
    ]
    uv = dict(zip(table["model"], table["unexplained_variance_pct"], strict=True))
    assert uv["original mocap"] == 0.0
    assert uv["offline anechoic"] == pytest.approx(
        unexplained_variance_pct(original, model.reconstruct("straight"))
    )
    # online synthesis is close to its offline model for both kinds of sources
    assert uv["online oscillators + SVR"] < uv["offline anechoic"] + 2.0
    assert uv["online PCA-driven oscillators"] < uv["offline pca"] + 2.0
    assert list(table["sources"].fillna("")) == [
        "", "3 periodic", "3 periodic", "6 components", "6 components"
    ]
    assert set(table["evaluation"]) == {"in-sample"}


def test_table_and_exact_evaluators_agree(model, mapping):
    runs = {}
    for ev in ("table", "exact"):
        g = OnlineGenerator(model, 2, ["straight", "run"], DT, mapping=mapping, evaluator=ev)
        runs[ev] = np.array([g.step()[0] for _ in range(60)])
    err = np.abs(runs["table"] - runs["exact"]).max()
    assert err < 2e-3  # radians (0.11 degrees)
    assert err < 1e-3 * np.ptp(runs["exact"])


def test_avatars_are_independent_and_vectorised(model, mapping):
    styles = ["straight", "turn-left", "run"]
    phase = np.array([0.0, 0.3, 0.7])
    crowd = OnlineGenerator(model, 3, styles, DT, mapping=mapping, phase=phase)
    out = [crowd.step() for _ in range(40)]
    for a in range(3):
        one = OnlineGenerator(model, 1, styles[a], DT, mapping=mapping, phase=phase[a : a + 1])
        single = [one.step() for _ in range(40)]
        np.testing.assert_allclose([o[0][a] for o in out], [s[0][0] for s in single], atol=1e-12)
        np.testing.assert_allclose([o[1][a] for o in out], [s[1][0] for s in single], atol=1e-12)


def test_step_shapes_and_phase_state(model, mapping):
    g = OnlineGenerator(model, 4, "straight", DT, mapping=mapping)
    angles, pos = g.step()
    assert angles.shape == (4, len(model.dof_labels))
    assert pos.shape == (4, model.skeleton.n_joints, 3)
    assert g.phase_state.shape == (4, 2)
    assert np.shares_memory(g.phase_state, g.osc)


def oscillator_phases(g):
    z = g.mapping.scaled_state(g.osc, g.omega0[:, None])
    return np.arctan2(z[..., 1], z[..., 0])


def cycle_phase_spread(g, period):
    """Largest phase difference to oscillator 0, averaged over the next cycle (rad)."""
    diffs = []
    for _ in range(int(round(period / DT))):
        g.step()
        ph = oscillator_phases(g)[0]
        diffs.append(np.exp(1j * (ph[1:] - ph[0])))
    return float(np.abs(np.angle(np.mean(diffs, axis=0))).max())


def test_coupled_oscillators_resynchronise_after_a_noise_burst(model, mapping):
    """Thesis 4.3.4: dynamic noise on one oscillator; coupled ones recover, uncoupled don't."""
    period = model.period_s[0]
    spreads = {}
    for k in (0.0, 2.0):
        rng = np.random.default_rng(5)
        g = OnlineGenerator(model, 1, "straight", DT, mapping=mapping, k=k)
        for _ in range(int(0.5 * period / DT)):  # half a cycle of strong noise (4.8)
            noise = np.zeros((1, 3))
            noise[0, 1] = rng.normal(scale=800.0)
            g.step(noise=noise)
        spreads[k] = [cycle_phase_spread(g, period) for _ in range(4)]  # 4 cycles after
    # the same burst: uncoupled, the oscillators stay out of phase (neutral phase) ...
    assert min(spreads[0.0]) > 0.3
    # ... coupled (4.9), they are back in phase within a few cycles
    assert spreads[2.0][-1] < 0.02 and spreads[2.0][-2] < 0.02


def test_external_coupling_acts_on_the_first_oscillator_only(model, mapping):
    g = OnlineGenerator(model, 2, "straight", DT, mapping=mapping, k=0.0)
    h = OnlineGenerator(model, 2, "straight", DT, mapping=mapping, k=0.0)
    g.step(coupling=np.array([50.0, 0.0]))
    h.step()
    assert not np.allclose(g.osc[0, 0], h.osc[0, 0])
    np.testing.assert_array_equal(g.osc[0, 1:], h.osc[0, 1:])
    np.testing.assert_array_equal(g.osc[1], h.osc[1])


def test_speed_control_changes_the_gait_period(model, mapping):
    g = OnlineGenerator(model, 1, "straight", DT, mapping=mapping)
    g.set_speed(1.5)
    n = int(4 * model.period_s[0] / DT)
    ys = np.array([g.step() and g.phase_state[0, 0] for _ in range(n)])
    up = np.flatnonzero((ys[:-1] < 0) & (ys[1:] >= 0))
    measured = np.diff(up).mean() * DT
    assert measured == pytest.approx(model.period_s[0] / 1.5, rel=0.02)
    with pytest.raises(SynergyError, match="speed factor"):
        g.set_speed(0.0)


def test_morph_sequence_is_continuous(model, mapping):
    seq = morph_sequence(model, seconds=6.0, styles={"turn": "turn-left"})
    c, rec = continuity(model, seq, DT, mapping)
    assert c.angle_ratio > 1.8 and c.root_ratio > 1.8, c
    # the sequence really changes style: the run part is faster than the walking part
    root = rec.root_positions[:, 0]
    speed = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1) / DT
    t = rec.times[1:]
    assert speed[(t > 3.1) & (t < 3.6)].mean() > 1.5 * speed[t < 0.8].mean()


def test_one_shot_movement_is_triggered_blended_and_continuous():
    model = one_shot_model()
    arms = ["right_shoulder", "left_shoulder"]
    g = OnlineGenerator(model, 2, "straight", DT, one_shot_joints=arms)
    ref = OnlineGenerator(model, 2, "straight", DT, mapping=g.mapping, one_shot_joints=arms)
    n = int(0.6 / DT)
    for _ in range(n):
        g.step()
        ref.step()
    g.trigger("punch", avatars=[0])
    diffs, steps = [], []
    prev = g.angles.copy()
    for _ in range(int(model.period_s[-1] / DT) + 30):
        a, _ = g.step()
        r, _ = ref.step()
        diffs.append(a - r)
        steps.append(np.abs(a - prev).max())
        prev = a.copy()
    diffs = np.array(diffs)
    arm = np.array(
        [
            lab.split(".")[0] in ("right_shoulder", "right_elbow", "left_shoulder", "left_elbow")
            for lab in model.dof_labels
        ]
    )
    assert np.abs(diffs[:, 0, arm]).max() > 0.05  # the arms move
    assert np.abs(diffs[:, 0, ~arm]).max() == 0.0  # legs and trunk keep walking unchanged
    assert np.abs(diffs[:, 1]).max() == 0.0  # the other avatar is not triggered
    assert g.attractor[0] > 0.98 and g.attractor[1] == 0.0
    assert max(steps) < 0.2  # no jump at the trigger (rad per frame)
    with pytest.raises(SynergyError, match="one-shot"):
        OnlineGenerator(gait_model(), 1, "straight", DT).trigger("straight")


def test_state_round_trip_continues_identically(model, mapping, tmp_path):
    g = OnlineGenerator(model, 3, "straight", DT, mapping=mapping, phase=[0.1, 0.5, 0.9])
    for _ in range(30):
        g.step()
    g.set_morph("straight", "run", 0.4)
    path = tmp_path / "state.npz"
    g.save_state(path)
    expected = [g.step() for _ in range(20)]
    h = OnlineGenerator(model, 3, "turn-left", DT, mapping=mapping)
    h.load_state(path)
    got = [h.step() for _ in range(20)]
    for (a1, p1), (a2, p2) in zip(expected, got, strict=True):
        np.testing.assert_allclose(a2, a1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(p2, p1, rtol=0, atol=1e-12)
    with pytest.raises(SynergyError, match="oscillators"):
        OnlineGenerator(model, 2, "straight", DT, mapping=mapping).load_state(path)


def test_bad_arguments(model, mapping):
    with pytest.raises(SynergyError, match="dt"):
        OnlineGenerator(model, 1, "straight", 0.5, mapping=mapping)
    with pytest.raises(SynergyError, match="unknown style"):
        OnlineGenerator(model, 1, "moonwalk", DT, mapping=mapping)
    with pytest.raises(SynergyError, match="one style or one per avatar"):
        OnlineGenerator(model, 3, ["straight", "run"], DT, mapping=mapping)
    with pytest.raises(SynergyError, match="eta"):
        OnlineGenerator(model, 1, "straight", DT, mapping=mapping).set_morph("straight", "run", 1.5)


def test_synthesize_command_writes_bvh_csv_report_and_table(model, tmp_path):
    folder = tmp_path / "model"
    model.save(folder / "anechoic")
    pca_model(6).save(folder / "pca")
    out = tmp_path / "seq.bvh"
    table = tmp_path / "table.csv"
    argv = ["synthesize", str(folder), "--seconds", "3", "--out", str(out)]
    assert main([*argv, "--reconstruction", str(table), "--fps", "100"]) == 0
    motion = read_bvh(out)
    assert motion.n_frames == 300 and motion.fps == pytest.approx(100.0)
    angles = pd.read_csv(out.with_suffix(".csv"))
    assert len(angles) == 300 and list(angles.columns[1:]) == model.dof_labels
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["continuity"]["continuous"] is True
    assert 0 < report["mapping_table_max_error"] < 1e-2 * report["source_range"]
    assert report["schedule"]["styles"][2] == "turn-left"
    rows = pd.read_csv(table)
    assert list(rows.columns) == ["model", "sources", "evaluation", "unexplained_variance_pct"]
    assert "online PCA-driven oscillators" in set(rows["model"])
    # a folder with no model of the asked method is a clear error
    assert main([*argv, "--method", "ica"]) == 2


def test_bench_synth_json_contract(model, tmp_path, capsys):
    model.save(tmp_path / "anechoic")
    argv = ["bench", "synth", "--model", str(tmp_path / "anechoic"), "--avatars", "1,8"]
    assert main([*argv, "--steps", "2", "--repeats", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["steps_per_second"]) == {"1", "8"}
    assert all(v > 0 for v in report["steps_per_second"].values())
    n = report["realtime_avatars_120hz"]
    assert isinstance(n, int) and n >= 8  # 8 avatars are far below one step per 1/120 s
    assert "forward kinematics" in report["breakdown_ms_at_realtime_count"]
    assert report["step_ms"][str(n)] <= 1e3 / 120  # the real-time count was run
    assert isinstance(report["growth_exponent"], float)


def test_style_blending_and_morph_weights(model):
    a = np.array([0, 0, 0])
    b = np.array([2, 2, 2])
    p = blend_styles(model, a, b, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(p.means[0], model.means[0])
    np.testing.assert_allclose(p.weights[2], model.weights[2])
    np.testing.assert_allclose(p.delays[1], 0.5 * (model.delays[0] + model.delays[2]))
    # the gait frequency (not the period) is interpolated (5.5)
    assert p.frequency[1] == pytest.approx(0.5 / model.period_s[0] + 0.5 / model.period_s[2])
    assert smoothstep(0.5) == 0.5 and smoothstep(-1.0) == 0.0 and smoothstep(2.0) == 1.0
    assert distance_eta(0.0, 3.0) == pytest.approx(0.5)
    assert distance_eta(2.0, 3.0) == pytest.approx(1 / (1 + np.exp(-6.0)))
    np.testing.assert_allclose(turning_eta(np.array([-0.2, 0.5, 2.0]), 1.0), [0.2, 0.5, 1.0])
    sched = StyleSchedule((0.0, 2.0, 4.0), ("straight", "run", "run"))
    assert sched.at(1.0) == ("straight", "run", 0.5)
    assert sched.at(3.0)[:2] == ("run", "run") and sched.at(9.0) == ("run", "run", 0.0)
    with pytest.raises(SynergyError, match="increase"):
        StyleSchedule((0.0, 0.0), ("straight", "run"))
    with pytest.raises(SynergyError, match="max_turn_rate"):
        turning_eta(1.0, 0.0)


def test_default_one_shot_joints_follow_the_weights():
    model = one_shot_model()
    g = OnlineGenerator(model, 1, "straight", DT)
    mask = g.one_shot_mask("punch").astype(bool)
    joint_of = [lab.split(".")[0] for lab in model.dof_labels]
    chosen = {j for j, k in zip(joint_of, mask, strict=True) if k}
    limbs = {  # the DeepMimic limbs' rotating joints
        side: {f"{side}_shoulder", f"{side}_elbow"} for side in ("left", "right")
    } | {
        f"{side} leg": {f"{side}_hip", f"{side}_knee", f"{side}_ankle"}
        for side in ("left", "right")
    }
    # one whole arm or leg: the one with the largest weight energy on the one-shot source
    w2 = model.weights[model.style_index("punch")][:, 3] ** 2
    energy = {k: sum(w2[i] for i, j in enumerate(joint_of) if j in v) for k, v in limbs.items()}
    assert chosen == limbs[max(energy, key=energy.get)]
    ref = OnlineGenerator(model, 1, "straight", DT, mapping=g.mapping)
    g.trigger("punch")
    moved = np.array([g.step()[0][0] - ref.step()[0][0] for _ in range(60)])
    assert np.abs(moved[:, ~mask]).max() == 0.0 and np.abs(moved[:, mask]).max() > 0.0


def test_gait_term_of_the_non_periodic_source_is_reproduced_online():
    model = one_shot_model()
    mapping = SynergyMapping().fit(model.sources, model.periodic)
    terms, (angles, times) = gait_cycle_terms(model, mapping)
    s = model.style_index("straight")
    periodic_only = model.weights.copy()
    periodic_only[:, :, ~model.periodic] = 0.0
    without = SynergyModel(**{**vars(model), "weights": periodic_only})
    # the term is the offline model minus its periodic part, made periodic by a ramp
    r = model.reconstruct("straight") - without.reconstruct("straight")
    np.testing.assert_allclose(terms[s, 0], r[0], atol=1e-12)
    np.testing.assert_allclose(terms[s, -1], terms[s, 0])
    assert np.abs(terms[s, :-1] - r).max() <= np.abs(2 * r[-1] - r[-2] - r[0]).max() + 1e-12
    assert np.all(np.diff(angles) > 0) and angles[0] == 0.0 and times[-1] == model.T
    # online, the straight cycle follows the full offline model better than the
    # periodic part alone would
    offline = model.reconstruct("straight")
    on = align_phase(online_cycle(model, "straight", DT, mapping=mapping), offline)
    uv_full = unexplained_variance_pct(offline, on)
    uv_without = unexplained_variance_pct(offline, without.reconstruct("straight"))
    assert uv_full < 0.5 * uv_without, (uv_full, uv_without)
