"""Power by simulation: how many participants give the wanted power for an effect.

For each number of participants, ``reps`` studies are simulated with the design's
simulated observer (``synergy experiment simulate``, :mod:`analysis.simulation`),
analysed exactly as real data, and the share of significant results (alpha = 0.05)
is the power, with its 95 % Clopper-Pearson interval.

- Rating designs: the effect is a difference of latent condition means (DESIGN.md 7):
  level B of the observer's factor gets ``mean_A + effect``; the test is the crossed
  mixed model's B-vs-A effect (Wald z). The implied difference of expected ratings on
  the 1..7 scale is reported too.
- Staircase designs: the effect is a threshold shift (intensity units) between two
  groups of N participants, group B simulated with ``threshold + effect``; the test is
  Welch's t-test (pingouin) on the participants' psignifit thresholds.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np
import pandas as pd

from analysis import exclusions, ratings
from analysis.choices import choice_trials, fit_psychometric
from analysis.errors import AnalysisError
from analysis.io import load_sessions
from analysis.simulation import read_design, simulate_sessions


def _interval(k: int, n: int) -> tuple[float, float]:
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(k, n, alpha=0.05, method="beta")
    return float(lo), float(hi)


def _rating_p(folder: Path, factor: str, a: str, b: str, factors: list[str]) -> dict:
    """p of the B-vs-A contrast (``contrast``), and with ``factors`` the Type-III p of the
    factor and of the highest interaction in the factorial model (``factorial``,
    ``interaction``) and of the factor in the ordinal mixed model (``ordinal``)."""
    from analysis import factorial, ordinal

    kept = exclusions.kept(exclusions.apply(load_sessions(folder)))
    rows = ratings.rating_table(kept, factor)
    table = ratings.mixed_table(ratings.mixed_model(rows, reference=a), intervals=False)
    out = {"contrast": float(table.loc[table["term"] == f"condition[{b}]", "p"].iloc[0])}
    if factors:
        frows, _ = factorial.factorial_rows(kept, factors)
        terms = factorial.analyse_factorial(frows, factors).terms.set_index("term")["p"]
        out["factorial"] = float(terms[factor])
        out["interaction"] = float(terms[" x ".join(factors)]) if len(factors) > 1 else np.nan
        oterms = ordinal.ordinal_factorial(frows, factors).terms.set_index("term")["p"]
        out["ordinal"] = float(oterms[factor])
    return out


def _thresholds(folder: Path, sigmoid: str) -> np.ndarray:
    data, infos = load_sessions(folder, with_info=True)
    intensity = infos[0].intensity()
    if intensity is None:
        raise AnalysisError(f"{folder}: the forced-choice sessions have no intensity column")
    trials = choice_trials(exclusions.kept(exclusions.apply(data)))
    x = pd.to_numeric(trials[intensity], errors="coerce")
    if x.isna().any():
        raise AnalysisError(f"{folder}: intensity column {intensity!r} has non-numeric values")
    trials = trials.assign(_x=x.to_numpy())
    # per participant only (the pooled fit of analysis.choices.psychometric is not needed)
    return np.array([fit_psychometric(g["_x"].to_numpy(), g["correct"].to_numpy(),
                                      sigmoid)["threshold"]
                     for _, g in trials.groupby("participant", observed=True)])  # fmt: skip


def power_analysis(design: str | Path, effect: float, participants: list[int], reps: int = 20,
                   contrast: str | None = None, target: float = 0.8, seed: int = 0,
                   progress: TextIO | None = None,
                   simulate: Callable[..., Path] = simulate_sessions) -> dict:  # fmt: skip
    """Simulated power for each number of participants.

    Parameters
    ----------
    design : path-like
        Experiment design TOML with an ``[observer]`` table.
    effect : float
        Latent rating difference (rating designs) or threshold shift (staircase).
    participants : list of int
        Numbers of participants to try (per group for a threshold shift).
    reps : int
        Simulated studies per number.
    contrast : str, optional
        ``"A,B"``: the compared levels of the rating factor.
    target : float
        Wanted power.

    Returns
    -------
    dict
        ``kind``, ``effect``, ``curve`` (``participants``, ``power``, ``ci_low``,
        ``ci_high``, ``reps``; for rating designs also ``power_factorial`` (the factor's
        Type-III test in the factorial model of the design's factors),
        ``power_ordinal`` (its test in the ordinal mixed model) and, with two or more
        factors, ``interaction_rejections`` (share of studies rejecting the highest
        interaction, which the observer does not have: a type-I rate)),
        ``participants_needed`` (None when no number reached the
        target) and ``answer`` (one sentence).
    """
    raw = read_design(design)
    kind = raw["experiment"]["response"]
    if reps < 2 or not participants or min(participants) < 2:
        raise AnalysisError("--reps must be >= 2 and every --participants number >= 2")
    if not 0 < target < 1:
        raise AnalysisError(f"--target: a power between 0 and 1, got {target}")
    work = Path(tempfile.mkdtemp(prefix="synergy-power-"))
    try:
        if kind == "rating":
            obs = raw["observer"].get("rating", {})
            factor = obs.get("factor")
            levels = [str(v) for v in raw.get("factors", {}).get(factor, [])]
            if not factor or len(levels) < 2:
                raise AnalysisError(f"{design}: [observer.rating] factor needs a design factor "
                                    "with >= 2 levels")
            a, b = (contrast.split(",") if contrast else levels[:2])
            if a not in levels or b not in levels or a == b:
                raise AnalysisError(f"--contrast {contrast!r}: two different levels of {levels}")
            mean_a = float(obs.get("means", {}).get(a, 4.0))
            over = {f"observer.rating.means.{b}": mean_a + effect}
            implied = {**{k: float(v) for k, v in obs.get("means", {}).items()}, b: mean_a + effect}
            cut = {"rating": {"means": implied, "sd_participant": obs.get("sd_participant", 0.5),
                              "sd_stimulus": obs.get("sd_stimulus", 0.3),
                              "sd_noise": obs.get("sd_noise", 1.0),
                              "cutpoints": obs.get("cutpoints", [1.5, 2.5, 3.5, 4.5, 5.5, 6.5])}}
            expected = ratings.true_rating_means(cut, [a, b])
            what = (f"a latent difference of {effect:g} between {b} and {a} (expected ratings "
                    f"{expected[b] - expected[a]:+.2f} on the 1..7 scale)")
        elif kind == "staircase":
            choice = raw["observer"].get("choice", {})
            a0 = float(choice.get("threshold", 0.5))
            sigmoid = choice.get("sigmoid", "logistic")
            what = f"a threshold shift of {effect:g} between two groups (from {a0:g})"
        else:
            raise AnalysisError(f"{design}: power is for rating and staircase designs, not {kind}")
        curve = []
        factors = []
        if kind == "rating":
            from analysis.factorial import model_factors

            factors = model_factors({f: v for f, v in raw.get("factors", {}).items()})
        for n in participants:
            hits = 0
            more = {"factorial": 0, "interaction": 0, "ordinal": 0}
            for r in range(reps):
                s = seed + 1000 * n + r
                if kind == "rating":
                    folder = simulate(design, work / f"n{n}-r{r}", n, s,
                                      {"observer.stimulus_seed": s, **over})
                    ps = _rating_p(folder, factor, a, b, factors)
                    p = ps["contrast"]
                    for key in more:
                        more[key] += bool(ps.get(key, np.nan) < 0.05)
                else:
                    import pingouin as pg

                    ga = _thresholds(simulate(design, work / f"n{n}-r{r}-a", n, s, {}), sigmoid)
                    gb = _thresholds(simulate(design, work / f"n{n}-r{r}-b", n, s + 500,
                                              {"observer.choice.threshold": a0 + effect}), sigmoid)
                    p = float(pg.ttest(ga, gb, correction=True)["p_val"].iloc[0])
                hits += p < 0.05
            lo, hi = _interval(hits, reps)
            point = {"participants": n, "power": hits / reps, "ci_low": lo, "ci_high": hi,
                     "reps": reps}
            if factors:
                point.update(power_factorial=more["factorial"] / reps,
                             power_ordinal=more["ordinal"] / reps)
                if len(factors) > 1:
                    # the simulated observer has no interaction: this is its type-I rate
                    point["interaction_rejections"] = more["interaction"] / reps
            curve.append(point)
            if progress is not None:
                print(f"N = {n}: {hits}/{reps} significant", file=progress, flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ok = [c["participants"] for c in curve if c["power"] >= target]
    needed = ok[0] if ok else None
    per = " per group" if kind == "staircase" else ""
    answer = (f"{needed} participants{per} give {target:.0%} power for {what}"
              if needed is not None else
              f"none of {participants} participants{per} reaches {target:.0%} power for {what}")
    return {"kind": kind, "effect": effect, "curve": pd.DataFrame(curve).to_dict("records"),
            "participants_needed": needed, "answer": answer}
