"""Staircases: reversal thresholds per staircase, per participant and overall.

An adaptive staircase (PsychoPy ``StairHandler``; several interleaved ones from a
``MultiStairHandler`` carry a ``staircase`` id column) moves the intensity after each
trial. A *reversal* is a trial at which the direction of the intensity changes
(steps of size 0, e.g. the correct trials that a 3-down rule waits for, carry the
previous direction on). The classic threshold estimate is the mean intensity of the
last ``k`` reversals of each staircase (Levitt 1971; with 1-up/3-down it converges on
79.4 % correct). This module gives it per staircase, the mean over each participant's
interleaved staircases, and the mean over participants with a t interval, beside the
psignifit fit of :mod:`analysis.choices`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import apa
from analysis.errors import AnalysisError

#: Reversals averaged per staircase (fewer when a staircase has fewer; said in a warning).
LAST_K = 6
REVERSAL_COLUMNS = ["participant", "staircase", "threshold", "n_reversals", "k_used",
                    "n_trials", "final_intensity"]  # fmt: skip


def reversal_indices(intensity: np.ndarray) -> np.ndarray:
    """Positions (into ``intensity``) of the trials at which the direction reverses.

    The trial *before* the new direction's first step is the reversal point: its
    intensity is the turning point of the track.
    """
    x = np.asarray(intensity, dtype=float)
    steps = np.diff(x)
    out = []
    last = 0.0
    for i, s in enumerate(steps):
        if s == 0 or not np.isfinite(s):
            continue
        if last != 0 and np.sign(s) != np.sign(last):
            out.append(i)
        last = s
    return np.asarray(out, dtype=int)


def tracks(rows: pd.DataFrame, intensity: str) -> dict[tuple[str, str], pd.DataFrame]:
    """``(participant, staircase)`` -> its trials in order (columns ``x``, ``correct``).

    The staircase id is the ``staircase`` column when the sessions have one (several
    interleaved staircases; rows without one count as staircase ``"1"``), else ``"1"``
    per participant and session.
    """
    if intensity not in rows.columns:
        raise AnalysisError(f"intensity column {intensity!r} is not in the sessions")
    x = pd.to_numeric(rows[intensity], errors="coerce")
    if x.isna().all():
        raise AnalysisError(f"intensity column {intensity!r} has no numeric value")
    rows = rows.assign(_x=x.to_numpy())
    sid = (rows["staircase"].astype("string").fillna("1") if "staircase" in rows.columns
           else pd.Series("1", index=rows.index))
    if "session" in rows.columns and rows["session"].astype(str).nunique() > 1:
        sid = rows["session"].astype(str).radd("ses-") + "/" + sid
    rows = rows.assign(_sid=sid.to_numpy()).sort_values(["participant", "session", "trial"])
    out = {}
    for (p, s), g in rows.groupby(["participant", "_sid"], observed=True, sort=True):
        out[(str(p), str(s))] = g[["_x", "correct", "trial"]].rename(columns={"_x": "x"})
    return out


def reversal_thresholds(rows: pd.DataFrame, intensity: str, k: int = LAST_K,
                        warnings: list[str] | None = None) -> pd.DataFrame:  # fmt: skip
    """Mean of the last ``k`` reversals per staircase (:data:`REVERSAL_COLUMNS`).

    A staircase without a reversal has no threshold (NaN) and a warning.
    """
    if k < 1:
        raise AnalysisError(f"last k reversals: k must be >= 1, got {k}")
    table = []
    for (p, s), g in tracks(rows, intensity).items():
        x = g["x"].to_numpy()
        rev = reversal_indices(x)
        used = rev[-k:]
        thr = float(x[used].mean()) if len(used) else float("nan")
        if warnings is not None and len(rev) < k:
            warnings.append(f"participant {p} staircase {s}: {len(rev)} reversal(s), fewer "
                            f"than the {k} averaged" + ("" if len(rev) else "; no threshold"))
        table.append({"participant": p, "staircase": s, "threshold": thr,
                      "n_reversals": len(rev), "k_used": len(used), "n_trials": len(x),
                      "final_intensity": float(x[-1])})
    return pd.DataFrame(table, columns=REVERSAL_COLUMNS)


def summarise(table: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """Per-participant means over their staircases, and the mean over participants.

    Returns
    -------
    per_participant : DataFrame
        ``participant, threshold, n_staircases``.
    overall : dict
        ``mean, ci_low, ci_high, sd, n`` (t interval over participants).
    """
    from scipy import stats

    per = (table.dropna(subset=["threshold"]).groupby("participant", sort=True)
           .agg(threshold=("threshold", "mean"), n_staircases=("staircase", "nunique"))
           .reset_index())
    v = per["threshold"].to_numpy(dtype=float)
    out = {"mean": float(v.mean()) if len(v) else float("nan"), "ci_low": float("nan"),
           "ci_high": float("nan"), "sd": float("nan"), "n": len(v)}
    if len(v) >= 2:
        sd = float(v.std(ddof=1))
        half = stats.t.ppf(0.975, len(v) - 1) * sd / np.sqrt(len(v))
        out.update(sd=sd, ci_low=out["mean"] - half, ci_high=out["mean"] + half)
    return per, out


def reversal_paragraph(table: pd.DataFrame, overall: dict, intensity: str, k: int) -> str:
    """APA sentence of the reversal thresholds."""
    n_stairs = table.groupby("participant")["staircase"].nunique()
    several = bool((n_stairs > 1).any())
    how = ("averaged over each participant's interleaved staircases" if several
           else "one per participant")
    text = (f"Reversal thresholds: the mean {intensity} of the last {k} reversals of each "
            f"staircase ({len(table)} staircase(s), {how}) was "
            f"M = {apa.num(overall['mean'], 3)}")
    if np.isfinite(overall["ci_low"]):
        text += (f", SD = {apa.num(overall['sd'], 3)}, "
                 f"{apa.ci(overall['ci_low'], overall['ci_high'], 3)} over N = {overall['n']} "
                 "participants (t interval)")
    else:
        text += f" (N = {overall['n']} participant(s); no interval)"
    return text + "."
