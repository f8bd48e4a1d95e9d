"""Pipeline stage ``data``: fetch the dataset, summarise it, detect gait cycles."""

from __future__ import annotations

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.body.gait import CYCLE_COLUMNS, CycleSet, cycle_set


def plot_cycles(cs: CycleSet, path) -> None:
    """Hip and knee angle curves of every detected cycle, one panel per joint.

    For each joint the rotation-vector component with the largest variance (the
    flexion axis) is shown, in degrees over the gait cycle (0-100 %).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synergy_core.body.anatomy import find_joint

    panels = [(part, side) for part in ("hip", "knee") for side in ("left", "right")]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    pct = np.arange(cs.T) * 100.0 / cs.T
    styles = list(dict.fromkeys(cs.table["style"]))
    colours = dict(zip(styles, plt.cm.tab10.colors, strict=False))
    for ax, (part, side) in zip(axes.flat, panels, strict=True):
        name = cs.skeleton.names[find_joint(cs.skeleton, part, side)]
        cols = [n for n, lab in enumerate(cs.dof_labels) if lab.split(".")[0] == name]
        col = cols[int(np.argmax(cs.angles[:, :, cols].reshape(-1, len(cols)).var(0)))]
        for n, style in enumerate(cs.table["style"]):
            ax.plot(
                pct,
                np.degrees(cs.angles[n, :, col]),
                color=colours[style],
                lw=0.8,
                alpha=0.6,
                label=style,
            )
        ax.set_title(f"{side} {part} ({cs.dof_labels[col]})")
        ax.set_ylabel("angle (deg)")
    for ax in axes[1]:
        ax.set_xlabel("gait cycle (%)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(unique.values(), unique.keys(), loc="upper center", ncol=len(unique))
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def stage(ctx) -> None:
    """Summarise the dataset and its gait cycles; write cycles.csv and cycles.png."""
    from synergy_core.body.jointmap import load_joint_map
    from synergy_core.io.datasets import load_motions, registry

    overrides = load_joint_map(ctx.joint_map) if ctx.joint_map else None
    clips = load_motions(ctx.dataset, overrides)
    total = sum(m.duration for m in clips.values())
    ctx.report(f"dataset {ctx.dataset}: {len(clips)} clips, {total:.1f} s of motion")
    if ctx.dataset in registry():
        ctx.report(f"licence: {registry()[ctx.dataset].licence}")
    cs = cycle_set(clips)
    summary = cs.table.groupby("style").agg(
        cycles=("clip", "size"),
        mean_period_s=("period_s", "mean"),
        mean_speed_m_s=("speed_m_s", "mean"),
    )
    ctx.report(f"detected {len(cs.table)} gait cycles in {cs.table['clip'].nunique()} clips")
    ctx.report(summary.round(3).to_string())
    with atomic_path(ctx.out / "cycles.csv") as tmp:
        cs.table[CYCLE_COLUMNS].to_csv(tmp, index=False)
    plot_cycles(cs, ctx.out / "cycles.png")
    ctx.report(f"wrote {ctx.out / 'cycles.csv'} and {ctx.out / 'cycles.png'}")
    ctx.results["clips"] = clips
    ctx.results["cycles"] = cs
