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

from synergy_core.cli.data_map import add_reading_options
from synergy_core.errors import SynergyError


@dataclass
class PipelineContext:
    """What the stages share: options, the output folder and results so far."""

    out: Path
    dataset: str
    quick: bool
    results: dict = field(default_factory=dict)
    joint_map: Path | None = None
    repair: bool = False
    units: str | None = None
    up: str | None = None

    def reading_options(self) -> list[str]:
        """``--joint-map FILE``, ``--repair``, ``--units`` and ``--up`` as given, for the
        commands a stage runs."""
        return ((["--joint-map", str(self.joint_map)] if self.joint_map else [])
                + (["--repair"] if self.repair else [])
                + (["--units", self.units] if self.units else [])
                + (["--up", self.up] if self.up else []))

    def report(self, line: str = "") -> None:
        print(line, flush=True)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pipeline",
        help="the main job: data summary, synergies, synthesis, crowds and stimuli",
    )
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--dataset", default="deepmimic", metavar="NAME_OR_PATH",
                   help="dataset name, or a file or folder of one's own files (deepmimic)")
    p.add_argument("--joint-map", type=Path, metavar="FILE.toml",
                   help="joint roles for rigs the names and geometry do not settle")
    add_reading_options(p)
    p.add_argument("--only", nargs="*", metavar="STAGE", help="run only these stages")
    p.add_argument("--quick", action="store_true", help="shorter runs (for tests)")
    p.set_defaults(func=_run)


def stages() -> list:
    """Installed stages, in order: list of (name, function)."""
    eps = sorted(entry_points(group="synergy.pipeline"), key=lambda e: e.name)
    return [(ep.name, ep) for ep in eps]


def _run(args) -> int:
    ctx = PipelineContext(out=Path(args.out), dataset=args.dataset, quick=args.quick,
                          joint_map=args.joint_map, repair=args.repair, units=args.units,
                          up=args.up)
    if ctx.joint_map is not None:
        from synergy_core.body.jointmap import load_joint_map

        load_joint_map(ctx.joint_map)  # a bad file stops here, before any stage runs
    known = {n: n.split("-", 1)[-1] for n, _ in stages()}
    unknown = [s for s in args.only or [] if s not in known and s not in known.values()]
    if args.only is not None and (unknown or not args.only):
        raise SynergyError(f"--only {' '.join(unknown)}: no such stage; stages are "
                           f"{', '.join(known.values())}")  # fmt: skip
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
