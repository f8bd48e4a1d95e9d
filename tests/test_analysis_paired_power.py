"""Bradley-Terry labels from the sidecar's Design.target (older sidecars without it stay
readable), and power by simulation for a threshold shift (`synergy analyze power`)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

from analysis import exclusions, paired
from analysis.io import load_sessions
from analysis.recovery import STAIRCASE_DESIGN
from analysis.simulation import simulate_sessions
from synergy_core.cli import main

CHOICE = Path(__file__).resolve().parents[1] / "experiments" / "which-recorded.toml"


def _scale(folder: Path) -> list[str]:
    data, infos = load_sessions(folder, with_info=True)
    target = infos[0].target()
    bt = paired.bradley_terry(paired.comparisons(exclusions.kept(exclusions.apply(data)),
                                                 target), reference=target[1])  # fmt: skip
    assert bt.set_index("condition").loc[target[1], "scale"] == 0.0
    return sorted(bt["condition"])


def test_bradley_terry_names_the_target_condition(tmp_path):
    folder = simulate_sessions(CHOICE, tmp_path / "new", 4, 7)
    sidecars = sorted(folder.glob("sub-*/ses-1/beh/*_beh.json"))
    assert json.loads(sidecars[0].read_text())["Design"]["target"] == {"source": "original"}
    assert _scale(folder) == ["offline", "online", "original", "pca"]
    # a sidecar written before Design.target existed: the target is named by its role
    old = tmp_path / "old"
    shutil.copytree(folder, old)
    for path in old.glob("sub-*/ses-1/beh/*_beh.json"):
        side = json.loads(path.read_text())
        del side["Design"]["target"]
        path.write_text(json.dumps(side))
    assert _scale(old) == ["offline", "online", "pca", "target"]


def test_power_threshold_shift_command():
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["analyze", "power", str(STAIRCASE_DESIGN), "--effect", "0.3",
                   "--participants", "3", "--reps", "2", "--json"])  # fmt: skip
    assert rc == 0
    res = json.loads(out.getvalue())
    assert res["kind"] == "staircase" and res["effect"] == 0.3
    # threshold 0.5 against 0.8 (width 0.08): every simulated study tells the groups apart
    assert res["curve"] == [{"participants": 3, "power": 1.0, "ci_low": res["curve"][0]["ci_low"],
                             "ci_high": 1.0, "reps": 2}]  # fmt: skip
    assert res["participants_needed"] == 3
    assert res["answer"].startswith("3 participants per group give 80% power for a threshold "
                                    "shift of 0.3 between two groups (from 0.5)")  # fmt: skip
