"""Figures of the analysis, each written as PNG and SVG (atomically).

Ratings by condition with intervals, psychometric curves with the data, the
Bradley-Terry scale, and the convergence rates and slopes against the theory in the
style of the thesis's figure 6.11 (a: rate vs k; b: slope d rate / dk vs N).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from synergy_core.atomic import atomic_path


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, folder: Path, stem: str) -> list[Path]:
    """Write ``stem.png`` (120 dpi) and ``stem.svg`` into ``folder``; close the figure."""
    plt = _plt()
    fig.tight_layout()
    paths = []
    for ext in ("png", "svg"):
        path = Path(folder) / f"{stem}.{ext}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, dpi=120)
        paths.append(path)
    plt.close(fig)
    return paths


def ratings(summary: pd.DataFrame, rows: pd.DataFrame, folder: Path) -> list[Path]:
    """Mean rating per condition with its 95 % bootstrap interval, participants' means."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    x = np.arange(len(summary))
    per = rows.groupby(["condition", "participant"], observed=True)["rating"].mean()
    for i, cond in enumerate(summary["condition"]):
        vals = per.loc[cond].to_numpy() if cond in per.index.get_level_values(0) else []
        jitter = np.linspace(-0.15, 0.15, len(vals)) if len(vals) else []
        ax.plot(i + np.asarray(jitter), vals, ".", color="0.7", ms=5, zorder=1)
    err = np.vstack([summary["mean"] - summary["ci_low"], summary["ci_high"] - summary["mean"]])
    ax.errorbar(x, summary["mean"], yerr=err, fmt="o", color="C0", capsize=4, zorder=2,
                label="mean, 95 % bootstrap CI")
    top = int(rows["scale_points"].max()) if "scale_points" in rows else 7
    ax.set(xticks=x, xticklabels=summary["condition"], ylim=(1, top), ylabel=f"rating (1-{top})",
           title="naturalness ratings by condition")
    ax.legend(fontsize=7, loc="lower left")
    return save(fig, folder, "ratings")


def psychometric(table: pd.DataFrame, fits: dict, folder: Path) -> list[Path]:
    """Pooled and per-participant psychometric curves with the binned data."""
    plt = _plt()
    conds = list(dict.fromkeys(table["condition"]))
    fig, axes = plt.subplots(1, len(conds), figsize=(4.5 * len(conds), 3.5), squeeze=False)
    for ax, cond in zip(axes[0], conds, strict=True):
        keys = [k for k in fits if k[1] == cond]
        for key in keys:
            res, x, k = fits[key]
            pooled = key[0] == "pooled" or len(keys) == 1
            grid = np.linspace(x.min(), x.max(), 200)
            p = res.proportion_correct(grid)
            ax.plot(grid, p, color="C0" if pooled else "0.75", lw=2 if pooled else 0.8,
                    zorder=3 if pooled else 1, label="pooled fit" if pooled else None)
            if pooled:
                levels = np.unique(x)
                pc = [k[x == v].mean() for v in levels]
                n = [(x == v).sum() for v in levels]
                ax.scatter(levels, pc, s=8 + 40 * np.asarray(n) / max(n), color="k", zorder=4,
                           label="data (size ~ trials)")
                row = table[(table["participant"] == key[0]) & (table["condition"] == cond)]
                if len(row):
                    r = row.iloc[0]
                    xerr = [[r["threshold"] - r["ci_low"]], [r["ci_high"] - r["threshold"]]]
                    ax.errorbar([r["threshold"]], [0.5 + (0.5 - r["lapse"]) / 2], xerr=xerr,
                                fmt="s", color="C3", capsize=3, zorder=5,
                                label="threshold, 95 % CI")
        ax.set(xlabel="intensity", ylabel="proportion correct", ylim=(0.35, 1.02),
               title=f"psychometric function ({cond})")
        ax.legend(fontsize=7, loc="lower right")
    return save(fig, folder, "psychometric")


def bradley_terry(table: pd.DataFrame, folder: Path) -> list[Path]:
    """Bradley-Terry scale values with 95 % intervals."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    y = np.arange(len(table))[::-1]
    err = np.vstack([table["scale"] - table["ci_low"], table["ci_high"] - table["scale"]])
    ax.errorbar(table["scale"], y, xerr=err, fmt="o", capsize=4)
    ax.axvline(0, color="0.6", lw=0.8)
    ax.set(yticks=y, yticklabels=table["condition"], xlabel="scale value log p (vs reference)",
           title="Bradley-Terry scale")
    return save(fig, folder, "bradley_terry")


def convergence(rates: pd.DataFrame, table: pd.DataFrame, folder: Path) -> list[Path]:
    """Thesis figure 6.11: (a) rate vs k at the median N, (b) slope vs N with intervals."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    ns = np.sort(rates["n"].unique())
    n_fig = int(ns[len(ns) // 2])
    for i, topology in enumerate(dict.fromkeys(table["topology"])):
        c = f"C{i}"
        sel = rates[(rates["topology"] == topology) & (rates["n"] == n_fig)].sort_values("k")
        a.plot(sel["k"], sel["rate_measured"], "*", color=c, ms=9, label=f"{topology} simulated")
        a.plot(sel["k"], sel["rate_theory"], "--", color=c, label=f"{topology} bound k lambda2 - 1")
        if "rate_linear" in sel:
            a.plot(sel["k"], sel["rate_linear"], ":", color=c, label=f"{topology} linear k lambda2")
        t = table[table["topology"] == topology].sort_values("n")
        b.plot(t["n"], t["slope_theory"], "--", color=c, label=f"{topology} theory lambda2")
        err = np.vstack([t["slope_measured"] - t["ci_low"], t["ci_high"] - t["slope_measured"]])
        b.errorbar(t["n"], t["slope_measured"], yerr=np.nan_to_num(err), fmt="*", color=c, ms=8,
                   capsize=3, label=f"{topology} simulated, 95 % CI")
    a.set(title=f"(a) convergence rate, N = {n_fig}", xlabel="coupling k (1/s)",
          ylabel="rate (1/s)")
    b.set(title="(b) slope d rate / dk", xlabel="N", ylabel="slope", yscale="log")
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    return save(fig, folder, "convergence")


def detection(table: pd.DataFrame, folder: Path, stem: str = "detection") -> list[Path]:
    """d' per split level: participants (grey), pooled counts (square) and the
    participants' mean with its 95 % t interval (circle), one panel per task and split."""
    plt = _plt()
    panels = list(dict.fromkeys(zip(table["task"], table["split"], strict=True)))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels) + 0.6, 3.4),
                             squeeze=False)  # fmt: skip
    for ax, (task, split) in zip(axes[0], panels, strict=True):
        sel = table[(table["task"] == task) & (table["split"] == split)]
        levels = list(dict.fromkeys(sel["condition"]))
        for i, lv in enumerate(levels):
            g = sel[sel["condition"] == lv]
            per = g[~g["participant"].isin(["pooled", "mean"])]["dprime"].to_numpy()
            ax.plot(i + np.linspace(-0.12, 0.12, len(per)), per, ".", color="0.65", ms=5)
            for who, marker, dx, label in (("pooled", "s", 0.22, "pooled counts"),
                                           ("mean", "o", -0.22, "participant mean, 95 % CI")):
                r = g[g["participant"] == who]
                if r.empty:
                    continue
                r = r.iloc[0]
                lo, hi = r["ci_low"], r["ci_high"]
                err = None if not np.isfinite(lo) else [[r["dprime"] - lo], [hi - r["dprime"]]]
                ax.errorbar([i + dx], [r["dprime"]], yerr=err, fmt=marker, capsize=3,
                            color="C3" if who == "pooled" else "C0",
                            label=label if i == 0 else None)
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set(xticks=range(len(levels)), xticklabels=levels, ylabel="d'",
               title=f"{task}: {'all trials' if split == 'all' else 'by ' + split}")
        ax.legend(fontsize=6, loc="best")
    return save(fig, folder, stem)


def staircase_tracks(tracks: dict, reversals: pd.DataFrame, folder: Path,
                     k: int) -> list[Path]:  # fmt: skip
    """Intensity per trial of every staircase (one panel per participant), correct
    (filled) and wrong (open) answers, reversals circled, the last-k mean dashed."""
    from analysis.staircases import reversal_indices

    plt = _plt()
    parts = list(dict.fromkeys(p for p, _ in tracks))
    cols = min(3, len(parts))
    rows = int(np.ceil(len(parts) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.8 * cols, 2.8 * rows), squeeze=False,
                             sharey=True)  # fmt: skip
    for ax, participant in zip(axes.flat, parts, strict=False):
        for j, ((p, s), g) in enumerate((key, g) for key, g in tracks.items()
                                        if key[0] == participant):
            x = g["x"].to_numpy()
            n = np.arange(1, len(x) + 1)
            c = f"C{j % 10}"
            ax.plot(n, x, "-", color=c, lw=0.9, label=f"staircase {s}")
            ok = g["correct"].to_numpy() == 1
            ax.plot(n[ok], x[ok], "o", color=c, ms=3)
            ax.plot(n[~ok], x[~ok], "o", mfc="white", color=c, ms=3)
            rev = reversal_indices(x)
            ax.plot(n[rev], x[rev], "o", mfc="none", mec="k", ms=7)
            r = reversals[(reversals["participant"] == p) & (reversals["staircase"] == s)]
            if len(r) and np.isfinite(r["threshold"].iloc[0]):
                ax.axhline(r["threshold"].iloc[0], color=c, ls="--", lw=0.8)
        ax.set(title=f"participant {participant}", xlabel="trial", ylabel="intensity")
        ax.legend(fontsize=6, loc="upper right")
    for ax in list(axes.flat)[len(parts):]:
        ax.set_visible(False)
    fig.suptitle(f"staircase tracks (circled: reversals; dashed: mean of the last {k})",
                 fontsize=9)
    return save(fig, folder, "staircase_tracks")


def confusion(matrices: dict[str, pd.DataFrame], folder: Path) -> list[Path]:
    """Row-normalised confusion matrices (intended x perceived), one per source."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(matrices), figsize=(4.2 * len(matrices), 3.8),
                             squeeze=False)  # fmt: skip
    for ax, (name, conf) in zip(axes[0], matrices.items(), strict=True):
        m = conf.to_numpy(dtype=float)
        share = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                ax.text(j, i, f"{share[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if share[i, j] > 0.6 else "black")
        ax.set(xticks=range(m.shape[1]), yticks=range(m.shape[0]), xlabel="perceived",
               ylabel="intended", title=f"confusion ({name})")
        ax.set_xticklabels(conf.columns, rotation=45, ha="right", fontsize=7)
        ax.set_yticklabels(conf.index, fontsize=7)
    return save(fig, folder, "confusion")


def interaction(rows: pd.DataFrame, x: str, trace: str, folder: Path) -> list[Path]:
    """Interaction plot: mean rating by ``x`` (axis) and ``trace`` (lines), the means of
    participants' cell means with 95 % t intervals."""
    from scipy import stats

    plt = _plt()
    cell = (rows.groupby([x, trace, "participant"], observed=True)["rating"].mean()
            .reset_index())
    fig, ax = plt.subplots(figsize=(5, 3.5))
    xs = [str(v) for v in rows[x].astype("category").cat.remove_unused_categories()
          .cat.categories]
    for j, (lv, g) in enumerate(cell.groupby(trace, observed=True)):
        stat = g.groupby(x, observed=True)["rating"].agg(["mean", "std", "count"])
        stat.index = stat.index.astype(str)
        stat = stat.reindex(xs)
        half = stats.t.ppf(0.975, np.maximum(stat["count"] - 1, 1)) * stat["std"] / np.sqrt(
            stat["count"])
        ax.errorbar(np.arange(len(xs)) + 0.05 * j, stat["mean"], yerr=np.nan_to_num(half),
                    fmt="-o", capsize=3, label=f"{trace} = {lv}")
    top = int(rows["scale_points"].max()) if "scale_points" in rows else 7
    ax.set(xticks=range(len(xs)), xticklabels=xs, xlabel=x, ylabel=f"mean rating (1-{top})",
           title=f"rating by {x} x {trace} (95 % t CI)")
    ax.legend(fontsize=7)
    return save(fig, folder, f"interaction_{x}_{trace}")


def nafc(table: pd.DataFrame, positions: pd.DataFrame, folder: Path) -> list[Path]:
    """m-AFC proportion correct per split level (participants grey, pooled counts
    square, participant mean with its 95 % t interval circle, chance dashed) and the
    pooled choice frequency per position against the unbiased expectation."""
    plt = _plt()
    splits = list(dict.fromkeys(table["split"]))
    fig, axes = plt.subplots(1, len(splits) + 1, figsize=(3.4 * (len(splits) + 1) + 0.6, 3.4),
                             squeeze=False)  # fmt: skip
    chance = float(table["chance"].iloc[0])
    for ax, split in zip(axes[0], splits, strict=False):
        sel = table[table["split"] == split]
        levels = list(dict.fromkeys(sel["condition"]))
        for i, lv in enumerate(levels):
            g = sel[sel["condition"] == lv]
            per = g[~g["participant"].isin(["pooled", "mean"])]["pc"].to_numpy()
            ax.plot(i + np.linspace(-0.12, 0.12, len(per)), per, ".", color="0.65", ms=5)
            for who, marker, dx, label in (("pooled", "s", 0.22, "pooled counts, Wilson CI"),
                                           ("mean", "o", -0.22, "participant mean, 95 % CI")):
                r = g[g["participant"] == who]
                if r.empty:
                    continue
                r = r.iloc[0]
                lo, hi = r["pc_ci_low"], r["pc_ci_high"]
                err = None if not np.isfinite(lo) else [[r["pc"] - lo], [hi - r["pc"]]]
                ax.errorbar([i + dx], [r["pc"]], yerr=err, fmt=marker, capsize=3,
                            color="C3" if who == "pooled" else "C0",
                            label=label if i == 0 else None)
        ax.axhline(chance, color="0.4", lw=0.8, ls="--", label=f"chance 1/{round(1 / chance)}")
        ax.set(xticks=range(len(levels)), xticklabels=levels, ylabel="proportion correct",
               ylim=(0, 1), title="all trials" if split == "all" else f"by {split}")
        ax.legend(fontsize=6, loc="lower right")
    ax = axes[0][-1]
    who = "pooled" if (positions["participant"] == "pooled").any() else \
        str(positions["participant"].iloc[0])
    pos = positions[positions["participant"] == who]
    x = pos["position"].to_numpy()
    ax.bar(x - 0.2, pos["chosen_prop"], width=0.4, color="C0", label="chosen")
    ax.bar(x + 0.2, pos["expected_prop"], width=0.4, color="0.7", label="expected if unbiased")
    ax.set(xticks=x, xlabel="position (from the left)", ylabel="proportion of choices",
           title=f"position choices ({'pooled counts' if who == 'pooled' else who})",
           ylim=(0, 1.35 * float(max(pos["chosen_prop"].max(), pos["expected_prop"].max()))))
    ax.legend(fontsize=6, loc="upper right")
    return save(fig, folder, "nafc")
