"""Dot occlusion as a batch design factor (issue 16): ``occlusion = [false, true]`` under
``[factors]`` makes a manifest column, puts ``occl`` into the occluded cells' file names,
and hides the dots behind the walker's body in those files only."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import stimuli.batch as batch
from stimuli.design import load_design
from stimuli.video import read_video
from synergy_core.errors import ConfigError

DESIGN = """
[design]
name = "occlusion"
seed = 3
repetitions = 1

[render]
width = 96
height = 64
fps = 20
duration_s = 0.5
camera = "fixed"
antialias = "none"
dot_radius_px = 1.5

[factors]
source = ["original"]
style = ["walk"]
viewpoint = ["side"]
display = [{display}]
occlusion = {occlusion}

[styles]
walk = "deepmimic:walker/0walk_forward"
"""


def _design(tmp_path: Path, display: str = '"pointlight"', occlusion: str = "[false, true]"):
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.format(display=display, occlusion=occlusion))
    return path


@pytest.mark.render
def test_occlusion_factor_in_the_manifest_and_the_files(tmp_path):
    out = tmp_path / "out"
    manifest = pd.read_csv(batch.run_batch(load_design(_design(tmp_path)), out, progress=False))
    assert list(manifest["occlusion"]) == [False, True]
    plain, hidden = manifest["path"]
    assert "occl" in hidden and "occl" not in plain
    assert manifest["seed"].nunique() == 2 and manifest["spec_sha256"].nunique() == 2
    lit = {p: int((read_video(out / p)[0][..., 0] > 128).sum()) for p in (plain, hidden)}
    assert 0 < lit[hidden] < lit[plain]  # the far arm and leg behind the body, side view
    # a manifest written before the factor existed still resumes (the column's default)
    table = pd.read_csv(out / batch.MANIFEST).drop(columns="occlusion")
    table.to_csv(out / batch.MANIFEST, index=False)
    assert list(batch.read_manifest(out)["occlusion"]) == [False, False]


@pytest.mark.parametrize(
    ("display", "occlusion", "message"),
    [('"avatar"', "[true]", r"\[factors.occlusion\] is a point-light factor"),
     ('"pointlight"', "[1]", r"\[factors.occlusion\] invalid level 1"),
     ('"pointlight"', "[true, true]", r"\[factors.occlusion\] levels must be distinct")],
)  # fmt: skip
def test_bad_occlusion_levels_name_the_factor(tmp_path, display, occlusion, message):
    with pytest.raises(ConfigError, match=message):
        load_design(_design(tmp_path, display, occlusion))
