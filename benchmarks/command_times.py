"""Start-up time of the commands, each in a fresh process, side by side with a baseline.

    python benchmarks/command_times.py [--baseline COMMIT] [--rounds 7]

CPU seconds (user + system of the child, its threads included; wall clock beside) of
``synergy --help``, ``synergy bench --help`` and ``python -c "import synergy_core"``,
median over ``--rounds`` interleaved runs, in two modes: ``PYTHONDONTWRITEBYTECODE=1``
(no bytecode of this tree is ever cached, so its modules are compiled on every start;
as on the development machine) and bytecode cached (``PYTHONPYCACHEPREFIX`` in a
temporary folder, written by a first, untimed run; as after a wheel install). With
``--baseline``, that commit is checked out into a temporary git worktree (removed
afterwards) and put first on ``PYTHONPATH``, so the same console script imports it.
Children start in a neutral folder: ``python -c`` puts its working folder first on
``sys.path``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
COMMANDS = {
    "synergy --help": [str(BIN / "synergy"), "--help"],
    "synergy bench --help": [str(BIN / "synergy"), "bench", "--help"],
    "import synergy_core": [sys.executable, "-c", "import synergy_core"],
}


def _time(cmd: list[str], env: dict, cwd: str) -> tuple[float, float]:
    """CPU and wall seconds of one run of ``cmd``."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, check=True, env=env, cwd=cwd)
    wall = time.perf_counter() - w0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime, wall


def _cell(runs: list[tuple[float, float]]) -> str:
    cpu = statistics.median(c for c, _ in runs)
    wall = statistics.median(w for _, w in runs)
    return f"{cpu:.3f} ({wall:.3f})"


def measure(trees: dict[str, dict], rounds: int, tmp: Path) -> list[str]:
    """Markdown rows: command, mode, then CPU (wall) per tree."""
    unset = ("PYTHONDONTWRITEBYTECODE", "PYTHONPYCACHEPREFIX", "PYTHONPATH")
    base = {k: v for k, v in os.environ.items() if k not in unset}
    rows = []
    for mode in ("no bytecode cache", "bytecode cached"):
        for name, cmd in COMMANDS.items():
            envs = {}
            for tree, env in trees.items():
                cache = {"PYTHONPYCACHEPREFIX": str(tmp / f"pyc-{tree}")}
                no_cache = {"PYTHONDONTWRITEBYTECODE": "1"}
                envs[tree] = base | env | (no_cache if mode == "no bytecode cache" else cache)
                _time(cmd, envs[tree], str(tmp))  # untimed: page cache, bytecode cache
            runs: dict[str, list[tuple[float, float]]] = {t: [] for t in envs}
            for _ in range(rounds):
                for tree, env in envs.items():
                    runs[tree].append(_time(cmd, env, str(tmp)))
            cells = " | ".join(_cell(v) for v in runs.values())
            rows.append(f"| `{name}` | {mode} | {cells} |")
            print(rows[-1], flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", help="git commit to time beside this tree")
    p.add_argument("--rounds", type=int, default=7, help="interleaved runs per tree (median)")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be >= 1")
    with tempfile.TemporaryDirectory(prefix="synergy-command-times-") as tmp:
        trees: dict[str, dict] = {"after": {}}
        worktree = Path(tmp) / "baseline"
        if args.baseline:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(worktree),
                            args.baseline], check=True, capture_output=True)  # fmt: skip
            trees = {"before": {"PYTHONPATH": str(worktree)}, **trees}
        try:
            print(f"load {os.getloadavg()[0]:.1f}; CPU s (wall s), median of {args.rounds}")
            print("| command | mode | " + " | ".join(trees) + " |")
            print("|---|---|" + "---|" * len(trees))
            measure(trees, args.rounds, Path(tmp))
            print(f"load {os.getloadavg()[0]:.1f}")
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(worktree)], capture_output=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
