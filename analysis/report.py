"""One self-contained HTML report: headline results, exclusions, tables, model summaries,
figures embedded (PNG as data URIs), software versions. No external file is referenced."""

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
img{max-width:100%}li{margin:0.2em 0}"""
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
    return f'<figure><img alt="{alt}" src="data:image/png;base64,{data}"></figure>'


def render(title: str, sections: list[tuple[str, str]]) -> str:
    """An HTML page from (heading, body HTML) sections."""
    body = "\n".join(f"<h2>{html.escape(h)}</h2>\n{b}" for h, b in sections)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>\n"
            f"{body}</body></html>\n")


def _list(items: list[str]) -> str:
    return "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>"


def write_report(res, path: Path) -> Path:
    """Write the report of a :class:`analysis.study.StudyResult`."""
    info = res.infos[0]
    sessions = pd.DataFrame([
        {"file": str(i.file), "design": i.design, "response": i.response, "trials": i.n_trials,
         "simulated observer": i.observer is not None, "cut": i.cut or ""}
        for i in res.infos
    ])
    sections = [
        ("Headline results", _list(res.headlines or ["no analysable task"])),
        ("Data", f"<p>design <b>{html.escape(info.design)}</b> (sha256 "
                 f"{html.escape(info.design_sha256[:16])}...), response {info.response}, "
                 f"factors {html.escape(str(info.factors))}</p>" + _table(sessions)
                 + (_list(res.notes) if res.notes else "")),
        ("Exclusions", _list(res.rules.describe()) + _table(res.tables["exclusions"])),
    ]
    for name, heading in (("ratings_summary", "Ratings by condition (95 % bootstrap CI)"),
                          ("models", "Models (LMM: Wald 95 % CI; ordinal: cumulative logit)"),
                          ("contrasts", "Pairwise contrasts (Holm-corrected, Hedges' g)"),
                          ("psychometric", "Psychometric functions (psignifit 4, 95 % credible)"),
                          ("detection", "Signal detection and proportion correct"),
                          ("bradley_terry", "Bradley-Terry scale values (choix, 95 % CI)")):
        if name in res.tables:
            sections.append((heading, _table(res.tables[name])))
    for heading, text in res.model_texts.items():
        sections.append((heading, f"<pre>{html.escape(text)}</pre>"))
    pngs = [p for p in res.figures if p.suffix == ".png"]
    if pngs:
        sections.append(("Figures", "".join(_image(p) for p in pngs)))
    versions = {"analysis": software_versions(), "sessions": info.software}
    sections.append(("Software versions", "<pre>" + html.escape(
        "\n".join(f"{k}: {v}" for k, v in versions.items())) + "</pre>"
        + f"<p>analysis took {res.seconds:.1f} s</p>"))
    with atomic_path(path) as tmp:
        tmp.write_text(render(f"synergy-lab analysis: {info.design}", sections), encoding="utf-8")
    return path
