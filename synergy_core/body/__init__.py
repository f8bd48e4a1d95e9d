"""The body and its motion (DESIGN.md 1).

- :mod:`~synergy_core.body.skeleton`: the rig (joints, parents, offsets);
- :mod:`~synergy_core.body.motion`: :class:`Motion`, joint angles as rotation vectors over frames;
- :mod:`~synergy_core.body.rotations`: Rodrigues, Shepperd, intrinsic Euler, 2*pi unwrapping;
- :mod:`~synergy_core.body.kinematics`: forward kinematics, vectorised over frames and avatars;
- :mod:`~synergy_core.body.anatomy`: which joint of a rig plays which anatomical role (names);
- :mod:`~synergy_core.body.rig_geometry`: the same roles from the skeleton's geometry;
- :mod:`~synergy_core.body.jointmap`: a motion's resolved joint map, ``--joint-map`` files;
- :mod:`~synergy_core.body.markers`: point-light marker sets and marker trajectories;
- :mod:`~synergy_core.body.gait`: heel strikes, gait cycles resampled to T samples, gait styles.
"""
