"""``synergy bench learn``: fit time of anechoic demixing, PCA and ICA on one matrix.

Every method and number of sources is fitted ``--repeats`` times on the same gait
matrix (deepmimic by default) with BLAS limited to ``--threads`` threads (one core
by default); the report gives the median seconds, the ratio to PCA's median for the
same n (measured in the same run), and the total anechoic time for all n.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("learn", help="fit time of anechoic demixing vs PCA and ICA")
    p.add_argument("--dataset", default="deepmimic", choices=["deepmimic", "walk-take"])
    p.add_argument("--sources", default="1-8", help="numbers of sources, e.g. 1-8")
    p.add_argument("--repeats", type=int, default=3, help="fits per method and n (median)")
    p.add_argument("--threads", type=int, default=1, help="BLAS threads (1 = one core)")
    p.add_argument("--restarts", type=int, default=3, help="anechoic restarts")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def measure(X: np.ndarray, n_range, repeats: int, restarts: int) -> dict[str, dict[int, float]]:
    """Median fit seconds per method and n on the matrix X (m, T)."""
    from synergy_core.demixing.evaluation import METHODS, make_estimator

    medians: dict[str, dict[int, float]] = {m: {} for m in METHODS}
    for n in n_range:
        times: dict[str, list[float]] = {m: [] for m in METHODS}
        for _ in range(repeats):  # interleaved, so that all methods see the same machine state
            for method in METHODS:
                kwargs = {"n_restarts": restarts} if method == "anechoic" else {}
                est = make_estimator(method, n, 0, **kwargs)
                start = time.perf_counter()
                est.fit(X)
                times[method].append(time.perf_counter() - start)
        for method in METHODS:
            medians[method][n] = float(np.median(times[method]))
    return medians


def run(args: argparse.Namespace) -> int:
    from threadpoolctl import threadpool_limits

    from synergy_core.cli.learn import parse_range
    from synergy_core.demixing.learning import learning_data

    n_range = parse_range(args.sources)
    data = learning_data(args.dataset)
    X = data.gait.X[data.gait.active]
    with threadpool_limits(limits=args.threads):
        medians = measure(X, n_range, args.repeats, args.restarts)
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
        "median_fit_s": {m: {str(n): v for n, v in d.items()} for m, d in medians.items()},
        "ratio_to_pca": {m: {str(n): v for n, v in d.items()} for m, d in ratio.items()},
        "anechoic_total_s": float(sum(medians["anechoic"].values())),
    }
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"synergy bench learn: {args.dataset} matrix {X.shape[0]} x {X.shape[1]}, "
          f"{args.threads} thread(s), median of {args.repeats} fits")
    print(f"{'n':>3} {'anechoic s':>11} {'pca s':>9} {'ica s':>9} {'anechoic/pca':>13} "
          f"{'ica/pca':>8}")
    for n in n_range:
        print(f"{n:>3} {medians['anechoic'][n]:>11.3f} {medians['pca'][n]:>9.4f} "
              f"{medians['ica'][n]:>9.4f} {ratio['anechoic'][n]:>13.0f} {ratio['ica'][n]:>8.1f}")
    print(f"anechoic total for n = {n_range[0]}..{n_range[-1]}: {report['anechoic_total_s']:.1f} s")
    return 0
