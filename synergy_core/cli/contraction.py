"""``synergy contraction``: the synchronisation bound of a coupling graph (DESIGN.md 6).

Example::

    synergy contraction --topology ring --n 8 --k 0.3
    synergy contraction --topology all-to-all --n 4 --k 0.2 --alpha 0.25 --json
    synergy contraction --adjacency graph.csv --k 1.5 --oscillator vdp --omega0 6.28
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from synergy_core.cli.progress import Progress
from synergy_core.config import fits_in_memory, option
from synergy_core.dynamics.contraction import VDP_DEFAULTS, ContractionReport, analyse
from synergy_core.dynamics.coupling import TOPOLOGIES, CouplingError


def _load_adjacency(path: str) -> np.ndarray:
    """An adjacency matrix from a text file (comma or whitespace separated) or ``.npy``."""
    p = Path(path)
    if not p.is_file():
        raise CouplingError(f"adjacency file {path} does not exist")
    try:
        if p.suffix == ".npy":
            return np.load(p, allow_pickle=False)
        return np.loadtxt(p, delimiter="," if p.suffix == ".csv" else None, ndmin=2)
    except ValueError as err:
        raise CouplingError(f"adjacency file {path}: not a numeric matrix ({err})") from err


#: Largest graph analysed: the dense eigen-analysis needs about 3 n^2 doubles (2.4 GB).
MAX_N = 10000
#: n x n double matrices alive at once in an analysis (adjacency, Laplacian and its
#: symmetric part, projection basis, the projected matrix and the eigensolver's copy).
DENSE_COPIES = 6


def format_report(report: ContractionReport) -> str:
    """Human-readable summary of a contraction analysis."""
    leader = f", alpha = {report.alpha:g}" if report.alpha > 0 else ""
    lines = [
        f"{report.topology} coupling of {report.n} {report.oscillator} oscillators, "
        f"k = {report.k:g}{leader}",
        f"  lambda2(L)             = {report.lambda2:.6g}",
        f"  coupling eigenvalue mu = {report.coupling_eigenvalue:.6g} 1/s",
        f"  sup lambda_max(J_s)    = {report.sup_lambda_max:.6g} 1/s",
        f"  bound: k > {report.bound:.6g}   margin k - bound = {report.margin:.6g}",
        f"  guaranteed rate        = {report.guaranteed_rate:.6g} 1/s",
        f"  synchronisation guaranteed: {'yes' if report.holds else 'NO'}",
    ]
    if report.leader_lock is not None:
        lines.append(f"  lock onto the leader guaranteed: {'yes' if report.leader_lock else 'no'}")
    if not report.holds:
        lines.append("warning: the couplings violate the sufficient contraction bound")
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    if (args.topology is None) == (args.adjacency is None):
        raise CouplingError("give exactly one of --topology (with --n) or --adjacency FILE")
    if args.topology is not None and args.n is None:
        raise CouplingError(f"--topology {args.topology} needs --n")
    topology = args.topology if args.topology is not None else _load_adjacency(args.adjacency)
    params = None
    if args.oscillator == "vdp":
        params = {"zeta": args.zeta, "a": args.a, "omega0": args.omega0}
    n = len(topology) if args.topology is None else args.n
    fits_in_memory(DENSE_COPIES * 8.0 * n * n, f"a contraction analysis of {n} avatars")
    solves = Progress(f"eigenvalue problems of {n} x {n} (an estimated total)")
    report = analyse(topology, args.n, args.k, args.alpha, args.oscillator, params,
                     progress=solves)  # fmt: skip
    if args.json:
        print(json.dumps(report.as_dict(), allow_nan=False))
    else:
        print(format_report(report))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``contraction`` subcommand."""
    p = subparsers.add_parser(
        "contraction",
        help="contraction bound of a coupling graph (lambda2, bound, margin, rate)",
        description="Sufficient condition for global exponential synchronisation of "
        "coupled oscillators, mu = lambda_min(V(kL + alpha B)V^T) > sup lambda_max(J_s) "
        "(thesis 2.15, 2.28, 2.34).",
    )
    p.add_argument("--topology", choices=sorted(TOPOLOGIES), help="named coupling graph")
    p.add_argument("--n", type=option(1, MAX_N, integer=True),
                   help="number of coupled avatars (leader not counted)")  # fmt: skip
    p.add_argument("--adjacency", metavar="FILE", help="user adjacency matrix (.csv, .txt, .npy)")
    p.add_argument("--k", type=option(-1e6, 1e6), required=True, help="coupling gain, 1/s")
    p.add_argument("--alpha", type=option(0.0, 1e6),
                   default=0.0, help="leader gain, 1/s (default 0)")  # fmt: skip
    p.add_argument("--oscillator", choices=["hopf", "vdp"], default="hopf")
    p.add_argument("--zeta", type=option(0.0, 1e3, lo_open=True),
                   default=VDP_DEFAULTS["zeta"], help="Van der Pol zeta")  # fmt: skip
    p.add_argument("--a", type=option(0.0, 1e3, lo_open=True),
                   default=VDP_DEFAULTS["a"], help="Van der Pol a")  # fmt: skip
    p.add_argument(
        "--omega0", type=option(0.0, 1e4, lo_open=True), default=VDP_DEFAULTS["omega0"],
        help="Van der Pol omega0, rad/s",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)
