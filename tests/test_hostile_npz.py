"""Hostile body-frame NPZ files (issue 22): refused with one line before any space is
allocated from what they declare, or read right and fast.

Cases edit the real ``humanoid_walk.npz`` of the ``amp-humanoid`` dataset; the large tree
is a synthetic chain (its parents are the ground truth).
"""

from __future__ import annotations

import io
import re
import time
import zipfile

import numpy as np
import pytest

from synergy_core.body.rotations import matrix_to_quat
from synergy_core.errors import DataFormatError
from synergy_core.io import bodies_npz
from synergy_core.io.bodies_npz import read_body_npz
from synergy_core.io.datasets import fetch


@pytest.fixture(scope="module")
def walk():
    path = fetch("amp-humanoid")["humanoid_walk.npz"]
    with np.load(path) as doc:
        return path, {k: doc[k] for k in bodies_npz.KEYS}


def _refused(path, pattern: str) -> None:
    with pytest.raises(DataFormatError) as err:
        read_body_npz(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message, message
    assert re.search(pattern, message), message


def _npy(array: np.ndarray, shape=None) -> bytes:
    """``array`` as .npy bytes, its header claiming ``shape`` where given."""
    buf = io.BytesIO()
    np.save(buf, array)
    raw = buf.getvalue()
    if shape is None:
        return raw
    old = repr(array.shape).encode()
    new = repr(shape).encode()
    header_len = int.from_bytes(raw[8:10], "little")
    header = raw[10 : 10 + header_len].replace(old, new)
    header = header.rstrip(b" \n")
    header += b" " * (header_len - len(header) - 1) + b"\n"
    assert len(header) == header_len
    return raw[:10] + header + raw[10 + header_len :]


def _zip(path, members: dict[str, bytes], compress: bool = False):
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in members.items():
            z.writestr(name + ".npy", data)
    return path


def _members(arrays: dict) -> dict[str, bytes]:
    return {k: _npy(np.asarray(v)) for k, v in arrays.items()}


def test_a_header_that_lies_about_its_shape_is_refused(tmp_path, walk):
    _, arrays = walk
    members = _members(arrays)
    pos = arrays["body_positions"]
    members["body_positions"] = _npy(pos, shape=(10**9, 10**6, 3))  # 43.7 TiB declared
    _refused(_zip(tmp_path / "lie.npz", members),
             r"body_positions: the header declares shape \(1000000000, 1000000, 3\) of float32 "
             r"\(12000000000000000 bytes\); the member holds \d+ bytes")  # fmt: skip


def test_a_zip_bomb_is_refused_from_its_declared_size(tmp_path, walk, monkeypatch):
    """The limit scales to real files (2 GiB); here it is lowered to 16 MiB so that the
    bomb (64 MiB of zeros in 64 KiB) is quick to build."""
    _, arrays = walk
    monkeypatch.setattr(bodies_npz, "MAX_MEMBER_BYTES", 16 << 20)
    members = _members(arrays)
    members["body_rotations"] = _npy(np.zeros((1 << 21, 1, 4)))
    path = _zip(tmp_path / "bomb.npz", members, compress=True)
    assert path.stat().st_size < 1 << 20
    _refused(path, r"body_rotations declares 67108992 bytes uncompressed \(limit 16777216\)")
    real = read_body_npz(fetch("amp-humanoid")["humanoid_dance.npz"])  # the real files pass
    assert real.n_frames == 902


@pytest.mark.parametrize(
    "key, value, pattern",
    [("body_positions", "complex", r"body_positions is not real numbers \(complex64\)"),
     ("body_rotations", "bool", r"body_rotations is not real numbers \(bool\)"),
     ("fps", np.array(True), r"fps must be one number, got bool of shape \(\)"),
     ("fps", np.array("60"), r"fps must be one number, got <U2"),
     ("fps", np.array([60.0, 30.0]), r"fps must be one number, got float64 of shape \(2,\)"),
     ("body_names", np.arange(15), r"body_names must be a list of names, got int64")],
)  # fmt: skip
def test_values_of_the_wrong_kind_are_refused(tmp_path, walk, key, value, pattern):
    _, arrays = walk
    if isinstance(value, str):
        base = arrays[key]
        value = base + 1j * base if value == "complex" else base != 0
    path = tmp_path / "m.npz"
    np.savez(path, **{**arrays, key: value})
    _refused(path, pattern)


def test_not_a_zip_or_truncated_is_refused(tmp_path, walk):
    path, _ = walk
    raw = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    _refused(tmp_path / "cut.npz", r"not a NumPy .npz file")
    (tmp_path / "text.npz").write_text("fps = 60\n")
    _refused(tmp_path / "text.npz", r"not a NumPy .npz file")


def _chain(n_bodies: int, n_frames: int, seed: int = 0):
    """A chain of bodies 0.1 m apart, each joint turning smoothly: world poses."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    angles = np.cumsum(rng.normal(0.0, 0.03, (n_frames, n_bodies, 3)), axis=0)
    local = Rotation.from_rotvec(angles.reshape(-1, 3)).as_matrix()
    local = local.reshape(n_frames, n_bodies, 3, 3)
    world = np.empty_like(local)
    pos = np.zeros((n_frames, n_bodies, 3))
    world[:, 0] = local[:, 0]
    for j in range(1, n_bodies):
        world[:, j] = world[:, j - 1] @ local[:, j]
        pos[:, j] = pos[:, j - 1] + world[:, j - 1] @ np.array([0.0, 0.1, 0.0])
    return pos, matrix_to_quat(world)


def test_three_thousand_bodies_take_seconds_not_minutes(tmp_path):
    """3,000 bodies x 50 frames took 119 s (O(bodies^2 x frames)); the parents here are
    the ground truth, each body hanging from the one before."""
    pos, quat = _chain(3000, 50)
    path = tmp_path / "chain.npz"
    np.savez(path, fps=np.array(60), body_names=np.array([f"b{j}" for j in range(3000)]),
             body_positions=pos, body_rotations=quat)  # fmt: skip
    start = time.perf_counter()
    motion = read_body_npz(path, units="m")
    took = time.perf_counter() - start
    np.testing.assert_array_equal(motion.skeleton.parents, np.arange(-1, 2999))
    np.testing.assert_allclose(motion.skeleton.offsets[1:], [[0.0, 0.1, 0.0]] * 2999, atol=1e-9)
    assert took < 40.0, took  # about 2 s on a quiet 2-core machine


def test_a_declared_size_over_the_real_limit_is_refused_unread(tmp_path, walk):
    """The zip directory of a real file edited to declare 4 GB for one member (as an
    11 MB zip bomb declares 4.47 GiB): refused by the 2 GiB limit before reading."""
    path, _ = walk
    raw = bytearray(path.read_bytes())
    name = b"body_rotations.npy"
    entry = raw.index(b"PK\x01\x02")
    while raw[entry + 46 : entry + 46 + len(name)] != name:  # central directory entries
        entry = raw.index(b"PK\x01\x02", entry + 4)
    raw[entry + 24 : entry + 28] = (4_000_000_000).to_bytes(4, "little")
    (tmp_path / "big.npz").write_bytes(bytes(raw))
    _refused(tmp_path / "big.npz", r"body_rotations declares 4000000000 bytes uncompressed "
                                   r"\(limit 2147483648\)")  # fmt: skip
