"""The ``synergy`` command line.

Subcommands are contributed by each top-level package through the entry-point
groups ``synergy.commands`` and ``synergy.benchmarks`` (see ``pyproject.toml``).
Each entry point is a function ``register(subparsers)`` that adds one parser
and sets its ``func``. This keeps the dependency arrows one way: the core never
imports ``stimuli`` or ``experiments``; they plug themselves in.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points

from synergy_core.errors import SynergyError


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every installed subcommand."""
    parser = argparse.ArgumentParser(
        prog="synergy",
        description="synergy-lab: learned movement synergies, online synthesis of walkers "
        "and crowds, rendering and psychophysics.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench = sub.add_parser("bench", help="benchmarks (speed and memory targets)")
    bench_sub = bench.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    for ep in sorted(entry_points(group="synergy.commands"), key=lambda e: e.name):
        ep.load()(sub)
    for ep in sorted(entry_points(group="synergy.benchmarks"), key=lambda e: e.name):
        ep.load()(bench_sub)
    bench.set_defaults(func=lambda args: bench.print_help() or 0)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``synergy`` console command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except SynergyError as err:
        print(f"synergy: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
