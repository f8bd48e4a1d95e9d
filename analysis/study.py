"""One study end to end: load, exclude, model every task present, write tables and figures.

``analyse(PATH, OUT)`` is what ``synergy analyze PATH --out DIR`` runs. It writes (the
issue's output contract) ``trials.csv`` (every trial with ``excluded`` and
``exclusion_reason``), ``ratings_summary.csv``, ``models.csv``, ``contrasts.csv``,
``psychometric.csv``, ``detection.csv``, ``bradley_terry.csv`` for the tasks present,
``exclusions.csv``, ``figures/*.png|svg`` and ``report.html``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis import choices, exclusions, figures, paired, ratings
from analysis.errors import AnalysisError
from analysis.io import SessionInfo, load_sessions
from synergy_core.atomic import atomic_path


@dataclass
class StudyResult:
    """Everything one analysis produced (tables by file stem, texts for the report)."""

    out: Path
    infos: list[SessionInfo]
    trials: pd.DataFrame
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    model_texts: dict[str, str] = field(default_factory=dict)
    headlines: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    rules: exclusions.ExclusionRules = field(default_factory=exclusions.ExclusionRules)
    seconds: float = 0.0


def write_csv(df: pd.DataFrame, path: Path) -> Path:
    """Write a table atomically (temporary name, then rename)."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    return path


def rating_factor(infos: list[SessionInfo], requested: str | None) -> str:
    """The factor whose levels are the rating conditions.

    ``requested`` if given; else the simulated observer's ``rating.factor``; else the
    first design factor with at least two levels.
    """
    factors = infos[0].factors
    if requested is not None:
        if requested not in factors:
            raise AnalysisError(f"--factor {requested!r}: design factors are {list(factors)}")
        return requested
    observed = ((infos[0].observer or {}).get("rating") or {}).get("factor")
    if observed and observed in factors:
        return observed
    for name, levels in factors.items():
        if len(levels) >= 2:
            return name
    name, levels = next(iter(factors.items()))
    raise AnalysisError(f"factor {name!r} has one level ({levels}): there is nothing to compare")


def _attempt(res: StudyResult, what: str, fn):
    """Run one model; a failure becomes a one-line note and the analysis goes on."""
    import numpy as np

    try:
        return fn()
    except (AnalysisError, ValueError, np.linalg.LinAlgError) as err:
        line = str(err).splitlines()[0] if str(err) else type(err).__name__
        res.notes.append(f"ratings: {what} not fitted: {line}")
        return None


def _ratings(res: StudyResult, kept: pd.DataFrame, factor: str | None, fig_dir: Path) -> None:
    rows = ratings.rating_table(kept, rating_factor(res.infos, factor))
    summary = ratings.summarise(rows)
    res.tables["ratings_summary"] = summary[["condition", "n", "mean", "ci_low", "ci_high"]]
    try:
        lmm, label = ratings.mixed_model(rows), "LMM"
        title = "Linear mixed model (crossed participant + stimulus)"
        res.notes += [f"ratings: {n}" for n in ratings.random_effects(
            rows.assign(stimulus=rows["stimulus"].astype(str)), ["condition"])[1]]
    except AnalysisError as err:
        lmm, label = ratings.fixed_model(rows), "OLS"
        title = "Least squares (no random effect identifiable)"
        res.notes.append(f"ratings: {err}; fitted by least squares instead")
    chi2, p, df = ratings.condition_test(lmm)
    res.model_texts[title] = str(lmm.summary())
    stat = "F" if label == "OLS" else "chi2"
    res.model_texts[f"{label} Wald test of condition"] = f"{stat}({df}) = {chi2:.3f}, p = {p:.3g}"
    models = [_attempt(res, "the condition model's variance intervals",
                       lambda: ratings.mixed_table(lmm)),
              _attempt(res, "the ordinal model of condition", lambda: ratings.ordinal_model(rows))]
    _factorial(res, kept, [factor] if factor else None, models)
    res.tables["models"] = pd.concat([m for m in models if m is not None], ignore_index=True)
    if rows["participant"].nunique() >= 2:
        table = _attempt(res, "pairwise contrasts", lambda: ratings.contrasts(rows))
        if table is not None:
            res.tables["contrasts"] = table
    else:
        res.notes.append("one participant: no pairwise contrasts between participants' "
                         "means; rating intervals bootstrap that participant's trials")
    res.figures += figures.ratings(summary, rows, fig_dir)
    ref = str(rows["condition"].cat.categories[0])
    res.headlines.append(
        "ratings: " + ", ".join(f"{r.condition} {r.mean:.2f} [{r.ci_low:.2f}, {r.ci_high:.2f}]"
                                for r in summary.itertuples())
        + f"; {label} condition effect {stat}({df}) = {chi2:.2f}, p = {p:.3g} (reference {ref})"
    )


def _factorial(res: StudyResult, kept: pd.DataFrame, factors: list[str] | None,
               models: list) -> None:  # fmt: skip
    """The factorial linear and ordinal models (analysis.factorial, analysis.ordinal):
    tables ``factorial_terms``, ``emmeans``, ``factorial_contrasts``, ``ordinal_terms``,
    their coefficients appended to ``models``, warnings and the sensitivity line in
    ``notes``."""
    from analysis import factorial, ordinal

    factors = factors or factorial.model_factors(res.infos[0].factors)
    if not factors:
        res.notes.append("ratings: no design factor with two levels for the factorial model")
        return
    prepared = _attempt(res, "the factorial model", lambda: factorial.factorial_rows(
        kept, factors))
    if prepared is None:
        return
    rows, dropped = prepared
    factors = [f for f in factors if f in rows.columns and rows[f].nunique() >= 2]
    res.notes += [f"ratings: {n}" for n in dropped]
    lin = _attempt(res, "the factorial model", lambda: factorial.analyse_factorial(rows,
                                                                                   factors))
    if lin is not None:
        res.tables["factorial_terms"] = lin.terms
        res.tables["emmeans"] = lin.emmeans
        res.tables["factorial_contrasts"] = lin.contrasts
        models.append(lin.coefficients)
        res.notes += [f"ratings, {lin.formula}: {w}" for w in lin.warnings]
        res.model_texts[f"Factorial model {lin.formula} (Type-III Wald tests)"] = \
            lin.terms.to_string(index=False)
    ordi = _attempt(res, "the ordinal mixed model", lambda: ordinal.ordinal_factorial(
        rows, factors))
    if ordi is not None:
        res.tables["ordinal_terms"] = ordi.terms
        models.append(ordi.coefficients)
        res.notes += [f"ratings, ordinal model: {w}" for w in ordi.warnings]
        if lin is not None:
            line = ordinal.sensitivity(lin.terms, ordi.terms, linear_coef=lin.coefficients,
                                       ordinal_coef=ordi.coefficients)
            if "disagree" in line and "stimulus" in lin.random:
                line += (" (the linear model has a stimulus random effect, the ordinal "
                         "model a participant random effect only)")
            res.notes.append("ratings: " + line)


def _detection(res: StudyResult, kept: pd.DataFrame, factor: str | None, fig_dir: Path) -> None:
    det = choices.detection(kept, res.infos[0].target())
    res.tables["detection"] = det
    res.headlines += choices.verdicts(det)


def _psychometric(res: StudyResult, kept: pd.DataFrame, factor: str | None,
                  fig_dir: Path) -> None:  # fmt: skip
    info = res.infos[0]
    intensity = info.intensity()
    sigmoid = ((info.observer or {}).get("choice") or {}).get("sigmoid", "logistic")
    table, fits = choices.psychometric(choices.choice_trials(kept), intensity, sigmoid)
    res.tables["psychometric"] = table
    res.figures += figures.psychometric(table, fits, fig_dir)
    pooled = table[table["participant"] == choices.POOLED]
    r = (pooled if len(pooled) else table).iloc[0]
    res.headlines.append(
        f"psychometric ({intensity}, pooled): threshold {r['threshold']:.3g} "
        f"[{r['ci_low']:.3g}, {r['ci_high']:.3g}], slope {r['slope']:.3g}"
    )


def _paired(res: StudyResult, kept: pd.DataFrame, factor: str | None, fig_dir: Path) -> None:
    target = res.infos[0].target()
    bt = paired.bradley_terry(paired.comparisons(kept, target),
                              reference=target[1] if target else None)
    res.tables["bradley_terry"] = bt
    res.figures += figures.bradley_terry(bt, fig_dir)
    res.headlines.append("Bradley-Terry: " + ", ".join(
        f"{r.condition} {r.scale:+.2f} [{r.ci_low:+.2f}, {r.ci_high:+.2f}]"
        for r in bt.itertuples()))


def _sections(res: StudyResult, kept: pd.DataFrame) -> list[tuple[str, object]]:
    """The analyses that the tasks present call for, in report order."""
    kinds = set(kept["response_kind"])
    info = res.infos[0]
    forced = not choices.choice_trials(kept).empty
    paired_ok = info.target() is not None or {"option_a", "option_b"} <= set(kept.columns)
    wanted = [("ratings", _ratings, "rating" in kinds),
              ("detection", _detection, bool(kinds & {"yesno", "2afc"})),
              ("psychometric", _psychometric, forced and info.intensity() is not None),
              ("Bradley-Terry", _paired, forced and paired_ok)]
    return [(name, fn) for name, fn, ok in wanted if ok]


def analyse(
    path: str | Path, out: str | Path, rules: exclusions.ExclusionRules | None = None,
    factor: str | None = None, manifest: str | Path | None = None, strict: bool = True,
) -> StudyResult:
    """Analyse every session under ``path`` and write the results into ``out``.

    With ``strict`` (the command line), an analysis that the data cannot support (too
    few trials after the exclusions, a one-level factor) stops with its message; without
    (the main job), the message goes into the report and the other analyses go on.
    """
    t0 = time.perf_counter()
    data, infos = load_sessions(path, manifest=manifest, with_info=True)
    rules = rules or exclusions.ExclusionRules()
    marked = exclusions.apply(data, rules)
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    res = StudyResult(out=out, infos=infos, trials=marked, rules=rules)
    res.notes += [i.cut for i in infos if i.cut]
    res.tables["exclusions"] = exclusions.summary(marked)
    try:
        kept = exclusions.kept(marked)
        sections = _sections(res, kept)
    except AnalysisError as err:
        if strict:
            raise
        res.headlines.append(f"not analysed: {err}")
        sections = []
    for name, section in sections:
        try:
            section(res, kept, factor, fig_dir)
        except AnalysisError as err:
            if strict:
                raise
            res.headlines.append(f"{name}: not analysed: {err}")
    res.tables = {"trials": marked, **res.tables}
    for name, table in res.tables.items():
        write_csv(table, out / f"{name}.csv")
    res.seconds = time.perf_counter() - t0
    from analysis.report import write_report

    write_report(res, out / "report.html")
    return res
