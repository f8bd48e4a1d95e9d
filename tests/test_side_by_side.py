"""The side-by-side benchmark tool (issue 15): its probes measure the tree they are given."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import probes  # noqa: E402
import side_by_side  # noqa: E402


def test_every_case_names_a_probe_with_its_arguments():
    for cases in side_by_side.CASES.values():
        for _, args, key, _ in cases:
            assert args[0] in probes.PROBES and key
            assert probes.PROBES[args[0]].__code__.co_argcount == len(args) - 1


def test_startup_probe_reports_the_tree_it_imported():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    probe = [sys.executable, str(ROOT / "benchmarks" / "probes.py"), "startup"]
    done = subprocess.run(probe, env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert Path(out["tree"]).resolve() == ROOT and 0 <= out["import_s"] <= out["parser_s"]


def test_unknown_benchmark_is_refused(capsys):
    with pytest.raises(SystemExit) as stop:
        side_by_side.main(["--baseline", "HEAD", "--only", "crowd,nope"])
    assert stop.value.code == 2
    assert "--only: unknown nope" in capsys.readouterr().err
