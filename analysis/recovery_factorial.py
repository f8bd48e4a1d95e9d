"""Recovery of the factorial rating model and of the ordinal thresholds (issue 21).

Like :mod:`analysis.recovery`, simulated observers answer through the real session
files (``synergy experiment simulate`` on ``analysis/designs/recovery-factorial.toml``,
source x display x 4 stimuli per cell) and the analysis code fits them:

- factorial: :func:`analysis.factorial.analyse_factorial` per data set (new participant
  and stimulus effects each); its 95 % Wald intervals of the sum-coded coefficients
  ``source[S.original]`` (truth ``(E[R | original] - E[R | pca]) / 2`` on the 1..7
  scale, :func:`analysis.ratings.true_rating_means`), ``display[S.avatar]`` and the
  interaction ``source[S.original] x display[S.avatar]`` (truth 0: the observer's means
  depend on source only);
- ordinal: :func:`analysis.ordinal.ordinal_factorial` with the probit link (the
  observer's latent noise is normal) on data sets without stimulus effects
  (``sd_stimulus = 0``, one simulation split into data sets by participant), so that
  the random-intercept model is the true model: the thresholds are
  ``(cut_j - mean of the source means) / sd_noise`` and ``sd(participant)`` is
  ``sd_participant / sd_noise``.

``python -m analysis.recovery_factorial --datasets 200`` prints the coverages as JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import TextIO

import numpy as np
import pandas as pd

from analysis import exclusions, factorial, ordinal, ratings
from analysis.errors import AnalysisError
from analysis.io import load_sessions
from analysis.recovery import DESIGNS, Simulator, _interval
from analysis.simulation import read_design, simulate_sessions

FACTORIAL_DESIGN = DESIGNS / "recovery-factorial.toml"
FACTORS = ["source", "display"]
INTERACTION = "source[S.original] x display[S.avatar]"


def factorial_truth(observer: dict) -> dict[str, float]:
    """True sum-coded coefficients of the factorial model on the 1..7 scale."""
    means = ratings.true_rating_means(observer, ["original", "pca"])
    return {"source[S.original]": (means["original"] - means["pca"]) / 2,
            "display[S.avatar]": 0.0, INTERACTION: 0.0}


def ordinal_truth(observer: dict) -> dict[str, float]:
    """True thresholds and participant SD of the probit random-intercept model."""
    r = observer["rating"]
    centre = float(np.mean([float(v) for v in r["means"].values()]))
    noise = float(r["sd_noise"])
    cuts = [float(c) for c in r["cutpoints"]]
    out = {f"threshold {j}|{j + 1}": (c - centre) / noise for j, c in enumerate(cuts, 1)}
    out["sd(participant)"] = float(r["sd_participant"]) / noise
    return out


def _covered(table: pd.DataFrame, truth: dict[str, float]) -> pd.DataFrame:
    rows = table[table["term"].isin(truth)].copy()
    rows["truth"] = rows["term"].map(truth)
    rows["covered"] = (rows["ci_low"] <= rows["truth"]) & (rows["truth"] <= rows["ci_high"])
    return rows[["term", "estimate", "se", "ci_low", "ci_high", "truth", "covered"]]


def fit_factorial_dataset(folder: Path) -> pd.DataFrame:
    """Fit one simulated data set: the covered rows of the three coefficients."""
    data, infos = load_sessions(folder, with_info=True)
    rows, _ = factorial.factorial_rows(exclusions.kept(exclusions.apply(data)), FACTORS)
    res = factorial.analyse_factorial(rows, FACTORS)
    return _covered(res.coefficients, factorial_truth(infos[0].observer))


def fit_ordinal_datasets(folder: Path, participants: int,
                         progress: TextIO | None = None) -> pd.DataFrame:  # fmt: skip
    """Split one simulation into data sets of ``participants`` and fit the probit CLMM
    of each; rows of the thresholds and ``sd(participant)`` with ``dataset``."""
    data, infos = load_sessions(folder, with_info=True)
    truth = ordinal_truth(infos[0].observer)
    rows, _ = factorial.factorial_rows(exclusions.kept(exclusions.apply(data)), FACTORS)
    ids = sorted(rows["participant"].astype(str).unique())
    out = []
    for i in range(len(ids) // participants):
        members = ids[i * participants:(i + 1) * participants]
        chunk = rows[rows["participant"].astype(str).isin(members)]
        res = ordinal.ordinal_factorial(chunk, FACTORS, distr="probit")
        out.append(_covered(res.coefficients, truth).assign(dataset=i))
        if progress is not None:
            print(f"ordinal data set {i + 1}: thresholds covered "
                  f"{int(out[-1]['covered'].iloc[:-1].sum())}/{len(out[-1]) - 1}, "
                  f"sd(participant) {'in' if out[-1]['covered'].iloc[-1] else 'OUT'}",
                  file=progress, flush=True)  # fmt: skip
    return pd.concat(out, ignore_index=True)


def _summary(rows: pd.DataFrame, prefix: str) -> dict:
    k, n = int(rows["covered"].sum()), len(rows)
    return {f"coverage_{prefix}": k / n, f"coverage_{prefix}_ci": _interval(k, n),
            f"{prefix}_intervals": n}


def run_factorial_recovery(datasets: int = 200, participants: int = 8, seed: int = 0,
                           out: str | Path | None = None, progress: TextIO | None = None,
                           simulate: Simulator = simulate_sessions,
                           design: Path = FACTORIAL_DESIGN) -> dict:  # fmt: skip
    """Coverage of the factorial model's intervals and of the ordinal thresholds.

    Parameters
    ----------
    datasets : int
        Data sets per check.
    participants : int
        Participants per data set.
    seed : int
        First simulation seed; data set i uses ``seed + i``.
    out : path-like, optional
        Keep the sessions and write ``recovery_factorial.csv`` and
        ``recovery_ordinal.csv`` there (default: a temporary folder, removed).

    Returns
    -------
    dict
        ``coverage_interaction``, ``coverage_source``, ``coverage_display``,
        ``coverage_thresholds`` (all thresholds of all data sets),
        ``coverage_threshold_min`` / ``_max`` (the worst and best single threshold),
        ``coverage_sd_participant``, each with ``*_ci`` (95 % Clopper-Pearson) and
        ``*_intervals``; ``interaction_false_positive_rate`` (the interval of the true
        interaction 0 excludes 0), ``datasets``, ``participants``, ``seconds``.
    """
    if datasets < 1 or participants < 2:
        raise AnalysisError("--datasets must be >= 1 and --participants >= 2")
    read_design(design)
    t0 = time.perf_counter()
    work = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="synergy-factorial-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        fac = []
        for i in range(datasets):
            s = seed + i
            folder = simulate(design, work / f"factorial-{s}", participants, s,
                              {"observer.stimulus_seed": s})
            fac.append(fit_factorial_dataset(folder).assign(dataset=i))
            if progress is not None:
                flags = ", ".join(f"{r.term} {'in' if r.covered else 'OUT'}"
                                  for r in fac[-1].itertuples())
                print(f"factorial data set {i + 1}/{datasets}: {flags}", file=progress,
                      flush=True)  # fmt: skip
        folder = simulate(design, work / "ordinal", participants * datasets, seed,
                          {"observer.rating.sd_stimulus": 0.0})
        ordi = fit_ordinal_datasets(folder, participants, progress)
        fac = pd.concat(fac, ignore_index=True)
        if out is not None:
            fac.to_csv(work / "recovery_factorial.csv", index=False)
            ordi.to_csv(work / "recovery_ordinal.csv", index=False)
    finally:
        if out is None:
            shutil.rmtree(work, ignore_errors=True)
    res = {}
    for name, term in (("interaction", INTERACTION), ("source", "source[S.original]"),
                       ("display", "display[S.avatar]")):
        res.update(_summary(fac[fac["term"] == term], name))
    th = ordi[ordi["term"].str.startswith("threshold")]
    res.update(_summary(th, "thresholds"))
    per = th.groupby("term")["covered"].mean()
    res["coverage_threshold_min"] = float(per.min())
    res["coverage_threshold_max"] = float(per.max())
    res.update(_summary(ordi[ordi["term"] == "sd(participant)"], "sd_participant"))
    res["interaction_false_positive_rate"] = 1.0 - res["coverage_interaction"]
    res.update(datasets=datasets, participants=participants,
               seconds=round(time.perf_counter() - t0, 1))
    return res


def main(argv: list[str] | None = None) -> int:
    """``python -m analysis.recovery_factorial [--datasets N] [--participants N]``."""
    parser = argparse.ArgumentParser(prog="python -m analysis.recovery_factorial")
    parser.add_argument("--datasets", type=int, default=200)
    parser.add_argument("--participants", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    try:
        res = run_factorial_recovery(args.datasets, args.participants, args.seed, args.out,
                                     progress=sys.stderr)
    except AnalysisError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
