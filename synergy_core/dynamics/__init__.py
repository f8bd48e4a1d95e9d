"""Dynamic primitives and their coupling (DESIGN.md 3 and 6).

- :mod:`~synergy_core.dynamics.primitives`: Van der Pol (4.2), Andronov-Hopf (2.16) and
  point-attractor (4.3) right-hand sides, vectorised over avatars;
- :mod:`~synergy_core.dynamics.integrate`: RK4 with a step check;
- :mod:`~synergy_core.dynamics.mapping`: the SVR mapping from the phase plane to the sources
  (4.6, 4.7) and its polar table;
- :mod:`~synergy_core.dynamics.coupling`: coupling graphs, Laplacians, leaders, schedules;
- :mod:`~synergy_core.dynamics.contraction`: the partial-contraction bound (section 6);
- :mod:`~synergy_core.dynamics.convergence`: angular dispersion and measured rates;
- :mod:`~synergy_core.dynamics.sweep`: rates and slopes over topologies, N and k (figure 6.11);
- :mod:`~synergy_core.dynamics.thesis_examples`: the thesis's examples as graphs, measured (each
  is read from its scenario file by :mod:`synergy_core.crowd.phase_example`).
"""
