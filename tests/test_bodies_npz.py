"""Body-frame NPZ motions (Isaac Lab's AMP humanoid): the tree the reader infers, the
file's own body positions given back by forward kinematics, gait cycles of the real walk,
and one-line refusals of broken files."""

from __future__ import annotations

import numpy as np
import pytest

from synergy_core.body.gait import cycle_table
from synergy_core.errors import DataFormatError, SynergyError
from synergy_core.io.bodies_npz import read_body_npz
from synergy_core.io.datasets import fetch, load_motions

PARENT = {"torso": "pelvis", "head": "torso", "right_upper_arm": "torso",
          "right_lower_arm": "right_upper_arm", "right_hand": "right_lower_arm",
          "right_thigh": "pelvis", "right_shin": "right_thigh", "right_foot": "right_shin"}


@pytest.fixture(scope="module")
def files():
    return fetch("amp-humanoid")


@pytest.mark.parametrize("clip", ["humanoid_walk.npz", "humanoid_dance.npz"])
def test_tree_and_forward_kinematics_give_the_file_back(files, clip):
    motion = read_body_npz(files[clip])
    sk = motion.skeleton
    parents = {n: sk.names[p] for n, p in zip(sk.names, sk.parents, strict=True) if p >= 0}
    want = PARENT | {k.replace("right", "left"): v.replace("right", "left")
                     for k, v in PARENT.items()}
    assert parents == want
    assert motion.provenance["units"] == "m" and motion.fps == 60
    with np.load(files[clip]) as doc:
        np.testing.assert_allclose(motion.positions(), doc["body_positions"], atol=1e-5)


def test_real_walk_is_z_up_one_metre_strides(files):
    walk = load_motions("amp-humanoid")["humanoid_walk"]
    assert walk.provenance["up"] == "z"
    for side, n in (("right", 1), ("left", 2)):  # 2.57 s: one right stride, two left
        table = cycle_table({"walk": walk}, side=side)
        assert len(table) == n
        np.testing.assert_allclose(table["period_s"], 1.0, atol=0.02)
        np.testing.assert_allclose(table["speed_m_s"], 1.55, atol=0.03)
    # the right stride alone (the left foot's strides cut off) is no gait
    with pytest.raises(SynergyError, match="no gait cycle"):
        cycle_table({"walk": walk.slice(30, 100)})


def _write(path, **arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("change, message", [
    (dict(body_positions=None), "no body_positions"),
    (dict(fps=np.array(0.0)), "fps 0: expected 0.1 to 10000 Hz"),
    (dict(body_rotations=np.zeros((20, 3, 4))), "frame 0 body a: zero quaternion"),
    (dict(body_positions=np.zeros((20, 2, 3))), "body_positions must be (F >= 2, 3, 3)"),
    (dict(body_names=np.array(["a", "a", "c"])), "at least two distinct names"),
    (dict(stretch=True), "body c keeps no fixed offset from an earlier body"),
])
def test_broken_files_are_refused_naming_the_problem(tmp_path, change, message):
    F = 20
    pos = np.zeros((F, 3, 3))
    pos[:, 1] = [0.0, 0.0, 0.5]
    pos[:, 2] = [0.0, 0.0, 1.0]
    if change.pop("stretch", False):
        pos[:, 2, 2] += np.linspace(0.0, 0.2, F)  # c drifts away from a and b
    quat = np.zeros((F, 3, 4))
    quat[..., 0] = 1.0
    arrays = dict(fps=np.array(60.0), body_names=np.array(["a", "b", "c"]),
                  body_positions=pos, body_rotations=quat) | change
    path = _write(tmp_path / "m.npz", **{k: v for k, v in arrays.items() if v is not None})
    with pytest.raises(DataFormatError) as err:
        read_body_npz(path)
    assert message in str(err.value) and str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_folder_keeps_body_npz_and_leaves_other_npz_out(files, tmp_path, capsys):
    import shutil

    from stimuli.figures import load_figures
    from synergy_core.cli import main

    shutil.copy(files["humanoid_walk.npz"], tmp_path / "walk.npz")
    np.savez(tmp_path / "model.npz", weights=np.ones(3))  # not a motion: left out
    assert list(load_motions(tmp_path)) == ["walk"]
    assert main(["data", "cycles", str(tmp_path), "--out", str(tmp_path / "c.csv")]) == 0
    assert "walk" in (tmp_path / "c.csv").read_text()
    capsys.readouterr()
    assert load_figures(tmp_path / "walk.npz").positions.shape == (154, 1, 15, 3)
