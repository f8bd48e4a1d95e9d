"""Crowds of coupled, navigating walkers and their scenarios (DESIGN.md 5, 6; thesis 5.2, 6).

- :mod:`~synergy_core.crowd.crowd`: :class:`Crowd`, every avatar's first oscillator, heading
  and position stepped as arrays; :mod:`~synergy_core.crowd.generator_crowd`:
  :class:`GeneratorCrowd`, whose bodies are online-synthesised walkers;
  :mod:`~synergy_core.crowd.bodies`: :class:`CycleLibrary`, recorded cycles replayed;
- :mod:`~synergy_core.crowd.events`: perturbations, style morphs, following, zones, records;
- :mod:`~synergy_core.crowd.navigation` (the terms 5.7-5.11),
  :mod:`~synergy_core.crowd.navigator` (:class:`Navigator`),
  :mod:`~synergy_core.crowd.obstacles` (columns); :mod:`~synergy_core.crowd.following` (2.5);
- scenarios as TOML files: :mod:`~synergy_core.crowd.scenario` (schema, validation, the
  shipped files in ``scenarios/``), :mod:`~synergy_core.crowd.build`,
  :mod:`~synergy_core.crowd.metrics`, :mod:`~synergy_core.crowd.runs`;
  :mod:`~synergy_core.crowd.phase_example`: a coupled scenario as a phase-only thesis example
  (examples 1-8 are defined by their scenario files alone).

The scenario workflow is importable from here: ``load``, ``build``, ``run``, ``metrics``,
``save``.
"""

from synergy_core.crowd.bodies import CycleLibrary
from synergy_core.crowd.build import body_library, build, synergy_model
from synergy_core.crowd.crowd import Crowd
from synergy_core.crowd.events import CrowdRecord, Following, Perturbation, StyleMorph, ZoneCoupling
from synergy_core.crowd.generator_crowd import GeneratorCrowd
from synergy_core.crowd.metrics import agreement, metrics, partner_metrics, sync_time
from synergy_core.crowd.navigation import NavigationParams, bearing
from synergy_core.crowd.navigator import Navigator
from synergy_core.crowd.obstacles import Columns
from synergy_core.crowd.runs import run, save
from synergy_core.crowd.scenario import Group, Scenario, available, couples_adjacency, load, resolve

__all__ = [
    "Columns", "Crowd", "CrowdRecord", "CycleLibrary", "Following", "GeneratorCrowd", "Group",
    "NavigationParams", "Navigator", "Perturbation", "Scenario", "StyleMorph", "ZoneCoupling",
    "agreement", "available", "bearing", "body_library", "build", "couples_adjacency", "load",
    "metrics", "partner_metrics", "resolve", "run", "save", "sync_time", "synergy_model",
]
