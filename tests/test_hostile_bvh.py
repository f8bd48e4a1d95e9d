"""Hostile BVH input (issue 22): refused with one line, quickly and without allocating
from what the file declares. Cases edit the real ``test_mocapbank.bvh`` of ``bvh-rigs``."""

from __future__ import annotations

import re
import time

import pytest

from synergy_core.errors import DataFormatError
from synergy_core.io.bvh import MAX_JOINTS, read_bvh
from synergy_core.io.datasets import fetch


@pytest.fixture(scope="module")
def text():
    """The real rig with its first 10 frames."""
    raw = fetch("bvh-rigs")["test_mocapbank.bvh"].read_text()
    head, _, frames = raw.partition("Frame Time:")
    time_line, *lines = frames.split("\n")
    head = re.sub(r"Frames:\s*\d+", "Frames: 10", head)
    return head + "Frame Time:" + time_line + "\n" + "\n".join(lines[:10]) + "\n"


def _refused(tmp_path, text: str, pattern: str, name: str = "take.bvh") -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(DataFormatError) as err:
        read_bvh(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message, message
    assert re.search(pattern, message), message


def test_the_short_rig_reads(tmp_path, text):
    (tmp_path / "ok.bvh").write_text(text)
    assert read_bvh(tmp_path / "ok.bvh").n_frames == 10


def test_a_billion_declared_frames_over_ten_lines_is_refused_without_allocating(tmp_path, text):
    huge = re.sub(r"Frames: 10", "Frames: 1000000000", text)
    _refused(tmp_path, huge, r"truncated: 'Frames:' declares 1000000000 frames, the file has "
                             r"10 frame lines")  # fmt: skip
    _refused(tmp_path, re.sub(r"Frames: 10", "Frames: " + "9" * 5000, text), r"bad frame count")


@pytest.mark.parametrize("old, new, pattern", [
    (r"OFFSET\s+\S+", "OFFSET 1_0", r"expected an OFFSET value, found '1_0'"),
    (r"Frame Time:\s*\S+", "Frame Time: 0.0_4", r"bad frame time '0.0_4'"),
    (r"OFFSET\s+\S+", "OFFSET 0x10", r"expected an OFFSET value, found '0x10'"),
    (r"OFFSET\s+\S+", "OFFSET " + "1" * 500, r"expected an OFFSET value, found '1111"),
    (r"OFFSET\s+\S+", "OFFSET \u0661", r"expected an OFFSET value, found '\u0661'"),
    (r"OFFSET\s+\S+", "OFFSET True", r"expected an OFFSET value, found 'True'"),
    (r"Frames: 10", "Frames: \u0661\u0660", r"bad frame count"),
])  # fmt: skip
def test_numbers_only_in_bvh_syntax(tmp_path, text, old, new, pattern):
    _refused(tmp_path, re.sub(old, new, text, count=1), pattern)


def _siblings(n: int) -> str:
    lines = ["HIERARCHY", "ROOT hips", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]  # fmt: skip
    for j in range(n):
        lines += [f"JOINT j{j}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
                  "End Site", "{", "OFFSET 0 1 0", "}", "}"]  # fmt: skip
    values = " ".join(["0"] * (6 + 3 * n))
    return "\n".join([*lines, "}", "MOTION", "Frames: 2", "Frame Time: 0.033333", values,
                      values]) + "\n"  # fmt: skip


def test_100000_sibling_joints_are_refused_within_seconds(tmp_path):
    text = _siblings(100_000)
    assert len(text) > 10e6  # as the audit's 11 MB file (which ran past 120 s)
    start = time.perf_counter()
    _refused(tmp_path, text, rf"200001 joints and end sites; at most {MAX_JOINTS} are read")
    assert time.perf_counter() - start < 10.0


def test_a_rig_under_the_limit_reads_in_linear_time(tmp_path):
    """4,999 joints and as many end sites (was quadratic in the joints: names checked by
    list counts, end-site names against a set rebuilt per joint)."""
    path = tmp_path / "wide.bvh"
    path.write_text(_siblings(4_999))
    start = time.perf_counter()
    motion = read_bvh(path)
    assert motion.skeleton.n_joints == 9_999 and motion.n_frames == 2
    assert time.perf_counter() - start < 30.0  # about 1 s on a quiet machine


def test_deep_nesting_is_refused(tmp_path):
    n = 2000
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for j in range(n):
        lines += [f"JOINT j{j}", "{", "OFFSET 0 1 0"]
    lines += ["}"] * (n + 1) + ["MOTION", "Frames: 1", "Frame Time: 0.1", "0 0 0"]
    _refused(tmp_path, "\n".join(lines) + "\n", r"joints nested deeper than 256 levels")


def test_few_bytes_cannot_declare_terabytes_of_rotations(tmp_path):
    """Frames of one value for 9,001 joints: 10,000 short lines would be 6.5 GB of
    rotation matrices; channel-less rigs cannot declare a billion frames either."""
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 1 Xrotation"]
    for j in range(9000):
        lines += [f"JOINT j{j}", "{", "OFFSET 0 1 0", "}"]
    lines += ["}", "MOTION", "Frames: 10000", "Frame Time: 0.1"] + ["0"] * 10000
    _refused(tmp_path, "\n".join(lines) + "\n",
             r"10000 frames of 9001 joints would need 6.5 GB of rotations")  # fmt: skip
    bare = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1000000000\nFrame Time: 0.1\n"
    _refused(tmp_path, bare, r"truncated: 'Frames:' declares 1000000000 frames, the file has 1 ")
