"""The ``synergy`` command line.

Subcommands are contributed by each top-level package through the entry-point
groups ``synergy.commands`` and ``synergy.benchmarks`` (see ``pyproject.toml``).
Each entry point is a function ``register(subparsers)`` that adds one parser
and sets its ``func``. This keeps the dependency arrows one way: the core never
imports ``stimuli`` or ``experiments``; they plug themselves in.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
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
    from synergy_core.cli.data_map import reading_given, repairs_reported

    try:
        with sigterm_as_interrupt(), repairs_reported(args), reading_given(args):
            return int(args.func(args) or 0)
    except SynergyError as err:
        print(f"synergy: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:  # Ctrl-C, or SIGTERM
        print(f"synergy: interrupted ({str(stop) or 'Ctrl-C'}); finished outputs are kept",
              file=sys.stderr)  # fmt: skip
        return 130
    except OSError as err:  # the operating system refused: one line, the path and the cause
        path = err.filename2 or err.filename  # a rename names its target second
        where = f"{path}: " if path else ""
        print(f"synergy: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While a command runs in the main thread, SIGTERM stops it as Ctrl-C does, so that
    its clean-up (temporary files, worker processes) runs before it exits."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame) -> None:
        raise KeyboardInterrupt(f"stopped by {signal.Signals(signum).name}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
