"""Run files (``run.npz`` of ``synergy simulate``) are checked on load (issue 13): a key
missing, of the wrong shape or type, or with values no run can have is one line naming
the file and the key, exit 2, and nothing is written.

The run is a real simulation (the thesis's all-to-all example, 1 s, synthesised walkers);
each case edits one key of it.
"""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.figures import Figures
from stimuli.runfile import RunFileError, read_run
from synergy_core import crowd as sc
from synergy_core.cli import main


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    scenario = sc.load("thesis-1-all-to-all-fulfils")
    crowd, record, result = sc.run(scenario, duration_s=1.0)
    path, _ = sc.save(tmp_path_factory.mktemp("run") / "run.npz", scenario, crowd, record, result)
    with np.load(path) as z:
        return path, {k: z[k] for k in z.files}


def _edited(tmp_path, arrays: dict, **change) -> object:
    out = dict(arrays)
    for key, value in change.items():
        if value is None:
            del out[key]
        else:
            out[key] = value
    path = tmp_path / "edited.npz"
    np.savez(path, **out)
    return path


def _nan_at(a, f, n):
    a = a.copy()
    a[f, n, 2, 1] = np.nan
    return a


def test_a_real_run_reads_back(run):
    path, arrays = run
    checked = read_run(path)
    assert checked["positions"].shape == arrays["positions"].shape
    assert checked["fps"] == float(arrays["fps"])
    figures = Figures.from_run(path)
    assert figures.n_avatars == arrays["positions"].shape[1] and figures.names[0]


CASES = {
    "no positions": (lambda a: {"positions": None}, "run file lacks the key(s) positions"),
    "nan": (lambda a: {"positions": _nan_at(a["positions"], 5, 1)},
            "key 'positions': frame 5, avatar 1 is nan; expected finite and within 10000 m"),
    "far": (lambda a: {"positions": a["positions"] * 1e6},
            "key 'positions': frame 0, avatar 0 is"),
    "3-d positions": (lambda a: {"positions": a["positions"][..., 0]},
                      "key 'positions' has shape"),
    "integer positions": (lambda a: {"positions": a["positions"].astype(int)},
                          "key 'positions' has type int64"),
    "parent out of range": (lambda a: {"parents": np.where(np.arange(len(a["parents"])) == 3,
                                                           99, a["parents"])},
                            "key 'parents' is not a tree"),
    "parents short": (lambda a: {"parents": a["parents"][:-1]}, "key 'parents' has shape"),
    "names short": (lambda a: {"joint_names": a["joint_names"][:-1]},
                    "key 'joint_names' has shape"),
    "fps 0": (lambda a: {"fps": np.asarray(0.0)}, "key 'fps' is 0.0; expected one frame rate"),
    "fps nan": (lambda a: {"fps": np.asarray(np.nan)}, "key 'fps' is nan"),
    "fps list": (lambda a: {"fps": np.array([30.0, 60.0])}, "key 'fps' is [30.0, 60.0]"),
    "times short": (lambda a: {"times": a["times"][:-1]}, "key 'times' has shape"),
    "times backwards": (lambda a: {"times": a["times"][::-1].copy()},
                        "key 'times' does not increase"),
    "roots inf": (lambda a: {"roots": np.where(a["roots"] > 0, np.inf, a["roots"])},
                  "key 'roots': frame 0, avatar"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_an_edited_run_is_refused_naming_the_file_and_key(case, run, tmp_path, capsys):
    change, message = CASES[case]
    path = _edited(tmp_path, run[1], **change(run[1]))
    out = tmp_path / "markers.csv"
    assert main(["stimuli", "markers", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"synergy: error: {path}: ") and "\n" not in err, err
    assert message in err, err
    assert not out.exists()


def test_a_truncated_or_missing_run_is_one_line(run, tmp_path):
    cut = tmp_path / "cut.npz"
    cut.write_bytes(run[0].read_bytes()[: run[0].stat().st_size // 2])
    with pytest.raises(RunFileError, match=r"cut.npz: not a readable run file"):
        read_run(cut)
    data = bytearray(run[0].read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte inside the compressed positions
    cut.write_bytes(bytes(data))
    with pytest.raises(RunFileError, match=r"cut.npz: not a readable run file"):
        read_run(cut)
    with pytest.raises(RunFileError, match=r"gone.npz: no such run file"):
        read_run(tmp_path / "gone.npz")
