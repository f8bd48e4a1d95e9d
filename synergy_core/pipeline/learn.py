"""Main-job stage ``20-learn``: synergies of the gait data, anechoic vs PCA vs ICA.

Runs ``synergy learn`` on the pipeline's dataset: the comparison table (Q and
explained variance per method and number of sources, on the fitted cycles and on
held-out styles) and the saved anechoic and PCA models in ``<out>/model``, which the
synthesis stage then drives online. With ``--quick`` only n = 3 is fitted.
"""

from __future__ import annotations

from pathlib import Path


def stage(ctx) -> None:
    """Pipeline stage: write ``<out>/model/comparison.csv``, the plot and the models."""
    from synergy_core.cli import main

    out = Path(ctx.out) / "model"
    argv = ["learn", "--dataset", ctx.dataset, "--out", str(out)]
    argv += ctx.reading_options()
    argv += ["--sources", "3", "--no-heldout-style"] if ctx.quick else ["--sources", "1-8"]
    if main(argv) != 0:
        raise RuntimeError(f"synergy {' '.join(argv)} failed")
    ctx.results["learn"] = {"model_dir": out, "comparison": out / "comparison.csv"}
