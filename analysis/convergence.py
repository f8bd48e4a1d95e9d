"""Convergence statistics of coupled crowds against contraction theory (DESIGN.md 6, 8).

Reads the ``rates.csv`` (and ``slopes.csv``) of ``synergy convergence --sweep`` and the
``run.json`` files of ``synergy simulate``:

- per topology and N, the slope ``d lambda_exp / dk`` of the measured rates against k
  (ordinary least squares, statsmodels) with its 95 % t interval over the k values,
  against the theoretical slope ``lambda2`` (the slope of ``k lambda2 - 1``), and their
  ratio with its interval;
- the thesis's claims (slope rises with N for all-to-all, falls for chain and ring)
  tested as the sign of a regression of ``log slope`` on ``log N``: one-sided t-test,
  the claim holds when the slope of that regression has the claimed sign at p < 0.05;
- sync times over seeds per scenario from run.json files (median and a bootstrap
  interval, and how many runs synchronised).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from analysis.errors import AnalysisError

CONVERGENCE_COLUMNS = ["topology", "n", "slope_measured", "slope_theory", "ratio", "ci_low",
                       "ci_high", "ratio_ci_low", "ratio_ci_high", "n_k", "alpha"]  # fmt: skip
CLAIM_COLUMNS = ["claim", "statistic", "p", "holds"]
#: The thesis's qualitative claims (figure 6.11 b): sign of d slope / d N.
CLAIMS = {"all-to-all": +1, "chain": -1, "ring": -1}
_RATE_NEEDS = ["topology", "n", "k", "rate_measured", "rate_theory"]


def read_sweep(folder: str | Path) -> pd.DataFrame:
    """The rates table of a sweep folder (``rates.csv``), checked."""
    folder = Path(folder)
    path = folder / "rates.csv" if folder.is_dir() else folder
    if not path.is_file():
        raise AnalysisError(f"{folder}: no rates.csv (the output of synergy convergence --sweep)")
    try:
        rates = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        raise AnalysisError(f"{path}: cannot read ({err})") from None
    missing = [c for c in _RATE_NEEDS if c not in rates.columns]
    if missing:
        raise AnalysisError(f"{path}: columns {missing} missing")
    if "alpha" not in rates.columns:
        rates["alpha"] = 0.0
    return rates


def slope_table(rates: pd.DataFrame) -> pd.DataFrame:
    """Measured and theoretical slopes d rate / dk per topology, N and alpha.

    Returns
    -------
    DataFrame
        :data:`CONVERGENCE_COLUMNS`: ``ci_low``/``ci_high`` are the 95 % interval of
        ``slope_measured`` (OLS over the k with a measured rate; NaN with fewer than 3),
        ``ratio_*`` the same divided by ``slope_theory``.
    """
    import statsmodels.api as sm

    rows = []
    for (topology, n, alpha), g in rates.groupby(["topology", "n", "alpha"], sort=True):
        ok = g[np.isfinite(g["rate_measured"])]
        theory = measured = lo = hi = float("nan")
        if ok["k"].nunique() >= 2:
            theory = float(np.polyfit(g["k"], g["rate_theory"], 1)[0])
            fit = sm.OLS(ok["rate_measured"].to_numpy(), sm.add_constant(ok["k"].to_numpy())).fit()
            measured = float(fit.params[1])
            if len(ok) >= 3:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    lo, hi = (float(v) for v in fit.conf_int(0.05)[1])
        rows.append({"topology": topology, "n": int(n), "slope_measured": measured,
                     "slope_theory": theory, "ratio": measured / theory, "ci_low": lo,
                     "ci_high": hi, "ratio_ci_low": lo / theory, "ratio_ci_high": hi / theory,
                     "n_k": len(ok), "alpha": float(alpha)})
    return pd.DataFrame(rows, columns=CONVERGENCE_COLUMNS)


def claims(table: pd.DataFrame) -> pd.DataFrame:
    """Test the thesis's claims on the slope table (one row per topology present)."""
    import statsmodels.api as sm

    rows = []
    for topology, sign in CLAIMS.items():
        g = table[(table["topology"] == topology) & np.isfinite(table["slope_measured"])
                  & (table["slope_measured"] > 0)]
        word = "rises" if sign > 0 else "falls"
        claim = f"slope d rate/dk {word} with N for {topology}"
        if g["n"].nunique() < 3:
            if topology in set(table["topology"]):
                raise AnalysisError(
                    f"claim '{claim}': needs measured slopes at >= 3 group sizes, "
                    f"got {g['n'].nunique()}"
                )
            continue
        fit = sm.OLS(np.log(g["slope_measured"].to_numpy()),
                     sm.add_constant(np.log(g["n"].to_numpy(dtype=float)))).fit()
        t = float(fit.tvalues[1])
        p = float(stats.t.sf(sign * t, fit.df_resid))
        rows.append({"claim": f"{claim} (t of log slope on log N)", "statistic": t, "p": p,
                     "holds": bool(p < 0.05)})
    if not rows:
        raise AnalysisError(
            f"no topology of the thesis's claims ({', '.join(CLAIMS)}) in the sweep"
        )
    return pd.DataFrame(rows, columns=CLAIM_COLUMNS)


def sync_times(folder: str | Path, n_boot: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Sync times over seeds per scenario, from every run.json under ``folder``.

    Returns
    -------
    DataFrame
        ``scenario``, ``runs``, ``synchronized`` (count), ``sync_time_median_s``,
        ``ci_low``, ``ci_high`` (95 % bootstrap interval of the median over the runs that
        synchronised; NaN with fewer than 2), ``bound_holds``. Empty when no run file.
    """
    rows = []
    for path in sorted(Path(folder).rglob("*.json")):
        try:
            run = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if not isinstance(run, dict) or not {"scenario", "sync_time_s"} <= set(run):
            continue
        rows.append({"scenario": run["scenario"], "sync_time_s": run["sync_time_s"],
                     "bound_holds": run.get("contraction_bound_holds"), "file": str(path)})
    cols = ["scenario", "runs", "synchronized", "sync_time_median_s", "ci_low", "ci_high",
            "bound_holds"]
    if not rows:
        return pd.DataFrame(columns=cols)
    runs = pd.DataFrame(rows)
    out = []
    rng = np.random.default_rng(seed)
    for scenario, g in runs.groupby("scenario", sort=True):
        t = pd.to_numeric(g["sync_time_s"], errors="coerce").dropna().to_numpy()
        lo = hi = float("nan")
        if len(t) >= 2 and np.ptp(t) > 0:
            ci = stats.bootstrap((t,), np.median, n_resamples=n_boot, method="percentile",
                                 random_state=rng).confidence_interval
            lo, hi = float(ci.low), float(ci.high)
        out.append({"scenario": scenario, "runs": len(g), "synchronized": len(t),
                    "sync_time_median_s": float(np.median(t)) if len(t) else float("nan"),
                    "ci_low": lo, "ci_high": hi, "bound_holds": g["bound_holds"].iloc[0]})
    return pd.DataFrame(out, columns=cols)


def analyse_sweep(sweep: str | Path, out: str | Path, runs: str | Path | None = None) -> dict:
    """``synergy analyze convergence``: write convergence.csv, claims.csv, the figure and a report.

    Parameters
    ----------
    sweep : path-like
        Output folder of ``synergy convergence --sweep`` (``rates.csv``).
    out : path-like
        Output folder: ``convergence.csv`` (:data:`CONVERGENCE_COLUMNS`), ``claims.csv``
        (:data:`CLAIM_COLUMNS`), ``sync_times.csv`` (when run.json files are found under
        ``runs``, default ``sweep``), ``figures/convergence.png|svg``, ``report.html``.

    Returns
    -------
    dict
        ``convergence``, ``claims``, ``sync_times`` tables and ``headlines`` (lines).
    """
    from analysis import figures
    from analysis.report import _list, _table, render, software_versions
    from analysis.study import write_csv
    from synergy_core.atomic import atomic_path

    rates = read_sweep(sweep)
    table = slope_table(rates)
    tested = claims(table)
    syncs = sync_times(runs if runs is not None else sweep)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(table, out / "convergence.csv")
    write_csv(tested, out / "claims.csv")
    if len(syncs):
        write_csv(syncs, out / "sync_times.csv")
    figs = figures.convergence(rates, table, out / "figures")
    ok = table[np.isfinite(table["ratio"])]
    headlines = [
        f"{t}: measured / theoretical slope {g['ratio'].min():.3f} .. {g['ratio'].max():.3f} "
        f"over N = {g['n'].min()}..{g['n'].max()}"
        for t, g in ok.groupby("topology", sort=True)
    ] + [f"{r.claim}: t = {r.statistic:.2f}, p = {r.p:.3g}: {'holds' if r.holds else 'not shown'}"
         for r in tested.itertuples()]
    headlines += [
        f"{r.scenario}: {r.synchronized}/{r.runs} runs synchronised"
        + (f", median sync time {r.sync_time_median_s:.2f} s [{r.ci_low:.2f}, {r.ci_high:.2f}]"
           if r.synchronized else "")
        for r in syncs.itertuples()
    ]
    import base64

    png = next(p for p in figs if p.suffix == ".png")
    img = base64.b64encode(png.read_bytes()).decode()
    sections = [("Headline results", _list(headlines)),
                ("Slopes against the theory (95 % OLS interval over k)", _table(table, 200)),
                ("The thesis's claims", _table(tested)),
                ("Figure (thesis 6.11)",
                 f'<img alt="convergence" src="data:image/png;base64,{img}">')]
    if len(syncs):
        sections.append(("Sync times over seeds", _table(syncs)))
    sections.append(("Software versions", "<pre>" + "\n".join(
        f"{k}: {v}" for k, v in software_versions().items()) + "</pre>"))
    with atomic_path(out / "report.html") as tmp:
        tmp.write_text(render("synergy-lab convergence analysis", sections), encoding="utf-8")
    return {"convergence": table, "claims": tested, "sync_times": syncs, "headlines": headlines}
