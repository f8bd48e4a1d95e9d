"""ASF/AMC reading on the real take of the asf-amc dataset: units, any axis order, radians."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from synergy_core.body.rotations import matrix_to_euler
from synergy_core.errors import DataFormatError
from synergy_core.io.asfamc import _euler, find_asf, read_amc, read_asf, read_asf_amc
from synergy_core.io.datasets import fetch
from synergy_core.io.readers import read_motion

FRAMES = 120  # frames of the take used where the whole take is not needed


@pytest.fixture(scope="module")
def files():
    paths = fetch("asf-amc")
    return paths["test.asf"], paths["test.amc"]


@pytest.fixture(scope="module")
def short(files, tmp_path_factory):
    """The real ASF and the first FRAMES frames of the real AMC."""
    asf, amc = files
    lines = amc.read_text().splitlines()
    stop = next(n for n, line in enumerate(lines) if line.strip() == str(FRAMES + 1))
    folder = tmp_path_factory.mktemp("short")
    shutil.copy(asf, folder / "take.asf")
    (folder / "take.amc").write_text("\n".join(lines[:stop]) + "\n")
    return folder / "take.asf", folder / "take.amc"


def test_real_take(files):
    motion = read_asf_amc(*files)
    assert (motion.n_frames, motion.fps, motion.skeleton.n_joints) == (2751, 120.0, 38)
    assert motion.provenance["units_m"] == pytest.approx(0.0254 / 0.45)
    femur = np.linalg.norm(motion.skeleton.offsets[motion.skeleton.index("ltibia")])
    assert femur == pytest.approx(7.1578 * 0.0254 / 0.45)  # lfemur length of the ASF
    p = motion.positions()[::100]
    sk = motion.skeleton
    height = p[:, sk.index("head_end"), 1] - p[:, sk.index("ltoes_end"), 1]
    assert 1.4 < np.median(height) < 1.9


def _write(path_asf, path_amc, asf, values, frames, axis_order, dof_order, radians):
    """Write ``asf`` (its bones re-expressed in ``axis_order``, 3-dof rotations in
    ``dof_order``, the root's rotations after its translations in reverse order)."""
    unit = 1.0 if radians else np.pi / 180.0
    to_file = 1.0 / unit
    root_rot = [c for c in asf.root_order if c.startswith("R")]
    new_root = [c for c in asf.root_order if c.startswith("T")] + root_rot[::-1]
    lines = [":version 1.10", ":name test", ":units", "  mass 1.0",
             f"  length {asf.length_unit}", f"  angle {'rad' if radians else 'deg'}",
             ":root", f"   order {' '.join(new_root)}", f"   axis {axis_order}",
             "   position 0 0 0", "   orientation 0 0 0", ":bonedata"]
    new_values = {"root": np.zeros_like(values["root"])}
    r_axes = "".join(c[1] for c in root_rot)
    M = _euler(values["root"][:, [asf.root_order.index(c) for c in root_rot]] * np.pi / 180,
               r_axes)
    rot = matrix_to_euler(M, r_axes)[:, ::-1]  # angles of the reversed order
    for k, c in enumerate(new_root):
        if c.startswith("T"):
            new_values["root"][:, k] = values["root"][:, asf.root_order.index(c)]
        else:
            new_values["root"][:, k] = rot[:, k - 3] * to_file
    for b in asf.bones.values():
        C = _euler(b.axis * np.pi / 180, b.axis_order)
        axis = matrix_to_euler(C, axis_order[::-1])[::-1] * to_file
        rdofs = [d for d in b.dof if d.startswith("r")]
        dof = dof_order if len(rdofs) == 3 else tuple(b.dof)
        if len(rdofs) == 3:
            M = _euler(values[b.name] * np.pi / 180, "".join(d[1].upper() for d in b.dof))
            new = "".join(d[1].upper() for d in dof)
            new_values[b.name] = matrix_to_euler(M, new[::-1])[:, ::-1] * to_file
        else:
            new_values[b.name] = values[b.name] * np.pi / 180 * to_file
        lines += ["  begin", f"     name {b.name}",
                  "     direction " + " ".join(f"{v:.17g}" for v in b.direction),
                  f"     length {b.length!r}",
                  "     axis " + " ".join(f"{v:.17g}" for v in axis) + f" {axis_order}"]
        lines += [f"    dof {' '.join(dof)}"] if dof else []
        lines += ["  end"]
    lines += [":hierarchy", "  begin"]
    for parent, kids in asf.children.items():
        lines.append(f"    {parent} {' '.join(kids)}")
    lines += ["  end"]
    path_asf.write_text("\n".join(lines) + "\n")
    out = [":FULLY-SPECIFIED", ":RADIANS" if radians else ":DEGREES"]
    for f, number in enumerate(frames):
        out.append(str(number))
        for name, v in new_values.items():
            if v.shape[1]:
                out.append(name + " " + " ".join(f"{x:.17g}" for x in v[f]))
    path_amc.write_text("\n".join(out) + "\n")


@pytest.mark.parametrize(
    "axis_order, dof_order, radians",
    [("ZYX", ("rz", "rx", "ry"), False), ("YZX", ("ry", "rz", "rx"), True),
     ("XYZ", ("rx", "ry", "rz"), True)],
)
def test_any_axis_order_and_radians(short, tmp_path, axis_order, dof_order, radians):
    asf = read_asf(short[0])
    frames, values, degrees = read_amc(short[1], asf)
    assert degrees
    _write(tmp_path / "t.asf", tmp_path / "t.amc", asf, values, frames, axis_order,
           dof_order, radians)
    want = read_asf_amc(*short).positions()
    got = read_asf_amc(tmp_path / "t.asf", tmp_path / "t.amc").positions()
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_units_given(short):
    auto = read_asf_amc(*short)
    assert read_asf_amc(*short, units="inch").provenance["units_m"] == auto.provenance["units_m"]
    metres = read_asf_amc(*short, units="m")
    np.testing.assert_allclose(metres.positions(), auto.positions() / 0.0254, rtol=1e-12)
    with pytest.raises(DataFormatError, match="unknown units 'feet'"):
        read_asf_amc(*short, units="feet")


def test_amc_finds_its_asf_and_reads_through_read_motion(short, tmp_path):
    shutil.copy(short[0], tmp_path / "35.asf")
    shutil.copy(short[1], tmp_path / "35_01.amc")
    assert find_asf(tmp_path / "35_01.amc") == tmp_path / "35.asf"
    motion = read_motion(tmp_path / "35_01.amc")
    assert motion.name == "35_01" and motion.n_frames == FRAMES
    (tmp_path / "36.asf").write_text("")
    shutil.copy(short[1], tmp_path / "x.amc")
    with pytest.raises(DataFormatError, match="no ASF skeleton.*2 ASF files"):
        find_asf(tmp_path / "x.amc")


def test_bad_files_name_file_and_line(short, tmp_path):
    text = short[0].read_text()
    bad = tmp_path / "bad.asf"
    bad.write_text(text.replace("lfemur ltibia", "lfemur"))
    with pytest.raises(DataFormatError, match=r"bad.asf: bone\(s\) ltibia missing from"):
        read_asf(bad)
    bad.write_text(text.replace("axis 0 0 20  XYZ", "axis 0 0 20  XYQ", 1))
    with pytest.raises(DataFormatError, match=r"bad.asf:\d+: axis order 'XYQ'"):
        read_asf(bad)
    asf = read_asf(short[0])
    amc = short[1].read_text().splitlines()
    cut = tmp_path / "cut.amc"
    cut.write_text("\n".join(line for line in amc if not line.startswith("rtibia")) + "\n")
    with pytest.raises(DataFormatError, match=r"cut.amc:\d+: frame 1 lacks bone\(s\) rtibia"):
        read_amc(cut, asf)
    cut.write_text("\n".join(line + " 1" if line.startswith("ltibia") else line
                             for line in amc) + "\n")
    with pytest.raises(DataFormatError, match="bone 'ltibia' has 2 values; its dof lists 1"):
        read_amc(cut, asf)
