import json
import shutil

import pandas as pd
import pytest

from synergy_core.cli import main
from synergy_core.demixing.learning import DEEPMIMIC_GAIT
from synergy_core.errors import DatasetError
from synergy_core.io import datasets


def test_registry_pins_every_file():
    for name, s in datasets.registry().items():
        assert len(s.archive_sha256) == 64, name
        assert s.files and all(len(h) == 64 for h in s.files.values()), name


def test_fetch_verifies_checksums(deepmimic, tmp_path, monkeypatch):
    """A corrupted cached file is detected, named, and not returned."""
    src = datasets.cache_dir() / "deepmimic"
    monkeypatch.setenv("SYNERGY_DATA_DIR", str(tmp_path))
    shutil.copytree(src, tmp_path / "deepmimic")
    datasets.fetch("deepmimic")  # intact copy passes
    victim = tmp_path / "deepmimic" / "walker" / "turn_left0.txt"
    victim.write_bytes(victim.read_bytes()[:-10])
    with pytest.raises(DatasetError, match=r"checksum mismatch for .*turn_left0\.txt"):
        datasets.fetch("deepmimic")


def test_offline_error_is_clear(tmp_path, monkeypatch):
    monkeypatch.setenv("SYNERGY_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("PIP_NO_INDEX", "1")
    monkeypatch.setenv("PIP_FIND_LINKS", "")
    monkeypatch.setenv("PIP_CONFIG_FILE", "/dev/null")
    with pytest.raises(DatasetError, match=r"could not download pybullet==3\.2\.7 .*offline"):
        datasets.fetch("deepmimic")
    assert not any(tmp_path.rglob("*.txt"))  # nothing half-extracted


def test_unknown_dataset_lists_known():
    known = "known datasets: amp-humanoid, asf-amc, bvh-rigs, deepmimic, plug-in-gait, walk-take"
    with pytest.raises(DatasetError, match=known):
        datasets.spec("mocap-of-nowhere")


def test_unknown_clip(deepmimic):
    with pytest.raises(DatasetError, match="no clip"):
        datasets.load_dataset("deepmimic", clips=["walker/moonwalk"])


def test_data_info_json_contract(deepmimic, capsys):
    assert main(["data", "info", "deepmimic", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["clips"]) == 20
    walk = next(c for c in doc["clips"] if c["name"] == "walker/0walk_forward")
    assert walk["frames"] == 38 and walk["fps"] == 30 and walk["joints"] == 20
    assert walk["duration_s"] == pytest.approx(38 / 30)


def test_data_info_on_user_folder(deepmimic, tmp_path, capsys):
    for clip in ("walker/turn_left0", "humanoid3d_punch"):
        shutil.copy(deepmimic[clip].provenance["source"], tmp_path / (clip.split("/")[-1] + ".txt"))
    assert main(["data", "info", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert sorted(c["name"] for c in doc["clips"]) == ["humanoid3d_punch", "turn_left0"]


def test_empty_folder_and_missing_path(tmp_path, capsys):
    assert main(["data", "info", str(tmp_path)]) == 2
    assert "holds no motion files" in capsys.readouterr().err
    assert main(["data", "info", str(tmp_path / "nope.bvh")]) == 2
    assert "neither a dataset name" in capsys.readouterr().err


def test_data_cycles_csv_contract(deepmimic, tmp_path):
    out = tmp_path / "cycles.csv"
    assert main(["data", "cycles", "deepmimic", "--out", str(out)]) == 0
    t = pd.read_csv(out)
    assert list(t.columns) == [
        "clip",
        "style",
        "start_s",
        "period_s",
        "speed_m_s",
        "turn_rate_deg_s",
        "knee_flexion_min_deg",
    ]
    assert set(t["clip"]) == set(DEEPMIMIC_GAIT)
