"""Main-job stage ``95-analysis``: analyse the simulated session of stage ``90-experiment``.

The experiment stage leaves the session it ran in ``ctx.results["experiment"]``
(``{"trials": TSV, "folder": DIR}``); this stage analyses that session (earlier runs of
the main job add further sessions to the folder, possibly of an edited design). Without
it the stage analyses ``ctx.out / "experiment"``. Writes ``ctx.out / "analysis"`` and
prints the report's path.
"""

from __future__ import annotations

from pathlib import Path

from analysis.errors import AnalysisError


def session_folder(ctx) -> Path:
    """Where stage 90 wrote its sessions."""
    found = ctx.results.get("experiment")
    if isinstance(found, dict):
        found = found.get("trials") or found.get("folder")
    folder = Path(found) if found is not None else Path(ctx.out) / "experiment"
    if not folder.exists():
        raise AnalysisError(
            f"{folder}: no sessions to analyse (stage 90-experiment writes them; run it first)"
        )
    return folder


def stage(ctx) -> None:
    """Pipeline stage: ``synergy analyze`` on the main job's simulated session."""
    from analysis.study import analyse

    res = analyse(session_folder(ctx), Path(ctx.out) / "analysis", strict=False)
    n_ex = int(res.trials["excluded"].sum())
    ctx.report(f"   {len(res.infos)} session(s), {len(res.trials)} trials, {n_ex} excluded")
    for line in res.headlines:
        ctx.report(f"   {line}")
    ctx.results["analysis"] = {"out": res.out, "report": res.out / "report.html"}
    ctx.report(f"   report: {(res.out / 'report.html').resolve()}")
