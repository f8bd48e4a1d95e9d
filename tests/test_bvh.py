"""BVH reader and writer on the real ``walk-take`` takes, bad input, and fuzzing."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from synergy_core.body.motion import Motion
from synergy_core.body.rotations import euler_to_matrix, rotvec_to_matrix
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError
from synergy_core.io.bvh import read_bvh
from synergy_core.io.bvh_writer import write_bvh
from synergy_core.io.datasets import load_dataset

TAKES = ("test", "test2", "test3")


@pytest.fixture(scope="module")
def takes() -> dict[str, Motion]:
    return load_dataset("walk-take")


@pytest.fixture(scope="module")
def small_text(takes) -> str:
    """test3.bvh (position channels on non-root joints) cut to its first 6 frames."""
    text = Path(takes["test3"].provenance["source"]).read_text()
    head, _, body = text.partition("MOTION")
    frames = body.strip().splitlines()[2:8]
    return head + "MOTION\nFrames: 6\nFrame Time: 0.041667\n" + "\n".join(frames) + "\n"


def _write(tmp_path: Path, text: str | bytes, name: str = "clip.bvh") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


# -- an independent, straightforward reading of the same files --------------------------


def _raw_frames(text: str) -> np.ndarray:
    body = text.split("MOTION", 1)[1].strip().splitlines()[2:]
    return np.array([[float(v) for v in line.split()] for line in body if line.strip()])


def _reference_positions(motion: Motion, raw: np.ndarray, frames, scale: float) -> np.ndarray:
    """World joint positions, frame by frame, joint by joint, with scipy rotations."""
    sk = motion.skeleton
    out = np.empty((len(frames), sk.n_joints, 3))
    for n, f in enumerate(frames):
        column = 0
        world_rot: list[Rotation] = []
        for j in range(sk.n_joints):
            chans = sk.channels[j]
            vals = raw[f, column : column + len(chans)]
            column += len(chans)
            offset = sk.offsets[j].copy()
            rot_axes, rot_vals = "", []
            for c, v in zip(chans, vals, strict=True):
                if c.endswith("position"):
                    offset["XYZ".index(c[0])] = v * scale
                else:
                    rot_axes += c[0]
                    rot_vals.append(v)
            local = (
                Rotation.from_euler(rot_axes, rot_vals, degrees=True)
                if rot_axes
                else (Rotation.identity())
            )
            p = sk.parents[j]
            if p < 0:
                out[n, j] = offset
                world_rot.append(local)
            else:
                out[n, j] = out[n, p] + world_rot[p].apply(offset)
                world_rot.append(world_rot[p] * local)
    return out


# -- real takes -------------------------------------------------------------------------


@pytest.mark.parametrize("clip", TAKES)
def test_real_take_matches_independent_reading(takes, clip):
    motion = takes[clip]
    text = Path(motion.provenance["source"]).read_text()
    raw = _raw_frames(text)
    assert motion.n_frames == raw.shape[0]
    assert motion.provenance["format"] == "bvh"
    scale = {"cm": 0.01, "m": 1.0}[motion.provenance["units"]]
    # the header: OFFSET and CHANNELS lines in file order
    offsets = [[float(v) for v in m.split()] for m in re.findall(r"OFFSET([^\n]*)", text)]
    np.testing.assert_allclose(motion.skeleton.offsets, np.array(offsets) * scale, atol=1e-12)
    channels = [tuple(m.split()[1:]) for m in re.findall(r"CHANNELS([^\n]*)", text)]
    assert [
        c for c, e in zip(motion.skeleton.channels, motion.skeleton.end_site, strict=True) if not e
    ] == channels
    frames = np.linspace(0, motion.n_frames - 1, 25).astype(int)
    ref = _reference_positions(motion, raw, frames, scale)
    np.testing.assert_allclose(motion.positions()[frames], ref, rtol=0, atol=1e-9)


def test_units_detected_and_overridden(takes):
    # the rigs themselves: test.bvh leg bones of about 43 (cm), test3.bvh of about 0.33 (m)
    assert takes["test"].provenance["units"] == "cm"
    assert takes["test3"].provenance["units"] == "m"
    leg = takes["test"].skeleton.offsets[takes["test"].skeleton.index("LeftLeg")]
    assert 0.3 < np.linalg.norm(leg) < 0.6
    path = takes["test3"].provenance["source"]
    as_cm = read_bvh(path, units="cm")
    np.testing.assert_allclose(as_cm.skeleton.offsets, takes["test3"].skeleton.offsets * 0.01)
    with pytest.raises(DataFormatError, match="unknown units"):
        read_bvh(path, units="furlong")


def test_frame_rate_and_end_sites(takes):
    assert takes["test"].fps == 30.0 and takes["test3"].fps == 24.0
    sk = takes["test"].skeleton
    assert sk.end_site.sum() == 5 and "Head_end" in sk.names
    assert np.all(takes["test"].rotations[:, sk.end_site] == np.eye(3))
    # position channels on non-root joints are kept per frame
    assert takes["test"].local_translations is None
    assert takes["test3"].local_translations is not None


@pytest.mark.parametrize("clip", ["test", "test3"])
def test_write_read_round_trip(takes, clip, tmp_path):
    motion = takes[clip]
    for units in ("m", "cm"):
        path = tmp_path / f"{clip}_{units}.bvh"
        write_bvh(motion, path, units=units)
        back = read_bvh(path)
        assert back.provenance["units"] == units
        assert back.skeleton.names == motion.skeleton.names
        assert back.skeleton.channels == motion.skeleton.channels
        np.testing.assert_array_equal(back.skeleton.parents, motion.skeleton.parents)
        np.testing.assert_allclose(back.skeleton.offsets, motion.skeleton.offsets, atol=1e-12)
        assert back.fps == motion.fps and back.n_frames == motion.n_frames
        np.testing.assert_allclose(back.rotations, motion.rotations, rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.root_positions, motion.root_positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(back.positions(), motion.positions(), rtol=0, atol=1e-12)
    assert len(list(tmp_path.iterdir())) == 2  # no temporary files left behind
    # Euler tracks are written continuous (animation packages interpolate them)
    raw = _raw_frames((tmp_path / f"{clip}_m.bvh").read_text())
    is_rot = [c.endswith("rotation") for chans in back.skeleton.channels for c in chans]
    assert np.abs(np.diff(raw[:, is_rot], axis=0)).max() < 180.0


@settings(max_examples=60, deadline=None)
@given(
    order=st.sampled_from(["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]),
    seed=st.integers(0, 2**32 - 1),
    gimbal=st.booleans(),
)
def test_write_read_any_order_property(order, seed, gimbal):
    """Every Tait-Bryan order, random rotations, also exactly at gimbal lock."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-180, 180, size=(5, 2, 3))
    if gimbal:
        angles[:, :, 1] = rng.choice([-90.0, 90.0], size=(5, 2))
    chans = tuple(f"{a}rotation" for a in order)
    skeleton = Skeleton(names=("r", "j"), parents=np.array([-1, 0]), offsets=np.eye(3)[:2],
                        channels=(chans, chans))
    R = euler_to_matrix(np.deg2rad(angles), order)
    motion = Motion(skeleton, 30.0, np.zeros((5, 3)), R)
    with tempfile.TemporaryDirectory() as d:
        write_bvh(motion, Path(d) / "p.bvh")
        back = read_bvh(Path(d) / "p.bvh")
    np.testing.assert_allclose(back.rotations, R, atol=1e-12)


def test_write_motion_built_elsewhere(tmp_path):
    """Channel-less joints get ZXY rotations (plus root position); round trip is exact."""
    rng = np.random.default_rng(0)
    skeleton = Skeleton(
        names=("pelvis", "thigh", "shin", "toe", "spine"),
        parents=np.array([-1, 0, 1, 2, 0]),
        offsets=np.array([[0, 0.9, 0], [0.1, 0, 0], [0, -0.45, 0], [0, -0.45, 0.1], [0, 0.2, 0]]),
        end_site=np.array([False, False, False, True, False]),
    )
    angles = rng.normal(scale=1.0, size=(40, 5, 3))
    angles[:, 3] = 0.0
    motion = Motion.from_angles(skeleton, 60.0, rng.normal(size=(40, 3)), angles)
    path = tmp_path / "synth.bvh"
    write_bvh(motion, path)
    back = read_bvh(path)
    assert back.skeleton.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Xrotation",
        "Yrotation",
    )
    assert back.skeleton.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    np.testing.assert_allclose(back.rotations, motion.rotations, atol=1e-12)
    np.testing.assert_allclose(back.positions(), motion.positions(), atol=1e-12)


def test_write_deepmimic_clip(tmp_path):
    """A real clip from another format (no channel layout, joints not in file order)."""
    motion = load_dataset("deepmimic", clips=["walker/turn_left0"])["walker/turn_left0"]
    path = tmp_path / "turn.bvh"
    write_bvh(motion, path)
    back = read_bvh(path)
    sk = motion.skeleton
    # end sites come back as <parent>_end, <parent>_end2, ... in their original order
    names = {}
    for j in range(sk.n_joints):
        if sk.end_site[j]:
            parent = sk.names[sk.parents[j]]
            k = sum(1 for n in names.values() if n.startswith(f"{parent}_end"))
            names[j] = f"{parent}_end" + (str(k + 1) if k else "")
        else:
            names[j] = sk.names[j]
    order = [back.skeleton.index(names[j]) for j in range(sk.n_joints)]
    assert back.fps == motion.fps
    np.testing.assert_allclose(back.positions()[:, order], motion.positions(), atol=1e-12)
    rotating = ~sk.end_site
    np.testing.assert_allclose(
        back.rotations[:, order][:, rotating], motion.rotations[:, rotating], atol=1e-12
    )


def test_write_refuses_what_bvh_cannot_hold(tmp_path):
    skeleton = Skeleton(
        names=("root", "elbow"),
        parents=np.array([-1, 0]),
        offsets=np.ones((2, 3)),
        channels=(("Zrotation",), ("Xrotation",)),
    )
    motion = Motion(skeleton, 30.0, np.zeros((3, 3)), rotvec_to_matrix(np.full((3, 2, 3), 0.3)))
    with pytest.raises(DataFormatError, match=r"joint 'root', frame 0: .*'Z'"):
        write_bvh(motion, tmp_path / "x.bvh")
    motion.rotations[2, 1, 0, 0] = np.nan
    with pytest.raises(DataFormatError, match=r"x.bvh: motion rotations are not finite at frame 2"):
        write_bvh(motion, tmp_path / "x.bvh")
    assert not (tmp_path / "x.bvh").exists()


def test_any_rotation_order_and_position_channels(tmp_path):
    """Two-axis, repeated-axis and interleaved channel lists, against scipy."""
    text = """HIERARCHY
ROOT a
{
  OFFSET 0 1 0
  CHANNELS 4 Yrotation Xposition zROTATION Zposition
  JOINT b
  {
    OFFSET 0.5 0 0
    CHANNELS 3 Xrotation Zrotation Xrotation
    JOINT c
    {
      OFFSET 0 0.5 0
      CHANNELS 2 Yposition Yrotation
      End Site
      {
        OFFSET 0 0 0.25
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.01
10 0.1 20 0.2 30 40 50 0.7 60
-10 -0.1 -20 -0.2 -30 -40 -50 -0.7 -60
"""
    motion = read_bvh(_write(tmp_path, text))
    assert motion.provenance["units"] == "m" and motion.fps == 100.0
    assert motion.skeleton.channels[0] == ("Yrotation", "Xposition", "Zrotation", "Zposition")
    raw = _raw_frames(text)
    ref = _reference_positions(motion, raw, [0, 1], 1.0)
    np.testing.assert_allclose(motion.positions(), ref, atol=1e-12)
    # root: X and Z replace the OFFSET, Y keeps it
    np.testing.assert_allclose(motion.positions()[0, 0], [0.1, 1.0, 0.2])


# -- bad input --------------------------------------------------------------------------


def _mutate(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text
    return text.replace(old, new, count)


def _frame_line(text: str, k: int) -> int:
    """1-based line number of frame ``k``."""
    lines = text.splitlines()
    return lines.index(next(line for line in lines if line.startswith("Frame Time"))) + 2 + k


def test_bad_input_errors_name_file_and_line(small_text, tmp_path):
    frame0 = _frame_line(small_text, 0)
    body = small_text.splitlines()
    n_values = len(body[frame0 - 1].split())
    channels_line = next(n for n, line in enumerate(body, 1) if "CHANNELS 3" in line)
    cases = {
        "empty": ("", r"empty file"),
        "blank": ("  \n\n", r"empty file"),
        "truncated header": (small_text[: small_text.index("thigh.L")], r"no MOTION"),
        "truncated hierarchy": (
            small_text[: small_text.index("JOINT thigh.L")] + "MOTION\n",
            r"line \d+: truncated hierarchy",
        ),
        "truncated frames": (small_text.rsplit("\n", 3)[0] + "\n", r"truncated.*declares 6"),
        "truncated mid-line": (
            small_text[:-200],
            rf"line {frame0 + 5} \(frame 5\): expected {n_values}",
        ),
        "unknown channel": (
            _mutate(small_text, "CHANNELS 3 Xrotation", "CHANNELS 3 Xrotashun"),
            rf"line {channels_line}: unknown channel name 'Xrotashun'",
        ),
        "short frame line": (
            _mutate(small_text, " -6.553231 ", " "),
            rf"line {frame0} \(frame 0\): expected {n_values} values, found {n_values - 1}",
        ),
        "too many frames": (_mutate(small_text, "Frames: 6", "Frames: 5"), r"declares 5 frames"),
        "too few frames": (_mutate(small_text, "Frames: 6", "Frames: 60"), r"truncated"),
        "non-numeric": (
            _mutate(small_text, "-6.553231", "-6.55x3231"),
            rf"line {frame0} \(frame 0\): not a number: '-6.55x3231'",
        ),
        "non-finite": (_mutate(small_text, "-6.553231", "nan"), r"frame 0\): value 10 is not"),
        "bad frame count": (_mutate(small_text, "Frames: 6", "Frames: six"), r"bad frame count"),
        "bad frame time": (
            _mutate(small_text, "Frame Time: 0.041667", "Frame Time: 0"),
            r"bad frame time",
        ),
        "no frame time": (_mutate(small_text, "Frame Time: 0.041667\n", ""), r"'Frame Time: T'"),
        "duplicate joint": (
            _mutate(small_text, "JOINT shin.R", "JOINT shin.L"),
            r"'shin.L' is used twice",
        ),
        "missing offset": (
            _mutate(small_text, "OFFSET 0.000000 0.230300 0.012070", ""),
            r"'spine.001' has no OFF",
        ),
        "two roots": (_mutate(small_text, "MOTION", "ROOT b\n{\n}\nMOTION"), r"a second ROOT"),
        "not text": (small_text.encode().replace(b"pelvis.L", b"pelvis\xff"), r"not utf-8 text"),
    }
    for case, (text, pattern) in cases.items():
        path = _write(tmp_path, text, name=f"{case.replace(' ', '_')}.bvh")
        with pytest.raises(DataFormatError) as info:
            read_bvh(path)
        assert str(path) in str(info.value), case
        assert re.search(pattern, str(info.value)), (case, str(info.value))
    with pytest.raises(DataFormatError, match="cannot read"):
        read_bvh(tmp_path / "does-not-exist.bvh")


def test_small_real_file_reads(small_text, tmp_path):
    motion = read_bvh(_write(tmp_path, small_text.replace("\n", "\r\n")))
    assert motion.n_frames == 6 and motion.local_translations is not None


# -- fuzzing: nothing but DataFormatError escapes read_bvh ------------------------------

_mutation = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1), st.binary(max_size=0)),
    st.tuples(st.just("delete"), st.floats(0, 1), st.binary(max_size=0)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=12)),
    st.tuples(
        st.just("insert"),
        st.floats(0, 1),
        st.sampled_from(
            [
                b"{",
                b"}",
                b"JOINT",
                b"End Site",
                b"OFFSET",
                b"CHANNELS 3",
                b"CHANNELS 99",
                b"\n",
                b"MOTION",
                b"ROOT",
                b"-",
                b".",
                b"e",
                b"nan",
                b"1e999",
                b"Frames: 0",
                b"\x00",
            ]
        ),
    ),
)


@pytest.fixture(scope="module")
def fuzz_dir():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


def _read_or_format_error(path: Path) -> None:
    try:
        motion = read_bvh(path)
    except DataFormatError as err:
        assert str(path) in str(err)
    else:
        assert isinstance(motion, Motion)
        assert np.all(np.isfinite(motion.rotations))


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(mutations=st.lists(_mutation, min_size=1, max_size=4))
def test_fuzz_mutated_real_file(small_text, fuzz_dir, mutations):
    data = small_text.encode()
    for kind, where, blob in mutations:
        at = int(where * len(data))
        if kind == "truncate":
            data = data[:at]
        elif kind == "delete":
            data = data[:at] + data[at + 1 + at % 17 :]
        else:
            data = data[:at] + blob + data[at:]
    path = fuzz_dir / "mutated.bvh"
    path.write_bytes(data)
    _read_or_format_error(path)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=400), prefix=st.sampled_from([b"", b"HIERARCHY\nROOT r\n{\n"]))
def test_fuzz_random_bytes(fuzz_dir, data, prefix):
    path = fuzz_dir / "random.bvh"
    path.write_bytes(prefix + data)
    _read_or_format_error(path)
