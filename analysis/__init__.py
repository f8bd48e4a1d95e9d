"""Statistics, figures and reports of sessions and convergence runs (DESIGN.md 8).

Reads the files the other packages write (session TSVs and sidecars of ``synergy
experiment``, ``manifest.csv`` of stimulus sets, ``rates.csv`` of ``synergy convergence``,
``run.json`` of ``synergy simulate``) with pandas; imports only ``synergy_core`` of this
project. ``load_sessions(PATH)`` gives every session under a folder as one tidy table.
"""

__all__ = ["load_sessions"]


def __getattr__(name: str):
    # PEP 562: pandas loads with the first use, not with ``synergy --help`` (analysis.cli).
    if name == "load_sessions":
        from analysis.io import load_sessions

        return load_sessions
    raise AttributeError(f"module 'analysis' has no attribute {name!r}")
