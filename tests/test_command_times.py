"""The start-up timing tool (issue 15) times each command in both bytecode modes."""

import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import command_times  # noqa: E402


def test_every_command_is_timed_in_both_modes(capsys):
    assert command_times.main(["--rounds", "1"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| `")]
    assert len(rows) == 2 * len(command_times.COMMANDS)
    for row in rows:
        cpu, wall = map(float, re.fullmatch(r".*\| ([\d.]+) \(([\d.]+)\) \|", row).groups())
        assert 0 < cpu < 30 and 0 < wall < 60


def test_rounds_below_one_are_refused():
    with pytest.raises(SystemExit) as stop:
        command_times.main(["--rounds", "0"])
    assert stop.value.code == 2
