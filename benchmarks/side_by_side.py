"""Benchmarks of a baseline commit and of this tree, side by side in one run (issue 15).

    python benchmarks/side_by_side.py --baseline 3009757 [--only crowd,synth,...] [--out DIR]

Checks the baseline out into a temporary git worktree (removed afterwards), then runs
each probe of :mod:`benchmarks.probes` in a fresh process for the baseline and for this
tree in turn, ``--rounds`` times, and prints medians over the rounds as a Markdown table
(CPU time, one core; the load average beside). Sizes that the baseline cannot run in
reasonable time (the crowd at 10,000 avatars: a dense 10,000 x 10,000 Laplacian) run
for this tree only. ``--out DIR`` also writes every measurement to ``DIR/side_by_side.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBES = Path(__file__).with_name("probes.py")

#: (label, probe arguments, the value to compare, whether the baseline runs it)
CASES = {
    "crowd": [(f"crowd step, {n} avatars, ms", ["crowd", str(n), "none", "20", "3"], "step_ms",
               n <= 4096) for n in (1024, 2048, 4096, 10000)],
    "generator-crowd": [(f"crowd of synthesised walkers, {n}, step ms",
                         ["crowd", str(n), "generator", "10", "3"], "step_ms", True)
                        for n in (500, 1000, 2000)],
    "synth": [(f"synthesis step, {n} avatars, 120 Hz, ms", ["synth", str(n), "20", "3"],
               "step_ms", True) for n in (256, 4096, 5000)],
    "learn": [(f"anechoic fit n = {n}, s", ["learn", str(n), "1"], "fit_s", True)
              for n in range(1, 9)]
    + [(f"anechoic fit n = {n}, Q", ["learn", str(n), "1"], "q", True) for n in (3, 7)],
    "bvh": [("read_bvh of the long take, ms", ["bvh", "9"], "read_bvh_ms", True),
            ("read_bvh / plain parse speed", ["bvh", "9"], "ratio", True)],
    "startup": [("import synergy_core, s", ["startup"], "import_s", True),
                ("synergy --help parser, s", ["startup"], "parser_s", True)],
}  # fmt: skip


def _probe(tree: Path, args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, str(PROBES), *args], env=env, cwd=tree,
                          capture_output=True, text=True, timeout=1800)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"probe {' '.join(args)} failed in {tree}: {done.stderr.strip()[-500:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(out["tree"]).resolve() != tree.resolve():
        raise SystemExit(f"probe imported {out['tree']}, not {tree}")
    return out


def _worktree(ref: str, folder: Path) -> None:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(folder), ref],
                   check=True, capture_output=True)  # fmt: skip


def run(baseline: str, only: list[str], rounds: int) -> list[dict]:
    """Every case of ``only``: median over ``rounds`` of the baseline's and this tree's value."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="synergy-baseline-") as tmp:
        base = Path(tmp) / "tree"
        _worktree(baseline, base)
        try:
            cache: dict[tuple, dict] = {}
            for name in only:
                for label, args, key, both in CASES[name]:
                    trees = {"before": base, "after": ROOT} if both else {"after": ROOT}
                    values: dict[str, list[float]] = {t: [] for t in trees}
                    for r in range(rounds):
                        for t, tree in trees.items():
                            k = (t, tuple(args), r)
                            if k not in cache:
                                cache[k] = _probe(tree, args)
                            values[t].append(cache[k][key])
                    row = {"case": label, "load": os.getloadavg()[0]}
                    row |= {t: statistics.median(v) for t, v in values.items()}
                    row |= {f"{t}_runs": v for t, v in values.items()}
                    rows.append(row)
                    print(_line(row), flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           capture_output=True)  # fmt: skip
    return rows


def _line(row: dict) -> str:
    before = row.get("before")
    b = "-" if before is None else f"{before:.4g}"
    timed = row["case"].endswith(("ms", ", s"))  # times: how many times faster
    ratio = f"{before / row['after']:.2f}" if timed and before and row["after"] else "-"
    return f"| {row['case']} | {b} | {row['after']:.4g} | {ratio} | {row['load']:.1f} |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", required=True, help="git commit of the code before")
    p.add_argument("--only", default=",".join(CASES), help=f"comma-separated: {', '.join(CASES)}")
    p.add_argument("--rounds", type=int, default=3, help="runs per tree and case (median)")
    p.add_argument("--out", type=Path, help="folder for side_by_side.json")
    args = p.parse_args(argv)
    only = [s for s in args.only.split(",") if s]
    unknown = sorted(set(only) - set(CASES))
    if unknown or args.rounds < 1:
        p.error(f"--only: unknown {', '.join(unknown)}" if unknown else "--rounds must be >= 1")
    print("| case | before | after | before / after | load |\n|---|---|---|---|---|")
    rows = run(args.baseline, only, args.rounds)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        tmp = args.out / "side_by_side.json.part"
        tmp.write_text(json.dumps({"baseline": args.baseline, "rows": rows}, indent=1))
        tmp.replace(args.out / "side_by_side.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
