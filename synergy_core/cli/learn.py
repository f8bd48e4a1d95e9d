"""``synergy learn``: fit anechoic, PCA and ICA models and compare them.

    synergy learn --dataset deepmimic --sources 1-8 --out model/

writes ``comparison.csv`` (method, n_sources, split, q, explained_variance),
``comparison.png``, and the chosen models ``anechoic.npz/.json`` (``--model-sources``
periodic sources, plus one non-periodic source fitted on the one-shot trials where
the data set has them) and ``pca.npz/.json`` (as many components as needed to reach
the anechoic model's Q on the same matrix).
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
from pathlib import Path

import numpy as np

from synergy_core.cli.data_map import add_joint_map_option, add_reading_options, joint_map_of
from synergy_core.cli.progress import Progress
from synergy_core.config import option
from synergy_core.errors import SynergyError

MAX_PCA = 30


def parse_range(text: str) -> list[int]:
    """``"1-8"`` -> [1..8]; ``"1,3,5"`` -> [1, 3, 5]."""
    try:
        out: list[int] = []
        for part in text.split(","):
            a, _, b = part.partition("-")
            out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    except ValueError:
        raise SynergyError(f"--sources: cannot read {text!r}; use e.g. 1-8 or 1,3,5") from None
    if not out or min(out) < 1:
        raise SynergyError(f"--sources: numbers of sources must be >= 1, got {text!r}")
    return sorted(set(out))


def register(sub) -> None:
    p = sub.add_parser("learn", help="learn synergies (anechoic vs PCA vs ICA) and save models")
    p.add_argument("--dataset", default="deepmimic", metavar="NAME_OR_PATH",
                   help="deepmimic, walk-take, or a file or folder of one's own motion files")
    add_joint_map_option(p)
    add_reading_options(p)
    p.add_argument("--sources", default="1-8", help="numbers of sources, e.g. 1-8 or 2,3,4")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--T", type=option(8, 10000, integer=True),
                   default=100, help="samples per gait cycle")  # fmt: skip
    p.add_argument("--restarts", type=option(1, 100, integer=True),
                   default=3, help="anechoic restarts")  # fmt: skip
    p.add_argument("--seed", type=option(0, 2**32 - 1, integer=True),
                   default=0, help="random_state of every fit")  # fmt: skip
    p.add_argument("--model-sources", type=option(1, 64, integer=True), default=3,
                   help="periodic sources of the saved anechoic model")
    p.add_argument("--no-heldout-style", action="store_true",
                   help="skip the leave-one-style-out split (faster)")
    p.add_argument("--processes", type=option(1, 1024, integer=True), default=os.cpu_count() or 1,
                   help="worker processes for the comparison (default: all cores)")
    p.set_defaults(func=run)


def _write_csv(table, path: Path) -> None:
    from synergy_core.atomic import atomic_path

    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False, float_format="%.6f")


def _plot(table, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synergy_core.atomic import atomic_path

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    styles = {"fit": "-", "heldout_style": "--", "heldout_cycle": ":"}
    for (method, split), g in table.groupby(["method", "split"], sort=False):
        ax.plot(g["n_sources"], g["q"], styles[split], marker="o", label=f"{method} ({split})")
    ax.set_xlabel("number of sources n")
    ax.set_ylabel("Q = 1 - ||X - O|| / ||X||")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def _one_shot_report(model, one_shot_styles, top: int = 5) -> list[str]:
    """Where the non-periodic source's weights concentrate, per one-shot style."""
    lines = []
    j = int(np.flatnonzero(~model.periodic)[0])
    for style in one_shot_styles:
        w = np.abs(model.weights[model.style_index(style), :, j])
        order = np.argsort(-w)[:top]
        share = w[order] ** 2 / np.sum(w**2)
        parts = ", ".join(f"{model.dof_labels[d]} {100 * s:.0f}%" for d, s in zip(order, share,
                                                                                 strict=True))
        lines.append(f"  {style}: {parts}")
    return lines


def run(args: argparse.Namespace) -> int:
    from synergy_core.demixing.anechoic import AnechoicDemixing
    from synergy_core.demixing.baselines import PCADemixing
    from synergy_core.demixing.evaluation import METHODS, compare, fit_matrix
    from synergy_core.demixing.learning import learning_data
    from synergy_core.demixing.model import SynergyModel

    n_range = parse_range(args.sources)
    data = learning_data(args.dataset, args.T, joint_map_of(args))
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    print(f"{args.dataset}: {len(data.gait.styles)} styles x {len(data.gait.dof_labels)} DOFs, "
          f"T={data.gait.T}; heldout cycles: {data.provenance['heldout_cycles']}", flush=True)
    n_cells, done = len(METHODS) * len(n_range), itertools.count(1)
    fits = Progress(f"fits (method x sources, each with its splits and {args.restarts} restarts)")

    def report(line: str) -> None:
        print("  " + line, file=sys.stderr, flush=True)
        fits(next(done), n_cells)

    table = compare(
        data.gait, n_range, heldout_cycles=data.heldout_cycles,
        heldout_style=not args.no_heldout_style, random_state=args.seed,
        n_restarts=args.restarts, processes=args.processes, progress=report,
    )
    _write_csv(table, out / "comparison.csv")
    _plot(table, out / "comparison.png", f"{args.dataset}: anechoic vs PCA vs ICA")
    wide = table.pivot_table(index="n_sources", columns=["split", "method"], values="q")
    print("Q by number of sources (split, method):")
    print(wide.round(4).to_string())

    provenance = dict(data.provenance, restarts=args.restarts, seed=args.seed)
    k = args.model_sources
    if data.one_shot is not None:
        matrix = data.gait.concat(data.one_shot)
        est = AnechoicDemixing(k + 1, periodic=[True] * k + [False], n_restarts=args.restarts,
                               random_state=args.seed)
    else:
        matrix = data.gait
        est = AnechoicDemixing(k, n_restarts=args.restarts, random_state=args.seed)
    fit_matrix(est, matrix)
    anechoic = SynergyModel.from_estimator(est, matrix, data.skeleton, "anechoic", provenance)
    anechoic.save(out / "anechoic")
    print(f"anechoic model: {est.sources_.shape[0]} sources (periodic {est.periodic_.tolist()}) "
          f"on {len(matrix.styles)} styles, Q={est.q_:.4f} -> {out / 'anechoic.npz'}")
    if data.one_shot is not None:
        print("non-periodic source, largest weights (share of its squared weights):")
        print("\n".join(_one_shot_report(anechoic, data.one_shot.styles)))
    for n in range(1, MAX_PCA + 1):
        pca = fit_matrix(PCADemixing(n), matrix)
        if pca.q_ >= est.q_ or n == min(MAX_PCA, int(matrix.active.sum())):
            break
    pca_model = SynergyModel.from_estimator(pca, matrix, data.skeleton, "pca", provenance)
    pca_model.save(out / "pca")
    print(f"pca model: {n} components, Q={pca.q_:.4f} -> {out / 'pca.npz'}")
    print(f"wrote {out / 'comparison.csv'} and {out / 'comparison.png'}")
    return 0
