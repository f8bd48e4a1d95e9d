"""The command line's last line of defence: every error is one line naming the file and
the problem, an unexpected one with its type and where to report it; tracebacks only
with ``--debug`` or ``SYNERGY_DEBUG=1``; errors of the operating system (full disk,
permissions, read-only file system) name the path; the exit codes stay 2 for bad input,
1 for the operating system and for bugs, 130 for Ctrl-C.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from faults_support import CLI, one_line_error, snapshot, tmpfs

from synergy_core.cli import main, simulate
from synergy_core.errors import ConfigError

TINY = """name = "tiny"
description = "two avatars"
duration_s = 1.0
body = "none"

[[group]]
n = 2
period_s = 1.0
speed_m_s = 1.0
"""


def run_cli(*args: str, capsys) -> tuple[int, str]:
    try:
        code = main(list(args))
    except SystemExit as stop:  # argparse refused an option
        code = stop.code
    return code, capsys.readouterr().err.strip()


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture
def broken_simulate(monkeypatch):
    """``synergy simulate`` with a bug: a division by zero deep inside."""

    def divide(args) -> int:
        return int(len(args.scenario) / 0)

    monkeypatch.setattr(simulate, "_simulate", divide)


def test_an_unexpected_error_is_one_line_with_its_type(broken_simulate, tiny, capsys, monkeypatch):
    monkeypatch.delenv("SYNERGY_DEBUG", raising=False)
    code, err = run_cli("simulate", str(tiny), capsys=capsys)
    assert code == 1
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("synergy: internal error: ZeroDivisionError: division by zero; ")
    assert "report it" in err and "--debug" in err


@pytest.mark.parametrize("how", ["before", "after", "env"])
def test_debug_shows_the_traceback(broken_simulate, tiny, capsys, monkeypatch, how):
    monkeypatch.delenv("SYNERGY_DEBUG", raising=False)
    args = ["simulate", str(tiny)]
    if how == "before":
        args.insert(0, "--debug")
    elif how == "after":
        args.append("--debug")
    else:
        monkeypatch.setenv("SYNERGY_DEBUG", "1")
    code, err = run_cli(*args, capsys=capsys)
    assert code == 1
    assert err.startswith("Traceback (most recent call last):")
    assert "in divide" in err  # the frame where it happened
    assert err.splitlines()[-1].startswith("synergy: internal error: ZeroDivisionError")


def test_bad_input_keeps_exit_code_2_and_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("SYNERGY_DEBUG", raising=False)
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("n = 2", "n = 0"))
    out = str(tmp_path / "run.npz")
    code, err = run_cli("simulate", str(bad), "--out", out, capsys=capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("synergy: error: ") and str(bad) in err and "'n'" in err
    # with --debug the same line comes after the traceback
    code, err = run_cli("--debug", "simulate", str(bad), "--out", out, capsys=capsys)
    assert code == 2 and "Traceback" in err and ConfigError.__name__ in err
    assert err.splitlines()[-1].startswith("synergy: error: ")


def test_a_multi_line_message_becomes_one_line(monkeypatch, tiny, capsys):
    def boom(args) -> int:
        raise RuntimeError("first line\n  second line\n")

    monkeypatch.setattr(simulate, "_simulate", boom)
    code, err = run_cli("simulate", str(tiny), capsys=capsys)
    assert code == 1 and len(err.splitlines()) == 1
    assert "RuntimeError: first line second line;" in err


def test_ctrl_c_keeps_130(monkeypatch, tiny, capsys):
    def interrupted(args) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate, "_simulate", interrupted)
    code, err = run_cli("simulate", str(tiny), capsys=capsys)
    assert code == 130 and err.startswith("synergy: interrupted (Ctrl-C)")


def test_full_disk_names_the_path_and_leaves_no_temporary(tmp_path, tiny):
    """The run's JSON no longer fits: the message names it (before, the full disk was
    reported as 'No space left on device' alone)."""
    with tmpfs(tmp_path / "disk", size="8k") as disk:
        proc = subprocess.run([sys.executable, "-c", CLI, "simulate", str(tiny),
                               "--out", str(disk / "run.npz")],
                              capture_output=True, text=True, timeout=240)  # fmt: skip
        line = one_line_error(proc, "No space left on device")
        assert proc.returncode == 1
        assert line.startswith(f"synergy: error: {disk}/run.")  # the npz or its JSON
        assert not [p for p in snapshot(disk) if p.startswith(".")]  # no temporary left


def test_read_only_file_system_names_the_path(tmp_path, tiny, capsys):
    with tmpfs(tmp_path / "ro", readonly=True) as ro:
        code, err = run_cli("simulate", str(tiny), "--out", str(ro / "run.npz"), capsys=capsys)
        assert code == 1 and err == f"synergy: error: {ro / 'run.npz'}: Read-only file system"
        assert snapshot(ro) == {}


def test_permission_denied_names_the_path(tmp_path, tiny):
    """A folder the user may not write into: root without the capability to override
    file permissions (as an ordinary user is), so that the test also holds as root."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        proc = subprocess.run(["setpriv", "--bounding-set=-dac_override,-dac_read_search",
                               sys.executable, "-c", CLI, "simulate", str(tiny),
                               "--out", str(locked / "run.npz")],
                              capture_output=True, text=True, timeout=240,
                              env={**os.environ, "SYNERGY_DEBUG": "0"})  # fmt: skip
        line = one_line_error(proc, "Permission denied")
        assert proc.returncode == 1 and line == (
            f"synergy: error: {locked / 'run.npz'}: Permission denied"
        )
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


def test_an_os_error_naming_no_file_is_still_one_line(monkeypatch, tiny, capsys):
    import errno

    def full(args) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(simulate, "_simulate", full)
    code, err = run_cli("simulate", str(tiny), capsys=capsys)
    assert code == 1
    assert err == "synergy: error: No space left on device (no file named; --debug shows where)"


def test_a_folder_with_one_bad_take_reads_the_others_and_names_it_in_one_line(tmp_path, capsys):
    from synergy_core.io.datasets import fetch

    for member, path in fetch("bvh-rigs").items():
        (tmp_path / Path(member).name).write_bytes(path.read_bytes())
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT Hips\n")
    code, err = run_cli("data", "info", str(tmp_path), capsys=capsys)
    assert code == 0
    assert err.splitlines() == [err] and err.startswith("synergy: warning: left out: ")
    assert "bad.bvh" in err and "Traceback" not in err
