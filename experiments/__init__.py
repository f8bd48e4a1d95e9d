"""Experiments: PsychoPy sessions with time-locked stimuli and data that survives any crash.

Modules, one job each:

- ``design``: the experiment TOML, validated on load, and seeded trial orders;
- ``observer``: the simulated observer of DESIGN.md 7;
- ``stimset``: the stimulus set (a ``synergy stimuli batch`` manifest, generated on first
  use), SHA-256 checked;
- ``stimulus``: the TrialStimulus protocol of the frame loop and the video stimuli;
- ``timing``: refresh check, paced flips without vsync, dropped frames (DESIGN.md 7);
- ``presentation``: the PsychoPy window, the trial's frame loop, keyboard and slider;
- ``bids``: the BIDS behavioural session files, appended and fsync'd per trial;
- ``session``: a participant's session (order, stimuli, answers, files, resume);
- ``xvfb``: a private X server where there is no display;
- ``cli`` and ``pipeline``: ``synergy experiment run|check|simulate`` and the main job's
  stage.

PsychoPy is imported only where a window opens (and ``psychopy.data`` for staircases).
"""
