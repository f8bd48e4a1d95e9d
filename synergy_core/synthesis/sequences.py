"""Scripted synthesis sequences and their measured continuity.

The morph sequence walks straight, morphs to turning, to running and back to
straight walking (5.4, 5.5), and triggers a one-shot movement mid-walk (4.3).

Continuity is measured, not eyeballed: a trajectory that is continuous changes
per frame in proportion to the step, so halving dt halves the largest
frame-to-frame change; a jump of size J keeps a change of at least J at any step.
:func:`continuity` runs the same sequence at dt and dt / 2 and reports the ratio of
the largest changes (2 for a continuous sequence, about 1 for one with jumps).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from synergy_core.dynamics.mapping import SynergyMapping
from synergy_core.errors import SynergyError
from synergy_core.synthesis.generator import OnlineGenerator
from synergy_core.synthesis.morphing import StyleSchedule
from synergy_core.synthesis.recording import Recording

#: Key times of the morph sequence as fractions of its duration, and the style roles.
MORPH_KEYS = (
    (0.00, "straight"),
    (0.15, "straight"),
    (0.25, "turn"),
    (0.40, "turn"),
    (0.50, "run"),
    (0.62, "run"),
    (0.72, "straight"),
    (1.00, "straight"),
)
#: When the one-shot movement starts, as a fraction of the duration (mid-walk).
MORPH_TRIGGER = 0.82

_ROLE_PATTERNS = {
    "straight": (r"straight", r"^walk", r"walk"),
    "turn": (r"turn.*left", r"turn", r"curv"),
    "run": (r"run", r"fast"),
    "one-shot": (r"punch", r"kick", r"wave", r"arm"),
}


#: Gait label of a role, looked up first (:meth:`SynergyModel.resolve_style`).
_ROLE_LABELS = {"straight": "straight", "turn": "turn-left", "run": "run"}


def pick_style(model, role: str) -> str:
    """The model's style for a role ("straight", "turn", "run", "one-shot"): the style
    with the role's gait label, else by name rules."""
    label = _ROLE_LABELS.get(role)
    if label is not None and label in model.style_labels.values():
        return model.resolve_style(label)
    for pat in _ROLE_PATTERNS[role]:
        for s in model.styles:
            if re.search(pat, s, re.IGNORECASE):
                return s
    raise SynergyError(
        f"the model has no style for the role {role!r} (styles: {', '.join(model.styles)}); "
        f"name one explicitly"
    )


@dataclass(frozen=True)
class Sequence:
    """A style time line plus one-shot triggers ``(time_s, style)``."""

    schedule: StyleSchedule
    triggers: tuple[tuple[float, str], ...]
    seconds: float


def morph_sequence(model, seconds: float = 20.0, styles: dict[str, str] | None = None) -> Sequence:
    """straight -> turning -> run -> straight, with a one-shot movement mid-walk.

    Parameters
    ----------
    model : SynergyModel
    seconds : float
        Duration.
    styles : dict, optional
        Style name per role (keys "straight", "turn", "run", "one-shot"); missing roles
        are found by :func:`pick_style`. Without a one-shot source no trigger is set.
    """
    styles = dict(styles or {})
    for role in ("straight", "turn", "run"):
        if role not in styles:  # (setdefault would look the role up even when given)
            styles[role] = pick_style(model, role)
    schedule = StyleSchedule(
        tuple(f * seconds for f, _ in MORPH_KEYS), tuple(styles[r] for _, r in MORPH_KEYS)
    )
    triggers: tuple[tuple[float, str], ...] = ()
    if not np.all(model.periodic):
        one_shot = styles.get("one-shot") or pick_style(model, "one-shot")
        triggers = ((MORPH_TRIGGER * seconds, one_shot),)
    return Sequence(schedule, triggers, float(seconds))


def walk_sequence(model, seconds: float, style: str | None = None) -> Sequence:
    """Steady walking in one style."""
    style = style or pick_style(model, "straight")
    return Sequence(StyleSchedule((0.0,), (style,)), (), float(seconds))


#: Steps between two calls of a synthesis's progress callback.
PROGRESS_EVERY = 256


def n_sequence_steps(sequence: Sequence, dt: float) -> int:
    """Generator steps of ``sequence`` at step ``dt`` (s)."""
    return int(round(sequence.seconds / dt))


def run_sequence(
    model,
    sequence: Sequence,
    dt: float = 1 / 120,
    mapping: SynergyMapping | None = None,
    progress: Callable[[int, int], None] | None = None,
    **generator_args,
) -> Recording:
    """Synthesise one avatar through a sequence; returns the recording of every step.

    ``progress(step, n_steps)``, if given, is called every :data:`PROGRESS_EVERY` steps.
    """
    a, _, _ = sequence.schedule.at(0.0)
    gen = OnlineGenerator(model, 1, a, dt, mapping=mapping, **generator_args)
    rec = Recording(gen)
    pending = sorted(sequence.triggers)
    n_steps = n_sequence_steps(sequence, dt)
    for n in range(n_steps):
        if progress is not None and n % PROGRESS_EVERY == 0:
            progress(n, n_steps)
        t = n * dt
        a, b, eta = sequence.schedule.at(t)
        gen.set_morph(a, b, eta)
        while pending and pending[0][0] <= t:
            gen.trigger(pending.pop(0)[1])
        gen.step()
        rec.capture()
    return rec


@dataclass(frozen=True)
class Continuity:
    """Largest frame-to-frame changes at dt and dt / 2, and their ratios (2 = continuous)."""

    max_angle_step_rad: float
    max_angle_step_half_rad: float
    max_root_step_m: float
    max_root_step_half_m: float

    @property
    def angle_ratio(self) -> float:
        return self.max_angle_step_rad / self.max_angle_step_half_rad

    @property
    def root_ratio(self) -> float:
        return self.max_root_step_m / self.max_root_step_half_m


def max_steps(recording: Recording) -> tuple[float, float]:
    """Largest per-frame change of any joint angle (rad) and of the root position (m)."""
    ang = recording.angles[:, 0]
    root = recording.root_positions[:, 0]
    return (
        float(np.abs(np.diff(ang, axis=0)).max()),
        float(np.linalg.norm(np.diff(root, axis=0), axis=1).max()),
    )


def continuity(
    model,
    sequence: Sequence,
    dt: float = 1 / 120,
    mapping: SynergyMapping | None = None,
    progress: Callable[[int, int], None] | None = None,
    **generator_args,
) -> tuple[Continuity, Recording]:
    """Run the sequence at dt and dt / 2 and compare the largest per-frame changes.

    ``progress(step, n_steps)`` counts the steps of both runs together.
    Returns the continuity and the recording at ``dt``.
    """
    if mapping is None:
        mapping = SynergyMapping().fit(model.sources, model.periodic)
    first = n_sequence_steps(sequence, dt)
    total = first + n_sequence_steps(sequence, dt / 2)

    def at(offset: int):
        return None if progress is None else (lambda n, _: progress(offset + n, total))

    rec = run_sequence(model, sequence, dt, mapping, at(0), **generator_args)
    half = run_sequence(model, sequence, dt / 2, mapping, at(first), **generator_args)
    a1, r1 = max_steps(rec)
    a2, r2 = max_steps(half)
    return Continuity(a1, a2, r1, r2), rec
