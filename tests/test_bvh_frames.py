"""The compiled BVH frame parser gives strtod's doubles, or hands over to the checked reader."""

import io

import numpy as np

from synergy_core.body.rotations import euler_to_matrix
from synergy_core.io.bvh_frames import euler_rotations, parse_frames
from synergy_core.io.datasets import fetch


def test_fast_parse_equals_numpy_text_reader_on_the_long_take():
    raw = fetch("walk-take")["test.bvh"].read_bytes()
    body = raw.split(b"MOTION", 1)[1].split(b"\n", 3)[3]
    expected = np.loadtxt(io.BytesIO(body), dtype=float, comments=None, ndmin=2)
    values, ok = parse_frames(np.frombuffer(body, np.uint8), *expected.shape)
    assert ok and np.array_equal(values, expected)  # bit for bit


def test_what_the_fast_path_cannot_read_exactly_is_handed_over():
    def ok(text: bytes, frames=1, channels=3):
        return parse_frames(np.frombuffer(text, np.uint8), frames, channels)[1]

    assert ok(b"1.5 -2e-3 +0.25\n\n") and ok(b"1 2 3\r\n", 1, 3)
    for bad in (b"1 2\n", b"1 2 3 4\n", b"1 2 nan\n", b"1 2 3x\n", b"1 2 3\n4 5 6\n",
                b"1 2 1.23456789012345678\n", b"1 2 3e40\n", b"1 2 .\n"):
        assert not ok(bad), bad
    rng = np.random.default_rng(0)
    x = rng.uniform(-500, 500, 201)
    text = "\n".join(f"{a:.6f} {b:.9f} {c:.3e}" for a, b, c in x.reshape(-1, 3)).encode()
    values, done = parse_frames(np.frombuffer(text, np.uint8), len(x) // 3, 3)
    assert done and np.array_equal(values, np.loadtxt(io.BytesIO(text), ndmin=2))


def test_compiled_euler_equals_euler_to_matrix():
    deg = np.random.default_rng(1).uniform(-400, 400, (20, 6))
    rotations = np.zeros((20, 3, 3, 3))
    euler_rotations(deg, np.array([0, 2]), np.array([[0, 1, 2], [5, 4, 3]]), np.array([2, 0, 1]),
                    rotations)
    for joint, cols in ((0, [0, 1, 2]), (2, [5, 4, 3])):
        expected = euler_to_matrix(np.deg2rad(deg[:, cols]), "ZXY")
        assert np.allclose(rotations[:, joint], expected, rtol=0, atol=1e-15)
