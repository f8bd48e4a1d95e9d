import os
from pathlib import Path

import pytest

from synergy_core.atomic import atomic_path


def test_atomic_write_renames_with_normal_permissions(tmp_path):
    target = tmp_path / "sub" / "table.csv"
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".csv" and tmp.parent == target.parent
        tmp.write_text("a,b\n")
        assert not target.exists()
    assert target.read_text() == "a,b\n"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_umask_is_never_changed_and_still_applies(tmp_path, monkeypatch):
    """The temporary is created with mode 0666 under the kernel's umask: the process
    umask is never set (not even for an instant: another thread could create a file
    meanwhile). The umask is read from /proc, as the product never does."""
    status = Path("/proc/self/status").read_text()
    umask = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("Umask:")), 8)

    def forbidden(mask):
        raise AssertionError(f"os.umask({mask:o}) called")

    monkeypatch.setattr(os, "umask", forbidden)
    target = tmp_path / "t.txt"
    with atomic_path(target) as tmp:
        tmp.write_text("x")
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_an_os_error_without_a_file_names_the_final_path(tmp_path):
    """A full disk during write() names no file; the error names the output."""
    import errno

    target = tmp_path / "run.json"
    with pytest.raises(OSError) as caught, atomic_path(target):
        raise OSError(errno.ENOSPC, "No space left on device")
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []
    # an error about another file (an input read inside the block) is left alone
    with pytest.raises(FileNotFoundError) as caught, atomic_path(target):
        open(tmp_path / "missing.csv")  # noqa: SIM115
    assert caught.value.filename == str(tmp_path / "missing.csv")
