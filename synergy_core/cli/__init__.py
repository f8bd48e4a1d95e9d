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
import os
import signal
import sys
import threading
import traceback
from collections.abc import Iterator
from importlib.metadata import entry_points

from synergy_core.cli.warnlines import one_line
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


REPORT = ("this is a bug in synergy-lab: please report it to its maintainers with this line "
          "and the command; run again with --debug (or SYNERGY_DEBUG=1) for the traceback")


def debug_wanted(argv: list[str]) -> tuple[bool, list[str]]:
    """Whether ``--debug`` (anywhere before a ``--``) or ``SYNERGY_DEBUG=1`` asks for
    tracebacks; returns it and ``argv`` without the flag."""
    cut = argv.index("--") if "--" in argv else len(argv)
    flagged = "--debug" in argv[:cut]
    rest = [a for a in argv[:cut] if a != "--debug"] + argv[cut:]
    env = os.environ.get("SYNERGY_DEBUG", "").strip().lower() not in ("", "0", "no", "false")
    return flagged or env, rest


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``synergy`` console command.

    Exit codes: 0 done, 2 bad input (a :class:`SynergyError`), 1 refused by the operating
    system (the message names the path) or an unexpected error (one line with its type
    and where to report it; the traceback only with ``--debug``), 130 stopped by Ctrl-C or
    SIGTERM. Argparse's own usage errors exit 2.
    """
    debug, argv = debug_wanted(sys.argv[1:] if argv is None else list(argv))
    try:
        with sigterm_as_interrupt():
            return _run(argv)
    except SynergyError as err:
        _traceback(debug)
        print(f"synergy: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:  # Ctrl-C, or SIGTERM
        _traceback(debug)
        print(f"synergy: interrupted ({str(stop) or 'Ctrl-C'}); finished outputs are kept",
              file=sys.stderr)  # fmt: skip
        return 130
    except OSError as err:  # the operating system refused: one line, the path and the cause
        _traceback(debug)
        path = err.filename2 or err.filename  # a rename names its target second
        what = one_line(err.strerror or err)
        if path:
            print(f"synergy: error: {path}: {what}", file=sys.stderr)
        else:  # every writer names its file (atomic_path); this is a bug, but still one line
            print(f"synergy: error: {what} (no file named; --debug shows where)",
                  file=sys.stderr)  # fmt: skip
        return 1
    except Exception as err:  # last resort: never a traceback unless asked for
        _traceback(debug)
        detail = one_line(err) or "(no message)"
        print(f"synergy: internal error: {type(err).__name__}: {detail[:500]}; {REPORT}",
              file=sys.stderr)  # fmt: skip
        return 1


def _run(argv: list[str]) -> int:
    """Parse ``argv`` and run the command it names."""
    parser = build_parser()
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error (or set SYNERGY_DEBUG=1)")  # fmt: skip
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    from synergy_core.cli.data_map import reading_given, repairs_reported
    from synergy_core.cli.json_stdout import json_only_stdout
    from synergy_core.cli.warnlines import warnings_as_lines

    with json_only_stdout(getattr(args, "json", False) is True), repairs_reported(args), \
            reading_given(args), warnings_as_lines():  # fmt: skip
        return int(args.func(args) or 0)


def _traceback(debug: bool) -> None:
    """Print the traceback of the exception being handled when ``debug`` is on."""
    if debug:
        traceback.print_exc(file=sys.stderr)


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
