"""Hostile C3D files (issue 22): a crash or a runaway allocation of the native parser is
one line naming the file, and a folder with one bad take reads the others.

The mutants are the real trial of the ``plug-in-gait`` dataset with 8 bytes of its
parameter section changed (found by random search: ezc3d 1.7.2 in the same process
dies of SIGSEGV on the first and allocates without end on the second).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
import warnings

import pytest

from synergy_core.errors import DataFormatError
from synergy_core.io.c3d import read_c3d
from synergy_core.io.datasets import SkippedFileWarning, fetch, load_source

SEGFAULT = [(1748, 32), (7858, 127), (5951, 153), (7076, 7), (4988, 37), (4214, 237),
            (5561, 18), (5515, 33)]  # fmt: skip
RUNAWAY = [(4399, 222), (9369, 73), (1569, 154), (6665, 199), (6435, 183), (8947, 234),
           (9051, 220), (7157, 235)]  # fmt: skip


@pytest.fixture(scope="module")
def trial():
    return fetch("plug-in-gait")["dynamic.c3d"]


def _mutant(trial, path, changes):
    raw = bytearray(trial.read_bytes())
    for offset, value in changes:
        raw[offset] = value
    path.write_bytes(bytes(raw))
    return path


def test_the_segfault_mutant_kills_ezc3d_in_process(trial, tmp_path):
    """The ground truth of the test below: in-process, ezc3d dies of this file."""
    path = _mutant(trial, tmp_path / "crash.c3d", SEGFAULT)
    proc = subprocess.run([sys.executable, "-c", f"import ezc3d; ezc3d.c3d({str(path)!r})"],
                          capture_output=True, timeout=120)  # fmt: skip
    assert proc.returncode == -11


@pytest.mark.parametrize("changes, pattern", [
    (SEGFAULT, r"not a readable C3D file \(ezc3d crashed reading it: SIGSEGV; the file is "),
    (RUNAWAY, r"not a readable C3D file \((RuntimeError: std::bad_alloc|MemoryError|ezc3d "
              r"crashed|ezc3d did not finish)"),
])  # fmt: skip
def test_a_native_crash_is_one_line(trial, tmp_path, changes, pattern):
    path = _mutant(trial, tmp_path / "bad.c3d", changes)
    start = time.perf_counter()
    with pytest.raises(DataFormatError) as err:
        read_c3d(path)
    assert time.perf_counter() - start < 60
    message = str(err.value)
    assert message.startswith(str(path)) and "\n" not in message, message
    assert re.search(pattern, message), message


def test_a_folder_with_one_bad_take_reads_the_others(trial, tmp_path):
    shutil.copy(trial, tmp_path / "good.c3d")
    _mutant(trial, tmp_path / "bad.c3d", SEGFAULT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        clips = load_source(tmp_path)
    assert list(clips) == ["good"] and clips["good"].n_markers > 30
    skipped = [str(w.message) for w in caught if w.category is SkippedFileWarning]
    assert len(skipped) == 1 and "bad.c3d: not a readable C3D file (ezc3d crashed" in skipped[0]
    (tmp_path / "good.c3d").unlink()
    with pytest.raises(DataFormatError, match=r"bad.c3d: not a readable C3D file"):
        load_source(tmp_path)  # nothing reads: an error, not an empty result


def test_the_real_trial_reads_as_before(trial):
    import ezc3d
    import numpy as np

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        markers = read_c3d(trial)
    direct = np.asarray(ezc3d.c3d(str(trial))["data"]["points"])
    assert markers.n_frames == direct.shape[2] and markers.n_markers == direct.shape[1]
