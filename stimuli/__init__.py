"""Stimuli: offscreen rendering of walkers and crowds, point-light displays, stimulus sets.

Modules, one job each:

- ``backend``: headless OpenGL platform (EGL, else OSMesa) chosen before pyrender loads;
- ``figures``: what is rendered, joint positions (F, N, J, 3) from any source;
- ``camera``: lenses, fixed / orbiting / following rigs, projection to pixels;
- ``puppet``: capsule figures of all avatars as one mesh;
- ``pointlight``: dots and the inverted, spatially and phase-scrambled conditions;
- ``render``: frames from figures, a rig and a look;
- ``video``: MP4 (H.264) and PNG sequences, written atomically;
- ``design`` and ``batch``: stimulus sets from a design TOML, with ``manifest.csv``;
- ``cli``, ``bench``, ``pipeline``: ``synergy stimuli``, ``synergy bench render`` and the
  main job's stage.

Nothing heavy is imported here; pyrender loads on the first render.
"""
