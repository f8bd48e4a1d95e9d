"""Main-job stage ``50-synthesis``: a synthesised morph sequence as BVH, CSV and table.

Takes the model of the learn stage (``ctx.results["learn"]["model_dir"]``, or the
folder ``<out>/model``); without one it learns the quick 3-source model of
:func:`synergy_core.demixing.model_store.quick_model` and saves it beside the outputs.
Then runs ``synergy synthesize`` on it: the straight -> turning -> run -> straight
sequence (20 s, 6 s with ``--quick``) with its measured continuity, foot skating
and the reconstruction table of straight walking.
"""

from __future__ import annotations

from pathlib import Path

from synergy_core.demixing.model_store import model_files, quick_model


def _model_dir(ctx) -> Path:
    learned = ctx.results.get("learn", {}).get("model_dir")
    if learned:
        return Path(learned)
    default = Path(ctx.out) / "model"
    if default.is_dir() and model_files(default).get("anechoic"):
        return default
    folder = Path(ctx.out) / "synthesis" / "model"
    quick_model().save(folder / "anechoic")
    ctx.report(f"   no learned model found: learned a quick one into {folder}")
    return folder


def _stand_ins(ctx, model_dir: Path) -> list[str]:
    """``--turn-style``/``--run-style`` for a model of one's own data that lacks them: the
    morph then walks straight there (reported), instead of stopping."""
    from synergy_core.demixing.model_store import load_model
    from synergy_core.errors import SynergyError
    from synergy_core.synthesis.sequences import pick_style

    model = load_model(model_dir)
    straight = pick_style(model, "straight")
    out = []
    for role in ("turn", "run"):
        try:
            pick_style(model, role)
        except SynergyError:
            ctx.report(f"   the data have no {role} style: the morph walks {straight!r} there")
            out += [f"--{role}-style", straight]
    return out


def stage(ctx) -> None:
    """Pipeline stage: write ``<out>/synthesis/morph.{bvh,csv,json}`` and the table."""
    from synergy_core.cli import main

    out = Path(ctx.out) / "synthesis"
    out.mkdir(parents=True, exist_ok=True)
    model_dir = _model_dir(ctx)
    bvh, table = out / "morph.bvh", out / "reconstruction.csv"
    seconds = "6" if ctx.quick else "20"
    argv = ["synthesize", str(model_dir), "--sequence", "morph", "--seconds", seconds]
    argv += ["--out", str(bvh), "--reconstruction", str(table), "--dataset", ctx.dataset]
    argv += ctx.reading_options()
    argv += _stand_ins(ctx, model_dir)
    if main(argv) != 0:
        raise RuntimeError(f"synergy {' '.join(argv)} failed")
    ctx.results["synthesis"] = {"bvh": bvh, "csv": bvh.with_suffix(".csv"), "table": table}
