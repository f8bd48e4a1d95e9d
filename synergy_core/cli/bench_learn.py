"""``synergy bench learn``: fit time of anechoic demixing, PCA and ICA on one matrix.

Every method and number of sources is fitted ``--repeats`` times on the same gait
matrix (deepmimic by default) with BLAS limited to ``--threads`` threads (one core
by default); the report gives the median seconds in CPU time of the fitting thread
(wall clock beside: on a shared machine it counts the other processes too), the
ratio to PCA's median for the same n (measured in the same run), the total anechoic
time for all n, and for every anechoic fit whether its kept start reached the
tolerance (``converged``; a stop at ``max_iter`` is reported there instead of warned),
its alternations and how many of its restarts did (the starts dropped after the
screening alternations count only where they converged within them).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

from synergy_core.config import option


def register(sub) -> None:
    p = sub.add_parser("learn", help="fit time of anechoic demixing vs PCA and ICA")
    p.add_argument("--dataset", default="deepmimic", choices=["deepmimic", "walk-take"])
    p.add_argument("--sources", default="1-8", help="numbers of sources, e.g. 1-8")
    p.add_argument("--repeats", type=option(1, 1000, integer=True),
                   default=3, help="fits per method and n (median)")  # fmt: skip
    p.add_argument("--threads", type=option(1, 256, integer=True),
                   default=1, help="BLAS threads (1 = one core)")  # fmt: skip
    p.add_argument("--restarts", type=option(1, 100, integer=True),
                   default=3, help="anechoic restarts")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def measure(X: np.ndarray, n_range, repeats: int, restarts: int) -> dict:
    """Median fit seconds per method and n on the matrix X (m, T): CPU and wall time,
    and the anechoic fits' convergence (``converged``, ``restarts_converged``, ``q``)."""
    from sklearn.exceptions import ConvergenceWarning

    from synergy_core.demixing.evaluation import METHODS, make_estimator

    cpu: dict[str, dict[int, float]] = {m: {} for m in METHODS}
    wall: dict[str, dict[int, float]] = {m: {} for m in METHODS}
    fits: dict[int, dict] = {}
    make_estimator("anechoic", 1, 0, n_restarts=1).fit(X)  # first call: load compiled code
    for n in n_range:
        times: dict[str, list[float]] = {m: [] for m in METHODS}
        walls: dict[str, list[float]] = {m: [] for m in METHODS}
        for _ in range(repeats):  # interleaved, so that all methods see the same machine state
            for method in METHODS:
                kwargs = {"n_restarts": restarts} if method == "anechoic" else {}
                est = make_estimator(method, n, 0, **kwargs)
                c0, w0 = time.thread_time(), time.perf_counter()
                with warnings.catch_warnings():  # a stop at max_iter goes into "converged"
                    warnings.simplefilter("ignore", ConvergenceWarning)
                    est.fit(X)
                times[method].append(time.thread_time() - c0)
                walls[method].append(time.perf_counter() - w0)
                if method == "anechoic":
                    fits[n] = {
                        "converged": bool(est.converged_),
                        "restarts_converged": int(est.restart_converged_.sum()),
                        "n_iter": int(est.n_iter_),
                        "q": float(est.q_),
                    }
        for method in METHODS:
            cpu[method][n] = float(np.median(times[method]))
            wall[method][n] = float(np.median(walls[method]))
    return {"cpu": cpu, "wall": wall, "fits": fits}


def run(args: argparse.Namespace) -> int:
    from threadpoolctl import threadpool_limits

    from synergy_core.cli.learn import parse_range
    from synergy_core.demixing.anechoic import AnechoicDemixing
    from synergy_core.demixing.learning import learning_data

    n_range = parse_range(args.sources)
    data = learning_data(args.dataset)
    X = data.gait.X[data.gait.active]
    with threadpool_limits(limits=args.threads):
        measured = measure(X, n_range, args.repeats, args.restarts)
    medians = measured["cpu"]
    ratio = {
        method: {n: medians[method][n] / medians["pca"][n] for n in n_range} for method in medians
    }
    report = {
        "benchmark": "learn",
        "dataset": args.dataset,
        "matrix_shape": list(X.shape),
        "threads": args.threads,
        "repeats": args.repeats,
        "anechoic_restarts": args.restarts,
        "clock": "CPU time of the fitting thread; wall clock in median_fit_wall_s",
        "median_fit_s": {m: {str(n): v for n, v in d.items()} for m, d in medians.items()},
        "median_fit_wall_s": {
            m: {str(n): v for n, v in d.items()} for m, d in measured["wall"].items()
        },
        "converged": {str(n): f["converged"] for n, f in measured["fits"].items()},
        "anechoic_fits": {str(n): f for n, f in measured["fits"].items()},
        "ratio_to_pca": {m: {str(n): v for n, v in d.items()} for m, d in ratio.items()},
        "anechoic_total_s": float(sum(medians["anechoic"].values())),
    }
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"synergy bench learn: {args.dataset} matrix {X.shape[0]} x {X.shape[1]}, "
          f"{args.threads} thread(s), median CPU time of {args.repeats} fits")
    print(f"{'n':>3} {'anechoic s':>11} {'pca s':>9} {'ica s':>9} {'anechoic/pca':>13} "
          f"{'ica/pca':>8}  anechoic Q, converged (starts converged; dropped ones ran "
          f"{AnechoicDemixing().screen_iter})")
    for n in n_range:
        f = measured["fits"][n]
        print(f"{n:>3} {medians['anechoic'][n]:>11.3f} {medians['pca'][n]:>9.4f} "
              f"{medians['ica'][n]:>9.4f} {ratio['anechoic'][n]:>13.0f} {ratio['ica'][n]:>8.1f}"
              f"  {f['q']:.3f}, {'yes' if f['converged'] else 'no, stopped at max_iter'} "
              f"({f['restarts_converged']}/{args.restarts})")
    print(f"anechoic total for n = {n_range[0]}..{n_range[-1]}: {report['anechoic_total_s']:.1f} s")
    return 0
