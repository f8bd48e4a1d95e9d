"""Trial and participant exclusions that labs use, applied visibly.

Every trial keeps its row; :func:`apply` adds ``excluded`` (bool) and
``exclusion_reason`` (empty when kept; reasons joined by ``"; "``), and
:func:`summary` counts what went and why, for the report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.errors import AnalysisError


@dataclass(frozen=True)
class ExclusionRules:
    """The rules, with the thresholds a report states.

    Parameters
    ----------
    max_dropped_frames : int
        A trial with more dropped frames than this is excluded (default 1: one late
        flip is tolerated, a stall of two or more refreshes is not).
    rt_min_s, rt_max_s : float
        Reaction-time window, seconds; trials with an ``rt_s`` outside it go (anticipations
        and lapses). Missing RTs (no response) go as "no response".
    min_catch_correct : float
        Participants whose proportion correct on catch trials (``trial_type == "catch"``)
        is below this lose all their trials.
    drop_practice : bool
        Practice trials (``block == "practice"`` or ``trial_type == "practice"``) go.
    """

    max_dropped_frames: int = 1
    rt_min_s: float = 0.15
    rt_max_s: float = 10.0
    min_catch_correct: float = 0.75
    drop_practice: bool = True

    def __post_init__(self):
        if self.max_dropped_frames < 0:
            raise AnalysisError("--max-dropped: must be >= 0 frames")
        if not 0 <= self.rt_min_s < self.rt_max_s:
            raise AnalysisError(
                f"RT window: need 0 <= min < max, got {self.rt_min_s} .. {self.rt_max_s} s"
            )
        if not 0 <= self.min_catch_correct <= 1:
            raise AnalysisError("--min-catch: a proportion between 0 and 1")

    def describe(self) -> list[str]:
        """The rules in words, for the report."""
        return [
            f"practice trials removed: {self.drop_practice}",
            f"trials with more than {self.max_dropped_frames} dropped frame(s)",
            f"reaction times outside {self.rt_min_s:g} .. {self.rt_max_s:g} s, or no response",
            f"participants below {self.min_catch_correct:.0%} correct on catch trials",
        ]


def apply(data: pd.DataFrame, rules: ExclusionRules | None = None) -> pd.DataFrame:
    """Mark excluded trials (every row kept).

    Parameters
    ----------
    data : DataFrame
        From :func:`analysis.io.load_sessions`.
    rules : ExclusionRules, optional

    Returns
    -------
    DataFrame
        A copy with ``excluded`` and ``exclusion_reason``.
    """
    rules = rules or ExclusionRules()
    out = data.copy()
    reasons: list[tuple[str, pd.Series]] = []
    trial_type = out["trial_type"].astype("string") if "trial_type" in out else None
    practice = out["block"].astype("string").eq("practice").fillna(False)
    if trial_type is not None:
        practice |= trial_type.eq("practice").fillna(False)
    if rules.drop_practice:
        reasons.append(("practice", practice))
    catch = trial_type.eq("catch").fillna(False) if trial_type is not None else None
    if catch is not None and catch.any():
        reasons.append(("catch trial", catch))
        pc = out[catch].groupby("participant", observed=True)["correct"].mean()
        bad = pc[pc < rules.min_catch_correct]
        for participant, value in bad.items():
            sel = out["participant"] == participant
            reasons.append((f"participant {value:.0%} correct on catch trials", sel))
    reasons.append(
        (f"more than {rules.max_dropped_frames} dropped frames",
         out["n_dropped"].fillna(0) > rules.max_dropped_frames)
    )
    rt = out["rt_s"]
    reasons.append(("no response", out["response"].isna() & ~practice))
    reasons.append(
        (f"RT outside {rules.rt_min_s:g}-{rules.rt_max_s:g} s",
         rt.notna() & ((rt < rules.rt_min_s) | (rt > rules.rt_max_s)))
    )
    text = np.full(len(out), "", dtype=object)
    for label, mask in reasons:
        m = mask.to_numpy(dtype=bool)
        text[m] = np.where(text[m] == "", label, text[m] + "; " + label)
    out["excluded"] = text != ""
    out["exclusion_reason"] = text
    return out


def summary(data: pd.DataFrame) -> pd.DataFrame:
    """Counts of excluded trials per reason (``reason``, ``trials``, ``participants``)."""
    ex = data[data["excluded"]]
    rows = []
    for reason, group in ex.groupby("exclusion_reason", sort=True):
        rows.append({"reason": reason, "trials": len(group),
                     "participants": group["participant"].nunique()})
    rows.append({"reason": "kept", "trials": int((~data["excluded"]).sum()),
                 "participants": data.loc[~data["excluded"], "participant"].nunique()})
    return pd.DataFrame(rows, columns=["reason", "trials", "participants"])


def kept(data: pd.DataFrame) -> pd.DataFrame:
    """The trials that survive the exclusions; raise when none does."""
    out = data[~data["excluded"]]
    if out.empty:
        raise AnalysisError(
            "every trial was excluded (see the exclusion table); relax the rules "
            "(--max-dropped, --rt-min, --rt-max, --min-catch)"
        )
    return out
