"""Online synthesis of walkers from learned synergies (DESIGN.md 3 and 4).

- :mod:`~synergy_core.synthesis.generator`: :class:`OnlineGenerator`, primitives + mapping +
  mixture (4.1) stepped for all avatars at once, with coupling, noise, morphing and triggers;
  its state is saved and restored by :mod:`~synergy_core.synthesis.generator_state`;
- :mod:`~synergy_core.synthesis.cycle_terms`: the generator's per-cycle terms and the
  heading-frame kinematics;
- :mod:`~synergy_core.synthesis.morphing`: style and speed morphs (5.4, 5.5);
- :mod:`~synergy_core.synthesis.propagation`: foot-planted propagation of the root (5.1.2);
- :mod:`~synergy_core.synthesis.sequences`: scripted sequences (walk, morphs, one-shots);
- :mod:`~synergy_core.synthesis.recording`: BVH and CSV export of a synthesised run;
- :mod:`~synergy_core.synthesis.reconstruction`: reconstruction of recorded cycles (4.3.3).
"""
