"""Statistics, figures and reports of sessions and convergence runs (DESIGN.md 8).

Reads the files the other packages write (session TSVs and sidecars of ``synergy
experiment``, ``manifest.csv`` of stimulus sets, ``rates.csv`` of ``synergy convergence``,
``run.json`` of ``synergy simulate``) with pandas; imports only ``synergy_core`` of this
project. ``load_sessions(PATH)`` gives every session under a folder as one tidy table.
"""

from analysis.io import load_sessions

__all__ = ["load_sessions"]
