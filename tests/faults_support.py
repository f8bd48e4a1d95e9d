"""Fault injection for the tests: small and read-only file systems, a file-size limit,
process groups, and the state a command leaves on disk.

The mounts need root (CI runs as root): a tmpfs of a few kilobytes is a full disk, and
a tmpfs remounted read-only is a read-only folder (``chmod`` does not stop root).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pandas as pd

CLI = "import sys; from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"


@contextlib.contextmanager
def tmpfs(path: Path, size: str = "64k", files: dict[str, bytes] | None = None,
          readonly: bool = False) -> Iterator[Path]:  # fmt: skip
    """Mount a tmpfs of ``size`` at ``path`` holding ``files``, read-only if asked."""
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                   check=True)  # fmt: skip
    try:
        for name, data in (files or {}).items():
            (path / name).write_bytes(data)
        if readonly:
            subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True)
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=True)


def snapshot(folder: Path) -> dict[str, str]:
    """Relative path -> SHA-256 of every file under ``folder`` (hidden files included)."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def synergy(*args: str, limit_fsize: int | None = None, timeout: float = 240,
            cwd: Path | None = None) -> subprocess.CompletedProcess:  # fmt: skip
    """Run the ``synergy`` command in a subprocess, optionally under RLIMIT_FSIZE bytes
    with SIGXFSZ ignored (so writes fail with EFBIG instead of killing the process)."""
    code = CLI
    if limit_fsize is not None:
        code = (f"import resource, signal; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
                f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit_fsize}, {limit_fsize})); "
                + CLI)  # fmt: skip
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)  # fmt: skip


def one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Assert a non-zero exit with a one-line message (no traceback) holding ``needles``."""
    err = proc.stderr.strip()
    assert proc.returncode != 0, (proc.returncode, proc.stdout, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("synergy")]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def live_group_members(pgid: int) -> list[str]:
    """Processes (not zombies) whose process group is ``pgid``, as 'pid state cmd'."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        fields = text[text.rindex(")") + 2 :].split()
        state, group = fields[0], int(fields[2])
        if group == pgid and state != "Z":
            try:
                cmd = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:200]
            except OSError:
                cmd = "?"
            found.append(f"{stat.parent.name} {state} {cmd}")
    return found


def check_batch_folder(out: Path) -> pd.DataFrame:
    """The manifest lists exactly the files under final names, each with its checksum;
    no temporary file is left. Returns the manifest."""
    manifest = pd.read_csv(out / "manifest.csv", dtype={"viewpoint": str})
    hidden = [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert not hidden, f"temporaries left: {hidden}"
    finals = sorted(p.name for p in out.iterdir() if p.name != "manifest.csv")
    assert sorted(manifest["path"]) == finals
    for row in manifest.to_dict("records"):
        digest = hashlib.sha256((out / row["path"]).read_bytes()).hexdigest()
        assert digest == row["sha256"], row["path"]
    return manifest


def free_kib(path: Path) -> int:
    """Free space of the file system holding ``path``, KiB."""
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize // 1024
