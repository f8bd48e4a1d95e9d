"""``synergy simulate SCENARIO -o run.npz``: run a crowd scenario, write npz + JSON metrics."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from synergy_core.cli.progress import Progress
from synergy_core.config import MAX_DURATION_S, option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a crowd scenario (shipped name or TOML path); write run.npz and run.json",
    )
    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="shipped name or TOML file")
    p.add_argument("-o", "--out", metavar="RUN.npz", help="output file (metrics go to RUN.json)")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    p.add_argument("--duration", type=option(0.0, MAX_DURATION_S, lo_open=True), metavar="S",
                   help="override the scenario duration")  # fmt: skip
    p.set_defaults(func=_simulate)


def _simulate(args) -> int:
    from synergy_core import crowd as sc
    from synergy_core.dynamics.contraction import ContractionReport, ContractionWarning
    from synergy_core.errors import ConfigError

    if args.list:
        for name, description in sc.available().items():
            print(f"{name:36s} {description}")
        return 0
    if args.scenario is None or args.out is None:
        raise ConfigError("synergy simulate needs SCENARIO and -o RUN.npz (or --list)")
    if Path(args.out).suffix != ".npz":
        raise ConfigError(f"-o {args.out}: the run is written as RUN.npz and its metrics beside "
                          "it as RUN.json; give a name ending in .npz")  # fmt: skip
    scenario = sc.load(args.scenario)
    crowd, record, result = sc.run(scenario, args.duration, Progress("simulation steps"))
    if result["contraction"] is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("always", ContractionWarning)
            report = ContractionReport(**result["contraction"])
            report.warn_if_violated(f"{scenario.source} [coupling]")
    npz, js = sc.save(args.out, scenario, crowd, record, result)
    keys = (
        "synchronized",
        "sync_time_s",
        "min_distance_m",
        "goals_reached",
        "contraction_bound_holds",
        "agrees",
    )
    print(json.dumps({k: result[k] for k in keys}))
    print(f"wrote {npz} and {js}")
    return 0
