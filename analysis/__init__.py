"""Statistics and figures of ratings and convergence runs (roadmap).

Reads the files the other packages write (``manifest.csv`` of stimulus sets,
``rates.csv`` and ``slopes.csv`` of ``synergy convergence``, ``run.json`` of
``synergy simulate``) with pandas, and may use ``synergy_core``.
"""
