"""PsychoPy sessions and presentation (roadmap).

Stands on ``synergy_core`` (online generators, crowds) and ``stimuli`` (rendering):
PsychoPy will present frames rendered by ``stimuli.render.render_frames`` or videos
from ``synergy stimuli batch``, log every flip time and time the responses. PsychoPy is
the optional extra ``experiments`` and is imported lazily.
"""
