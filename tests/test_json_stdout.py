"""``--json``: standard output is the JSON document and nothing else (issue 26).

PsychoPy logs ``WARNING Monitor specification not found...`` to ``sys.stdout``; child
processes and C code write to file descriptor 1. With ``--json`` all of that goes to
standard error, so that ``json.loads(stdout)`` works.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys

import numpy as np
import pytest
from faults_support import CLI

from synergy_core.cli import build_parser, contraction, main
from synergy_core.cli.json_stdout import JsonRouter, is_json_document

CONTRACTION = ["contraction", "--topology", "chain", "--n", "3", "--k", "1.0", "--json"]

# a command that prints like a library would, around its JSON document, also from a
# child process (file descriptor 1) and, at the end, without a line break
NOISY = (
    "import subprocess, sys\n"
    "from synergy_core.cli import contraction\n"
    "run = contraction._run\n"
    "def noisy(args):\n"
    "    print('2.9637 \\tWARNING \\tMonitor specification not found.', flush=True)\n"
    "    subprocess.run(['echo', 'from a child process'], check=True)\n"
    "    code = run(args)\n"
    "    sys.stdout.write('3.1 \\tINFO no line break at the end')\n"
    "    return code\n"
    "contraction._run = noisy\n" + CLI
)


def test_json_lines_and_other_lines_are_told_apart():
    assert is_json_document('{"a": 1}\n') and is_json_document("[1, 2]")
    for line in ("2.9637 \tWARNING \tMonitor specification not found", "1.5", '"text"',
                 "{not json}", "", "[1, 2", "null"):  # fmt: skip
        assert not is_json_document(line), line
    doc, other = io.StringIO(), io.StringIO()
    router = JsonRouter(doc, other)
    router.write('2.1 WARNING x\n{"a"')
    router.write(': [1,\n')  # a document split over two lines is not one document
    router.write('2]}\n{"b": 2}\nrest')
    router.finish()
    assert doc.getvalue() == '{"b": 2}\n'
    assert other.getvalue() == '2.1 WARNING x\n{"a": [1,\n2]}\nrest'


def test_stdout_is_json_only_in_process(monkeypatch, capsys):
    run = contraction._run

    def noisy(args):
        print("2.9637 \tWARNING \tMonitor specification not found. Creating a temporary one...")
        return run(args)

    monkeypatch.setattr(contraction, "_run", noisy)
    assert main(CONTRACTION) == 0
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert isinstance(report, dict) and report
    assert "WARNING \tMonitor specification not found" in err
    # without --json the line stays on standard output
    assert main(CONTRACTION[:-1]) == 0
    assert "Monitor specification" in capsys.readouterr().out


def test_stdout_is_json_only_from_a_child_process_and_unfinished_lines():
    done = subprocess.run([sys.executable, "-c", NOISY, *CONTRACTION], capture_output=True,
                          text=True, timeout=240)  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert isinstance(report, dict) and report
    for line in ("Monitor specification not found", "from a child process", "no line break"):
        assert line in done.stderr, (line, done.stderr)


def test_every_json_option_is_a_flag():
    """The routing applies to every command whose ``--json`` is a plain flag."""
    parser = build_parser()
    found = []

    def walk(p, path):
        for action in p._actions:
            if "--json" in action.option_strings:
                found.append(path)
                assert action.nargs == 0 and action.const is True, path
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    walk(child, [*path, name])

    walk(parser, [])
    assert ["experiment", "timing"] in found and ["contraction"] in found
    assert len(found) >= 9


@pytest.mark.render
def test_timing_self_test_json_parses_whole():
    """The real self-test under its own Xvfb: PsychoPy's monitor warning goes to stderr."""
    args = ["experiment", "timing", "--json", "--seconds", "0.2", "--window", "320x240"]
    done = subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True, text=True,
                          timeout=400)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    out = json.loads(done.stdout)
    assert "frame_interval_ms_median" in out and "live_frame_ms_16_pointlight" in out
    assert all(np.isfinite(v) for v in out.values())
    assert "Monitor specification not found" in done.stderr
