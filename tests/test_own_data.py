"""A lab's own files: ``synergy data map``, ``--joint-map``, point-light renders of every
real rig, and ``synergy learn`` / ``pipeline`` on a folder of one's own BVH files."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from synergy_core import SynergyModel
from synergy_core.cli import main
from synergy_core.io.bvh_writer import write_bvh
from synergy_core.io.datasets import load_dataset


def _map(capsys, *argv) -> dict:
    assert main(["data", "map", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def anonymous(tmp_path_factory):
    """The Mixamo take with its joints renamed j0, j1, ... (a rig whose names say nothing)."""
    motion = load_dataset("bvh-rigs", clips=["test_freebvh"])["test_freebvh"]
    names = tuple(f"j{k}" for k in range(motion.skeleton.n_joints))
    folder = tmp_path_factory.mktemp("anonymous")
    write_bvh(replace(motion, skeleton=replace(motion.skeleton, names=names)),
              folder / "take.bvh")
    return folder / "take.bvh"


def test_data_map_by_name_and_by_geometry(capsys, anonymous):
    named = _map(capsys, "bvh-rigs")
    mixamo = next(r for r in named["rigs"] if r["clips"] == ["test_freebvh"])
    assert mixamo["roles"]["left_knee"] == {"joint": "mixamorig:LeftLeg", "method": "name"}
    joints = load_dataset("bvh-rigs", clips=["test_freebvh"])["test_freebvh"].skeleton.names
    geometry = _map(capsys, anonymous)
    assert geometry["source"] == str(anonymous) and geometry["clips"] == ["take"]
    for role, v in mixamo["roles"].items():
        want = f"j{joints.index(v['joint'])}"
        assert geometry["roles"][role]["joint"] == want, role
        assert geometry["roles"][role]["method"] == ("name" if role == "pelvis" else "geometry")
    assert main(["data", "map", str(anonymous)]) == 0
    printed = capsys.readouterr().out
    assert "left_knee        j66" in printed and "geometry" in printed


def test_joint_map_file_fixes_roles_everywhere(capsys, anonymous, tmp_path):
    toml = tmp_path / "map.toml"
    toml.write_text('[roles]\nhead = "j6"\n')  # the head-top joint instead of the head
    before = _map(capsys, anonymous)
    got = _map(capsys, anonymous, "--joint-map", toml)
    assert before["roles"]["head"]["joint"] == "j5"
    assert got["roles"].pop("head") == {"joint": "j6", "method": "override"}
    assert got["roles"] == {r: v for r, v in before["roles"].items() if r != "head"}
    out = tmp_path / "pl.mp4"
    argv = ["stimuli", "render", str(anonymous), "--mode", "pointlight", "--size", "64x48",
            "--joint-map", str(toml), "--out", str(out)]
    assert main(argv) == 0 and out.stat().st_size > 0
    capsys.readouterr()
    bad = tmp_path / "bad.toml"
    for text, message in [('[roles]\nleft_wirst = "j1"\n', "roles.left_wirst: unknown role"),
                          ('[roles]\nhead = 3\n', "roles.head: must be a joint name"),
                          ('left_knee = "j2"\n', "expected one table [roles]"),
                          ('[roles]\nhead = "Top"\n', "no clip's rig has the joint(s) Top")]:
        bad.write_text(text)
        assert main(["data", "cycles", str(anonymous), "--out", str(tmp_path / "c.csv"),
                     "--joint-map", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "c.csv").exists()


@pytest.mark.parametrize("clip", ["deepmimic:walker/0walk_forward", "walk-take:test3",
                                  "asf-amc:test", "bvh-rigs:test_freebvh",
                                  "bvh-rigs:test_mocapbank", "plug-in-gait:dynamic",
                                  "amp-humanoid:humanoid_walk"])
def test_point_light_render_of_every_real_rig(clip, tmp_path, capsys):
    out = tmp_path / "pl.mp4"
    argv = ["stimuli", "render", clip, "--mode", "pointlight", "--size", "64x48",
            "--duration", "0.5", "--fps", "30", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    assert "15 frames" in capsys.readouterr().out


@pytest.fixture(scope="module")
def own_folder(tmp_path_factory, walk_take):
    """Two BVH files of one's own: the first two minutes of the long take, in two parts."""
    folder = tmp_path_factory.mktemp("my_takes")
    write_bvh(walk_take.slice(0, 1800), folder / "walk01.bvh", units="cm")
    write_bvh(walk_take.slice(1800, 3600), folder / "walk02.bvh", units="cm")
    return folder


def test_learn_on_a_folder_of_own_bvh_files(own_folder, tmp_path, capsys):
    out = tmp_path / "model"
    argv = ["learn", "--dataset", str(own_folder), "--sources", "2", "--restarts", "1",
            "--no-heldout-style", "--model-sources", "1", "--processes", "1", "--out", str(out)]
    assert main(argv) == 0
    table = pd.read_csv(out / "comparison.csv")
    fit = table[table["split"] == "fit"].set_index(["method", "n_sources"])["q"]
    assert fit["anechoic", 2] > fit["pca", 2]
    assert set(table["split"]) == {"fit", "heldout_cycle"}
    model = SynergyModel.load(out / "anechoic")
    assert model.provenance["dataset"] == str(own_folder)
    assert model.provenance["clips"] == ["walk01", "walk02"]
    assert model.skeleton.roles["left_knee"] == ("LeftLeg", "name")
    assert "x 66 DOFs" in capsys.readouterr().out
    # the data have no run style: synthesis takes a stand-in named on the command line
    bvh = tmp_path / "morph.bvh"
    assert main(["synthesize", str(out), "--seconds", "2", "--run-style", "straight",
                 "--out", str(bvh)]) == 0
    assert bvh.stat().st_size > 0


def test_pipeline_data_stage_on_a_folder(own_folder, tmp_path, capsys):
    assert main(["pipeline", "--dataset", str(own_folder), "--only", "data",
                 "--out", str(tmp_path)]) == 0
    cycles = pd.read_csv(tmp_path / "cycles.csv")
    assert set(cycles["clip"]) == {"walk01", "walk02"} and len(cycles) > 10
    assert "licence" not in capsys.readouterr().out


def test_a_z_up_export_is_turned_upright(walk_take, tmp_path):
    from synergy_core.body.jointmap import to_y_up
    from synergy_core.io.datasets import load_motions

    take = walk_take.slice(0, 600)
    z_up = to_y_up(take, "-z")  # turns the take's +y onto +z: a z-up file
    np.testing.assert_allclose(z_up.positions()[..., 2], take.positions()[..., 1], atol=1e-9)
    write_bvh(z_up, tmp_path / "zup.bvh")
    (motion,) = load_motions(tmp_path / "zup.bvh").values()
    assert motion.provenance["up"] == "z"
    np.testing.assert_allclose(motion.positions(), take.positions(), atol=1e-6)
    (given,) = load_motions(tmp_path / "zup.bvh", up="y").values()
    assert given.provenance["up"] == "y"
    assert np.ptp(given.positions()[..., 2]) > 1.0  # left standing along z


OWN_EXPERIMENT = """[experiment]
name = "ownwalkers"
seed = 3
response = "rating"
[stimuli]
batch = "naturalness"
dataset = "{folder}"
render = {{ width = 64, height = 48, fps = 30, duration_s = 0.5 }}
styles = {{ straight = "{folder}/walk01.bvh" }}
[stimuli.factors]
source = ["original", "offline"]
style = ["straight"]
viewpoint = ["side"]
display = ["pointlight"]
[factors]
source = ["original", "offline"]
"""


def test_experiment_stimuli_learned_on_a_folder_of_own_files(own_folder, tmp_path, monkeypatch,
                                                             capsys):
    from experiments.design import DesignError, load
    from experiments.stimset import models_folder, resolve

    monkeypatch.setenv("SYNERGY_DATA_DIR", str(tmp_path / "cache"))  # learn and render anew
    shutil.copytree(own_folder, tmp_path / "mine")  # inside the design's folder
    path = tmp_path / "own.toml"
    path.write_text(OWN_EXPERIMENT.format(folder="mine"))
    design = load(path)
    stimset = resolve(design)
    assert {r["source"] for r in stimset.rows} == {"offline", "original"}  # x 3 repetitions
    models = models_folder(str(own_folder.resolve()))
    assert models.name.startswith("models-own-") and models != models_folder()
    model = SynergyModel.load(models / "anechoic")
    assert model.provenance["clips"] == ["walk01", "walk02"]
    capsys.readouterr()
    path.write_text(OWN_EXPERIMENT.format(folder="nowhere"))
    with pytest.raises(DesignError, match=r"\[stimuli.dataset\] 'nowhere' is neither a dataset"):
        resolve(load(path))
