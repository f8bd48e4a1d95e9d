"""The report section of n-alternative forced choice (:mod:`analysis.nafc`).

:func:`nafc` is the builder :mod:`analysis.study` calls for sessions of response kind
``nafc``; it returns one :class:`analysis.results.AnalysisResult` (``nafc.csv``,
``nafc_positions.csv``, ``figures/nafc.png``) whose paragraph names both summaries
(pooled counts, participant mean) as the 2AFC section does.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import apa, choices, figures
from analysis import nafc as core
from analysis.errors import AnalysisError
from analysis.ratings import MODEL_COLUMNS
from analysis.results import AnalysisResult

_SUMMARY = (choices.POOLED, choices.MEAN)


def _sent(table: pd.DataFrame, split: str, level: str) -> str:
    """pc and d' of one split level: pooled counts and participant mean."""
    sel = table[(table["split"] == split) & (table["condition"] == level)].set_index(
        "participant")
    if choices.POOLED not in sel.index:
        r = sel.iloc[0]
        return (f"pc = {apa.prop(r['pc'])}, {apa.ci(r['pc_ci_low'], r['pc_ci_high'], 3, True)}, "
                f"binomial {apa.p_value(r['binom_p'])}, d' = {apa.num(r['dprime'])} "
                f"(one participant, {int(r['n_trials'])} trials)")
    p, m = sel.loc[choices.POOLED], sel.loc[choices.MEAN]
    text = (f"pooled counts pc = {apa.prop(p['pc'])}, "
            f"{apa.ci(p['pc_ci_low'], p['pc_ci_high'], 3, True)}, binomial "
            f"{apa.p_value(p['binom_p'])}, d' = {apa.num(p['dprime'])}, "
            f"{apa.ci(p['ci_low'], p['ci_high'])}; participant mean pc = {apa.prop(m['pc'])}, "
            f"{apa.ci(m['pc_ci_low'], m['pc_ci_high'], 3, True)}")
    if np.isfinite(m["t"]):
        text += f", {apa.stat('t', m['df'], m['t'])}, {apa.p_value(m['p'])} against chance"
    return text + f", mean d' = {apa.num(m['dprime'])}, {apa.ci(m['ci_low'], m['ci_high'])}"


def _verdict(table: pd.DataFrame, question: str, target: tuple[str, str] | None,
             m: int) -> tuple[str, bool | None]:  # fmt: skip
    """The design's question answered from the ``all`` row: the participant mean's t
    interval of pc against 1/m (else the pooled counts' Wilson interval)."""
    sel = table[table["split"] == "all"].set_index("participant")
    who = choices.MEAN if choices.MEAN in sel.index and np.isfinite(
        sel.loc[choices.MEAN, "pc_ci_low"]) else (choices.POOLED if choices.POOLED in sel.index
                                                  else sel.index[0])
    r = sel.loc[who]
    chance = 1.0 / m
    above = bool(r["pc_ci_low"] > chance)
    name = {choices.MEAN: "participant mean", choices.POOLED: "pooled counts"}.get(
        who, f"participant {who}")
    where = (f"the 95% CI of the pc of the {name} "
             f"{'lies above' if above else 'does not lie above'} chance 1/{m}")
    tgt = f"{target[0]} = {target[1]}" if target else "the target"
    return (f"Asked “{question}”, observers picked {tgt} among {m} alternatives "
            f"{'more often than chance' if above else 'no more often than chance'} "
            f"({where}).", above)


def _bias_sentence(pos: pd.DataFrame, m: int) -> str:
    per = pos[pos["participant"] != choices.POOLED].drop_duplicates("participant")
    n_sig = int((per["p"] < 0.05).sum())
    pooled = pos[pos["participant"] == choices.POOLED]
    base = pooled if len(pooled) else pos[pos["participant"] == pos["participant"].iloc[0]]
    dev = (base["chosen_prop"] - base["expected_prop"]).abs()
    worst = base.loc[dev.idxmax()]
    r = base.iloc[0]
    who = "pooled counts" if len(pooled) else f"participant {r['participant']}"
    return (f"Position bias (choices per position against those of an unbiased observer "
            f"with the same pc): {who} {apa.stat('chi2', m - 1, r['chi2'])}, "
            f"{apa.p_value(r['p'])}; position {int(worst['position'])} was chosen on "
            f"{apa.prop(worst['chosen_prop'])} of trials (expected "
            f"{apa.prop(worst['expected_prop'])}); {n_sig} of {len(per)} participant(s) "
            "showed a bias at p < .05.")


def _comparison(table: pd.DataFrame, split: str) -> tuple[str, dict | None]:
    cmp = choices.level_comparison(table, "nafc", split)
    if cmp is None:
        return "", None
    if cmp["test"] == "paired t":
        return (f" Within participants, d' differed between {cmp['a']} and {cmp['b']} by "
                f"{apa.num(cmp['difference'])}, {apa.ci(cmp['ci_low'], cmp['ci_high'])}, "
                f"{apa.stat('t', cmp['df'], cmp['t'])}, {apa.p_value(cmp['p'])}."), cmp
    return (f" A repeated-measures ANOVA of d' over {split}: "
            f"{apa.stat('F', (cmp['df1'], cmp['df2']), cmp['F'])}, {apa.p_value(cmp['p'])}, "
            f"η²G = {apa.num(cmp['ng2'])}."), cmp


def _glm_sentence(glm: dict) -> str:
    """The chance model (:func:`analysis.nafc.chance_model`) in APA style."""
    odds = apa.num(float(np.exp(glm["log_odds"])))
    return (f"Across participants with every trial modelled (binomial GLM, offset at chance, "
            f"cluster-robust errors by participant), the odds of a correct choice were {odds} "
            f"times those of chance, log odds "
            f"{apa.estimate('b', glm['log_odds'], glm['ci_low'], glm['ci_high'])}, "
            f"{apa.stat('z', None, glm['z'])}, {apa.p_value(glm['p'])}; population-averaged "
            f"pc = {apa.prop(glm['pc'])}, {apa.ci(glm['pc_ci_low'], glm['pc_ci_high'], 3, True)}.")


def nafc(ctx) -> AnalysisResult:
    """Proportion correct against 1/m, m-AFC d', splits, position bias, the figure."""
    rows = core.nafc_trials(ctx.kept)
    m = core.alternatives(ctx.info.meta, rows)
    notes: list[str] = []
    table = core.proportion_correct(rows, m, ctx.factor, ctx.factors(), notes)
    positions = core.position_bias(rows, m)
    verdict, above = _verdict(table, ctx.question, ctx.info.target(), m)
    allrows = table[table["split"] == "all"]
    per = allrows[~allrows["participant"].isin(_SUMMARY)]
    n_above = int(((per["binom_p"] < 0.05) & (per["pc"] > per["chance"])).sum())
    text = (f"{m}-alternative forced choice ({len(per)} participant(s), {len(rows)} trials; "
            f"chance 1/{m} = {apa.prop(1.0 / m)}; exact two-sided binomial tests against "
            f"chance; m-AFC d' of the equal-variance Gaussian model, pc(d') = ∫φ(t)Φ(t + d')"
            f"^{m - 1} dt, of the log-linear corrected proportion (k + 0.5)/(n + 1)). "
            f"All trials: {_sent(table, 'all', 'all')}. {n_above} of {len(per)} "
            f"participant(s) chose the target above chance (binomial p < .05). {verdict}")
    models: list[dict] = []
    numbers: dict = {"alternatives": m, "chance": 1.0 / m, "above_chance": above,
                     "participants_above_chance": n_above, "splits": {}}
    for split in [s for s in dict.fromkeys(table["split"]) if s != "all"]:
        levels = list(dict.fromkeys(table[table["split"] == split]["condition"]))
        text += f" By {split}: " + "; ".join(
            f"{lv}: {_sent(table, split, lv)}" for lv in levels) + "."
        sentence, cmp = _comparison(table, split)
        text += sentence
        numbers["splits"][split] = {"comparison": cmp}
    text += " " + _bias_sentence(positions, m) if len(positions) else ""
    try:
        glm = core.chance_model(rows, m)
        text += " " + _glm_sentence(glm)
        models.append({"model": "nafc-logit-cluster", "term": "log odds vs chance",
                       "estimate": glm["log_odds"], "se": glm["se"], "ci_low": glm["ci_low"],
                       "ci_high": glm["ci_high"], "p": glm["p"]})
    except (AnalysisError, ValueError, np.linalg.LinAlgError) as err:
        glm = None
        notes.append(f"nafc chance model not fitted: {err}")
    numbers["chance_model"] = glm
    for r in table[table["participant"].isin(_SUMMARY)].itertuples():
        model = "nafc-pooled" if r.participant == choices.POOLED else "nafc-mean"
        models.append({"model": model, "term": f"nafc pc {r.split}={r.condition}",
                       "estimate": r.pc, "ci_low": r.pc_ci_low, "ci_high": r.pc_ci_high,
                       "p": r.binom_p if r.participant == choices.POOLED else r.p})
        models.append({"model": model, "term": f"nafc d' {r.split}={r.condition}",
                       "estimate": r.dprime, "ci_low": r.ci_low, "ci_high": r.ci_high})
    numbers["rows"] = table[table["participant"].isin(_SUMMARY)]
    numbers["position_bias"] = positions[positions["participant"] == choices.POOLED]
    head_row = allrows.set_index("participant")
    who = choices.POOLED if choices.POOLED in head_row.index else head_row.index[0]
    r = head_row.loc[who]
    head = (f"nafc ({m} alternatives): {who} pc {r['pc']:.3f} [{r['pc_ci_low']:.3f}, "
            f"{r['pc_ci_high']:.3f}] vs chance {1.0 / m:.3f}, d' {r['dprime']:.2f}")
    if choices.MEAN in head_row.index:
        mr = head_row.loc[choices.MEAN]
        head += f"; participant mean pc {mr['pc']:.3f}, d' {mr['dprime']:.2f}"
    return AnalysisResult(
        name="nafc", title=f"{m}-alternative forced choice: proportion correct and d'",
        paragraph=text, tables={"nafc": table, "nafc_positions": positions},
        models=pd.DataFrame(models, columns=MODEL_COLUMNS),
        figures=figures.nafc(table, positions, ctx.fig_dir), warnings=notes,
        numbers=numbers, headline=f"{head}. {verdict}")
