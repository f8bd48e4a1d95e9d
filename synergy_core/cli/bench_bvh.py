"""``synergy bench bvh``: BVH reading and writing speed on the long walking take.

Times :func:`~synergy_core.io.bvh.read_bvh` and :func:`~synergy_core.io.bvh.write_bvh`
on ``test.bvh`` of the ``walk-take`` dataset (or ``--file``), median of ``--repeats``
runs in CPU time (wall clock beside). Side by side in the same run, as baselines for
the reader: a straightforward line-by-line parse of the ``MOTION`` block in Python
(``str.split`` and ``float`` per value, no header, no rotations), and
``bvhio.readAsBvh`` when ``bvhio`` is importable (it is not a dependency; install it
into the environment to compare).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from synergy_core.config import option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bvh", help="BVH reader/writer speed against baselines")
    p.add_argument("--file", metavar="PATH", help="BVH file (default: walk-take test.bvh)")
    p.add_argument("--repeats", type=option(1, 1000, integer=True),
                   default=5, help="timed runs per reader (median)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)


def _median_s(fn: Callable[[], object], repeats: int, result: dict, name: str) -> None:
    """Median CPU seconds of ``fn`` (this process) as ``result[name + "_s"]``, and the
    median wall seconds as ``result[name + "_wall_s"]``."""
    times, walls = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        times.append(time.process_time() - c0)
        walls.append(time.perf_counter() - w0)
    result[f"{name}_s"] = statistics.median(times)
    result[f"{name}_wall_s"] = statistics.median(walls)


def _python_lines(path: Path) -> list[list[float]]:
    """The straightforward baseline: every frame line split and converted in Python."""
    lines = path.read_text().split("MOTION", 1)[1].splitlines()[3:]
    return [[float(v) for v in line.split()] for line in lines if line.strip()]


def _run(args: argparse.Namespace) -> int:
    from synergy_core.io.bvh import read_bvh
    from synergy_core.io.bvh_writer import write_bvh

    if args.file:
        path = Path(args.file)
    else:
        from synergy_core.io.datasets import fetch

        path = fetch("walk-take")["test.bvh"]
    motion = read_bvh(path)
    result: dict = {
        "file": str(path),
        "frames": motion.n_frames,
        "joints": motion.skeleton.n_joints,
        "repeats": args.repeats,
        "clock": "CPU time of this process (_s); wall clock beside (_wall_s)",
    }
    for _ in range(2):  # twice, reader and baseline in turn: the second pass is reported
        _median_s(lambda: read_bvh(path), args.repeats, result, "read_bvh")
        _median_s(lambda: _python_lines(path), args.repeats, result, "python_lines")
    try:
        import bvhio
    except ImportError:
        result["bvhio_s"] = None
    else:
        _median_s(lambda: bvhio.readAsBvh(str(path)), args.repeats, result, "bvhio")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.bvh"
        _median_s(lambda: write_bvh(motion, out), args.repeats, result, "write_bvh")
    for name in ("python_lines", "bvhio"):
        base = result[f"{name}_s"]
        result[f"speedup_vs_{name}"] = None if base is None else base / result["read_bvh_s"]
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{path}: {motion.n_frames} frames, {motion.skeleton.n_joints} joints, "
          f"median of {args.repeats} runs")
    print(f"  read_bvh        {result['read_bvh_s'] * 1e3:8.1f} ms")
    print(f"  python lines    {result['python_lines_s'] * 1e3:8.1f} ms  "
          f"(its time / read_bvh's: {result['speedup_vs_python_lines']:.2f})")
    if result["bvhio_s"] is None:
        print("  bvhio           not installed (pip install bvhio to compare)")
    else:
        print(f"  bvhio.readAsBvh {result['bvhio_s'] * 1e3:8.1f} ms  "
              f"(its time / read_bvh's: {result['speedup_vs_bvhio']:.2f})")
    print(f"  write_bvh       {result['write_bvh_s'] * 1e3:8.1f} ms")
    return 0
