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
    for group, target in (("synergy.commands", sub), ("synergy.benchmarks", bench_sub)):
        for ep in sorted(entry_points(group=group), key=lambda e: e.name):
            try:
                register = ep.load()
            except ImportError as err:
                _unavailable(target, ep.name, err)
                continue
            register(target)
    bench.set_defaults(func=lambda args: bench.print_help() or 0)
    return parser


def _unavailable(sub: argparse._SubParsersAction, name: str, err: ImportError) -> None:
    """A command whose module cannot be imported: it explains why when it is run.

    One broken or missing optional part never takes the other commands down.
    """
    p = sub.add_parser(name, help=f"(unavailable: {err})", add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)

    def explain(args) -> int:
        raise SynergyError(f"'{name}' is unavailable: {err}")

    p.set_defaults(func=explain)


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
