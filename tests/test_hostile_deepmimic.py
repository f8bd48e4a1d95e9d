"""Hostile DeepMimic JSON (issue 22): each example is refused with one line, or read right.

Every case edits a real clip of the ``deepmimic`` dataset.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from synergy_core.errors import DataFormatError
from synergy_core.io.datasets import fetch
from synergy_core.io.deepmimic import read_deepmimic
from synergy_core.io.plausible import RepairedDataWarning


@pytest.fixture(scope="module")
def walk():
    """The real walk clip: its path and its document."""
    path = fetch("deepmimic")["humanoid3d_walk.txt"]
    return path, json.loads(path.read_text())


def _write(tmp_path, doc, name: str = "clip.txt"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def _refused(path, pattern: str, **kwargs) -> None:
    with pytest.raises(DataFormatError) as err:
        read_deepmimic(path, **kwargs)
    message = str(err.value)
    assert "\n" not in message and str(path) in message, message
    assert re.search(pattern, message), message


def _with(doc: dict, frame: int, index: int, value) -> dict:
    frames = [list(f) for f in doc["Frames"]]
    frames[frame][index] = value
    return {**doc, "Frames": frames}


def test_deep_nesting_is_refused_before_parsing(tmp_path):
    path = _write(tmp_path, '{"Frames": ' + "[" * 100_000 + "]" * 100_000 + "}")
    _refused(path, r"brackets nested 100001 deep; a DeepMimic file nests 3")


def test_huge_integers_are_refused(tmp_path, walk):
    _, doc = walk
    text = json.dumps(doc)
    for digits in (5000, 400, 19):
        big = text.replace("[0.033332,", "[" + "7" * digits + ",", 1)
        assert big != text
        _refused(_write(tmp_path, big), rf"an integer of {digits} digits \(77777")


@pytest.mark.parametrize(
    "value, shown",
    [([0.85], r"\[0.85\] \(list\)"), (True, r"true \(bool\)"), ("0.85", r'"0.85" \(str\)'),
     (None, r"null \(NoneType\)"), ({"v": 1}, r'\{"v": 1\} \(dict\)')],
)  # fmt: skip
def test_values_that_are_not_numbers_are_refused(tmp_path, walk, value, shown):
    _refused(_write(tmp_path, _with(walk[1], 3, 2, value)),
             rf"frame 3 value 2 is {shown}; expected a number")  # fmt: skip


def test_all_true_frames_are_not_a_1_fps_clip(tmp_path):
    _refused(_write(tmp_path, {"Frames": [[True] * 44] * 3}), r"frame 0 value 0 is true \(bool\)")


def test_knee_angle_of_1e300_rad_is_refused_or_repaired(tmp_path, walk):
    path = _write(tmp_path, _with(walk[1], 10, 20, 1e300))
    _refused(path, r"frame 10 \(t = 0.333 s\): rotation channel in column 20 is 5.7\d*e\+301 deg")
    good = read_deepmimic(walk[0])
    with pytest.warns(RepairedDataWarning, match=r"1 impossible rotation frame\(s\).*: 10"):
        fixed = read_deepmimic(path, repair=True)
    knee = good.skeleton.index("right_knee")
    np.testing.assert_allclose(np.delete(fixed.rotations, 10, 0), np.delete(good.rotations, 10, 0))
    assert np.isfinite(fixed.rotations[10, knee]).all()


def test_absurd_quaternion_and_root_are_refused(tmp_path, walk):
    _refused(_write(tmp_path, _with(walk[1], 4, 9, 1e300)),
             r"frame 4: quaternion for chest has a component of 1e\+300")  # fmt: skip
    _refused(_write(tmp_path, _with(walk[1], 6, 1, 1e308)),
             r"frame 6 .*the root at \[1e\+308, .*physically impossible")  # fmt: skip
    _refused(_write(tmp_path, _with(walk[1], 6, 0, 0.0)), r"frame 6 has duration 0 s")
    _refused(_write(tmp_path, {**walk[1], "Loop": ["wrap"]}), r"'Loop' must be a name")


def test_per_frame_durations_are_honoured(tmp_path, walk):
    """Ground truth: the real clip with frame 10 left out and frame 9 lasting two frames
    reads back as the real clip, frame 10 interpolated between its neighbours."""
    path, doc = walk
    good = read_deepmimic(path)
    frames = [list(f) for f in doc["Frames"]]
    frames[9][0] *= 2
    del frames[10]
    motion = read_deepmimic(_write(tmp_path, {**doc, "Frames": frames}))
    assert motion.fps == good.fps and motion.n_frames == good.n_frames
    assert motion.provenance["resampled_from"] == good.n_frames - 1
    keep = np.delete(np.arange(good.n_frames), 10)
    np.testing.assert_allclose(motion.root_positions[keep], good.root_positions[keep],
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(motion.rotations[keep], good.rotations[keep], atol=1e-12)
    mid = (good.root_positions[9] + good.root_positions[11]) / 2
    np.testing.assert_allclose(motion.root_positions[10], mid, atol=1e-12)
    # the real roll clip has one frame of 0.032666 s among frames of 0.016666 s: 2.016 s
    roll = read_deepmimic(fetch("deepmimic")["humanoid3d_roll.txt"])
    assert roll.fps == 60.0 and roll.provenance["resampled_from"] == 121
    assert roll.n_frames == 121 and abs(roll.duration - 2.0) < 0.02
