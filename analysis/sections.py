"""The analyses of a study, each as one :class:`analysis.results.AnalysisResult`.

:mod:`analysis.study` calls the builders that the tasks present call for; each gets a
:class:`Context` and returns a result (or raises :class:`AnalysisError` with the one
line that the report prints instead). Ratings are wrapped from what
:mod:`analysis.ratings` returns (summary, LMM or OLS, Wald test, ordinal model,
contrasts); the other builders are :func:`detection`, :func:`psychometric`,
:func:`staircase`, :func:`bradley_terry` and :func:`emotion`.
"""

from __future__ import annotations

import warnings as _warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import apa, choices, figures, paired, staircases
from analysis.errors import AnalysisError
from analysis.io import SessionInfo
from analysis.ratings import MODEL_COLUMNS
from analysis.results import AnalysisResult


@dataclass
class Context:
    """What every builder reads: kept trials, sessions, ``--factor``, the figure folder,
    the design's own question (sidecar ``TaskDescription``)."""

    kept: pd.DataFrame
    infos: list[SessionInfo]
    factor: str | None
    fig_dir: Path
    question: str

    @property
    def info(self) -> SessionInfo:
        return self.infos[0]

    def factors(self) -> list[str]:
        """Design factors with two or more levels."""
        return [f for f, lv in self.info.factors.items() if len(lv) >= 2]


def _models(rows: list[dict]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=MODEL_COLUMNS)


# ---------------------------------------------------------------- signal detection
def _who(r: pd.Series) -> str:
    return {"pooled": "pooled counts", "mean": "participant mean"}[r["participant"]]


def _dsent(table: pd.DataFrame, task: str, split: str, level: str) -> str:
    sel = table[(table["task"] == task) & (table["split"] == split)
                & (table["condition"] == level)].set_index("participant")
    if choices.POOLED not in sel.index:
        r = sel.iloc[0]
        return (f"d' = {apa.num(r['dprime'])}, {apa.ci(r['ci_low'], r['ci_high'])}, "
                f"pc = {apa.prop(r['pc'])} (one participant, {int(r['n_trials'])} trials)")
    p, m = sel.loc[choices.POOLED], sel.loc[choices.MEAN]
    t = choices.participant_test(table, task, split, level)
    text = (f"pooled counts d' = {apa.num(p['dprime'])}, {apa.ci(p['ci_low'], p['ci_high'])}, "
            f"pc = {apa.prop(p['pc'])}, {apa.ci(p['pc_ci_low'], p['pc_ci_high'], 3, True)}; "
            f"participant mean d' = {apa.num(m['dprime'])}, "
            f"{apa.ci(m['ci_low'], m['ci_high'])}, mean pc = {apa.prop(m['pc'])}")
    if np.isfinite(t["t"]):
        text += f", {apa.stat('t', t['df'], t['t'])}, {apa.p_value(t['p'])}"
    if task == "yesno":
        text += f", c = {apa.num(p['criterion'])}"
    return text


def _verdict(ctx: Context, table: pd.DataFrame, task: str) -> tuple[str, bool | None]:
    """The design's question answered from the ``all`` row (participant mean interval,
    else the pooled counts' interval)."""
    sel = table[(table["task"] == task) & (table["split"] == "all")].set_index("participant")
    who = choices.MEAN if choices.MEAN in sel.index and np.isfinite(
        sel.loc[choices.MEAN, "ci_low"]) else (choices.POOLED if choices.POOLED in sel.index
                                               else sel.index[0])
    r = sel.loc[who]
    if not np.isfinite(r["ci_low"]):
        return (f"Answers to “{ctx.question}” cannot be judged against chance (no interval "
                "of d').", None)
    told = not r["ci_low"] <= 0 <= r["ci_high"]
    target = ctx.info.target()
    name = "d' of the participant mean" if who == choices.MEAN else "d' of the pooled counts"
    where = f"the 95% CI of the {name} {'excludes' if told else 'includes'} 0"
    if task == "yesno":
        tf = target[0] if target else "signal"
        levels = [lv for lv in ctx.info.factors.get(tf, []) if target and lv != target[1]]
        what = (f"{tf} = {target[1]} from {tf} = {' or '.join(levels) or 'the other trials'}"
                if target else "signal from noise trials")
        return (f"Answers to “{ctx.question}” {'told' if told else 'did not reliably tell'} "
                f"{what} ({where}).", told)
    tgt = (f"{target[0]} = {target[1]}" if target and target[1] != "target"
           else "the target")
    return (f"Asked “{ctx.question}”, observers picked {tgt} "
            f"{'more often than chance' if told else 'no more often than chance'} ({where}).",
            told)


def detection(ctx: Context) -> AnalysisResult:
    """d' and pc (pooled counts and participant mean), splits, level comparisons."""
    notes: list[str] = []
    table = choices.detection(ctx.kept, ctx.info.target(), factor=ctx.factor,
                              factors=ctx.factors(), notes=notes)
    parts, models, numbers, heads = [], [], {}, []
    for task in dict.fromkeys(table["task"]):
        label = {"yesno": "Yes/no", "2afc": "Two-alternative forced choice"}[task]
        verdict, told = _verdict(ctx, table, task)
        allrows = table[(table["task"] == task) & (table["split"] == "all")]
        n_part = int((~allrows["participant"].isin([choices.POOLED, choices.MEAN])).sum())
        text = (f"{label} ({n_part} participant(s); log-linear correction (k + 0.5)/(n + 1)"
                + ("; 2AFC d' = √2 z(pc′) of the corrected proportion" if task == "2afc"
                   else "; d' = z(H) − z(F)")
                + f"). All trials: {_dsent(table, task, 'all', 'all')}. {verdict}")
        numbers[task] = {"told_apart": told, "splits": {}}
        for split in [s for s in dict.fromkeys(table["split"]) if s != "all"]:
            sub = table[(table["task"] == task) & (table["split"] == split)]
            if sub.empty:
                continue
            levels = list(dict.fromkeys(sub["condition"]))
            text += f" By {split}: " + "; ".join(
                f"{lv}: {_dsent(table, task, split, lv)}" for lv in levels) + "."
            cmp = choices.level_comparison(table, task, split)
            if cmp is not None and cmp["test"] == "paired t":
                text += (f" Within participants, d' differed between {cmp['a']} and "
                         f"{cmp['b']} by {apa.num(cmp['difference'])}, "
                         f"{apa.ci(cmp['ci_low'], cmp['ci_high'])}, "
                         f"{apa.stat('t', cmp['df'], cmp['t'])}, {apa.p_value(cmp['p'])}.")
            elif cmp is not None:
                text += (f" A repeated-measures ANOVA of d' over {split}: "
                         f"{apa.stat('F', (cmp['df1'], cmp['df2']), cmp['F'])}, "
                         f"{apa.p_value(cmp['p'])}, η²G = {apa.num(cmp['ng2'])}.")
            numbers[task]["splits"][split] = {"comparison": cmp}
        parts.append(text)
        for r in table[(table["task"] == task)
                       & table["participant"].isin([choices.POOLED, choices.MEAN])].itertuples():
            model = "sdt-pooled" if r.participant == choices.POOLED else "sdt-mean"
            models.append({"model": model, "term": f"{task} d' {r.split}={r.condition}",
                           "estimate": r.dprime, "ci_low": r.ci_low, "ci_high": r.ci_high})
            models.append({"model": model, "term": f"{task} pc {r.split}={r.condition}",
                           "estimate": r.pc, "ci_low": r.pc_ci_low, "ci_high": r.pc_ci_high})
        head = f"{task}: {_dsent(table, task, 'all', 'all')}. {verdict}"
        for split in [sp for sp in dict.fromkeys(table["split"]) if sp != "all"]:
            pooled = table[(table["task"] == task) & (table["split"] == split)
                           & (table["participant"] == choices.POOLED)]
            if len(pooled):
                head += f" By {split} (pooled counts): " + ", ".join(
                    f"{r.condition} d' = {r.dprime:.2f}" for r in pooled.itertuples()) + "."
        heads.append(head)
    numbers["rows"] = table[table["participant"].isin([choices.POOLED, choices.MEAN])]
    return AnalysisResult(
        name="detection", title="Signal detection and proportion correct",
        paragraph=" ".join(parts), tables={"detection": table}, models=_models(models),
        figures=figures.detection(table, ctx.fig_dir), warnings=notes, numbers=numbers,
        headline=" | ".join(heads))


# ---------------------------------------------------------------- psychometric, staircase
def psychometric(ctx: Context) -> AnalysisResult:
    """psignifit per participant and pooled (split by ``--factor`` where it can be)."""
    intensity = ctx.info.intensity()
    sigmoid = ((ctx.info.observer or {}).get("choice") or {}).get("sigmoid", "logistic")
    rows = choices.choice_trials(ctx.kept)
    warn: list[str] = []
    split = None
    if ctx.factor is not None and ctx.factor in rows.columns:
        x = pd.to_numeric(rows[intensity], errors="coerce")
        per = x.groupby(rows[ctx.factor].astype(str)).nunique()
        if len(per) >= 2 and (per >= 2).all():
            split = ctx.factor
        else:
            warn.append(f"psychometric functions not split by --factor {ctx.factor!r}: "
                        + ("one level" if len(per) < 2 else "a level holds one intensity"))
    table, fits = choices.psychometric(rows, intensity, sigmoid, condition=split)
    x = pd.to_numeric(rows[intensity], errors="coerce")
    lo, hi = float(x.min()), float(x.max())
    for r in table.itertuples():
        if r.ci_low <= lo or r.ci_high >= hi:
            warn.append(f"psychometric {r.participant} ({r.condition}): threshold interval "
                        f"[{r.ci_low:.3g}, {r.ci_high:.3g}] reaches the tested range "
                        f"[{lo:.3g}, {hi:.3g}] (boundary: poorly constrained)")
    pooled = table[table["participant"] == choices.POOLED]
    sents = []
    for r in (pooled if len(pooled) else table).itertuples():
        thr = apa.estimate("α", r.threshold, r.ci_low, r.ci_high, 3)
        sents.append(f"{r.condition}: threshold {thr} (credible), scale b = "
                     f"{apa.num(r.b, 3)}, slope at threshold "
                     f"{apa.num(r.slope, 2)} per unit, lapse λ = {apa.prop(r.lapse)}")
    per = table[table["participant"] != choices.POOLED]["threshold"]
    text = (f"Psychometric functions ({sigmoid}, 2AFC guess rate .5; psignifit 4, Bayesian, "
            f"95% credible intervals) of {intensity}, pooled over participants: "
            + "; ".join(sents) + f". Per-participant thresholds ranged "
            f"{apa.num(per.min(), 3)} to {apa.num(per.max(), 3)} (N = {len(per)}).")
    models = [{"model": "psignifit", "term": f"threshold {r.participant} {r.condition}",
               "estimate": r.threshold, "ci_low": r.ci_low, "ci_high": r.ci_high}
              for r in table.itertuples()]
    r0 = (pooled if len(pooled) else table).iloc[0]
    return AnalysisResult(
        name="psychometric", title="Psychometric functions (psignifit 4, 95 % credible)",
        paragraph=text, tables={"psychometric": table}, models=_models(models),
        figures=figures.psychometric(table, fits, ctx.fig_dir), warnings=warn,
        numbers={"intensity": intensity, "rows": table},
        headline=(f"psychometric ({intensity}, {r0['participant']}): threshold "
                  f"{r0['threshold']:.3g} [{r0['ci_low']:.3g}, {r0['ci_high']:.3g}], "
                  f"slope {r0['slope']:.3g}"))


def staircase(ctx: Context) -> AnalysisResult:
    """Mean of the last k reversals per staircase, participant and overall; tracks."""
    intensity = ctx.info.intensity()
    rows = ctx.kept[ctx.kept["response_kind"] == "staircase"].dropna(subset=["correct"])
    if rows.empty:
        raise AnalysisError("no staircase trials among the kept trials")
    warn: list[str] = []
    k = staircases.LAST_K
    table = staircases.reversal_thresholds(rows, intensity, k, warn)
    per, overall = staircases.summarise(table)
    if not len(per):
        raise AnalysisError(f"no staircase reached a reversal of {intensity}")
    tracks = staircases.tracks(rows, intensity)
    models = [{"model": "reversals", "term": f"threshold {r.participant} {r.staircase}",
               "estimate": r.threshold} for r in table.itertuples()]
    models.append({"model": "reversals", "term": "threshold mean",
                   "estimate": overall["mean"], "ci_low": overall["ci_low"],
                   "ci_high": overall["ci_high"]})
    return AnalysisResult(
        name="staircase", title=f"Staircases: mean of the last {k} reversals",
        paragraph=staircases.reversal_paragraph(table, overall, intensity, k),
        tables={"staircase_reversals": table, "staircase_participants": per},
        models=_models(models), warnings=warn,
        figures=figures.staircase_tracks(tracks, table, ctx.fig_dir, k),
        numbers={"intensity": intensity, "k": k, "overall": overall, "per_participant": per,
                 "per_staircase": table},
        headline=(f"staircase reversals ({intensity}, last {k}): mean "
                  f"{overall['mean']:.3g} [{overall['ci_low']:.3g}, {overall['ci_high']:.3g}]"))


# ---------------------------------------------------------------- Bradley-Terry, emotion
def bradley_terry(ctx: Context) -> AnalysisResult:
    """Bradley-Terry scale values (choix) against the target."""
    target = ctx.info.target()
    bt = paired.bradley_terry(paired.comparisons(ctx.kept, target),
                              reference=target[1] if target else None)
    ref = bt.iloc[0]["condition"]
    items = "; ".join(f"{r.condition} {apa.estimate('s', r.scale, r.ci_low, r.ci_high)}"
                      for r in bt.iloc[1:].itertuples())
    text = (f"Bradley-Terry scale values (log strength against {ref}; choix expectation "
            f"propagation, 95% intervals) from {int(bt['comparisons'].sum() / 2)} paired "
            f"comparisons: {items}.")
    models = [{"model": "bradley-terry", "term": f"scale {r.condition}", "estimate": r.scale,
               "ci_low": r.ci_low, "ci_high": r.ci_high} for r in bt.itertuples()]
    return AnalysisResult(
        name="bradley_terry", title="Bradley-Terry scale values (choix, 95 % CI)",
        paragraph=text, tables={"bradley_terry": bt}, models=_models(models),
        figures=figures.bradley_terry(bt, ctx.fig_dir), numbers={"rows": bt},
        headline="Bradley-Terry: " + ", ".join(
            f"{r.condition} {r.scale:+.2f} [{r.ci_low:+.2f}, {r.ci_high:+.2f}]"
            for r in bt.itertuples()))


def emotion_columns(ctx: Context) -> tuple[str, str | None] | None:
    """``(emotion factor, source factor)`` when the trials are emotion recognition: a
    design factor ``emotion`` whose levels the responses name."""
    name = str(ctx.info.meta.get("emotion_factor", "emotion"))
    if name not in ctx.kept.columns:
        return None
    labels = set(map(str, ctx.info.factors.get(name, [])))
    resp = ctx.kept["response"].dropna().astype(str)
    if not labels or resp.empty or resp.isin(labels).mean() < 0.5:
        return None
    source = "source" if "source" in ctx.kept.columns else None
    return name, source


def emotion(ctx: Context) -> AnalysisResult:
    """Confusion matrices, hit rates and Hu, the recognition model."""
    from analysis import emotion as emo

    name, source = emotion_columns(ctx)
    labels = [str(v) for v in ctx.info.factors[name]]
    rows = ctx.kept.dropna(subset=["response"])
    rows = rows[rows["response"].astype(str).isin(labels)]
    hits = emo.hit_table(rows, name, "response", labels, source)
    warn: list[str] = []
    try:
        res, terms = emo.recognition_model(rows, name, "response", source)
        ci = res.conf_int()
        models = [{"model": "logit-cluster", "term": t, "estimate": res.params[t],
                   "se": res.bse[t], "ci_low": ci.loc[t, 0], "ci_high": ci.loc[t, 1],
                   "p": res.pvalues[t]} for t in res.params.index]
        texts = {"Recognition model (binomial GLM, cluster-robust)": str(res.summary())}
    except (AnalysisError, ValueError, np.linalg.LinAlgError) as err:
        terms, models, texts = None, [], {}
        warn.append(f"recognition model not fitted: {err}")
    groups = {"all": rows} if source is None else {
        str(s): g for s, g in rows.groupby(source, observed=True)}
    mats = {s: emo.confusion(g, name, "response", labels) for s, g in groups.items()}
    n = rows["participant"].nunique()
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore")
        figs = figures.confusion(mats, ctx.fig_dir)
    tables = {"emotion_hits": hits, **{f"confusion_{s}": m.reset_index() for s, m in
                                         mats.items()}}
    if terms is not None:
        tables["emotion_terms"] = terms
    return AnalysisResult(
        name="emotion", title="Emotion recognition", paragraph=emo.paragraph(hits, terms, n),
        tables=tables, models=_models(models), figures=figs, warnings=warn, texts=texts,
        numbers={"hits": hits, "terms": terms if terms is not None else []},
        headline="emotion: " + ", ".join(f"{r.source} {r.emotion} Hu {r.hu:.2f}"
                                         for r in hits.itertuples()))


# ---------------------------------------------------------------- ratings (analysis.ratings)
def _boundary(table: pd.DataFrame) -> list[str]:
    """Variance components estimated at (or next to) zero."""
    var = table[table["term"].astype(str).str.startswith("var(")]
    resid = var[var["term"] == "var(residual)"]["estimate"]
    scale = float(resid.iloc[0]) if len(resid) else 1.0
    return [f"boundary fit: {r.term} = {r.estimate:.2g} (at zero relative to the residual "
            f"variance {scale:.3g}); the model is singular in this component"
            for r in var.itertuples() if r.term != "var(residual)"
            and np.isfinite(r.estimate) and r.estimate < 1e-4 * scale]


def ratings(ctx: Context) -> AnalysisResult:
    """Ratings from :mod:`analysis.ratings` as an :class:`AnalysisResult`.

    Each optional part (ordinal model, contrasts, the variance intervals) that fails
    adds a warning; the rest is still reported.
    """
    from analysis import ratings as rt
    from analysis.study import rating_factor

    factor = rating_factor(ctx.infos, ctx.factor)
    rows = rt.rating_table(ctx.kept, factor)
    summary = rt.summarise(rows)
    warn: list[str] = []
    texts: dict[str, str] = {}
    try:
        fit, label = rt.mixed_model(rows), "LMM"
        how = "a linear mixed model with crossed random intercepts of participant and stimulus"
        warn += [f"ratings: {n}" for n in rt.random_effects(
            rows.assign(stimulus=rows["stimulus"].astype(str)), ["condition"])[1]]
    except AnalysisError as err:
        fit, label = rt.fixed_model(rows), "OLS"
        how = "least squares (no random effect identifiable)"
        warn.append(f"ratings: {err}; fitted by least squares instead")
    chi2, p, df = rt.condition_test(fit)
    texts[f"{label} of rating ~ {factor}"] = str(fit.summary())
    try:
        table = rt.mixed_table(fit)
    except Exception as err:  # noqa: BLE001 - the profile intervals are optional
        warn.append(f"variance intervals not computed: {type(err).__name__}: {err}")
        table = rt.mixed_table(fit, intervals=False)
    warn += _boundary(table)
    parts = [table]
    try:
        parts.append(rt.ordinal_model(rows))
    except (AnalysisError, ValueError, np.linalg.LinAlgError) as err:
        warn.append(f"ordinal model not fitted: {err}")
    tables = {"ratings_summary": summary[["condition", "n", "mean", "ci_low", "ci_high"]]}
    if rows["participant"].nunique() >= 2:
        try:
            tables["contrasts"] = rt.contrasts(rows)
        except Exception as err:  # noqa: BLE001 - a failed contrast keeps the model
            warn.append(f"pairwise contrasts not computed ({type(err).__name__}: {err})")
    else:
        warn.append("one participant: no pairwise contrasts between participants' means")
    models = pd.concat(parts, ignore_index=True)
    ref = str(rows["condition"].cat.categories[0])
    stat = "F" if label == "OLS" else "chi2"
    coefs = models[(models["model"] != "ordinal")
                   & models["term"].astype(str).str.startswith("condition[")]
    effects = "; ".join(f"{r.term.split('[', 1)[1].rstrip(']')} vs {ref}: "
                        f"{apa.estimate('b', r.estimate, r.ci_low, r.ci_high)}"
                        for r in coefs.itertuples())
    means = ", ".join(f"{r.condition} M = {apa.num(r.mean)}, {apa.ci(r.ci_low, r.ci_high)}"
                      for r in summary.itertuples())
    top = int(rows["scale_points"].max()) if "scale_points" in rows else 7
    text = (f"Ratings (1-{top}) of {rows['participant'].nunique()} participant(s) by {factor}: "
            f"{means} (bootstrap over participants). In {how}, {factor} "
            f"{'affected' if p < 0.05 else 'did not reliably affect'} the ratings, "
            f"{apa.stat(stat, df, chi2)}, {apa.p_value(p)} (Wald); {effects}.")
    if "contrasts" in tables and len(tables["contrasts"]):
        c = tables["contrasts"]
        text += " Pairwise (Holm): " + "; ".join(
            f"{r.a} vs {r.b} {apa.stat('t', r.dof, r.t)}, p(Holm) "
            f"{apa.p_value(r.p_holm)[2:]}, g = {apa.num(r.hedges)}" for r in c.itertuples()) + "."
    figs = figures.ratings(summary, rows, ctx.fig_dir)
    others = [f for f in ctx.factors() if f != factor and f in rows.columns]
    for other in others:
        figs += figures.interaction(rows, factor, other, ctx.fig_dir)
    return AnalysisResult(
        name="ratings", title=f"Ratings by {factor}", paragraph=text, tables=tables,
        models=models[MODEL_COLUMNS], figures=figs, warnings=warn, texts=texts,
        numbers={"factor": factor, "model": label, "test": {"statistic": chi2, "df": df,
                 "p": p, "kind": stat}, "summary": tables["ratings_summary"]},
        headline=("ratings: " + ", ".join(
            f"{r.condition} {r.mean:.2f} [{r.ci_low:.2f}, {r.ci_high:.2f}]"
            for r in summary.itertuples())
            + f"; {label} condition effect {stat}({df}) = {chi2:.2f}, p = {p:.3g} "
            f"(reference {ref})"))
