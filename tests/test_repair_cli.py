"""``--repair`` on the commands that read motion files (issue 13): a file with physically
impossible frames is refused naming the frame, or, with ``--repair``, read with those
frames interpolated and each repair reported on standard error.

The file is the real DeepMimic walk written as BVH with two broken frame lines: the root
100 km away in frame 7, a rotation channel ``nan`` in frame 12.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from synergy_core.cli import build_parser, main
from synergy_core.cli.pipeline import PipelineContext
from synergy_core.io.bvh import read_bvh
from synergy_core.io.bvh_writer import write_bvh
from synergy_core.io.plausible import RepairedDataWarning, repairing

CLIP = "humanoid3d_walk"


@pytest.fixture(scope="module")
def walk(deepmimic):
    return deepmimic[CLIP]


@pytest.fixture
def broken(tmp_path, walk):
    """``take.bvh`` of the walk with the root 100 km away in frame 7 and a nan angle in 12."""
    path = tmp_path / "take.bvh"
    write_bvh(walk, path)
    text = path.read_text().split("\n")
    first = next(i for i, line in enumerate(text) if line.startswith("Frame Time")) + 1
    for frame, column, value in ((7, 0, "100000.0"), (12, 5, "nan")):
        values = text[first + frame].split()
        values[column] = value
        text[first + frame] = " ".join(values)
    path.write_text("\n".join(text))
    return path


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_every_command_that_reads_motion_takes_repair():
    parser = build_parser()
    for argv in (["data", "info", "x.bvh"], ["data", "cycles", "x.bvh", "--out", "c.csv"],
                 ["data", "map", "x.bvh"], ["learn", "--out", "m"],
                 ["synthesize", "m", "--out", "s.bvh"],
                 ["stimuli", "render", "x.bvh", "--out", "x.mp4"],
                 ["stimuli", "markers", "x.bvh", "--out", "x.csv"], ["pipeline"]):  # fmt: skip
        assert parser.parse_args([*argv, "--repair"]).repair is True
        assert parser.parse_args(argv).repair is False


def test_pipeline_passes_repair_and_joint_map_to_its_commands(tmp_path):
    ctx = PipelineContext(out=tmp_path, dataset="d", quick=True, joint_map=tmp_path / "j.toml",
                          repair=True)  # fmt: skip
    assert ctx.reading_options() == ["--joint-map", str(tmp_path / "j.toml"), "--repair"]
    assert PipelineContext(out=tmp_path, dataset="d", quick=True).reading_options() == []


def test_data_info_refuses_the_file_naming_the_frame_or_repairs_and_reports(broken, walk, capsys):
    code, out, err = _run(capsys, "data", "info", str(broken), "--json")
    assert code == 2 and out == ""
    assert err.strip() == (f"synergy: error: {broken}, line {err.split('line ')[1].split(' ')[0]} "
                           "(frame 12): value 6 is not finite (--repair interpolates it)")
    code, out, err = _run(capsys, "data", "info", str(broken), "--json", "--repair")
    assert code == 0
    assert json.loads(out)["clips"][0]["frames"] == walk.n_frames
    reports = err.strip().splitlines()
    assert reports == [
        f"synergy: repaired: {broken}: 1 impossible rotation frame(s) replaced by "
        "interpolation: 12",
        f"synergy: repaired: {broken}: 1 impossible frame(s) replaced by interpolation: 7",
    ]


def test_the_root_jump_alone_is_refused_naming_frame_7(broken, capsys):
    text = broken.read_text().replace(" nan ", " 0.0 ", 1)
    broken.write_text(text)
    table = broken.parent / "c.csv"
    code, _, err = _run(capsys, "data", "cycles", str(broken), "--out", str(table))
    assert code == 2
    assert f"{broken}: frame 7 (t = 0.233 s): the root at" in err
    assert "--repair" in err and not table.exists()


def test_repaired_frames_lie_between_their_neighbours(broken, walk):
    with pytest.warns(RepairedDataWarning), repairing():
        fixed = read_bvh(broken)
    assert np.abs(fixed.root_positions[7] - walk.root_positions[7]).max() < 0.05
    np.testing.assert_allclose(np.delete(fixed.root_positions, 7, 0),
                               np.delete(walk.root_positions, 7, 0), atol=1e-5)  # fmt: skip
    write_bvh(walk, broken.parent / "clean.bvh")
    clean = read_bvh(broken.parent / "clean.bvh").rotations
    assert np.isfinite(fixed.rotations).all()
    assert np.abs(fixed.rotations[12] - clean[12]).max() < 1e-3  # the nan angle, interpolated
    np.testing.assert_allclose(np.delete(fixed.rotations, 12, 0), np.delete(clean, 12, 0))
    with pytest.raises(Exception, match="frame 12"):  # outside the block: refused again
        read_bvh(broken)


@pytest.mark.render
def test_stimuli_render_repairs_with_the_flag(broken, tmp_path, capsys):
    argv = ["stimuli", "render", str(broken), "--mode", "pointlight", "--size", "32x32",
            "--antialias", "none", "--out", str(tmp_path / "walk.mp4")]  # fmt: skip
    code, _, err = _run(capsys, *argv)
    assert code == 2 and "frame 12" in err and not (tmp_path / "walk.mp4").exists()
    code, out, err = _run(capsys, *argv, "--repair")
    assert code == 0 and (tmp_path / "walk.mp4").stat().st_size > 0
    assert "synergy: repaired:" in err and "interpolation: 7" in err
