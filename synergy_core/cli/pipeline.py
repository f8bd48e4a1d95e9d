"""``synergy pipeline``: the main job, end to end on the built-in default data.

Stages are contributed by the top-level packages through the entry-point group
``synergy.pipeline`` (value ``module:function``); they run in the order of their
names (``10-data``, ``20-learn``, ...). Each stage is ``stage(ctx) -> None`` where
``ctx`` is a :class:`PipelineContext`; stages read what earlier ones left in it.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path


@dataclass
class PipelineContext:
    """What the stages share: options, the output folder and results so far."""

    out: Path
    dataset: str
    quick: bool
    results: dict = field(default_factory=dict)

    def report(self, line: str = "") -> None:
        print(line, flush=True)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pipeline",
        help="the main job: data summary, synergies, synthesis, crowds and stimuli",
    )
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--dataset", default="deepmimic", help="dataset name (default: deepmimic)")
    p.add_argument("--only", nargs="*", metavar="STAGE", help="run only these stages")
    p.add_argument("--quick", action="store_true", help="shorter runs (for tests)")
    p.set_defaults(func=_run)


def stages() -> list:
    """Installed stages, in order: list of (name, function)."""
    eps = sorted(entry_points(group="synergy.pipeline"), key=lambda e: e.name)
    return [(ep.name, ep) for ep in eps]


def _run(args) -> int:
    ctx = PipelineContext(out=Path(args.out), dataset=args.dataset, quick=args.quick)
    ctx.out.mkdir(parents=True, exist_ok=True)
    for name, ep in stages():
        short = name.split("-", 1)[-1]
        if args.only and short not in args.only and name not in args.only:
            continue
        ctx.report(f"== {short} ==")
        t0 = time.perf_counter()
        ep.load()(ctx)
        ctx.report(f"   ({time.perf_counter() - t0:.1f} s)")
    ctx.report(f"All outputs are in {ctx.out.resolve()}")
    return 0
