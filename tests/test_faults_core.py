"""Fault injection, core: edited and corrupted model files, impossible motion data,
truncated and unwritable C3D files, clips that share a stem, frame rates that cannot be
recorded exactly, outputs that would overwrite a run, unknown stages, OS errors.

For each case: the expected message (one line, naming the file, key or option) and the
disk afterwards (nothing created, changed or left behind).
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from faults_support import one_line_error, snapshot, tmpfs
from synth_support import gait_model

from synergy_core import crowd as sc
from synergy_core.cli import main
from synergy_core.crowd.scenario import scenario_dir
from synergy_core.demixing.model import SynergyModel
from synergy_core.errors import ConfigError, DataFormatError, ModelFileError, OutputError
from synergy_core.io.bvh import read_bvh
from synergy_core.io.bvh_writer import write_bvh
from synergy_core.io.c3d import read_c3d, write_c3d
from synergy_core.io.datasets import load_source
from synergy_core.io.plausible import RepairedDataWarning

CLIP = "walker/0walk_forward"


def run_cli(*args: str, capsys) -> tuple[int, str]:
    try:
        code = main(list(args))
    except SystemExit as stop:  # argparse refused an option
        code = stop.code
    return code, capsys.readouterr().err.strip()


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("model")
    return gait_model().save(folder / "anechoic")


@pytest.mark.parametrize("edit", ["swap styles", "offsets x10", "rename a DOF", "period"])
def test_edited_model_headers_are_refused(tmp_path, model_files, edit, capsys):
    npz, meta = model_files
    header = json.loads(meta.read_text())
    if edit == "swap styles":
        header["styles"] = header["styles"][::-1]
    elif edit == "offsets x10":
        header["skeleton"]["offsets"] = (10 * np.asarray(header["skeleton"]["offsets"])).tolist()
    elif edit == "rename a DOF":
        header["dof_labels"][0] = header["dof_labels"][0] + "_x"
    else:
        header["T"] = header["T"] + 1
    (tmp_path / npz.name).write_bytes(npz.read_bytes())
    (tmp_path / meta.name).write_text(json.dumps(header))
    with pytest.raises(ModelFileError, match="header was edited"):
        SynergyModel.load(tmp_path / "anechoic")
    code, err = run_cli("synthesize", str(tmp_path / "anechoic.npz"), "--seconds", "1",
                        "--out", str(tmp_path / "s.bvh"), capsys=capsys)  # fmt: skip
    assert code == 2 and "anechoic.json: the header was edited" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anechoic.json", "anechoic.npz"]


def test_corrupted_model_arrays_are_refused(tmp_path, model_files):
    npz, meta = model_files
    data = bytearray(npz.read_bytes())
    data[len(data) // 3] ^= 0x01
    (tmp_path / npz.name).write_bytes(bytes(data))
    (tmp_path / meta.name).write_bytes(meta.read_bytes())
    with pytest.raises(ModelFileError, match="do not match the SHA-256"):
        SynergyModel.load(tmp_path / "anechoic")


@pytest.fixture(scope="module")
def walk(deepmimic):
    return deepmimic[CLIP]


def _bvh_lines(path):
    text = path.read_text().split("\n")
    first = next(i for i, line in enumerate(text) if line.startswith("Frame Time")) + 1
    return text, first


def test_bvh_with_an_impossible_frame_is_refused_or_repaired(tmp_path, walk):
    path = tmp_path / "take.bvh"
    write_bvh(walk, path)
    text, first = _bvh_lines(path)
    values = text[first + 7].split()
    values[0] = "100000.0"  # the root 100 km away in frame 7
    text[first + 7] = " ".join(values)
    path.write_text("\n".join(text))
    with pytest.raises(DataFormatError, match=r"take.bvh: frame 7 \(t = 0.2\d+ s\): the root"):
        read_bvh(path)
    with pytest.warns(RepairedDataWarning, match="1 impossible frame"):
        fixed = read_bvh(path, repair=True)
    assert np.abs(fixed.root_positions[7] - walk.root_positions[7]).max() < 0.05
    others = np.delete(fixed.root_positions, 7, 0)
    assert np.allclose(others, np.delete(walk.root_positions, 7, 0), atol=1e-5)
    values[0], values[5] = str(values[1]), "1e9"  # a huge angle instead
    text[first + 7] = " ".join(values)
    path.write_text("\n".join(text))
    with pytest.raises(DataFormatError, match=r"frame 7 .*column 5 is 1000000000.0 degrees"):
        read_bvh(path)
    values[5] = "nan"
    text[first + 7] = " ".join(values)
    path.write_text("\n".join(text))
    with pytest.raises(DataFormatError, match="frame 7"):
        read_bvh(path)


def test_bvh_frame_time_out_of_range(tmp_path, walk):
    path = tmp_path / "take.bvh"
    write_bvh(walk, path)
    text, first = _bvh_lines(path)
    text[first - 1] = "Frame Time: 1e-300"
    path.write_text("\n".join(text))
    with pytest.raises(DataFormatError, match="frame time 1e-300 s is outside"):
        read_bvh(path)


def _markers(walk):
    from synergy_core.body.markers import Markers, point_light_set

    marker_set = point_light_set(walk.skeleton)
    return Markers(marker_set.labels, marker_set.positions(walk.positions()), walk.fps, "w")


def test_c3d_cut_short_or_with_absurd_points_is_refused(tmp_path, walk):
    markers = _markers(walk)
    path = tmp_path / "w.c3d"
    write_c3d(markers, path)
    data = path.read_bytes()
    (tmp_path / "cut.c3d").write_bytes(data[: len(data) - 700])
    with pytest.raises(DataFormatError, match="cut.c3d: truncated"):
        read_c3d(tmp_path / "cut.c3d")
    far = markers.positions.copy()
    far[5, 2] = 1e16  # metres
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no gap warning: the data are complete
        bad = type(markers)(markers.labels, far, markers.fps, "far")
    write_c3d(bad, tmp_path / "far.c3d", units="m")
    with pytest.raises(DataFormatError, match=r"far.c3d: frame 5 .*a marker at \[1\.0+\d*e\+16"):
        read_c3d(tmp_path / "far.c3d")


def test_c3d_on_a_full_disk_or_over_a_size_limit_is_never_left_truncated(tmp_path, walk):
    markers = _markers(walk)
    with tmpfs(tmp_path / "disk", size="8k", files={"keep.txt": b"k" * 2000}) as disk:
        before = snapshot(disk)
        with pytest.raises(OutputError, match="w.c3d: "):
            write_c3d(markers, disk / "w.c3d")
        assert snapshot(disk) == before
    code = (
        "import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
        "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096)); "
        "from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    out = tmp_path / "limit" / "w.c3d"
    out.parent.mkdir()
    proc = subprocess.run([sys.executable, "-c", code, "stimuli", "markers", f"deepmimic:{CLIP}",
                           "--out", str(out)], capture_output=True, text=True)  # fmt: skip
    one_line_error(proc, str(out), "file-size limit")
    assert list(out.parent.iterdir()) == []


def test_clips_sharing_a_stem_are_both_kept(tmp_path, walk):
    write_bvh(walk, tmp_path / "take01.bvh")
    write_c3d(_markers(walk), tmp_path / "take01.c3d")
    write_bvh(walk, tmp_path / "take02.bvh")
    clips = load_source(tmp_path)
    assert sorted(clips) == ["take01.bvh", "take01.c3d", "take02"]
    assert clips["take01.c3d"].n_markers == 13 and clips["take01.bvh"].n_frames == walk.n_frames


def _scenario(tmp_path, **top) -> str:
    text = (scenario_dir() / "thesis-1-all-to-all-fulfils.toml").read_text()
    lines = [f"{k} = {v}" for k, v in top.items()]
    path = tmp_path / "s.toml"
    path.write_text("\n".join(lines) + "\n" + "\n".join(
        ln for ln in text.splitlines() if ln.split("=")[0].strip() not in top))  # fmt: skip
    return str(path)


@pytest.mark.parametrize(
    "top, message",
    [({"fps": 60, "record_fps": 25}, "'record_fps' 25 is not fps = 60 divided by a whole"),
     ({"duration_s": 1e9}, "'duration_s' must be seconds above 0 and up to 86400"),
     ({"duration_s": "nan"}, "'duration_s' must be seconds above 0"),
     ({"fps": 1e6}, "'fps' must be a rate in Hz above 0 and up to 1000")],
)  # fmt: skip
def test_scenario_rates_and_durations(tmp_path, top, message):
    with pytest.raises(ConfigError, match=message):
        sc.load(_scenario(tmp_path, **top))


def test_record_fps_is_exact(tmp_path):
    s = sc.load(_scenario(tmp_path, fps=60, record_fps=20, duration_s=1.0))
    crowd, record, _ = sc.run(s)
    assert np.allclose(np.diff(record.times), 1 / 20)


def test_simulate_never_overwrites_its_run_and_refuses_bad_numbers(tmp_path, capsys):
    code, err = run_cli("simulate", "thesis-1-all-to-all-fulfils", "-o",
                        str(tmp_path / "run.json"), capsys=capsys)  # fmt: skip
    assert code == 2 and "give a name ending in .npz" in err
    for value in ("0", "nan", "-1", "1e9"):
        code, err = run_cli("simulate", "thesis-1-all-to-all-fulfils", "-o",
                            str(tmp_path / "run.npz"), "--duration", value,
                            capsys=capsys)  # fmt: skip
        assert code == 2 and "argument --duration" in err and "up to 86400" in err
    assert list(tmp_path.iterdir()) == []


def test_unknown_pipeline_stage_runs_nothing(tmp_path, capsys):
    code, err = run_cli("pipeline", "--only", "lern", "--out", str(tmp_path / "out"),
                        capsys=capsys)  # fmt: skip
    assert code == 2 and "--only lern: no such stage; stages are data, learn" in err
    assert not (tmp_path / "out").exists()


def test_os_errors_are_one_line(tmp_path, capsys):
    marker_csv = ["stimuli", "markers", f"deepmimic:{CLIP}", "--out"]
    with tmpfs(tmp_path / "ro", readonly=True) as ro:
        code, err = run_cli(*marker_csv, str(ro / "w.csv"), capsys=capsys)
        assert code == 1 and err == f"synergy: error: {ro / 'w.csv'}: Read-only file system"
    (tmp_path / "w.csv").mkdir()  # the output path is a folder
    code, err = run_cli(*marker_csv, str(tmp_path / "w.csv"), capsys=capsys)
    assert code == 1 and err == f"synergy: error: {tmp_path / 'w.csv'}: Is a directory"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ro", "w.csv"]
    assert list((tmp_path / "w.csv").iterdir()) == []
