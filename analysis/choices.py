"""Forced choice and yes/no: psychometric functions (psignifit 4) and signal detection.

DESIGN.md 7-8. Psychometric model ``P(correct | x) = g + (1 - g - l) F((x - a) / b)``
fitted by psignifit's Bayesian grid (2AFC: g = 0.5), per participant and pooled, with
95 % credible intervals. psignifit's ``threshold`` is where F = 0.5 (= a) and its
``width`` the distance from F = 0.05 to F = 0.95, so ``b = width / (2 F^-1(0.95))``.

Signal detection (yes/no: signal = the design's target level, e.g. recorded or
coupling above the bound): ``d' = z(H) - z(F)``, ``c = -(z(H) + z(F)) / 2`` with the
log-linear correction ``H = (hits + 0.5) / (signal trials + 1)`` (same for F). 2AFC:
``d' = sqrt(2) z(pc')`` with the same correction ``pc' = (correct + 0.5) / (trials + 1)``
(column ``pc_loglinear``; ``pc`` is the raw proportion). Each split (``all``, the foil
levels, the levels of a factor) is summarised two ways, both named in every table and
sentence: ``pooled`` = the counts of every participant summed, then d' and pc (delta /
Wilson intervals); ``mean`` = the mean of the per-participant values with a t interval.
:func:`detection_result` words the verdict from the design's own question.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from analysis.errors import AnalysisError

PSYCHOMETRIC_COLUMNS = ["participant", "condition", "threshold", "slope", "ci_low", "ci_high",
                        "b", "b_ci_low", "b_ci_high", "lapse", "n_trials"]  # fmt: skip
DETECTION_COLUMNS = ["participant", "condition", "dprime", "criterion", "pc", "ci_low",
                     "ci_high", "pc_ci_low", "pc_ci_high", "n_trials", "task", "split",
                     "pc_loglinear", "n_correct", "hits", "n_signal", "false_alarms",
                     "n_noise"]  # fmt: skip
POOLED = "pooled"
#: The per-participant mean row of :func:`detection` (``POOLED`` sums the counts).
MEAN = "mean"
_YES = {"yes", "y", "recorded", "1"}
_SIGMOIDS = {"logistic": "logistic", "normal": "norm", "norm": "norm"}


def fit_psychometric(x: np.ndarray, correct: np.ndarray, sigmoid: str = "logistic") -> dict:
    """psignifit 4 fit of 2AFC trials.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Stimulus intensity per trial.
    correct : ndarray, shape (n,)
        1 for a correct trial, 0 otherwise.
    sigmoid : str
        ``logistic`` or ``normal`` (F of DESIGN.md 7).

    Returns
    -------
    dict
        ``threshold`` (a, MAP) and its 95 % credible interval ``ci_low``/``ci_high``;
        ``b`` (the scale of DESIGN.md 7) with ``b_ci_low``/``b_ci_high``; ``slope`` (dP/dx
        at the threshold, per unit of x); ``lapse``; ``n_trials``.
    """
    import psignifit

    if sigmoid not in _SIGMOIDS:
        raise AnalysisError(f"sigmoid {sigmoid!r}: use logistic or normal")
    x = np.asarray(x, dtype=float)
    k = np.asarray(correct, dtype=float)
    levels = np.unique(x)
    if len(levels) < 2:
        raise AnalysisError(f"a psychometric function needs >= 2 intensities, got {levels}")
    data = np.array([[v, k[x == v].sum(), (x == v).sum()] for v in levels])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = psignifit.psignifit(data, sigmoid=_SIGMOIDS[sigmoid], experiment_type="2AFC",
                                  verbose=False)
    est = res.get_parameter_estimate()
    ci = res.confidence_intervals
    dist = stats.logistic if _SIGMOIDS[sigmoid] == "logistic" else stats.norm
    scale = 2 * dist.ppf(1 - res.configuration.width_alpha)
    slope = float(np.atleast_1d(res.slope(np.array([est["threshold"]])))[0])
    return {
        "threshold": float(est["threshold"]),
        "ci_low": float(ci["threshold"]["0.95"][0]), "ci_high": float(ci["threshold"]["0.95"][1]),
        "b": float(est["width"] / scale),
        "b_ci_low": float(ci["width"]["0.95"][0] / scale),
        "b_ci_high": float(ci["width"]["0.95"][1] / scale),
        "slope": slope, "lapse": float(est["lambda"]), "n_trials": int(len(x)),
        "_result": res,
    }


def choice_trials(data: pd.DataFrame) -> pd.DataFrame:
    """Forced-choice trials (2AFC and staircase) with a scored ``correct``."""
    rows = data[data["response_kind"].isin(["2afc", "staircase"])]
    return rows.dropna(subset=["correct"])


def psychometric(rows: pd.DataFrame, intensity: str, sigmoid: str = "logistic",
                 condition: str | None = None) -> tuple[pd.DataFrame, dict]:  # fmt: skip
    """Psychometric functions per participant and pooled (``participant == "pooled"``).

    Parameters
    ----------
    rows : DataFrame
        Forced-choice trials (:func:`choice_trials`).
    intensity : str
        Column of the stimulus intensity.
    sigmoid : str
    condition : str, optional
        Factor to fit separately per level (default: one function, ``condition = "all"``).

    Returns
    -------
    table : DataFrame
        :data:`PSYCHOMETRIC_COLUMNS`.
    fits : dict
        ``(participant, condition)`` -> the psignifit ``Result`` (for figures).
    """
    if intensity not in rows.columns:
        raise AnalysisError(f"intensity column {intensity!r} is not in the sessions")
    x = pd.to_numeric(rows[intensity], errors="coerce")
    if x.isna().any():
        raise AnalysisError(f"intensity column {intensity!r} has non-numeric values")
    rows = rows.assign(_x=x.to_numpy())
    groups = [("all", rows)] if condition is None else [
        (str(c), g) for c, g in rows.groupby(condition, observed=True)]
    table, fits = [], {}
    for cond, g in groups:
        parts = [(str(p), pg) for p, pg in g.groupby("participant", observed=True)]
        if len(parts) > 1:
            parts.append((POOLED, g))
        for participant, pg in parts:
            fit = fit_psychometric(pg["_x"].to_numpy(), pg["correct"].to_numpy(), sigmoid)
            fits[(participant, cond)] = (fit.pop("_result"), pg["_x"].to_numpy(),
                                         pg["correct"].to_numpy())
            table.append({"participant": participant, "condition": cond, **fit})
    return pd.DataFrame(table, columns=PSYCHOMETRIC_COLUMNS), fits


def _wilson(k: float, n: float) -> tuple[float, float]:
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(k, n, alpha=0.05, method="wilson")
    return float(lo), float(hi)


def _loglinear(k: float, n: float) -> float:
    return (k + 0.5) / (n + 1.0)


def _dprime_2afc(pc: list[float], n: float) -> np.ndarray:
    """``sqrt(2) z(pc)`` with pc kept within the log-linear range (no infinite d')."""
    p = np.clip(pc, _loglinear(0, n), _loglinear(n, n))
    return np.sqrt(2) * stats.norm.ppf(p)


def sdt(hits: int, n_signal: int, false_alarms: int, n_noise: int) -> dict:
    """d', criterion and an approximate 95 % interval of d' (log-linear rates).

    The interval is d' +- 1.96 se with the delta-method variance
    ``H (1 - H) / (N_s phi(z_H)^2) + F (1 - F) / (N_n phi(z_F)^2)``.
    """
    h, f = _loglinear(hits, n_signal), _loglinear(false_alarms, n_noise)
    zh, zf = stats.norm.ppf(h), stats.norm.ppf(f)
    var = h * (1 - h) / (n_signal * stats.norm.pdf(zh) ** 2) + f * (1 - f) / (
        n_noise * stats.norm.pdf(zf) ** 2)
    d = float(zh - zf)
    se = float(np.sqrt(var))
    return {"dprime": d, "criterion": float(-(zh + zf) / 2), "ci_low": d - 1.96 * se,
            "ci_high": d + 1.96 * se}


def _signal(rows: pd.DataFrame, target: tuple[str, str] | None) -> pd.Series:
    if "signal" in rows.columns:
        return pd.to_numeric(rows["signal"], errors="coerce") == 1
    if target is not None and target[0] in rows.columns:
        return rows[target[0]].astype(str) == target[1]
    yes = rows["response"].astype(str).str.lower().isin(_YES)
    return yes == (rows["correct"] == 1)


def _pooled(values: pd.Series, chance: float) -> dict:
    """Mean over participants, its 95 % t interval and the one-sample t-test against
    ``chance`` (scipy; pingouin rounds its interval to 2 decimals):
    ``mean, ci_low, ci_high, t, df, p, n``."""
    v = values.dropna().to_numpy(dtype=float)
    out = {"mean": float(v.mean()) if len(v) else float("nan"), "ci_low": float("nan"),
           "ci_high": float("nan"), "t": float("nan"), "df": len(v) - 1, "p": float("nan"),
           "n": len(v)}
    if len(v) < 2 or np.ptp(v) == 0:
        return out
    se = float(v.std(ddof=1) / np.sqrt(len(v)))
    half = float(stats.t.ppf(0.975, len(v) - 1)) * se
    res = stats.ttest_1samp(v, chance)
    out.update(ci_low=out["mean"] - half, ci_high=out["mean"] + half,
               t=float(res.statistic), p=float(res.pvalue))
    return out


def _splits(rows: pd.DataFrame, task: str, target: tuple[str, str] | None,
            factor: str | None, factors: list[str]) -> tuple[list, list[str]]:  # fmt: skip
    """``(split, level, mask)`` of the trials to summarise, and warnings.

    ``all`` trials; the foil levels of the target factor (when there are two or more);
    the levels of ``factor`` (else of every design factor with >= 2 levels present).
    A yes/no split by a non-target factor keeps both signal and noise trials of a level.
    """
    out = [("all", "all", pd.Series(True, index=rows.index))]
    notes = []
    tf = target[0] if target is not None and target[0] in rows.columns else None
    names = [factor] if factor is not None else [f for f in factors if f in rows.columns]
    for name in names:
        if name not in rows.columns:
            notes.append(f"--factor {name!r}: not a column of the {task} trials; not split")
            continue
        col = rows[name].astype(str)
        if name == tf:
            foils = [lv for lv in dict.fromkeys(col[~rows["_signal"]])] if task == "yesno" \
                else list(dict.fromkeys(col))
            if len(foils) < 2:
                if factor is not None:
                    notes.append(f"--factor {name!r}: the target factor has one foil level "
                                 f"({', '.join(foils)}); its split is the 'all' row")
                continue
            for lv in _ordered(rows[name], foils):
                sel = (rows["_signal"] | (col == lv)) if task == "yesno" else col == lv
                out.append((name, lv, sel))
            continue
        levels = list(dict.fromkeys(col))
        if len(levels) < 2:
            if factor is not None:
                notes.append(f"--factor {name!r}: one level ({levels[0]}) among the {task} "
                             "trials; not split")
            continue
        out += [(name, lv, col == lv) for lv in _ordered(rows[name], levels)]
    return out, notes


def _ordered(column: pd.Series, levels: list[str]) -> list[str]:
    """``levels`` in the design's order (categorical) where known."""
    cats = [str(c) for c in getattr(column, "cat", None).categories] if hasattr(
        column, "cat") else []
    return [c for c in cats if c in levels] + [lv for lv in levels if lv not in cats]


def _participant_row(g: pd.DataFrame, task: str) -> dict:
    """Counts, d', criterion and pc of one participant's (or the pooled) trials."""
    if task == "yesno":
        s, n = g[g["_signal"]], g[~g["_signal"]]
        hits, fa = int(s["_yes"].sum()), int(n["_yes"].sum())
        k = int((g["_yes"] == g["_signal"]).sum())
        res = sdt(hits, len(s), fa, len(n)) if len(s) and len(n) else {
            "dprime": float("nan"), "criterion": float("nan"), "ci_low": float("nan"),
            "ci_high": float("nan")}
        counts = {"hits": hits, "n_signal": len(s), "false_alarms": fa, "n_noise": len(n)}
    else:
        k, n_t = int(g["correct"].sum()), len(g)
        lo, hi = _wilson(k, n_t)
        d = _dprime_2afc([_loglinear(k, n_t), lo, hi], n_t)
        res = {"dprime": float(d[0]), "criterion": float("nan"), "ci_low": float(d[1]),
               "ci_high": float(d[2])}
        counts = {"hits": np.nan, "n_signal": np.nan, "false_alarms": np.nan, "n_noise": np.nan}
    lo, hi = _wilson(k, len(g))
    return {**res, "pc": k / len(g), "pc_ci_low": lo, "pc_ci_high": hi, "n_trials": len(g),
            "task": task, "pc_loglinear": _loglinear(k, len(g)), "n_correct": k, **counts}


def detection(data: pd.DataFrame, target: tuple[str, str] | None = None,
              factor: str | None = None, factors: list[str] | None = None,
              notes: list[str] | None = None) -> pd.DataFrame:  # fmt: skip
    """d', criterion and proportion correct per participant, pooled counts and mean.

    Parameters
    ----------
    data : DataFrame
        Kept trials (yes/no and/or 2AFC).
    target : (factor, level), optional
        The design's target (yes/no: the signal level; 2AFC: the target factor, whose
        column holds the trial's foil).
    factor : str, optional
        Split by this factor's levels only (``--factor``); default: every factor of
        ``factors`` with two or more levels present.
    factors : list of str, optional
        The design's factors (default: none but the target's).
    notes : list, optional
        Receives one-line warnings (a requested split that cannot be made).

    Returns
    -------
    DataFrame
        :data:`DETECTION_COLUMNS`; ``participant`` is the ID, :data:`POOLED` (counts
        summed) or :data:`MEAN` (mean of the participants, t interval); ``split`` the
        factor (``all`` for every trial) and ``condition`` its level.
    """
    out: list[dict] = []
    factors = list(factors or ([target[0]] if target else []))
    yesno = data[data["response_kind"] == "yesno"].dropna(subset=["response"])
    forced = choice_trials(data[data["response_kind"] == "2afc"])
    for task, rows in (("yesno", yesno), ("2afc", forced)):
        if rows.empty:
            continue
        if task == "yesno":
            rows = rows.assign(_signal=_signal(rows, target).to_numpy(),
                               _yes=rows["response"].astype(str).str.lower().isin(_YES))
            if not rows["_signal"].any() or rows["_signal"].all():
                raise AnalysisError("yes/no trials need both signal (target) and noise trials")
        else:
            rows = rows.assign(_signal=True)
        splits, warn = _splits(rows, task, target, factor, factors)
        if notes is not None:
            notes += warn
        for split, level, mask in splits:
            sel = rows[mask.to_numpy()]
            per = [{"participant": str(p), "condition": level, "split": split,
                    **_participant_row(g, task)}
                   for p, g in sel.groupby("participant", observed=True)]
            out += per
            if len(per) > 1:
                out.append({"participant": POOLED, "condition": level, "split": split,
                            **_participant_row(sel, task)})
                out.append(_mean_row(per, level, split, task))
    if not out:
        raise AnalysisError("no yes/no or forced-choice trials in these sessions")
    return pd.DataFrame(out, columns=DETECTION_COLUMNS)


def _mean_row(per: list[dict], level: str, split: str, task: str) -> dict:
    """The :data:`MEAN` row: means over participants with t intervals (pc clipped to
    0..1); n/a intervals when every participant has the same value."""
    t = pd.DataFrame(per)
    d, pc = _pooled(t["dprime"], 0.0), _pooled(t["pc"], 0.5)
    return {"participant": MEAN, "condition": level, "split": split, "dprime": d["mean"],
            "criterion": float(t["criterion"].mean()) if task == "yesno" else float("nan"),
            "pc": pc["mean"], "ci_low": d["ci_low"], "ci_high": d["ci_high"],
            "pc_ci_low": max(pc["ci_low"], 0.0) if np.isfinite(pc["ci_low"]) else np.nan,
            "pc_ci_high": min(pc["ci_high"], 1.0) if np.isfinite(pc["ci_high"]) else np.nan,
            "n_trials": int(t["n_trials"].sum()), "task": task,
            "pc_loglinear": float(t["pc_loglinear"].mean()), "n_correct": int(t["n_correct"].sum()),
            **{k: float(t[k].sum()) for k in ("hits", "n_signal", "false_alarms", "n_noise")}}


def participant_test(table: pd.DataFrame, task: str, split: str, level: str) -> dict:
    """One-sample t-test over participants of d' against 0 (see :func:`_pooled`)."""
    sel = table[(table["task"] == task) & (table["split"] == split)
                & (table["condition"] == level) & ~table["participant"].isin([POOLED, MEAN])]
    return _pooled(sel["dprime"], 0.0)


def level_comparison(table: pd.DataFrame, task: str, split: str) -> dict | None:
    """Within-participant comparison of d' between the levels of a split factor.

    Two levels: paired t-test with the mean difference and its 95 % interval; more:
    one-way repeated-measures ANOVA (pingouin) with generalised eta squared. ``None``
    when fewer than two participants have every level.
    """
    import pingouin as pg

    sel = table[(table["task"] == task) & (table["split"] == split)
                & ~table["participant"].isin([POOLED, MEAN])]
    wide = sel.pivot_table(index="participant", columns="condition", values="dprime",
                           observed=True).dropna()
    levels = list(dict.fromkeys(sel["condition"]))
    if wide.shape[0] < 2 or wide.shape[1] < 2 or np.ptp(wide.to_numpy()) == 0:
        return None
    wide = wide[[lv for lv in levels if lv in wide.columns]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if wide.shape[1] == 2:
            a, b = wide.columns
            d = _pooled(wide[a] - wide[b], 0.0)
            return {"test": "paired t", "a": str(a), "b": str(b), "t": d["t"],
                    "df": float(d["df"]), "p": d["p"], "difference": d["mean"],
                    "ci_low": d["ci_low"], "ci_high": d["ci_high"], "n": d["n"]}
        long = wide.reset_index().melt(id_vars="participant", var_name="level",
                                       value_name="dprime")
        res = pg.rm_anova(data=long, dv="dprime", within="level", subject="participant")
    p = res["p_unc"].iloc[0] if "p_unc" in res.columns else res["p-unc"].iloc[0]
    return {"test": "rm ANOVA", "F": float(res["F"].iloc[0]),
            "df1": float(res["ddof1"].iloc[0]), "df2": float(res["ddof2"].iloc[0]),
            "p": float(p), "ng2": float(res["ng2"].iloc[0]) if "ng2" in res else float("nan"),
            "n": int(wide.shape[0])}
