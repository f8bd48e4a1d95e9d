"""Live walkers and crowds as trial stimuli of the frame loop (``TrialStimulus``).

The loop (``experiments/stimulus.py``, CONTRACTS.md) calls, per trial::

    stim.prepare(win)                       # before onset: build the synthesis, preview
    stim.on_key(key, key_time_s, frame)     # interactive keys polled this refresh
    stim.draw(frame, content_time_s)        # content time k D (DESIGN.md 7)
    stim.extra_columns(); stim.close()

``prepare`` takes the refresh interval D from ``win.monitorFramePeriod`` (the loop
sets it to the measured interval) unless ``interval_s`` is given, chooses the
integration step ``D / n`` (:func:`experiments.live.synthesis.substeps`) and builds the
synthesis. A preview of the whole trial on a copy of the synthesis frames the view.
``draw`` advances the synthesis to frame k (:class:`~experiments.live.synthesis.TimeLock`)
and draws it: point-light dots (``ElementArrayStim``) or avatars (rendered offscreen
and uploaded, or straight into the window). An interactive key changes the synthesis
at once; the next ``draw`` is the first refresh that shows it, and its flip time
(``win.timeOnFlip``, the timebase of the keyboard's ``tDown``) gives the latency.
The per-frame work is timed in three parts: synthesis (per refresh of content: after a
dropped frame the catch-up is divided by the refreshes it covers), drawing, upload.
"""

from __future__ import annotations

import abc
import copy
import math
import time
from dataclasses import dataclass

import numpy as np

from experiments.live.synthesis import (
    MAX_STEP_S,
    CrowdSynthesis,
    LiveError,
    TimeLock,
    WalkerSynthesis,
    substeps,
)

MODES = ("pointlight", "avatar")
RENDERS = ("offscreen", "direct")
ACTIONS = ("trigger", "perturb", "steer-left", "steer-right", "steer-straight")
#: Extra trial columns of every live stimulus (``extra_columns``).
COLUMNS = ("live_step_ms", "live_substeps", "key", "key_time_s", "key_frame", "effect_frame",
           "effect_flip_s", "input_latency_ms", "synthesis_ms_median", "drawing_ms_median",
           "upload_ms_median")  # fmt: skip
#: Lead of the late key poll over the flip: this many times the recent per-frame work...
LEAD_FACTOR = 1.5
#: ... plus this margin, seconds, at most ``MAX_LEAD`` refresh intervals.
LEAD_MARGIN_S = 0.001
MAX_LEAD = 0.8


@dataclass(frozen=True)
class Interaction:
    """What a key does during the trial.

    Parameters
    ----------
    key : str
        PsychoPy key name.
    action : {"trigger", "perturb", "steer-left", "steer-right", "steer-straight"}
    avatar : int
        The avatar it acts on (trigger, perturb, steer).
    duration_s, frequency_scale : float
        Perturbation: the avatar's gait frequency is scaled by ``frequency_scale`` for
        ``duration_s`` seconds.
    """

    key: str
    action: str
    avatar: int = 0
    duration_s: float = 1.0
    frequency_scale: float = 1.5

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise LiveError(f"interaction action must be one of {ACTIONS}, got {self.action!r}")
        if not (self.duration_s > 0 and self.frequency_scale > 0):
            raise LiveError("interaction duration_s and frequency_scale must be positive")


@dataclass(frozen=True)
class Field:
    """Where a group of avatars is shown: centre and size in degrees, viewing direction.

    ``facing_deg``, when given, replaces ``azimuth_deg``: the walkers' facing direction
    relative to the viewer as in ``stimuli.placement`` (0 towards the viewer, +90
    walking to the viewer's right); the view follows from their heading at onset.
    """

    avatars: tuple[int, ...] | None = None  # None: all
    centre_deg: tuple[float, float] = (0.0, 0.0)
    size_deg: tuple[float, float] = (16.0, 10.0)
    azimuth_deg: float = 0.0
    elevation_deg: float = 0.0
    facing_deg: float | None = None


def _ms() -> float:
    return time.perf_counter() * 1e3


class LiveStimulus(abc.ABC):
    """Common part of the live stimuli (see the module text).

    ``dot_colour`` (PsychoPy rgb, default white) is set by the presenter from the design's
    ``[display] dot_luminance_cd_m2`` through the calibrated monitor.

    Parameters
    ----------
    duration_s : float
        Presentation duration, seconds.
    mode : {"pointlight", "avatar"}
    render : {"offscreen", "direct"}
        How avatars reach the window.
    fields : sequence of Field
    in_place : bool
        Show each walker on a treadmill: its floor displacement since onset is taken out.
    dot_deg : float
        Point-light dot diameter, degrees.
    look : stimuli.render.Look, optional
        Point-light content (``markers``, ``lifetime_frames``/``n_dots``,
        ``mask``/``mask_dots``: ``stimuli.framedots``) and avatar look (default:
        the 13 markers; lambert shading, no anti-aliasing, floor).
    interactions : sequence of Interaction
    max_step_s : float
        Largest integration step, seconds.
    interval_s : float, optional
        Refresh interval D; default ``win.monitorFramePeriod`` at ``prepare``.
    record : bool
        Keep ``trace``: (content time, shown joint positions (N, J, 3)) of every draw.
    """

    dot_colour: tuple = (1.0, 1.0, 1.0)

    def __init__(self, duration_s: float, mode: str = "pointlight", render: str = "offscreen",
                 fields=(Field(),), in_place: bool = False, dot_deg: float = 0.25, look=None,
                 interactions=(), max_step_s: float = MAX_STEP_S,
                 interval_s: float | None = None, record: bool = False):  # fmt: skip
        if mode not in MODES or render not in RENDERS:
            raise LiveError(f"mode must be one of {MODES} and render one of {RENDERS}")
        if not duration_s > 0:
            raise LiveError(f"duration_s must be positive, got {duration_s}")
        self.duration_s = float(duration_s)
        self.mode, self.render, self.fields = mode, render, tuple(fields)
        self.in_place, self.dot_deg, self.look = in_place, dot_deg, look
        self.interactions = {i.key: i for i in interactions}
        self.max_step_s, self.interval_s = max_step_s, interval_s
        self.synthesis = None
        self.lock: TimeLock | None = None
        self.frame_ms: dict[str, list[float]] = {"synthesis": [], "drawing": [], "upload": []}
        self.content_times: list[float] = []
        self.record = record
        self.trace: list[tuple[float, np.ndarray]] = []
        self.input = {"key": None, "key_time_s": None, "key_frame": None,
                      "effect_frame": None, "effect_flip_s": None, "n_keys": 0}  # fmt: skip
        self._pending = False

    # -- to be given by the subclasses ------------------------------------------------
    @abc.abstractmethod
    def build(self, step_s: float):
        """The synthesis (``step() -> (N, J, 3)``, ``positions``, ``skeleton``)."""

    @abc.abstractmethod
    def apply(self, interaction: Interaction) -> None:
        """Apply an interaction to the synthesis."""

    def trial_columns(self) -> dict[str, object]:
        """The stimulus's own per-trial columns."""
        return {}

    # -- TrialStimulus ------------------------------------------------------------------
    columns: tuple[str, ...] = COLUMNS

    @property
    def interactive_keys(self) -> tuple[str, ...]:
        """Keys the loop polls each refresh and passes to :meth:`on_key`."""
        return tuple(self.interactions)

    @property
    def draw_lead_s(self) -> float:
        """How long before the flip the loop should poll keys and draw, seconds.

        ``LEAD_FACTOR`` times the 90th percentile of the last 30 frames' work plus
        ``LEAD_MARGIN_S`` (at most ``MAX_LEAD`` intervals; half an interval before the
        first frame): a key that arrives during a refresh is then shown at the next
        flip, a latency of at most ``D + lead``.
        """
        D = self.interval_s or 0.0
        work = [sum(v) for v in zip(*(p[-30:] for p in self.frame_ms.values()), strict=True)]
        if not work:  # nothing measured yet: half a refresh
            return 0.5 * D
        lead = LEAD_FACTOR * float(np.percentile(work, 90)) / 1e3
        return min(lead + LEAD_MARGIN_S, MAX_LEAD * D)

    def prepare(self, win) -> None:
        """Build the synthesis for the window's refresh interval, frame it, build the drawers."""
        D = float(self.interval_s or win.monitorFramePeriod)
        self.interval_s = D
        step = D / substeps(D, self.max_step_s)
        self.synthesis = self.build(step)
        self.lock = TimeLock(self.synthesis, D)
        self._root0 = self.synthesis.positions[:, 0].copy()
        bounds = self._preview_bounds(int(np.ceil(self.duration_s / D)))
        self.win = win
        self.views, self.drawers = [], []
        from experiments.live.draw import (
            DirectAvatarDrawer,
            FieldView,
            OffscreenAvatarDrawer,
            PointLightDrawer,
        )

        n, track = len(self.synthesis.positions), None
        for field in self.fields:
            members = np.arange(n) if field.avatars is None else np.asarray(field.avatars)
            box = bounds(members)
            azimuth = field.azimuth_deg
            if field.facing_deg is not None:  # view azimuth = heading - facing
                azimuth = math.degrees(self._heading(members)) - field.facing_deg
            view = FieldView(box, field.centre_deg, field.size_deg, azimuth,
                             field.elevation_deg)  # fmt: skip
            rest = self._shown(self.synthesis.positions)[members]
            if self.mode == "pointlight":
                from stimuli.framedots import FrameDots
                from stimuli.look import Look

                look = self.look or Look()
                previewed = (look.mask is not None or look.occlusion
                             or look.condition == "inverted")  # fmt: skip
                if previewed and track is None:
                    track = self._preview_track(int(np.ceil(self.duration_s / D)))
                preview = track[:, members] if previewed else None
                content = FrameDots(self.synthesis.skeleton, look, int(getattr(self, "seed", 0)
                                                                      or 0), preview, 1.0 / D,
                                    eye=view.eye)  # fmt: skip
                drawer = PointLightDrawer(win, view, content, len(members), self.dot_deg,
                                          colour=self.dot_colour,
                                          frame_of=self.content_frame)  # fmt: skip
            else:
                from stimuli.render import Look

                look = self.look or Look(antialias="none")
                kind = OffscreenAvatarDrawer if self.render == "offscreen" else DirectAvatarDrawer
                drawer = kind(win, view, self.synthesis.skeleton, rest, look)
            self.views.append(view)
            self.drawers.append((members, drawer))

    def _preview_bounds(self, n_frames: int):
        """Run a copy of the synthesis through the trial; a function members -> box (2, 3)."""
        twin = copy.deepcopy(TimeLock(self.synthesis, self.lock.interval_s))
        p = self._shown(twin.positions)
        lo, hi = p.min(axis=1), p.max(axis=1)
        D = self.lock.interval_s
        for k in range(1, n_frames + 1, max(1, n_frames // 60)):
            p = self._shown(twin.advance(k * D))
            lo, hi = np.minimum(lo, p.min(axis=1)), np.maximum(hi, p.max(axis=1))
        return lambda members: np.stack([lo[members].min(axis=0), hi[members].max(axis=0)])

    def _preview_track(self, n_frames: int) -> np.ndarray:
        """Shown positions (n_frames + 1, N, J, 3) of a copy of the synthesis, every refresh."""
        twin = copy.deepcopy(TimeLock(self.synthesis, self.lock.interval_s))
        D = self.lock.interval_s
        return np.stack([self._shown(twin.positions).copy()]
                        + [self._shown(twin.advance(k * D)).copy() for k in range(1, n_frames + 1)])

    def _heading(self, members: np.ndarray, span_s: float = 1.0) -> float:
        """Walking direction of ``members`` over the first ``span_s`` (radians from +z to
        +x, :func:`stimuli.camera.heading_of`; 0 for walkers that do not travel)."""
        from stimuli.camera import heading_of

        twin = copy.deepcopy(TimeLock(self.synthesis, self.lock.interval_s))
        start = twin.positions[members].copy()
        return heading_of(np.stack([start, twin.advance(span_s)[members]]))

    def content_frame(self) -> int:
        """Content frame index k of the refresh being drawn (content time k D)."""
        return int(round(self.lock.time_s / self.lock.interval_s))

    def _shown(self, positions: np.ndarray) -> np.ndarray:
        """Positions as shown: with ``in_place`` the floor displacement since onset removed."""
        if not self.in_place:
            return positions
        shift = np.zeros_like(self._root0)
        shift[:, [0, 2]] = (positions[:, 0] - self._root0)[:, [0, 2]]
        return positions - shift[:, None, :]

    def on_key(self, key: str, key_time_s: float, frame: int) -> None:
        """Apply the key's interaction now; the next draw shows it (first key logged)."""
        action = self.interactions.get(key)
        if action is None:
            return
        self.apply(action)
        self.input["n_keys"] += 1
        if self.input["key"] is None:
            self.input.update(key=key, key_time_s=float(key_time_s), key_frame=int(frame))
            self._pending = True

    def draw(self, frame: int, content_time_s: float) -> None:
        """Advance to content time ``frame * D`` and draw (DESIGN.md 7)."""
        t0, before = _ms(), self.lock.steps
        positions = self._shown(self.lock.advance(content_time_s))
        t1 = _ms()
        refreshes = (self.lock.steps - before) / self.lock.n_sub  # > 1 after a drop
        drawing = upload = 0.0
        for members, drawer in self.drawers:
            d, u = drawer.draw(positions[members])
            drawing, upload = drawing + d, upload + u
        self.frame_ms["synthesis"].append((t1 - t0) / max(refreshes, 1.0))
        self.frame_ms["drawing"].append(drawing)
        self.frame_ms["upload"].append(upload)
        self.content_times.append(self.lock.time_s)
        if self.record:
            self.trace.append((self.lock.time_s, positions.copy()))
        if self._pending:
            self._pending = False
            self.input["effect_frame"] = int(frame)
            self.win.timeOnFlip(self.input, "effect_flip_s")

    def extra_columns(self) -> dict[str, object]:
        """Per-trial extras: live parameters, input latency, per-frame work medians (ms)."""
        inp = self.input
        latency = None
        if inp["effect_flip_s"] is not None:
            latency = 1e3 * (inp["effect_flip_s"] - inp["key_time_s"])
        out = {
            "live_step_ms": 1e3 * self.synthesis.step_s,
            "live_substeps": self.lock.n_sub,
            "key": inp["key"],
            "key_time_s": inp["key_time_s"],
            "key_frame": inp["key_frame"],
            "effect_frame": inp["effect_frame"],
            "effect_flip_s": inp["effect_flip_s"],
            "input_latency_ms": latency,
        }
        for part, values in self.frame_ms.items():
            out[f"{part}_ms_median"] = float(np.median(values)) if values else None
        out.update(self.trial_columns())
        return out

    def close(self) -> None:
        for _, drawer in getattr(self, "drawers", ()):
            drawer.close()
        self.drawers = []


class LiveWalkerStimulus(LiveStimulus):
    """Live walkers of a learned model (one field each, or all in one).

    Parameters
    ----------
    model : SynergyModel
    style : str
    eta : sequence of float
        Morph weight of the synthesis per walker (0: recorded cycle, 1: synthesised).
    noise_sd : float
        Oscillator noise (4.8), rad/s^2.
    noise_avatars : sequence of int, optional
        Walkers that get the noise (default all).
    recorded : ndarray, optional
        Recorded cycles (:func:`experiments.live.synthesis.recorded_cycles`).
    phase : sequence of float, optional
        Start phase per walker, cycles.
    spacing_m : float
        Distance between the walkers' start positions (along z).
    one_shot_style : str, optional
    seed : int
    **kwargs
        As :class:`LiveStimulus`.
    """

    def __init__(self, model, style: str = "straight", eta=(1.0,), noise_sd: float = 0.0,
                 noise_avatars=None, recorded=None, phase=None, spacing_m: float = 1.5,
                 one_shot_style: str | None = None, seed: int = 0, **kwargs):  # fmt: skip
        super().__init__(**kwargs)
        self.model, self.style = model, style
        self.eta = tuple(float(e) for e in eta)
        self.noise_sd, self.recorded, self.seed = noise_sd, recorded, seed
        self.noise_avatars = noise_avatars
        self.phase = None if phase is None else np.asarray(phase, float)
        self.spacing_m, self.one_shot_style = spacing_m, one_shot_style

    def build(self, step_s: float) -> WalkerSynthesis:
        n = len(self.eta)
        positions = np.stack([np.zeros(n), self.spacing_m * np.arange(n)], axis=1)
        return WalkerSynthesis(
            self.model, step_s, n, self.style, eta=self.eta, recorded=self.recorded,
            noise_sd=self.noise_sd, noise_avatars=self.noise_avatars, phase=self.phase,
            positions=positions,
            headings=np.zeros(n), seed=self.seed, one_shot_style=self.one_shot_style,
        )  # fmt: skip

    def apply(self, interaction: Interaction) -> None:
        if interaction.action == "trigger":
            self.synthesis.trigger([interaction.avatar])
        elif interaction.action.startswith("steer-"):
            self.synthesis.steer(interaction.action[len("steer-") :], [interaction.avatar])
        else:
            raise LiveError("a live walker cannot be perturbed; use a live crowd")

    columns = COLUMNS + ("live_eta", "live_noise_sd")

    def trial_columns(self) -> dict[str, object]:
        return {"live_eta": ";".join(f"{e:g}" for e in self.eta), "live_noise_sd": self.noise_sd}


class LiveCrowdStimulus(LiveStimulus):
    """A live crowd scenario, its coupling gain set per trial.

    Parameters
    ----------
    scenario : str or Path or Scenario
    k : float, optional
        Coupling gain, 1/s; default the scenario's.
    k_over_bound : float, optional
        Coupling gain as a multiple of the contraction bound (DESIGN.md 6) instead.
    seed : int, optional
        Scenario seed of this trial (starting phases); default the scenario's.
    **kwargs
        As :class:`LiveStimulus`.
    """

    def __init__(self, scenario, k: float | None = None, k_over_bound: float | None = None,
                 seed: int | None = None, **kwargs):  # fmt: skip
        super().__init__(**kwargs)
        if k is not None and k_over_bound is not None:
            raise LiveError("give the coupling as k or as k_over_bound, not both")
        self.scenario, self.k, self.k_over_bound = scenario, k, k_over_bound
        self.seed = seed
        self.bound_k: float | None = None

    def build(self, step_s: float) -> CrowdSynthesis:
        synthesis = CrowdSynthesis(self.scenario, step_s, self.k, self.seed)
        if synthesis.scenario.coupling is None:
            return synthesis  # uncoupled: no gain, no bound
        self.bound_k = synthesis.contraction_bound()
        if self.k_over_bound is not None:
            self.k = self.k_over_bound * self.bound_k
            synthesis = CrowdSynthesis(self.scenario, step_s, self.k, self.seed)
        self.k = synthesis.scenario.coupling["k"]
        return synthesis

    def apply(self, interaction: Interaction) -> None:
        if interaction.action != "perturb":
            raise LiveError(f"a live crowd takes perturb interactions, not {interaction.action!r}")
        self.synthesis.perturb(interaction.avatar, interaction.duration_s,
                               interaction.frequency_scale)  # fmt: skip

    columns = COLUMNS + ("coupling_k", "contraction_bound_k", "coupling_vs_bound", "dispersion_end")

    def trial_columns(self) -> dict[str, object]:
        return {
            "coupling_k": self.k,
            "contraction_bound_k": self.bound_k,
            "coupling_vs_bound": None if self.k is None else
            ("above" if self.k > self.bound_k else "below"),
            "dispersion_end": self.synthesis.dispersion(),
        }
