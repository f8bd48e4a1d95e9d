"""Hostile ASF/AMC input (issue 22): each example is refused with one line, or repaired.

Every case edits the real take of the ``asf-amc`` dataset (its ASF and its first frames).
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from synergy_core.errors import DataFormatError
from synergy_core.io.asfamc import read_asf_amc
from synergy_core.io.datasets import fetch
from synergy_core.io.plausible import RepairedDataWarning, repairing

FRAMES = 30


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    """Text of the real ASF and of the real AMC's first FRAMES frames."""
    paths = fetch("asf-amc")
    lines = paths["test.amc"].read_text().splitlines()
    stop = next(n for n, line in enumerate(lines) if line.strip() == str(FRAMES + 1))
    return paths["test.asf"].read_text(), "\n".join(lines[:stop]) + "\n"


def _write(tmp_path, asf: str, amc: str, folder: str = "t"):
    shutil.rmtree(tmp_path / folder, ignore_errors=True)
    (tmp_path / folder).mkdir()
    (tmp_path / folder / "take.asf").write_text(asf)
    (tmp_path / folder / "take.amc").write_text(amc)
    return tmp_path / folder / "take.asf", tmp_path / folder / "take.amc"


def _sub(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old
    return text.replace(old, new, count)


def _frame_line(amc: str, frame: int, bone: str, values: str) -> str:
    """The AMC with ``bone``'s line of ``frame`` given ``values``."""
    lines = amc.splitlines()
    start = lines.index(str(frame))
    k = next(i for i in range(start + 1, len(lines)) if lines[i].split()[0] == bone)
    lines[k] = f"{bone} {values}"
    return "\n".join(lines) + "\n"


def _refused(asf_path, amc_path, pattern: str) -> str:
    with pytest.raises(DataFormatError) as err:
        read_asf_amc(asf_path, amc_path)
    message = str(err.value)
    assert "\n" not in message, message
    assert re.search(pattern, message), message
    return message


ASF_CASES = {
    "bone length 1e308": (("length 7.1578", "length 1e308"), r"asf:\d+: bone length is 1e\+308"),
    "bone length -5": (("length 7.1578", "length -5"), r"take.asf:\d+: bone length is -5"),
    "units length 0": (("length 0.45", "length 0"), r"take.asf:7: units length is 0;"),
    "units length nan": (("length 0.45", "length nan"), r"take.asf:7: units length: expected 1"),
    "underscore": (("length 7.1578", "length 7_1578"), r"length: expected 1 numbers, got '7_1578'"),
    "dof rx rx rx": (("dof rx ry rz", "dof rx rx rx"), r"take.asf:\d+: repeated dof in 'rx rx rx'"),
    "self parent": (("lfemur ltibia", "lfemur lfemur ltibia"), r"bone 'lfemur' is its own parent"),
    "undefined child": (("lfoot ltoes", "lfoot ltoes lclaw"), r"unknown bone 'lclaw'"),
    "cycle": (
        ("root lhipjoint rhipjoint", "ltoes lhipjoint\n root rhipjoint"),
        r"bone\(s\) lhipjoint, lfemur, ltibia, lfoot, ltoes do not hang from the root",
    ),
    "garbage for position": (("position 0 0 0", "pXsition 0 0 0"), r"key 'pXsition' in :root"),
    "garbage position values": (("position 0 0 0", "position 0 zero 0"), r"position: expected 3"),
    "root position 1e308": (
        ("position 0 0 0", "position 1e308 0 0"),
        r"asf: a bone or the root position reaches 5.6.*e\+306 m",
    ),
    "axis 1e9 degrees": (("axis 0 0 20  XYZ", "axis 0 0 1e9  XYZ"), r"axis: angles beyond"),
    "root order repeated": (("order TX TY TZ RX RY RZ", "order TX TX TZ RX RY RZ"), r"root order"),
    "boolean length": (("length 7.1578", "length True"), r"length: expected 1 numbers, got 'True'"),
}  # fmt: skip


@pytest.mark.parametrize("case", ASF_CASES)
def test_hostile_asf_is_refused_with_one_line(take, tmp_path, case):
    (old, new), pattern = ASF_CASES[case]
    asf, amc = take
    _refused(*_write(tmp_path, _sub(asf, old, new), amc), pattern)


def test_equal_and_decreasing_frame_numbers_are_refused(take, tmp_path):
    asf, amc = take
    same = re.sub(r"(?m)^\d+$", "1", amc)
    _refused(*_write(tmp_path, asf, same), r"take.amc:\d+: frame number 1 after 1: frame numbers")
    back = _sub(amc, "\n3\n", "\n2\n")
    _refused(*_write(tmp_path, asf, back), r"frame number 2 after 2")
    _refused(*_write(tmp_path, asf, _sub(amc, "\n3\n", "\n٣\n")), r"bad frame number '٣'")
    _refused(*_write(tmp_path, asf, _sub(amc, "\n3\n", "\n" + "9" * 5000 + "\n")),
             r"bad frame number '9999")  # fmt: skip


def test_root_translation_1e308_is_refused_or_repaired(take, tmp_path):
    asf, amc = take
    paths = _write(tmp_path, asf, _frame_line(amc, 5, "root", "1e308 17.8 -17.3 -2.0 -7.6 -3.2"))
    _refused(*paths, r"take.amc \(root\): frame 4 .*translation at \[5.64\d*e\+306, .*impossible")
    good = read_asf_amc(*_write(tmp_path, asf, amc, "good"))
    with repairing(), pytest.warns(RepairedDataWarning, match=r"1 impossible frame\(s\).*: 4"):
        fixed = read_asf_amc(*paths)
    assert np.all(np.abs(fixed.root_positions) < 10)
    # frame 4 lies between its neighbours (interpolated), the other frames are untouched
    np.testing.assert_allclose(np.delete(fixed.root_positions, 4, 0),
                               np.delete(good.root_positions, 4, 0), atol=1e-12)  # fmt: skip
    mid = (good.root_positions[3] + good.root_positions[5]) / 2
    np.testing.assert_allclose(fixed.root_positions[4], mid, atol=1e-9)


def test_rotation_of_1e9_degrees_is_refused_or_repaired(take, tmp_path):
    asf, amc = take
    paths = _write(tmp_path, asf, _frame_line(amc, 7, "lfemur", "1e9 1.2 -13.8"))
    _refused(*paths, r"take.amc \(lfemur\): frame 6 .*rotation channel in column 0 is 1000000000")
    with pytest.warns(RepairedDataWarning, match=r"lfemur.*1 impossible rotation frame"):
        fixed = read_asf_amc(*paths, repair=True)
    assert np.isfinite(fixed.rotations).all()
    nan = _write(tmp_path, asf, _frame_line(amc, 7, "lfemur", "nan 1.2 -13.8"))
    _refused(*nan, r"rotation channel in column 0 is nan")


def test_bad_fps_is_refused(take, tmp_path):
    paths = _write(tmp_path, *take)
    for fps in (True, 0.0, float("nan"), 1e9):
        with pytest.raises(DataFormatError, match=r"take.amc: fps .*expected a rate"):
            read_asf_amc(*paths, fps=fps)


def test_the_real_take_still_reads(take, tmp_path):
    motion = read_asf_amc(*_write(tmp_path, *take))
    assert motion.n_frames == FRAMES and np.isfinite(motion.rotations).all()
