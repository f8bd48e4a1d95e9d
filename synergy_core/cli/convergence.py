"""``synergy convergence``: measured synchronisation rates against the theory (thesis 6.1.4).

Examples::

    synergy convergence --topology ring --n 8 --k 0.9
    synergy convergence --thesis-examples --out examples/
    synergy convergence --sweep --topologies all-to-all,chain,ring,star --n 3..20 \\
        --k-over-bound 1.1,1.5,2,2.5,3 --out sweep/ [--processes 4 | --scheduler ADDRESS]

A sweep writes ``DIR/rates.csv`` (topology, n, k, alpha, rate_measured, rate_theory,
offset_time_s, ...), ``DIR/slopes.csv`` (topology, n, slope_measured, slope_theory,
ratio), ``DIR/curves.csv`` (mean R(t)), the same as Parquet when pyarrow is
installed, and the figures of the thesis: ``dispersion.png`` (6.10 a, R(t)),
``offset.png`` (6.10 b, offset time vs k), ``rate_vs_k.png`` (6.11 a) and
``slope_vs_n.png`` (6.11 b, simulation against theory).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.config import option
from synergy_core.dynamics.convergence import ConvergenceError, run
from synergy_core.dynamics.coupling import TOPOLOGIES

if TYPE_CHECKING:  # pandas loads with the command, not with the parser
    from synergy_core.dynamics.sweep import SweepResult


def parse_ints(text: str) -> list[int]:
    """``"3..20"`` (inclusive range) or ``"3,5,8"`` to a list of ints."""
    try:
        if ".." in text:
            lo, hi = text.split("..")
            values = list(range(int(lo), int(hi) + 1))
        else:
            values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError as err:
        raise ConvergenceError(
            f"--n: expected 'LO..HI' or a comma list of ints, got {text!r}"
        ) from err
    if not values:
        raise ConvergenceError(f"--n: empty list {text!r}")
    return values


def parse_floats(text: str, flag: str) -> list[float]:
    """A comma list of floats, for ``flag``."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as err:
        raise ConvergenceError(f"{flag}: expected a comma list of numbers, got {text!r}") from err
    if not values:
        raise ConvergenceError(f"{flag}: empty list {text!r}")
    return values


def write_tables(result: SweepResult, out: Path) -> list[Path]:
    """Write rates, slopes and curves as CSV (and Parquet when pyarrow is installed)."""
    out.mkdir(parents=True, exist_ok=True)
    tables = {"rates": result.rates, "slopes": result.slopes, "curves": result.curves()}
    parquet = importlib.util.find_spec("pyarrow") is not None
    written = []
    for name, df in tables.items():
        path = out / f"{name}.csv"
        with atomic_path(path) as tmp:
            df.to_csv(tmp, index=False)
        written.append(path)
        if parquet:
            path = out / f"{name}.parquet"
            with atomic_path(path) as tmp:
                df.to_parquet(tmp, index=False)
            written.append(path)
    return written


def _figure_n(ns: np.ndarray) -> int:
    """The group size shown in the per-N figures: the median of the sweep's sizes."""
    ns = np.sort(np.unique(ns))
    return int(ns[len(ns) // 2])


def write_figures(result: SweepResult, out: Path) -> list[Path]:
    """The thesis figures 6.10 a/b and 6.11 a/b from a sweep."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    rates = result.rates
    n_fig = _figure_n(rates["n"].to_numpy())
    topologies = list(dict.fromkeys(rates["topology"]))
    colours = dict(zip(topologies, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    figures = {}

    fig, axes = plt.subplots(1, len(topologies), figsize=(4 * len(topologies), 3.5), squeeze=False)
    for ax, topology in zip(axes[0], topologies, strict=True):
        for r in result.runs:
            if r.topology == topology and r.n == n_fig:
                ax.semilogy(r.t / r.period_s, r.mean_r, label=f"k = {r.k:.3g}")
        ax.set(title=f"{topology}, N = {n_fig}", xlabel="time (gait cycles)", ylabel="mean R")
        ax.legend(fontsize=7)
    figures["dispersion.png"] = fig

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for topology in topologies:
        sel = rates[(rates["topology"] == topology) & (rates["n"] == n_fig)]
        ax.plot(sel["k"], sel["offset_cycles"], "o-", color=colours[topology], label=topology)
    ax.set(title=f"offset time, N = {n_fig}", xlabel="k", ylabel="offset (gait cycles)")
    ax.legend(fontsize=8)
    figures["offset.png"] = fig

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for topology in topologies:
        sel = rates[(rates["topology"] == topology) & (rates["n"] == n_fig)].sort_values("k")
        c = colours[topology]
        ax.plot(sel["k"], sel["rate_measured"], "*", color=c, ms=9, label=f"{topology} simulated")
        ax.plot(sel["k"], sel["rate_theory"], "--", color=c, label=f"{topology} bound")
        ax.plot(sel["k"], sel["rate_linear"], ":", color=c, label=f"{topology} linearised")
    ax.set(title=f"convergence rate, N = {n_fig}", xlabel="k", ylabel="rate (1/s)")
    ax.legend(fontsize=7)
    figures["rate_vs_k.png"] = fig

    fig, ax = plt.subplots(figsize=(5, 3.5))
    sl = result.slopes
    for topology in topologies:
        sel = sl[sl["topology"] == topology].sort_values("n")
        c = colours[topology]
        ax.semilogy(sel["n"], sel["slope_theory"], "--", color=c, label=f"{topology} theory")
        ax.semilogy(sel["n"], sel["slope_measured"], "*", color=c, ms=9, label=f"{topology} sim.")
    ax.set(title="slope d rate / dk", xlabel="N", ylabel="slope")
    ax.legend(fontsize=7)
    figures["slope_vs_n.png"] = fig

    written = []
    for name, fig in figures.items():
        fig.tight_layout()
        path = out / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def _examples(args: argparse.Namespace) -> int:
    import pandas as pd

    from synergy_core.crowd.phase_example import thesis_crowd_examples
    from synergy_core.dynamics.thesis_examples import thesis_examples

    duration = 40.0 if args.duration is None else args.duration
    table = thesis_examples(thesis_crowd_examples(), n_sims=args.n_sims, duration_s=duration,
                            period_s=args.period, seed=args.seed)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "examples.csv"
        with atomic_path(path) as tmp:
            table.to_csv(tmp, index=False)
        print(f"wrote {path}")
    return 0


def _run(args: argparse.Namespace) -> int:
    import pandas as pd

    from synergy_core.dynamics.sweep import SweepResult, slopes, sweep

    if args.thesis_examples:
        return _examples(args)
    run_kwargs = {"period_s": args.period}
    if args.duration is not None:
        run_kwargs["duration_s"] = args.duration
    if args.sweep:
        if args.out is None:
            raise ConvergenceError("--sweep needs --out DIR")
        if (args.k is None) == (args.k_over_bound is None):
            raise ConvergenceError("give exactly one of --k or --k-over-bound")
        topologies = [t for t in args.topologies.split(",") if t]
        unknown = sorted(set(topologies) - set(TOPOLOGIES))
        if unknown:
            raise ConvergenceError(
                f"--topologies: unknown {unknown}; choose from {sorted(TOPOLOGIES)}"
            )
        mode = "absolute" if args.k is not None else "bound"
        ks = parse_floats(args.k if args.k is not None else args.k_over_bound, "--k")
        result = sweep(topologies, parse_ints(args.n), ks, alpha=args.alpha, k_mode=mode,
                       n_sims=args.n_sims, processes=args.processes, scheduler=args.scheduler,
                       seed=args.seed, **run_kwargs)
    else:
        if args.topology is None or args.k is None:
            raise ConvergenceError("a single run needs --topology, --n and --k (or use --sweep)")
        ns, ks = parse_ints(args.n), parse_floats(args.k, "--k")
        if len(ns) != 1 or len(ks) != 1:
            raise ConvergenceError("a single run takes one --n and one --k; use --sweep for lists")
        r = run(args.topology, ns[0], ks[0], args.alpha, n_sims=args.n_sims, seed=args.seed,
                **run_kwargs)
        rates = pd.DataFrame([r.row()])
        result = SweepResult(rates=rates, slopes=slopes(rates), runs=[r])
        if args.out is None:
            row = {k: (v.item() if hasattr(v, "item") else v) for k, v in r.row().items()}
            print(json.dumps({k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                              for k, v in row.items()}))
            return 0
    out = Path(args.out)
    paths = write_tables(result, out)
    if not args.no_figures:
        paths += write_figures(result, out)
    with pd.option_context("display.width", 120, "display.max_rows", 200):
        print(result.slopes.to_string(index=False))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``convergence`` subcommand."""
    p = subparsers.add_parser(
        "convergence",
        help="measured synchronisation rates of coupled Hopf oscillators vs. the theory",
        description="Angular dispersion R(t) averaged over random initial phases, offset "
        "time and exponential rate (thesis 6.1.4, figures 6.10, 6.11).",
    )
    p.add_argument("--sweep", action="store_true", help="sweep topologies x N x k")
    p.add_argument("--thesis-examples", action="store_true",
                   help="measure the thesis examples 1-8 against the bound (examples.csv)")
    p.add_argument("--topology", choices=sorted(TOPOLOGIES), help="graph of a single run")
    p.add_argument("--topologies", default="all-to-all,chain,ring,star",
                   help="comma list for --sweep (default: all four)")
    p.add_argument("--n", default="3..20", help="group sizes: 'LO..HI' or '3,5,8'")
    p.add_argument("--k", help="coupling gains, comma list, 1/s")
    p.add_argument("--k-over-bound", help="gains as multiples of each condition's bound")
    p.add_argument("--alpha", type=option(0.0, 1e6), default=0.0, help="leader gain, 1/s")
    p.add_argument("--n-sims", type=option(1, 10**6, integer=True),
                   default=100, help="simulations per condition")  # fmt: skip
    p.add_argument("--duration", type=option(0.0, 86400.0, lo_open=True),
                   help="simulated seconds (default: from the rate)")  # fmt: skip
    p.add_argument("--period", type=option(0.0, 1e3, lo_open=True),
                   default=1.0, help="oscillator period, s")  # fmt: skip
    p.add_argument("--seed", type=option(0, 2**32 - 1, integer=True), default=0)
    p.add_argument("--processes", type=option(1, 1024, integer=True),
                   help="local worker processes (default: all CPUs)")  # fmt: skip
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the sweep on this Dask scheduler")
    p.add_argument("--out", metavar="DIR", help="write tables and figures here")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.set_defaults(func=_run)
