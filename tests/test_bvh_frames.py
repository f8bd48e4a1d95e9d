"""The compiled BVH frame parser gives strtod's doubles, or hands over to the checked reader;
the compiled rotations equal a plain reading of every real file to 1e-12."""

import io

import numpy as np
import pytest

from synergy_core.body.rotations import euler_to_matrix
from synergy_core.io.bvh import read_bvh
from synergy_core.io.bvh_frames import euler_rotations, parse_frames, sincos_degrees
from synergy_core.io.datasets import fetch

REAL_FILES = [("walk-take", f"{n}.bvh") for n in ("test", "test2", "test3")] + [
    ("bvh-rigs", f"{n}.bvh") for n in ("test_freebvh", "test_mocapbank")
]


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


def _sincos(degrees: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sin, cos = np.empty_like(degrees), np.empty_like(degrees)
    sincos_degrees(degrees, sin, cos)
    return sin, cos


def test_compiled_euler_equals_euler_to_matrix():
    deg = np.random.default_rng(1).uniform(-400, 400, (20, 8))
    rotations = np.zeros((20, 4, 3, 3))
    # joints 0 and 2 "ZXY" from columns 0-2 and 5, 4, 3; joint 3 "YZ" (two axes) from 6, 7
    columns, axes = np.array([0, 1, 2, 5, 4, 3, 6, 7]), np.array([2, 0, 1, 2, 0, 1, 1, 2])
    bad = euler_rotations(deg, columns, axes, np.array([0, 3, 6, 8]), np.array([0, 2, 3]),
                          400.0, rotations)  # fmt: skip
    assert bad == -1
    for joint, cols, order in ((0, [0, 1, 2], "ZXY"), (2, [5, 4, 3], "ZXY"), (3, [6, 7], "YZ")):
        expected = euler_to_matrix(np.deg2rad(deg[:, cols]), order)
        # np.deg2rad rounds 400 degrees to 2^-51 rad; the compiled sines reduce exactly
        assert np.allclose(rotations[:, joint], expected, rtol=0, atol=4e-15)
    assert not rotations[:, 1].any()  # a joint not asked for is left alone
    deg[7, 4] = 400.5
    assert euler_rotations(deg, columns, axes, np.array([0, 3, 6, 8]), np.array([0, 2, 3]),
                           400.0, rotations) == 7  # fmt: skip
    deg[3, 0] = np.nan
    assert euler_rotations(deg, columns, axes, np.array([0, 3, 6, 8]), np.array([0, 2, 3]),
                           400.0, rotations) == 3  # fmt: skip


def test_sines_of_degrees_within_an_ulp_of_libm():
    rng = np.random.default_rng(2)
    small = rng.uniform(-45, 45, 100_000)  # no reduction: the kernel polynomials alone
    sin, cos = _sincos(small)
    ref_sin, ref_cos = np.sin(np.deg2rad(small)), np.cos(np.deg2rad(small))
    assert np.all(np.abs(sin - ref_sin) <= np.spacing(np.abs(ref_sin)))
    assert np.all(np.abs(cos - ref_cos) <= np.spacing(np.abs(ref_cos)))
    wide = np.round(rng.uniform(-1e4, 1e4, 100_000), 6)  # as BVH files write them
    sin, cos = _sincos(wide)
    assert np.abs(sin - np.sin(np.deg2rad(wide))).max() < 1e-13  # deg2rad's rounding
    assert np.abs(cos - np.cos(np.deg2rad(wide))).max() < 1e-13
    assert np.allclose(sin**2 + cos**2, 1.0, rtol=0, atol=4e-16)
    sin, cos = _sincos(np.array([0.0, 90.0, 180.0, -90.0, 270.0, 360.0]))
    assert np.array_equal(np.abs(sin), [0, 1, 0, 1, 1, 0])  # exact at multiples of 90
    assert np.array_equal(np.abs(cos), [1, 0, 1, 0, 0, 1])
    assert np.array_equal(np.sign(sin[1:5]), [1, 0, -1, -1])


def _plain_reading(path) -> tuple[list[tuple[str, ...]], np.ndarray]:
    """Channel names per CHANNELS line and the frame values, by str.split and float."""
    text = path.read_text()
    head, _, body = text.partition("MOTION")
    channels = [tuple(line.split()[2:]) for line in head.splitlines() if "CHANNELS" in line]
    lines = body.strip().splitlines()[2:]
    return channels, np.array([[float(v) for v in line.split()] for line in lines if line.strip()])


@pytest.mark.parametrize(("dataset", "name"), REAL_FILES)
def test_fast_reader_equals_plain_reading_of_real_files(dataset, name):
    """Every frame of every real file: the values bit for bit, each joint's rotation to
    1e-12 of euler_to_matrix on np.deg2rad of the plainly parsed angles."""
    path = fetch(dataset)[name]
    channels, raw = _plain_reading(path)
    body = path.read_bytes().split(b"MOTION", 1)[1].split(b"\n", 3)[3]
    values, ok = parse_frames(np.frombuffer(body, np.uint8), *raw.shape)
    assert ok and np.array_equal(values, raw)
    motion = read_bvh(path)
    sk = motion.skeleton
    moving = [j for j in range(sk.n_joints) if not sk.end_site[j]]
    assert [sk.channels[j] for j in moving] == [tuple(c.capitalize() for c in ch)
                                                for ch in channels]  # fmt: skip
    column = 0
    for j in range(sk.n_joints):
        names = sk.channels[j]
        rot = [column + k for k, c in enumerate(names) if c.endswith("rotation")]
        column += len(names)
        if not rot:
            assert np.all(motion.rotations[:, j] == np.eye(3))
            continue
        order = "".join(c[0] for c in names if c.endswith("rotation"))
        expected = euler_to_matrix(np.deg2rad(raw[:, rot]), order)
        np.testing.assert_allclose(motion.rotations[:, j], expected, rtol=0, atol=1e-12)
    assert column == raw.shape[1]
