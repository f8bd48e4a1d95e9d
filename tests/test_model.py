"""SynergyModel: file format (npz + JSON, versioned), reconstruction, bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from synergy_core import SynergyModel
from synergy_core.body.skeleton import Skeleton
from synergy_core.demixing.model import ModelError, _content_sha256
from synergy_core.demixing.shifts import circular_shift
from synergy_core.errors import ModelFileError, SynergyError

T, S, D, n = 40, 2, 3, 2


def small_model() -> SynergyModel:
    rng = np.random.default_rng(0)
    skeleton = Skeleton(("hips", "knee"), np.array([-1, 0]), np.array([[0, 1, 0], [0, -0.4, 0]]))
    sources = rng.normal(size=(n, T))
    return SynergyModel(
        sources=sources / np.linalg.norm(sources, axis=1, keepdims=True),
        periodic=np.array([True, True]),
        styles=["walk", "run"],
        dof_labels=["hips.x", "hips.y", "knee.z"],
        means=rng.normal(size=(S, D)),
        weights=rng.normal(size=(S, D, n)),
        delays=rng.uniform(-5, 5, (S, D, n)),
        period_s=np.array([1.1, 0.7]),
        skeleton=skeleton,
        T=T,
        method="anechoic",
        provenance={"dataset": "synthetic", "q_fit": 0.9},
    )


def test_save_load_round_trip(tmp_path):
    model = small_model()
    npz, meta = model.save(tmp_path / "m" / "anechoic")
    assert npz.name == "anechoic.npz" and meta.name == "anechoic.json"
    for path in (tmp_path / "m" / "anechoic", npz, meta):
        loaded = SynergyModel.load(path)
        for name in ("sources", "periodic", "means", "weights", "delays", "period_s"):
            np.testing.assert_array_equal(getattr(loaded, name), getattr(model, name))
        assert loaded.styles == model.styles and loaded.dof_labels == model.dof_labels
        assert loaded.skeleton.names == model.skeleton.names and loaded.T == T
        assert loaded.provenance == model.provenance and loaded.method == "anechoic"
    assert json.loads(meta.read_text())["format_version"] == 2
    assert not list((tmp_path / "m").glob(".*"))  # no temporary files left


def test_reconstruct_follows_eq_4_1():
    model = small_model()
    s = model.style_index("run")
    x = model.reconstruct("run")
    assert x.shape == (T, D)
    expected = model.means[s][None] + sum(
        model.weights[s, :, j][None] * circular_shift(model.sources[j], model.delays[s, :, j]).T
        for j in range(n)
    )
    np.testing.assert_allclose(x, expected)
    np.testing.assert_allclose(model.reconstruct(s), x)
    with pytest.raises(SynergyError, match="no style 'jog'"):
        model.reconstruct("jog")


def test_inconsistent_arrays_are_refused():
    model = small_model()
    with pytest.raises(ModelError, match="'weights' has shape"):
        SynergyModel(**{**model.__dict__, "weights": np.zeros((S, D, n + 1))})
    with pytest.raises(ModelError, match="method"):
        SynergyModel(**{**model.__dict__, "method": "nmf"})


def test_other_version_is_refused(tmp_path):
    _, meta = small_model().save(tmp_path / "m")
    header = json.loads(meta.read_text())
    header["format_version"] = 99
    meta.write_text(json.dumps(header))
    with pytest.raises(ModelFileError, match="format_version 99"):
        SynergyModel.load(tmp_path / "m")


def test_corrupt_and_foreign_files_are_refused(tmp_path):
    npz, meta = small_model().save(tmp_path / "m")
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="SHA-256"):
        SynergyModel.load(npz)
    meta.write_text("{not json")
    with pytest.raises(ModelFileError, match="not a synergy-lab model header"):
        SynergyModel.load(npz)
    meta.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ModelFileError, match="not a synergy-lab model file"):
        SynergyModel.load(npz)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ModelFileError, match="no such model file"):
        SynergyModel.load(tmp_path / "other.npz")


def test_npz_without_the_arrays_is_corrupt(tmp_path):
    import hashlib

    npz, meta = small_model().save(tmp_path / "m")
    np.savez(npz, sources=np.zeros((n, T)))
    header = json.loads(meta.read_text())
    header["arrays_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    header["content_sha256"] = _content_sha256(header)  # a consistent, but foreign, pair
    meta.write_text(json.dumps(header))
    with pytest.raises(ModelFileError, match="corrupt model file"):
        SynergyModel.load(meta)
