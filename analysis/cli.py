"""``synergy analyze``: statistics of sessions and of convergence sweeps.

::

    synergy analyze PATH --out DIR [--factor F] [--manifest manifest.csv] [--max-dropped 1]
                    [--rt-min 0.15] [--rt-max 10] [--min-catch 0.75]
    synergy analyze convergence SWEEP_DIR --out DIR [--runs DIR_OF_RUN_JSON]
    synergy analyze recovery --datasets 50 [--participants 8] [--json]
    synergy analyze power DESIGN.toml --effect 0.5 [--contrast A,B] [--participants 4,8,16]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from analysis.errors import AnalysisError

USAGE = __doc__.split("::", 1)[1].strip("\n")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` subcommand."""
    p = sub.add_parser(
        "analyze", help="statistics, figures and an HTML report of sessions or sweeps",
        description="Analyse session data (ratings, psychometric functions, signal detection, "
        "Bradley-Terry), convergence sweeps, parameter recovery and power.",
        usage=USAGE, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=_dispatch)


def _parser(name: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=f"synergy analyze {name}".strip(), exit_on_error=False)


def _parse(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    try:
        return parser.parse_args(argv)
    except argparse.ArgumentError as err:
        raise AnalysisError(f"{parser.prog}: {err}") from None


def _dispatch(args: argparse.Namespace) -> int:
    argv = list(args.args)
    if not argv:
        print(f"usage:\n{USAGE}")
        return 2
    command = {"convergence": _convergence, "recovery": _recovery, "power": _power}.get(argv[0])
    if command is not None:
        return command(argv[1:])
    return _sessions(argv)


def _sessions(argv: list[str]) -> int:
    from analysis.exclusions import ExclusionRules
    from analysis.study import analyse

    p = _parser("")
    p.add_argument("path", help="folder of sessions (sub-*/ses-*/beh/*_beh.tsv) or one TSV")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--factor", help="factor to split and compare by (rating conditions, "
                   "d' by level, psychometric functions by level)")
    p.add_argument("--manifest", help="stimulus manifest.csv to join on the checksum")
    p.add_argument("--max-dropped", type=int, default=1, help="dropped frames tolerated per trial")
    p.add_argument("--rt-min", type=float, default=0.15, help="shortest valid RT, s")
    p.add_argument("--rt-max", type=float, default=10.0, help="longest valid RT, s")
    p.add_argument("--min-catch", type=float, default=0.75, help="catch-trial criterion")
    a = _parse(p, argv)
    rules = ExclusionRules(max_dropped_frames=a.max_dropped, rt_min_s=a.rt_min,
                           rt_max_s=a.rt_max, min_catch_correct=a.min_catch)
    res = analyse(a.path, a.out, rules=rules, factor=a.factor, manifest=a.manifest)
    if not res.ran:
        raise AnalysisError(res.failure())
    n_ex = int(res.trials["excluded"].sum())
    print(f"{len(res.infos)} session(s), {len(res.trials)} trials, {n_ex} excluded")
    for note in res.notes:
        print(f"note: {note}")
    for line in res.headlines:
        print(line)
    print(f"report: {(Path(a.out) / 'report.html').resolve()}")
    return 0


def _convergence(argv: list[str]) -> int:
    from analysis.convergence import analyse_sweep

    p = _parser("convergence")
    p.add_argument("sweep", help="output folder of synergy convergence --sweep (rates.csv)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--runs", help="folder of synergy simulate run.json files (sync times)")
    a = _parse(p, argv)
    res = analyse_sweep(a.sweep, a.out, runs=a.runs)
    for line in res["headlines"]:
        print(line)
    print(f"report: {(Path(a.out) / 'report.html').resolve()}")
    return 0


def _recovery(argv: list[str]) -> int:
    from analysis.recovery import run_recovery

    p = _parser("recovery")
    p.add_argument("--datasets", type=int, default=50, help="simulated data sets per check")
    p.add_argument("--participants", type=int, default=8, help="participants per data set")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="keep the simulated sessions and the per-data-set table here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = _parse(p, argv)
    res = run_recovery(a.datasets, a.participants, seed=a.seed, out=a.out, progress=sys.stderr)
    if a.json:
        print(json.dumps(res))
    else:
        for key, value in res.items():
            print(f"{key}: {value}")
    return 0


def _power(argv: list[str]) -> int:
    from analysis.power import power_analysis

    p = _parser("power")
    p.add_argument("design", help="experiment design TOML with an [observer] table")
    p.add_argument("--effect", type=float, required=True,
                   help="rating difference (latent scale) or threshold shift (intensity units)")
    p.add_argument("--contrast", help="A,B: the two levels compared (rating designs; default: "
                   "the first two levels of the observer's factor)")
    p.add_argument("--participants", default="4,8,12,16,24",
                   help="comma list of participant numbers to simulate")
    p.add_argument("--reps", type=int, default=20, help="simulated studies per number")
    p.add_argument("--target", type=float, default=0.8, help="power wanted")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = _parse(p, argv)
    try:
        ns = sorted({int(v) for v in a.participants.split(",") if v.strip()})
    except ValueError:
        raise AnalysisError(
            f"--participants: a comma list of ints, got {a.participants!r}"
        ) from None
    res = power_analysis(a.design, a.effect, ns, reps=a.reps, contrast=a.contrast,
                         target=a.target, seed=a.seed, progress=None if a.json else sys.stderr)
    if a.json:
        print(json.dumps(res))
    else:
        for row in res["curve"]:
            print(f"N = {row['participants']:3d}: power {row['power']:.2f} "
                  f"[{row['ci_low']:.2f}, {row['ci_high']:.2f}] ({row['reps']} studies)")
        print(res["answer"])
    return 0
