"""n-alternative forced choice (``nafc``): proportion correct against chance 1/m, m-AFC d'.

Each trial shows m alternatives side by side (positions ``1`` .. ``m`` from the left);
``correct`` is 1 when the chosen position held the target. Chance is ``1 / m``.

* **Proportion correct** per participant (Wilson 95 % interval, exact two-sided binomial
  test against 1/m), of the **pooled counts** (``participant = pooled``: every
  participant's trials summed; its binomial test ignores that trials cluster within
  participants) and the **participant mean** (``participant = mean``: mean of the
  per-participant proportions, t interval, one-sample t-test against 1/m over
  participants). Also across participants, trials modelled: :func:`chance_model`, a
  binomial GLM with its offset at chance and cluster-robust (participant) errors.
* **m-AFC d'** of the equal-variance Gaussian model (Green & Swets 1966; the tables of
  Hacker & Ratcliff 1979): the observer picks the largest of m draws, the target's from
  N(d', 1), each foil's from N(0, 1), so ``pc(d', m) = ∫ φ(t) Φ(t + d')^(m-1) dt``
  (integrated by 96-point Gauss-Hermite quadrature, inverted by Brent's method). As in
  the 2AFC section, d' is of the log-linear proportion ``(k + 0.5) / (n + 1)``; its
  interval maps the Wilson interval of pc through the (monotone) inverse. For m = 2 this
  is ``sqrt(2) z(pc)``.
* **Splits** by the levels of ``--factor`` (else of every design factor with two or more
  levels; the target factor's column holds the trial's foil level), compared within
  participants with :func:`analysis.choices.level_comparison`.
* **Position bias**: how often each position was chosen against how often an unbiased
  observer with the participant's pc would choose it (``pc`` where the target was,
  ``(1 - pc) / (m - 1)`` elsewhere, summed over trials); chi-square goodness of fit
  with m - 1 df per participant and of the pooled counts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import optimize, stats

from analysis.choices import MEAN, POOLED, _ordered, _pooled, _wilson
from analysis.errors import AnalysisError

NAFC_COLUMNS = ["participant", "split", "condition", "alternatives", "chance", "n_trials",
                "n_correct", "pc", "pc_ci_low", "pc_ci_high", "pc_loglinear", "binom_p",
                "dprime", "ci_low", "ci_high", "t", "df", "p", "task"]  # fmt: skip
POSITION_COLUMNS = ["participant", "position", "chosen", "targets", "expected", "chosen_prop",
                    "expected_prop", "pc_at_position", "chi2", "df", "p"]  # fmt: skip
_NODES, _WEIGHTS = np.polynomial.hermite_e.hermegauss(96)
_WEIGHTS = _WEIGHTS / np.sqrt(2.0 * np.pi)
_D_RANGE = 12.0


def pc_mafc(dprime: float, m: int) -> float:
    """Proportion correct of an unbiased m-AFC observer with sensitivity ``dprime``.

    ``pc = ∫ φ(t) Φ(t + d')^(m-1) dt`` (equal-variance Gaussian model).
    """
    if m < 2:
        raise AnalysisError(f"m-AFC needs m >= 2 alternatives, got {m}")
    return float(np.sum(_WEIGHTS * stats.norm.cdf(_NODES + dprime) ** (m - 1)))


def dprime_mafc(pc: float, m: int) -> float:
    """The d' whose m-AFC proportion correct is ``pc`` (inverse of :func:`pc_mafc`).

    ``pc`` must lie strictly between 0 and 1 (use a corrected proportion); below
    chance (1/m) d' is negative.
    """
    if not 0.0 < pc < 1.0:
        raise AnalysisError(f"m-AFC d': proportion correct {pc!r} must lie strictly in (0, 1)")
    lo, hi = pc_mafc(-_D_RANGE, m), pc_mafc(_D_RANGE, m)
    if pc <= lo:
        return -_D_RANGE
    if pc >= hi:
        return _D_RANGE
    return float(optimize.brentq(lambda d: pc_mafc(d, m) - pc, -_D_RANGE, _D_RANGE,
                                 xtol=1e-10))


def alternatives(meta: dict, rows: pd.DataFrame) -> int:
    """Number of alternatives m: the sidecar's ``response_options.alternatives``, else the
    entries of ``stimuli_by_position``."""
    opts = meta.get("response_options") if isinstance(meta, dict) else None
    value = opts.get("alternatives") if isinstance(opts, dict) else None
    if value is None and "stimuli_by_position" in rows.columns:
        found = rows["stimuli_by_position"].dropna().astype(str).str.count(";") + 1
        value = int(found.max()) if len(found) else None
    if value is None:
        raise AnalysisError("nafc sessions: the sidecar's 'Design.response_options."
                            "alternatives' is missing and no 'stimuli_by_position' column")
    try:
        m = int(value)
    except (TypeError, ValueError):
        raise AnalysisError(f"'Design.response_options.alternatives' is {value!r}; "
                            "expected a whole number 2..8") from None
    if not 2 <= m <= 8:
        raise AnalysisError(f"'Design.response_options.alternatives' is {m}; expected 2..8")
    return m


def nafc_trials(data: pd.DataFrame) -> pd.DataFrame:
    """Scored nafc trials (catch trials, which the exclusions remove anyway, left out)."""
    rows = data[data["response_kind"] == "nafc"].dropna(subset=["correct", "response"])
    if "trial_type" in rows.columns:
        rows = rows[rows["trial_type"].astype("string").fillna("") != "catch"]
    return rows


def _row(g: pd.DataFrame, m: int) -> dict:
    """Counts, pc with its interval, the binomial test and d' of one set of trials."""
    n, k = len(g), int(g["correct"].sum())
    lo, hi = _wilson(k, n)
    corr = (k + 0.5) / (n + 1.0)
    floor, ceil = 0.5 / (n + 1.0), (n + 0.5) / (n + 1.0)
    d_lo, d_hi = (dprime_mafc(float(np.clip(v, floor, ceil)), m) for v in (lo, hi))
    return {"alternatives": m, "chance": 1.0 / m, "n_trials": n, "n_correct": k,
            "pc": k / n, "pc_ci_low": lo, "pc_ci_high": hi, "pc_loglinear": corr,
            "binom_p": float(stats.binomtest(k, n, 1.0 / m).pvalue),
            "dprime": dprime_mafc(corr, m), "ci_low": d_lo, "ci_high": d_hi,
            "t": np.nan, "df": np.nan, "p": np.nan, "task": "nafc"}


def _clip(value: float) -> float:
    """A proportion's interval bound kept within 0..1 (NaN stays NaN)."""
    return float(min(max(value, 0.0), 1.0)) if np.isfinite(value) else float("nan")


def _mean(per: list[dict], m: int, split: str, level: str) -> dict:
    t = pd.DataFrame(per)
    pc, d = _pooled(t["pc"], 1.0 / m), _pooled(t["dprime"], 0.0)
    return {"participant": MEAN, "split": split, "condition": level, "alternatives": m,
            "chance": 1.0 / m, "n_trials": int(t["n_trials"].sum()),
            "n_correct": int(t["n_correct"].sum()), "pc": pc["mean"],
            "pc_ci_low": _clip(pc["ci_low"]), "pc_ci_high": _clip(pc["ci_high"]),
            "pc_loglinear": float(t["pc_loglinear"].mean()), "binom_p": np.nan,
            "dprime": d["mean"], "ci_low": d["ci_low"], "ci_high": d["ci_high"],
            "t": pc["t"], "df": pc["df"], "p": pc["p"], "task": "nafc"}


def splits(rows: pd.DataFrame, factor: str | None, factors: list[str],
           notes: list[str]) -> list[tuple[str, str, pd.Series]]:  # fmt: skip
    """``(split, level, mask)``: ``all``, then the levels of ``factor`` (else of every
    design factor with two or more levels among the trials)."""
    out = [("all", "all", pd.Series(True, index=rows.index))]
    for name in [factor] if factor is not None else factors:
        if name not in rows.columns:
            notes.append(f"--factor {name!r}: not a column of the nafc trials; not split")
            continue
        col = rows[name].astype(str)
        levels = list(dict.fromkeys(col))
        if len(levels) < 2:
            if factor is not None:
                notes.append(f"--factor {name!r}: one level ({levels[0]}) among the nafc "
                             "trials; not split")
            continue
        out += [(name, lv, col == lv) for lv in _ordered(rows[name], levels)]
    return out


def proportion_correct(rows: pd.DataFrame, m: int, factor: str | None = None,
                       factors: list[str] | None = None,
                       notes: list[str] | None = None) -> pd.DataFrame:  # fmt: skip
    """pc, binomial tests and m-AFC d' per participant, pooled counts and mean, per split.

    Parameters
    ----------
    rows : DataFrame
        Kept nafc trials (:func:`nafc_trials`).
    m : int
        Number of alternatives.
    factor : str, optional
        Split by this factor only (``--factor``).
    factors : list of str, optional
        Design factors with two or more levels (the default splits).
    notes : list, optional
        Receives one-line warnings (a split that cannot be made).

    Returns
    -------
    DataFrame
        :data:`NAFC_COLUMNS`; ``participant`` is the ID, :data:`POOLED` or :data:`MEAN`.
    """
    if rows.empty:
        raise AnalysisError("no scored nafc trials among the kept trials")
    notes = notes if notes is not None else []
    out: list[dict] = []
    for split, level, mask in splits(rows, factor, list(factors or []), notes):
        sel = rows[mask.to_numpy()]
        per = [{"participant": str(p), "split": split, "condition": level, **_row(g, m)}
               for p, g in sel.groupby("participant", observed=True) if len(g)]
        out += per
        if len(per) > 1:
            out.append({"participant": POOLED, "split": split, "condition": level,
                        **_row(sel, m)})
            out.append(_mean(per, m, split, level))
    return pd.DataFrame(out, columns=NAFC_COLUMNS)


def _position_rows(g: pd.DataFrame, m: int, who: str) -> list[dict]:
    chosen = pd.to_numeric(g["response"], errors="coerce")
    target = pd.to_numeric(g["target_side"], errors="coerce")
    ok = chosen.between(1, m) & target.between(1, m)
    chosen, target = chosen[ok].astype(int), target[ok].astype(int)
    if chosen.empty:
        return []
    pc = float((chosen == target).mean())
    pos = np.arange(1, m + 1)
    n_chosen = np.array([(chosen == j).sum() for j in pos], dtype=float)
    n_target = np.array([(target == j).sum() for j in pos], dtype=float)
    expected = n_target * pc + (len(target) - n_target) * (1.0 - pc) / (m - 1)
    if np.all(expected > 0):
        chi2, p = stats.chisquare(n_chosen, expected * n_chosen.sum() / expected.sum())
    else:  # pc of 0 or 1 with a position never the target: no variability to test
        chi2, p = np.nan, np.nan
    pc_at = [float((chosen[target == j] == j).mean()) if (target == j).any() else np.nan
             for j in pos]
    return [{"participant": who, "position": int(j), "chosen": int(n_chosen[i]),
             "targets": int(n_target[i]), "expected": float(expected[i]),
             "chosen_prop": float(n_chosen[i] / len(chosen)),
             "expected_prop": float(expected[i] / len(chosen)), "pc_at_position": pc_at[i],
             "chi2": float(chi2), "df": m - 1, "p": float(p)} for i, j in enumerate(pos)]


def position_bias(rows: pd.DataFrame, m: int) -> pd.DataFrame:
    """Chosen vs expected counts per position, per participant and pooled.

    Returns
    -------
    DataFrame
        :data:`POSITION_COLUMNS` (``chi2``, ``df``, ``p`` repeat on each of a
        participant's rows).
    """
    for col in ("target_side", "response"):
        if col not in rows.columns:
            raise AnalysisError(f"nafc trials: column {col!r} missing; no position bias")
    out = []
    groups = list(rows.groupby("participant", observed=True))
    for p, g in groups:
        out += _position_rows(g, m, str(p))
    if len(groups) > 1:
        out += _position_rows(rows, m, POOLED)
    return pd.DataFrame(out, columns=POSITION_COLUMNS)


def chance_model(rows: pd.DataFrame, m: int) -> dict:
    """Proportion correct against chance across participants, trials modelled.

    A binomial GLM ``logit P(correct) = logit(1/m) + b`` (intercept-only, offset at
    chance) with cluster-robust errors by participant (statsmodels, small-sample
    corrected): ``b`` is the log odds of a correct choice relative to chance, tested
    with a Wald z; the population-averaged ``pc = expit(logit(1/m) + b)`` with its
    95 % interval. Unlike the t-test it weights participants by their trials.

    Returns
    -------
    dict
        ``log_odds, se, ci_low, ci_high, z, p, pc, pc_ci_low, pc_ci_high,
        participants, trials``.
    """
    import warnings

    import statsmodels.api as sm

    groups = pd.factorize(rows["participant"].astype(str))[0]
    if len(np.unique(groups)) < 2:
        raise AnalysisError("the chance model needs >= 2 participants (cluster-robust "
                            "errors by participant)")
    y = rows["correct"].to_numpy(dtype=float)
    if y.min() == y.max():
        raise AnalysisError(f"every trial is {'correct' if y[0] else 'wrong'}: the chance "
                            "model's log odds are infinite")
    base = float(np.log((1.0 / m) / (1.0 - 1.0 / m)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sm.GLM(y, np.ones((len(y), 1)), family=sm.families.Binomial(),
                     offset=np.full(len(y), base)).fit(cov_type="cluster",
                                                       cov_kwds={"groups": groups})
    b, se = float(res.params[0]), float(res.bse[0])
    lo, hi = b - 1.959963984540054 * se, b + 1.959963984540054 * se

    def expit(v: float) -> float:
        return float(1.0 / (1.0 + np.exp(-(base + v))))

    return {"log_odds": b, "se": se, "ci_low": lo, "ci_high": hi, "z": b / se,
            "p": float(2 * stats.norm.sf(abs(b / se))), "pc": expit(b),
            "pc_ci_low": expit(lo), "pc_ci_high": expit(hi),
            "participants": int(len(np.unique(groups))), "trials": int(len(y))}
