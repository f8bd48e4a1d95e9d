"""Paired comparisons: Bradley-Terry scale values with intervals (choix).

DESIGN.md 8: ``P(i preferred to j) = p_i / (p_i + p_j)``; the scale value of a
condition is ``log p_i``. choix's expectation propagation (``ep_pairwise``) gives the
posterior mean and covariance of the log-strengths under a weak Gaussian prior; the
table reports each condition against the reference (the first item: the target,
i.e. the recorded walker, in "which one is recorded?" trials) with 95 % intervals
from that covariance.

Pairs come from the extras ``option_a`` / ``option_b`` with the chosen option in
``response`` when the sessions have them; otherwise from forced-choice trials
target-vs-foil, where the winner is the target when ``correct`` is 1 and the foil
(the trial's level of the target factor) otherwise.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.errors import AnalysisError

BT_COLUMNS = ["condition", "scale", "ci_low", "ci_high", "wins", "comparisons"]


def comparisons(data: pd.DataFrame, target: tuple[str, str] | None) -> pd.DataFrame:
    """One row per paired comparison: ``winner``, ``loser``."""
    forced = data[data["response_kind"].isin(["2afc", "staircase"])]
    if {"option_a", "option_b"} <= set(forced.columns):
        rows = forced.dropna(subset=["option_a", "option_b", "response"])
        a, b = rows["option_a"].astype(str), rows["option_b"].astype(str)
        resp = rows["response"].astype(str)
        ok = (resp == a) | (resp == b)
        loser = np.where(resp[ok] == a[ok], b[ok], a[ok])
        return pd.DataFrame({"winner": resp[ok], "loser": loser})
    if target is None or target[0] not in forced.columns:
        raise AnalysisError(
            "paired comparisons need option_a/option_b columns or the design's target "
            "(sidecar Design.target) to know which two conditions each trial showed"
        )
    rows = forced.dropna(subset=["correct"])
    foil = rows[target[0]].astype(str)
    won = rows["correct"] == 1
    return pd.DataFrame({"winner": np.where(won, target[1], foil),
                         "loser": np.where(won, foil, target[1])})


def bradley_terry(pairs: pd.DataFrame, reference: str | None = None,
                  prior_precision: float = 0.1) -> pd.DataFrame:  # fmt: skip
    """Bradley-Terry scale values ``log p_i - log p_ref`` with 95 % intervals.

    Parameters
    ----------
    pairs : DataFrame
        ``winner``, ``loser`` (condition labels).
    reference : str, optional
        Condition with scale 0 (default: the most frequent one, e.g. the target).
    prior_precision : float
        Precision of choix's Gaussian prior on the log-strengths (sd 3.2 by default: weak,
        but it keeps a condition that never wins finite).

    Returns
    -------
    DataFrame
        :data:`BT_COLUMNS`.
    """
    import choix

    if pairs.empty:
        raise AnalysisError("no paired comparisons to scale")
    items = sorted(set(pairs["winner"]) | set(pairs["loser"]))
    if len(items) < 2:
        raise AnalysisError(f"Bradley-Terry needs >= 2 conditions, got {items}")
    if reference is None:
        reference = pd.concat([pairs["winner"], pairs["loser"]]).value_counts().index[0]
    index = {c: i for i, c in enumerate(items)}
    data = [(index[w], index[lo]) for w, lo in zip(pairs["winner"], pairs["loser"], strict=True)]
    mean, cov = choix.ep_pairwise(len(items), data, prior_precision, model="logit")
    r = index[reference]
    rows = []
    for c in items:
        i = index[c]
        est = mean[i] - mean[r]
        se = np.sqrt(max(cov[i, i] + cov[r, r] - 2 * cov[i, r], 0.0))
        rows.append({"condition": c, "scale": est, "ci_low": est - 1.96 * se,
                     "ci_high": est + 1.96 * se, "wins": int((pairs["winner"] == c).sum()),
                     "comparisons": int(((pairs["winner"] == c) | (pairs["loser"] == c)).sum())})
    return pd.DataFrame(rows, columns=BT_COLUMNS).sort_values("scale", ascending=False,
                                                              ignore_index=True)
