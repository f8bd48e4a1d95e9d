"""Live and interactive walkers in the frame loop (the thesis's renderer-Psychtoolbox link).

Walkers and crowds that ``synergy_core`` synthesises while the trial runs, time-locked
to the refreshes (DESIGN.md 7), drawn as point-light dots or avatars, changed by the
participant's keys, with live parameters a staircase sets per trial:

- ``synthesis``: the time lock (content time k D in whole integration steps), live
  walkers of a learned model (morph towards the recorded cycle, oscillator noise,
  one-shot trigger, steering) and live crowd scenarios (coupling gain, perturbation);
- ``draw``: degrees of visual angle, point-light ``ElementArrayStim``, avatars rendered
  offscreen and uploaded or drawn straight into the window;
- ``stimulus``: ``LiveWalkerStimulus`` and ``LiveCrowdStimulus`` (the frame loop's
  ``TrialStimulus``);
- ``design``: the ``[stimuli.live]`` table of an experiment design;
- ``selftest``: ``synergy experiment timing``.

PsychoPy, pyglet and pyrender are imported when a stimulus is prepared, never here.
"""
