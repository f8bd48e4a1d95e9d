"""The main job end to end (its short form): every stage runs and writes its outputs."""

import pandas as pd
import pytest

from stimuli.video import read_video
from synergy_core.cli import main
from synergy_core.cli.pipeline import stages

pytestmark = pytest.mark.render  # the last stage renders


def test_stages_in_order():
    names = [name for name, _ in stages()]
    assert names == sorted(names)
    expected = ["data", "learn", "synthesis", "stimuli", "experiment", "analysis"]
    assert [n.split("-", 1)[1] for n in names] == expected


def test_quick_main_job_writes_every_output(tmp_path, capsys):
    assert main(["pipeline", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for stage in ("== data ==", "== learn ==", "== synthesis ==", "== stimuli =="):
        assert stage in out
    assert "mean_period_s" in out and "mean_speed_m_s" in out
    cycles = pd.read_csv(tmp_path / "cycles.csv")
    assert len(cycles) == 7
    table = pd.read_csv(tmp_path / "model" / "comparison.csv")
    assert set(table["method"]) == {"anechoic", "pca", "ica"}
    assert (tmp_path / "model" / "anechoic.npz").is_file()
    recon = pd.read_csv(tmp_path / "synthesis" / "reconstruction.csv")
    assert {"model", "unexplained_variance_pct"} <= set(recon.columns)
    assert (tmp_path / "synthesis" / "morph.bvh").stat().st_size > 0
    for name in ("crowd-sync-avatar.mp4", "crowd-sync-pointlight.mp4"):
        frames, _ = read_video(tmp_path / "stimuli" / name)
        assert frames.shape[0] > 30 and frames.max() > 0
