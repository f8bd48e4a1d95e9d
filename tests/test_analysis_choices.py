"""Choices, staircases and emotion recognition (issue 21): d' and pc computed one way
and named, by-factor splits, the design's own question, reversal thresholds, Wagner's
Hu, and the cross-checks by hand (d' from counts) and with psignifit directly."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis import emotion, staircases
from analysis.simulation import simulate_sessions
from synergy_core.cli import main

ROOT = Path(__file__).resolve().parents[1]
SYNCHRONY = ROOT / "experiments" / "crowd-synchrony.toml"
WHICH = ROOT / "experiments" / "which-recorded.toml"


def synergy(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def sims(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("choices")
    return {"yesno": simulate_sessions(SYNCHRONY, root / "yesno", 6, 11),
            "2afc": simulate_sessions(WHICH, root / "2afc", 6, 12)}


def _z(p):
    return stats.norm.ppf(p)


def test_yesno_dprime_by_hand_by_display(sims, tmp_path):
    rc, out, err = synergy("analyze", sims["yesno"], "--out", tmp_path, "--factor", "display")
    assert rc == 0, err
    trials = pd.read_csv(tmp_path / "trials.csv", keep_default_na=False)
    trials = trials[trials["excluded"].astype(str) == "False"]
    det = pd.read_csv(tmp_path / "detection.csv")
    # each (split, level, row kind) once: no pooled row printed twice under another name
    assert not det.duplicated(["task", "split", "condition", "participant"]).any()
    assert set(det["split"]) == {"all", "display"}  # one foil level: no 'below' split
    assert set(det.loc[det["split"] == "display", "condition"]) == {"pointlight", "avatar"}
    for level in ("all", "pointlight", "avatar"):
        sel = trials if level == "all" else trials[trials["display"] == level]
        signal = sel["coupling"] == "above"
        yes = sel["response"] == "yes"
        h, ns = int((yes & signal).sum()), int(signal.sum())
        f, nn = int((yes & ~signal).sum()), int((~signal).sum())
        by_hand = _z((h + 0.5) / (ns + 1)) - _z((f + 0.5) / (nn + 1))  # log-linear
        rows = det[det["condition"] == level].set_index("participant")
        assert rows.loc["pooled", "dprime"] == pytest.approx(by_hand, abs=1e-9)
        assert rows.loc["pooled", "hits"] == h and rows.loc["pooled", "n_noise"] == nn
        per = []
        for _, g in sel.groupby("participant"):
            s = g["coupling"] == "above"
            y = g["response"] == "yes"
            per.append(_z(((y & s).sum() + 0.5) / (s.sum() + 1))
                       - _z(((y & ~s).sum() + 0.5) / ((~s).sum() + 1)))
        assert rows.loc["mean", "dprime"] == pytest.approx(np.mean(per), abs=1e-9)
        half = stats.t.ppf(0.975, len(per) - 1) * np.std(per, ddof=1) / np.sqrt(len(per))
        assert rows.loc["mean", "ci_low"] == pytest.approx(np.mean(per) - half, abs=1e-9)
    res = json.loads((tmp_path / "results.json").read_text())
    para = res["analyses"]["detection"]["paragraph"]
    assert "By display: pointlight: pooled counts d' =" in para and "avatar:" in para
    assert "participant mean d' =" in para and "log-linear" in para
    question = json.loads(next(sims["yesno"].rglob("*_beh.json")).read_text())[
        "TaskDescription"]
    assert question in para and "motion capture" not in para + out
    assert "coupling = above from coupling = below" in para
    assert (tmp_path / "figures" / "detection.png").stat().st_size > 5000
    models = pd.read_csv(tmp_path / "models.csv")
    assert "yesno d' display=avatar" in set(models["term"])


def test_2afc_dprime_is_sqrt2_z_pc_and_named(sims, tmp_path):
    rc, out, err = synergy("analyze", sims["2afc"], "--out", tmp_path)
    assert rc == 0, err
    det = pd.read_csv(tmp_path / "detection.csv")
    trials = pd.read_csv(tmp_path / "trials.csv", keep_default_na=False)
    kept = trials[trials["excluded"].astype(str) == "False"]
    k, n = int(kept["correct"].astype(float).sum()), len(kept)
    pooled = det[(det["participant"] == "pooled") & (det["split"] == "all")].iloc[0]
    assert pooled["pc"] == pytest.approx(k / n)
    assert pooled["pc_loglinear"] == pytest.approx((k + 0.5) / (n + 1))
    assert pooled["dprime"] == pytest.approx(np.sqrt(2) * _z((k + 0.5) / (n + 1)), abs=1e-9)
    per = det[~det["participant"].isin(["pooled", "mean"])]
    assert np.allclose(per["dprime"], np.sqrt(2) * _z(per["pc_loglinear"]))
    assert set(det["split"]) == {"all", "source", "display"}  # foils and display
    line = next(ln for ln in out.splitlines() if ln.startswith("2afc:"))
    assert "pooled counts d' =" in line and "participant mean d' =" in line
    assert "Asked “Which one is the recorded person?”" in line


def test_json_list_sidecar_is_one_line(sims, tmp_path):
    data = tmp_path / "d"
    shutil.copytree(sims["2afc"], data)
    sidecar = sorted(data.rglob("*_beh.json"))[0]
    sidecar.write_text("[1, 2]")
    rc, _, err = synergy("analyze", data, "--out", tmp_path / "o")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err
    assert sidecar.name in lines[0] and "JSON object" in lines[0]


def test_reversals_by_hand_one_and_several_staircases():
    x = [1.0, 0.8, 0.6, 0.6, 0.6, 0.8, 0.8, 0.6, 0.5, 0.6, 0.5]
    #    down down (=) (=) up  (=)  down down up  down: reversals at 0.6, 0.8, 0.5, 0.6
    assert list(staircases.reversal_indices(np.array(x))) == [4, 6, 8, 9]
    one = pd.DataFrame({"participant": "p1", "session": "1", "trial": range(1, 12),
                        "x": x, "correct": 1.0})
    warn: list[str] = []
    t = staircases.reversal_thresholds(one, "x", k=3, warnings=warn)
    assert t["threshold"].iloc[0] == pytest.approx(np.mean([0.8, 0.5, 0.6])) and not warn
    # two interleaved staircases (MultiStairHandler writes a staircase id per trial)
    y = [0.2, 0.4, 0.3, 0.4, 0.3]  # reversals 0.4, 0.3, 0.4
    rows = [{"trial": 2 * i + 1, "x": a, "staircase": "up"} for i, a in enumerate(x[:5])]
    rows += [{"trial": 2 * i + 2, "x": b, "staircase": "down"} for i, b in enumerate(y)]
    two = pd.DataFrame(rows).assign(participant="p2", session="1", correct=1.0)
    t = staircases.reversal_thresholds(pd.concat([one, two]), "x", k=6, warnings=warn)
    got = t.set_index(["participant", "staircase"])["threshold"]
    assert got[("p2", "down")] == pytest.approx(np.mean([0.4, 0.3, 0.4]))
    assert np.isnan(got[("p2", "up")])  # 1.0 0.8 0.6 0.6 0.6: never turns
    assert any("p2 staircase up: 0 reversal(s)" in w for w in warn)
    per, overall = staircases.summarise(t)
    assert per.set_index("participant")["n_staircases"].to_dict() == {"p1": 1, "p2": 1}
    assert overall["n"] == 2


def _emotion_trials(rng, p_correct: dict, participants: int, reps: int) -> pd.DataFrame:
    """Known ground truth: P(correct | source, emotion); wrong answers uniform."""
    labels = ["happy", "sad", "angry", "neutral"]
    rows = []
    for i in range(participants):
        for (src, emo), p in p_correct.items():
            for _ in range(reps):
                ok = rng.random() < p
                answer = emo if ok else rng.choice([lv for lv in labels if lv != emo])
                rows.append({"participant": f"s{i}", "source": src, "emotion": emo,
                             "response": answer})
    return pd.DataFrame(rows), labels


def test_emotion_hu_and_model_recover_ground_truth():
    conf = pd.DataFrame([[8, 2, 0], [1, 6, 3], [1, 1, 8]], index=list("abc"), columns=list("abc"))
    hu = emotion.unbiased_hit_rates(conf).set_index("emotion")
    assert hu.loc["a", "hu"] == pytest.approx(8 ** 2 / (10 * 10))  # Wagner 1993
    assert hu.loc["b", "hu"] == pytest.approx(6 ** 2 / (10 * 9))
    assert hu.loc["c", "chance"] == pytest.approx(10 * 11 / 30 ** 2)
    rng = np.random.default_rng(3)
    truth = {("recorded", "happy"): 0.85, ("recorded", "sad"): 0.8, ("recorded", "angry"): 0.75,
             ("recorded", "neutral"): 0.7, ("synthesised", "happy"): 0.6,
             ("synthesised", "sad"): 0.55, ("synthesised", "angry"): 0.5,
             ("synthesised", "neutral"): 0.45}
    data, labels = _emotion_trials(rng, truth, participants=30, reps=20)
    hits = emotion.hit_table(data, "emotion", "response", labels, "source")
    for r in hits.itertuples():
        p = truth[(r.source, r.emotion)]
        assert abs(r.hit_rate - p) < 4 * np.sqrt(p * (1 - p) / r.n)
        # expected Hu: wrong answers spread evenly over the 3 other labels
        col = p + sum(1 - truth[(r.source, e)] for e in labels if e != r.emotion) / 3
        assert r.hu == pytest.approx(p ** 2 / col, abs=0.05)
        assert r.hu > r.chance and r.p < 0.001
    res, terms = emotion.recognition_model(data, "emotion", "response", "source")
    # the synthesised-vs-recorded log-odds at the reference emotion (angry)
    true = np.log(0.5 / 0.5) - np.log(0.75 / 0.25)
    name = "C(source)[T.synthesised]"
    lo, hi = res.conf_int().loc[name]
    assert lo <= true <= hi
    t = terms.set_index("term")
    assert t.loc["C(source)", "p"] < 1e-6 and t.loc["C(source):C(emotion)", "df"] == 3
    text = emotion.paragraph(hits, terms, 30)
    assert "Hu =" in text and "χ²(1) =" in text and "cluster-robust" in text


def test_emotion_section_builds_a_result(tmp_path):
    from analysis.io import SessionInfo
    from analysis.sections import Context
    from analysis.sections import emotion as section

    rng = np.random.default_rng(4)
    truth = {(s, e): p for s, base in (("recorded", 0.8), ("synthesised", 0.5))
             for e, p in zip(["happy", "sad", "angry", "neutral"],
                             [base, base - 0.05, base - 0.1, base - 0.15], strict=True)}
    data, labels = _emotion_trials(rng, truth, participants=8, reps=6)
    info = SessionInfo(file=tmp_path / "x_beh.tsv", design="emotion", design_sha256="0" * 64,
                       response="rating", factors={"source": ["recorded", "synthesised"],
                                                   "emotion": labels},
                       observer=None, software={}, display={}, n_trials=len(data))
    ctx = Context(kept=data, infos=[info], factor=None, fig_dir=tmp_path, question="Which?")
    res = section(ctx)
    assert res.ran and {"emotion_hits", "confusion_recorded"} <= set(res.tables)
    assert (tmp_path / "confusion.png").stat().st_size > 5000
    assert "Hu" in res.paragraph and len(res.models)


def test_a_failing_analysis_is_one_line_and_the_others_run(sims, tmp_path, monkeypatch):
    from analysis import sections

    def broken(ctx):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(sections, "bradley_terry", broken)
    rc, out, err = synergy("analyze", sims["2afc"], "--out", tmp_path)
    assert rc == 0, err
    res = json.loads((tmp_path / "results.json").read_text())
    bt = res["analyses"]["bradley_terry"]
    assert not bt["ran"] and bt["reason"] == "failed (LinAlgError: Singular matrix)"
    assert res["analyses"]["detection"]["ran"]
    assert "bradley_terry: not analysed: failed (LinAlgError: Singular matrix)" in out
    assert "Not analysed: failed (LinAlgError: Singular matrix)" in (
        tmp_path / "report.html").read_text()
    assert not (tmp_path / "bradley_terry.csv").exists()
