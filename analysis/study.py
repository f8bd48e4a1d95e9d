"""One study end to end: load, exclude, run every analysis the tasks call for, write.

``analyse(PATH, OUT)`` is what ``synergy analyze PATH --out DIR`` runs. Output
contract: ``report.html``, ``results.json``, ``models.csv`` and ``figures/`` always;
beside them ``trials.csv`` (every trial with ``excluded`` and ``exclusion_reason``),
``exclusions.csv`` and the tables of the analyses that ran (``ratings_summary.csv``,
``contrasts.csv``, ``detection.csv``, ``nafc.csv``, ``nafc_positions.csv``,
``psychometric.csv``, ``staircase_*.csv``,
``bradley_terry.csv``, ``emotion_hits.csv``, ``confusion_*.csv``).

Each analysis (:mod:`analysis.sections`) returns an
:class:`analysis.results.AnalysisResult`. An analysis that the data cannot support
(or that fails) is reported with a one-line reason and the others still run; the
command exits 0 when any analysis ran and 2 with one line when none could.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis import choices, exclusions, factorial_section, nafc_section, sections
from analysis.errors import AnalysisError
from analysis.io import SessionInfo, load_sessions
from analysis.ratings import MODEL_COLUMNS
from analysis.results import AnalysisResult, not_run, write_json
from synergy_core.atomic import atomic_path


@dataclass
class StudyResult:
    """Everything one analysis of a study produced."""

    out: Path
    infos: list[SessionInfo]
    trials: pd.DataFrame
    results: list[AnalysisResult] = field(default_factory=list)
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    headlines: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    rules: exclusions.ExclusionRules = field(default_factory=exclusions.ExclusionRules)
    question: str = ""
    seconds: float = 0.0

    @property
    def ran(self) -> list[AnalysisResult]:
        """The analyses that ran."""
        return [r for r in self.results if r.ran]

    @property
    def figures(self) -> list[Path]:
        return [f for r in self.ran for f in r.figures]

    def failure(self) -> str:
        """One line: why no analysis ran."""
        reasons = [r.reason for r in self.results if not r.ran] or [
            h for h in self.headlines if "not analysed" in h]
        return "nothing could be analysed: " + "; ".join(reasons or ["no analysable task"])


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
        check_factor(infos, requested)
        return requested
    observed = ((infos[0].observer or {}).get("rating") or {}).get("factor")
    if observed and observed in factors:
        return observed
    for name, levels in factors.items():
        if len(levels) >= 2:
            return name
    name, levels = next(iter(factors.items()))
    raise AnalysisError(f"factor {name!r} has one level ({', '.join(map(str, levels))}): "
                        "there is nothing to compare")


def check_factor(infos: list[SessionInfo], requested: str | None) -> None:
    """``--factor`` must name a design factor."""
    if requested is not None and requested not in infos[0].factors:
        raise AnalysisError(f"--factor {requested!r}: design factors are "
                            f"{list(infos[0].factors)}")


def task_question(info: SessionInfo) -> str:
    """The design's own question: the sidecar's ``TaskDescription`` (else the design's
    response question or title, else its name)."""
    try:
        side = json.loads(info.file.with_suffix(".json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        side = {}
    side = side if isinstance(side, dict) else {}
    for text in (side.get("TaskDescription"), info.meta.get("question"),
                 info.meta.get("title")):
        if isinstance(text, str) and text.strip():
            return " ".join(text.split())
    return info.design


Builder = Callable[[sections.Context], AnalysisResult]


def _wanted(kept: pd.DataFrame, info: SessionInfo,
            ctx: sections.Context) -> list[tuple[str, str, Builder]]:  # fmt: skip
    """``(name, title, builder)`` of the analyses the tasks present call for."""
    kinds = set(kept["response_kind"])
    forced = not choices.choice_trials(kept).empty
    paired_ok = info.target() is not None or {"option_a", "option_b"} <= set(kept.columns)
    emotion = sections.emotion_columns(ctx) is not None
    wanted = [
        ("ratings", "Ratings", sections.ratings, "rating" in kinds and not emotion),
        ("factorial", "Factorial model of the ratings", factorial_section.factorial,
         "rating" in kinds and not emotion),
        ("detection", "Signal detection and proportion correct", sections.detection,
         bool(kinds & {"yesno", "2afc"}) and not emotion),
        ("psychometric", "Psychometric functions", sections.psychometric,
         forced and info.intensity() is not None),
        ("staircase", "Staircase reversals", sections.staircase,
         "staircase" in kinds and info.intensity() is not None),
        ("bradley_terry", "Bradley-Terry scale values", sections.bradley_terry,
         forced and paired_ok and not emotion),
        ("emotion", "Emotion recognition", sections.emotion, emotion),
        ("nafc", "n-alternative forced choice", nafc_section.nafc, "nafc" in kinds),
    ]
    return [(n, t, b) for n, t, b, ok in wanted if ok]


def run_analyses(ctx: sections.Context, strict: bool = False) -> list[AnalysisResult]:
    """Every analysis the tasks call for; a failure becomes a one-line ``not_run``."""
    out = []
    for name, title, build in _wanted(ctx.kept, ctx.info, ctx):
        try:
            out.append(build(ctx))
        except AnalysisError as err:
            if strict:
                raise
            out.append(not_run(name, title, str(err)))
        except Exception as err:  # noqa: BLE001 - one analysis must not stop the others
            if strict:
                raise
            text = " ".join(str(err).split()) or "no message"
            out.append(not_run(name, title, f"failed ({type(err).__name__}: {text})"))
    if not out:
        out.append(not_run("study", "Study", "no analysable task (rating, yes/no, 2AFC, "
                           "nafc, staircase or emotion trials) in these sessions"))
    return out


def analyse(
    path: str | Path, out: str | Path, rules: exclusions.ExclusionRules | None = None,
    factor: str | None = None, manifest: str | Path | None = None, strict: bool = False,
) -> StudyResult:
    """Analyse every session under ``path`` and write the results into ``out``.

    Unreadable sessions and bad options raise :class:`AnalysisError` before anything is
    written. Then each analysis runs on its own: one the data cannot support is
    reported with its reason (with ``strict``, its error is raised instead).
    """
    t0 = time.perf_counter()
    data, infos = load_sessions(path, manifest=manifest, with_info=True)
    check_factor(infos, factor)
    rules = rules or exclusions.ExclusionRules()
    marked = exclusions.apply(data, rules)
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    res = StudyResult(out=out, infos=infos, trials=marked, rules=rules,
                      question=task_question(infos[0]))
    res.notes += [i.cut for i in infos if i.cut]
    res.tables["exclusions"] = exclusions.summary(marked)
    try:
        kept = exclusions.kept(marked)
    except AnalysisError as err:
        if strict:
            raise
        res.results.append(not_run("study", "Study", str(err)))
        kept = None
    if kept is not None:
        ctx = sections.Context(kept=kept, infos=infos, factor=factor, fig_dir=fig_dir,
                               question=res.question)
        res.results += run_analyses(ctx, strict=strict)
    excluded = res.tables["exclusions"]
    gone = excluded[excluded["reason"] != "kept"]
    if len(gone):
        line = (f"exclusions: {int(gone['trials'].sum())} of {len(marked)} trials excluded ("
                + "; ".join(f"{r.reason}: {r.trials}" for r in gone.itertuples()) + ")")
        for r in res.ran:
            r.warnings.append(line)
    res.headlines = [r.headline for r in res.results]
    tables = {"trials": marked, **res.tables}
    for r in res.ran:
        tables.update(r.tables)
    res.tables = tables
    for name, table in tables.items():
        write_csv(table, out / f"{name}.csv")
    models = [r.models for r in res.ran if r.models is not None and len(r.models)]
    write_csv(pd.concat(models, ignore_index=True)[MODEL_COLUMNS] if models
              else pd.DataFrame(columns=MODEL_COLUMNS), out / "models.csv")
    res.seconds = time.perf_counter() - t0
    from analysis.report import software_versions, write_report

    write_json(res.results, {
        "design": infos[0].design, "design_sha256": infos[0].design_sha256,
        "question": res.question, "sessions": len(infos), "trials": len(marked),
        "excluded": int(marked["excluded"].sum()), "factor": factor, "notes": res.notes,
        "exclusion_rules": rules.describe(), "software": software_versions(),
    }, out / "results.json")
    write_report(res, out / "report.html")
    return res
