"""The main job's stages in the core (``synergy pipeline``): data, learn, synthesis.

Stages are plugged in through the entry-point group ``synergy.pipeline`` and run in the
order of their names; ``stimuli``, ``experiments`` and ``analysis`` add their own.
"""
