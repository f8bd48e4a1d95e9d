"""One self-contained HTML report that reads like a results section.

One section per :class:`analysis.results.AnalysisResult`: its APA paragraph, its
warnings beside it, its figures (PNG embedded as data URIs, each ``<img>`` naming its
file under ``figures/`` in ``data-file``), its tables and model summaries folded away.
Analyses that could not run say why in one line. Then data, exclusions and software
versions. No external file is referenced."""

from __future__ import annotations

import base64
import html
import importlib.metadata as md
import platform
from pathlib import Path

import pandas as pd

from synergy_core.atomic import atomic_path

_STYLE = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f0f0f0}
pre{background:#f7f7f7;padding:0.6em;font-size:0.8em;overflow-x:auto}
img{max-width:100%}li{margin:0.2em 0}p.result{line-height:1.45}
.warn{border-left:4px solid #d08000;background:#fff6e5;padding:0.3em 0.8em;margin:0.5em 0}
.skip{border-left:4px solid #a00;background:#fdeaea;padding:0.3em 0.8em}
details{margin:0.4em 0}summary{cursor:pointer;color:#335}"""
_PACKAGES = ("synergy-lab", "numpy", "scipy", "pandas", "statsmodels", "psignifit", "pingouin",
             "choix", "matplotlib")  # fmt: skip


def software_versions() -> dict[str, str]:
    """Versions of the analysis software (Python and the packages used)."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _table(df: pd.DataFrame, max_rows: int = 60) -> str:
    shown = df.head(max_rows)
    text = shown.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="n/a",
                         border=0)
    if len(df) > max_rows:
        text += f"<p>({len(df) - max_rows} more rows in the CSV)</p>"
    return text


def _image(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    alt = html.escape(path.stem)
    name = html.escape(f"figures/{Path(path).name}")
    return (f'<figure><img alt="{alt}" data-file="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>")


def render(title: str, sections: list[tuple[str, str]]) -> str:
    """An HTML page from (heading, body HTML) sections."""
    body = "\n".join(f"<h2>{html.escape(h)}</h2>\n{b}" for h, b in sections)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>\n"
            f"{body}</body></html>\n")


def _list(items: list[str]) -> str:
    return "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>"


def _result(r) -> str:
    """One analysis: paragraph, warnings beside it, figures, tables, model texts."""
    if not r.ran:
        return f"<p class='skip'>Not analysed: {html.escape(r.reason)}</p>"
    parts = [f"<p class='result'>{html.escape(r.paragraph)}</p>"]
    if r.warnings:
        parts.append("<div class='warn'><b>Warnings</b>" + _list(r.warnings) + "</div>")
    parts += [_image(p) for p in r.figures if Path(p).suffix == ".png"]
    for stem, table in r.tables.items():
        parts.append(f"<details><summary>table {html.escape(stem)}.csv</summary>"
                     f"{_table(table)}</details>")
    for heading, text in r.texts.items():
        parts.append(f"<details><summary>{html.escape(heading)}</summary>"
                     f"<pre>{html.escape(text)}</pre></details>")
    return "\n".join(parts)


def write_report(res, path: Path) -> Path:
    """Write the report of a :class:`analysis.study.StudyResult`."""
    info = res.infos[0]
    sessions = pd.DataFrame([
        {"file": str(i.file), "design": i.design, "response": i.response, "trials": i.n_trials,
         "simulated observer": i.observer is not None, "cut": i.cut or ""}
        for i in res.infos
    ])
    n_ex = int(res.trials["excluded"].sum())
    intro = (f"<p>Design <b>{html.escape(info.design)}</b>, task: "
             f"“{html.escape(res.question)}” ({len(res.infos)} session(s), "
             f"{res.trials['participant'].nunique()} participant(s), {len(res.trials)} "
             f"trials, {n_ex} excluded).</p>")
    sections = [("Results", intro + _list(res.headlines or ["no analysable task"]))]
    sections += [(r.title, _result(r)) for r in res.results]
    sections += [
        ("Data", f"<p>design <b>{html.escape(info.design)}</b> (sha256 "
                 f"{html.escape(info.design_sha256[:16])}...), response {info.response}, "
                 f"factors {html.escape(str(info.factors))}</p>" + _table(sessions)
                 + (_list(res.notes) if res.notes else "")),
        ("Exclusions", _list(res.rules.describe()) + _table(res.tables["exclusions"])),
    ]
    versions = {"analysis": software_versions(), "sessions": info.software}
    sections.append(("Software versions", "<pre>" + html.escape(
        "\n".join(f"{k}: {v}" for k, v in versions.items())) + "</pre>"
        + f"<p>analysis took {res.seconds:.1f} s</p>"))
    with atomic_path(path) as tmp:
        tmp.write_text(render(f"synergy-lab analysis: {info.design}", sections), encoding="utf-8")
    return path
