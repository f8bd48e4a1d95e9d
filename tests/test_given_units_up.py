"""``--units`` and ``--up``: the length unit and up axis of one's own files, given where
detection would go wrong, on the commands that read motion files."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergy_core.body.gait import cycle_table
from synergy_core.body.jointmap import to_y_up
from synergy_core.cli import main
from synergy_core.cli.pipeline import PipelineContext
from synergy_core.io.bvh_writer import write_bvh
from synergy_core.io.datasets import load_motions
from synergy_core.io.given import reading_given


def _cli(capsys, *argv) -> tuple[int, str]:
    try:
        code = main([str(a) for a in argv])
    except SystemExit as stop:  # argparse refused an option
        code = stop.code
    return code, capsys.readouterr().err.strip()


@pytest.fixture(scope="module")
def take(walk_take):
    motion = walk_take.slice(0, 900)  # 30 s of walking
    return motion, cycle_table({"take": motion})


def test_units_given_for_a_file_in_inches(take, tmp_path, capsys):
    motion, cycles = take
    path = tmp_path / "inches.bvh"
    write_bvh(motion, path, units="in")  # a 1 m rig is 39 units: detected as centimetres
    out = tmp_path / "c.csv"
    code, err = _cli(capsys, "data", "cycles", path, "--units", "in", "--out", out)
    assert code == 0, err
    np.testing.assert_allclose(pd.read_csv(out)["speed_m_s"], cycles["speed_m_s"], rtol=1e-6)
    (detected,) = load_motions(path).values()
    assert detected.provenance["units"] == "cm"  # what --units corrects
    with reading_given(units="in"):
        (given,) = load_motions(path).values()
    assert given.provenance["units"] == "in"
    np.testing.assert_allclose(given.positions(), motion.positions(), atol=1e-6)


def test_up_given_for_a_z_up_export(take, tmp_path, capsys):
    motion, cycles = take
    path = tmp_path / "zup.bvh"
    write_bvh(to_y_up(motion, "-z"), path)  # the take's +y written as +z
    out = tmp_path / "c.csv"
    assert _cli(capsys, "data", "cycles", path, "--up", "z", "--out", out)[0] == 0
    np.testing.assert_array_equal(pd.read_csv(out)["start_s"], cycles["start_s"])
    code, err = _cli(capsys, "data", "cycles", path, "--up", "y", "--out", tmp_path / "y.csv")
    assert code == 2 and "no gait cycle" in err  # said y up, the walker lies on its back
    assert not (tmp_path / "y.csv").exists()


def test_c3d_given_its_own_up_is_turned_once():
    (auto,) = load_motions("plug-in-gait").values()
    with reading_given(up="z", units="mm"):  # what the file says: no second rotation
        (given,) = load_motions("plug-in-gait").values()
    np.testing.assert_allclose(given.positions(), auto.positions(), atol=1e-9)


@pytest.mark.parametrize("option, value", [("--units", "km"), ("--up", "x")])
def test_bad_units_or_up_refused_naming_the_option(tmp_path, capsys, option, value):
    code, err = _cli(capsys, "data", "cycles", "deepmimic", option, value,
                     "--out", tmp_path / "c.csv")
    assert code == 2 and f"argument {option}: invalid choice: '{value}'" in err


def test_pipeline_passes_units_and_up_to_its_commands(tmp_path):
    ctx = PipelineContext(out=tmp_path, dataset="mine", quick=True, units="in", up="z")
    assert ctx.reading_options() == ["--units", "in", "--up", "z"]
