"""C3D reading (files written here with ezc3d itself), writing, and marker CSV."""

from __future__ import annotations

import warnings

import ezc3d
import numpy as np
import pandas as pd
import pytest

from synergy_core.body.markers import point_light_set
from synergy_core.errors import DataFormatError
from synergy_core.io.c3d import MarkerGapWarning, read_c3d, write_c3d, write_marker_csv
from synergy_core.io.datasets import load_dataset


def _ezc3d_file(path, xyz, labels, rate=100.0, units="mm", residuals=None, y_screen=None):
    """A C3D file written by ezc3d directly; ``xyz`` is (F, M, 3) in the file's axes."""
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    if y_screen is not None:
        c.add_parameter("POINT", "Y_SCREEN", y_screen)
    F, M, _ = xyz.shape
    points = np.ones((4, M, F))
    points[:3] = xyz.transpose(2, 1, 0)
    c["data"]["points"] = points
    if residuals is not None:
        c["data"]["meta_points"] = {
            "residuals": residuals.T[None].astype(float),
            "camera_masks": np.zeros((7, M, F), dtype=bool),
        }
    c.write(str(path))
    return path


@pytest.fixture
def known():
    """Ground truth: 3 markers on known tracks, 50 frames, z up, millimetres."""
    t = np.arange(50) / 100.0
    xyz = np.stack(
        [
            np.stack([1000 * t, 20 * np.sin(t), 900 + 0 * t], -1),  # walking along x at 1 m/s
            np.stack([1000 * t, -150 + 0 * t, 500 + 10 * t], -1),
            np.stack([100 + 0 * t, 200 + 0 * t, 1700 + 0 * t], -1),
        ],
        axis=1,
    )
    return xyz


def test_read_units_axes_and_gaps(tmp_path, known):
    xyz = known.copy()
    residuals = np.zeros(xyz.shape[:2])
    residuals[10:13, 0] = -1.0  # gap coded by a negative residual
    xyz[20:24, 1] = 0.0  # gap coded by zeros
    path = _ezc3d_file(tmp_path / "walk.c3d", xyz, ["LASI", "RKNE", "HEAD "], residuals=residuals)
    with pytest.warns(MarkerGapWarning, match=r"walk.c3d: 2 of 3 markers.*LASI \(3 frames\)"):
        markers = read_c3d(path)
    assert markers.labels == ("LASI", "RKNE", "HEAD")
    assert markers.fps == 100.0 and markers.n_frames == 50
    assert markers.gaps == {"LASI": 3, "RKNE": 4, "HEAD": 0}
    assert markers.provenance == {"source": str(path), "format": "c3d", "units": "mm", "up": "z"}
    # z up in mm -> y up in metres: (x, y, z) -> (x, z, -y) / 1000
    expected = np.stack([known[..., 0], known[..., 2], -known[..., 1]], -1) / 1000.0
    ok = ~np.isnan(markers.positions)
    assert ok.sum() == 3 * (150 - 7)
    np.testing.assert_allclose(markers.positions[ok], expected[ok], atol=1e-6)  # float32 storage
    assert np.all(np.isnan(markers.positions[10:13, 0]))
    assert np.all(np.isnan(markers.positions[20:24, 1]))


def test_read_y_up_metres(tmp_path, known):
    path = _ezc3d_file(tmp_path / "m.c3d", known / 1e3, ["a", "b", "c"], units="m", y_screen="+Y")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no gaps, no warning
        markers = read_c3d(path)
    assert markers.provenance["up"] == "y"
    np.testing.assert_allclose(markers.positions, known / 1000.0, atol=1e-6)
    np.testing.assert_allclose(read_c3d(path, up="z").positions[..., 1], known[..., 2] / 1000.0,
                               atol=1e-6)


def test_bad_c3d_files(tmp_path, known):
    cases = {}
    xyz = known.copy()
    xyz[:, 1] = np.nan
    cases["nan-only marker"] = (_ezc3d_file(tmp_path / "nan.c3d", xyz, ["a", "RKNE", "c"]),
                                r"nan.c3d: marker\(s\) RKNE missing in every frame")
    cases["repeated labels"] = (_ezc3d_file(tmp_path / "r.c3d", known, ["a", "b", "a"]),
                                r"r.c3d: POINT:LABELS: .*repeated: a")
    cases["unknown units"] = (_ezc3d_file(tmp_path / "u.c3d", known, ["a", "b", "c"], units="ft"),
                              r"POINT:UNITS is 'ft'")
    good = _ezc3d_file(tmp_path / "walk.c3d", known, ["a", "b", "c"])
    data = good.read_bytes()
    (tmp_path / "cut.c3d").write_bytes(data[: len(data) // 2])
    cases["truncated"] = (tmp_path / "cut.c3d", r"cut.c3d: truncated: the header announces 50")
    (tmp_path / "junk.c3d").write_bytes(b"HIERARCHY\n" * 100)
    cases["not c3d"] = (tmp_path / "junk.c3d", r"junk.c3d: not a C3D file")
    (tmp_path / "empty.c3d").write_bytes(b"")
    cases["empty"] = (tmp_path / "empty.c3d", r"not a C3D file")
    cases["missing"] = (tmp_path / "none.c3d", r"none.c3d: cannot read file")
    for path, pattern in cases.values():
        with pytest.raises(DataFormatError, match=pattern):
            read_c3d(path)


@pytest.fixture(scope="module")
def point_lights():
    motion = load_dataset("walk-take", clips=["test"])["test"].slice(0, 120)
    return point_light_set(motion.skeleton).markers(motion)


def test_write_c3d_round_trip(tmp_path, point_lights):
    positions = point_lights.positions.copy()
    positions[30:35, 4] = np.nan
    markers = type(point_lights)(point_lights.labels, positions, point_lights.fps, name="pl")
    for units in ("mm", "m"):
        path = tmp_path / f"pl_{units}.c3d"
        write_c3d(markers, path, units=units)
        with pytest.warns(MarkerGapWarning, match="right_elbow"):
            back = read_c3d(path)
        assert back.labels == markers.labels and back.fps == markers.fps
        assert back.gaps == markers.gaps
        # float32 storage: about 1e-7 relative
        np.testing.assert_allclose(back.positions, markers.positions, atol=1e-6, equal_nan=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pl_m.c3d", "pl_mm.c3d"]


def test_marker_csv(tmp_path, point_lights):
    path = tmp_path / "pl.csv"
    write_marker_csv(point_lights, path)
    table = pd.read_csv(path)
    assert list(table.columns) == ["frame", "time_s", "marker", "x", "y", "z"]
    assert len(table) == point_lights.n_frames * point_lights.n_markers
    row = table[(table.frame == 7) & (table.marker == "left_knee")].iloc[0]
    np.testing.assert_allclose(row[["x", "y", "z"]].to_numpy(float),
                               point_lights.marker("left_knee")[7], atol=1e-8)
    np.testing.assert_allclose(row.time_s, 7 / point_lights.fps)
