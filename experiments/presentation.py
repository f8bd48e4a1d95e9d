"""The PsychoPy side: window, refresh check, the frame loop of a trial, responses.

``Display`` opens the window (``psychopy.visual.Window`` with a ``psychopy.monitors``
description, so stimulus sizes are in degrees), measures the refresh rate and stops on
a mismatch with the design's ``[display] refresh_hz``, and runs each trial's timeline:
fixation, stimulus (DESIGN.md 7: refresh k shows content time k D from the onset flip),
blank, response window, feedback. Every flip is timed (``psychopy.core.getTime`` right
after ``win.flip()``, the timebase of the keyboard's key-down times) and logged.
Responses (``experiments.responses``): ``psychopy.hardware.keyboard.Keyboard(backend='ptb')``
(reaction time = key-down time - onset flip; from the prompt's first flip as well), N-point
key scales, ``psychopy.visual.Slider`` for mouse ratings (ticks, or continuous for a
visual-analogue scale), a mouse click on one of the stimuli (``experiments.choice``) and
catch trials (their required key). Without
vertical sync (Xvfb) flips are paced to the nominal interval (``experiments.timing``).
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field

from experiments.design import ExperimentDesign
from experiments.observer import Answer
from experiments.responses import answer_key, key_value, points, positions, prompt
from experiments.stimulus import TrialStimulus
from experiments.timing import (
    RefreshCheck,
    check_refresh,
    missed_refreshes,
    next_flip,
    stimulus_stats,
    wait_until,
)

N_REFRESH_FLIPS = 40


class SessionAborted(Exception):
    """The participant pressed escape; the current trial is not recorded."""


@dataclass
class TrialResult:
    """What one presented trial gives the session (times in seconds from session start)."""

    onset_s: float
    offset_s: float
    response_onset_s: float
    response: object
    rt_s: float | None
    stats: dict
    frames: list = field(default_factory=list)
    rt_prompt_s: float | None = None


def _window_size(spec: str) -> tuple[bool, tuple[int, int]]:
    if spec == "fullscreen":
        return True, (0, 0)
    w, _, h = spec.lower().partition("x")
    return False, (int(w), int(h))


class Display:
    """A PsychoPy window with timed flips, the keyboard and the mouse.

    Parameters
    ----------
    design : ExperimentDesign
    window : str
        ``fullscreen`` or ``WxH`` pixels.
    log_path : path-like
        PsychoPy's log file (appended).
    inject : bool
        Simulated answers are typed and clicked with ``xdotool`` (the real input path)
        instead of being taken directly.
    """

    def __init__(self, design: ExperimentDesign, window: str, log_path, inject: bool = False):
        from psychopy import core, event, logging, monitors, visual
        from psychopy.hardware import keyboard

        self.core = core
        self.design = design
        self.inject = inject
        self.logfile = logging.LogFile(str(log_path), level=logging.INFO, filemode="a")
        d = design.display
        full, size = _window_size(window)
        # real-time priority where permitted (PsychoPy logs when not), taken before the
        # window so that the GL driver's threads (llvmpipe rasterisers) inherit it
        core.rush(True)
        level = logging.console.level
        logging.console.setLevel(logging.ERROR)  # "no saved calibration": the design has it
        spec = design.monitor  # [display] monitor: a calibrated monitor file, or None
        mon = monitors.Monitor(spec.name if spec else "synergy-lab", width=d["width_cm"],
                               distance=d["distance_cm"], autoLog=False)  # fmt: skip
        if spec is not None:
            spec.geometry(mon)  # the gamma is applied after the window opened (see below)
        kwargs = {"size": size} if not full else {}
        # checkTiming: PsychoPy measures the refresh itself (win.monitorFramePeriod);
        # the session's own check (experiments.timing) still decides and stops on a mismatch
        self.win = visual.Window(fullscr=full, units="pix", monitor=mon, color=d["color"],
                                 allowGUI=False, checkTiming=True, waitBlanking=True,
                                 **kwargs)  # fmt: skip
        logging.flush()  # messages are filtered when flushed
        logging.console.setLevel(level)
        if spec is None:
            mon.setSizePix(list(self.win.size))
        else:  # sizes in degrees from the screen's own pixels per cm; gamma in software
            spec.check_window(self.win.size, full)
            spec.apply(mon)
        lum = d.get("dot_luminance_cd_m2")  # point-light dots: cd/m^2 through the gamma
        self.dot_colour = None if lum is None else (spec.colour(lum, mon),) * 3
        self.kb = keyboard.Keyboard(backend="ptb")
        self.mouse = event.Mouse(win=self.win)
        self.text = visual.TextStim(self.win, text="", height=24, wrapWidth=self.win.size[0] * 0.8)
        self.fixation = visual.TextStim(self.win, text="+", height=40)
        w, h = self.win.size
        s = d["photodiode_size_px"]
        self.diode = self.diode_black = None
        if d["photodiode"]:  # a corner square, white on stimulus frames, for a light sensor
            corner = (-w / 2 + s / 2, -h / 2 + s / 2)
            self.diode, self.diode_black = (
                visual.Rect(self.win, width=s, height=s, pos=corner, fillColor=c, lineWidth=0,
                            autoLog=False)  # fmt: skip
                for c in ("white", "black")
            )
        self.t_zero = core.getTime()
        self.last_flip = self.t_zero
        self.triggers = None  # experiments.triggers.MarkerSender ([triggers]), set by the session
        self.eye = None  # experiments.eyetracking.EyeTracker ([eyetracking]), set by the session
        self.trial_info = (0, "")  # (trial, block) of the trial being presented, for markers
        self.fixation_result = (None, None)  # (tries, ok) of the last gaze-contingent fixation
        self.refresh = self._measure()
        self.D = self.refresh.interval_s
        self.win.monitorFramePeriod = self.D  # live stimuli choose their synthesis step from it
        self.slider = None
        self.choice = None
        self.catch_key: str | None = None

    # -- flips -------------------------------------------------------------------------

    def _measure(self) -> RefreshCheck:
        times = []
        for _ in range(N_REFRESH_FLIPS):
            self.win.flip()
            times.append(self.core.getTime())
        self.last_flip = self.grid_origin = times[-1]
        d = self.design.display
        return check_refresh(times[5:], d["refresh_hz"], d["refresh_tolerance"])

    def predicted_flip(self) -> float:
        origin = None if self.refresh.vsync else self.grid_origin
        return next_flip(self.core.getTime(), self.last_flip, self.D, origin)

    def flip(self, target: float, stimulus: bool = False) -> float:
        """Flip at the refresh ``target`` (paced without vsync); return the flip time."""
        if self.diode is not None:
            (self.diode if stimulus else self.diode_black).draw()
        if not self.refresh.vsync:
            wait_until(target, self.core.getTime)
        marks = self.triggers is not None and self.triggers.queued
        if marks:  # sent right after the buffer swap, time-stamped there (LSL clock)
            self.win.callOnFlip(self.triggers.fire)
        self.win.flip()
        t = self.core.getTime()
        self.last_flip = t
        if marks:
            self.triggers.flipped(t - self.t_zero)
        return t

    def mark(self, kind: str) -> None:
        """Send the marker ``kind`` (onset, offset, block) at the next flip."""
        if self.triggers is not None:
            self.triggers.queue(kind, *self.trial_info)

    def mark_response(self, key_time: float | None) -> None:
        """Send the response marker, time-stamped at the key-down time ``key_time``."""
        if self.triggers is not None and key_time is not None:
            self.triggers.send_at("response", *self.trial_info, key_time, self.t_zero)

    def screen(self, text: str, wait_key: str | None, answer_after_s: float | None) -> None:
        """Show a text screen; wait for ``wait_key`` (typed by xdotool when injecting)."""
        self.text.text = text
        self.text.draw()
        self.flip(self.predicted_flip())
        if wait_key is None:
            return
        self.kb.clearEvents()
        if answer_after_s is not None:
            if not self.inject:
                return
            _xdotool(["sleep", f"{answer_after_s:.3f}", "key", wait_key])
        while True:
            keys = self.kb.getKeys([wait_key, "escape"], waitRelease=True)
            if any(k.name == "escape" for k in keys):
                raise SessionAborted
            if keys:
                return
            self.text.draw()
            self.flip(self.predicted_flip())

    def close(self) -> None:
        from psychopy import logging

        logging.flush()
        self.core.rush(False)
        self.win.close()

    # -- one trial ---------------------------------------------------------------------

    def present(self, trial: int, stim: TrialStimulus, answer: Answer | None,
                target_side: str | None, catch_key: str | None = None) -> TrialResult:  # fmt: skip
        """Run one trial's timeline; ``answer`` is the simulated observer's, if any.

        ``catch_key``: a catch trial's required key (its prompt is the ``[catch]`` text).
        """
        tl = self.design.timeline
        opts = self.design.response_opts
        frames: list[tuple] = []

        def log(t: float, phase: str, content: float | None) -> None:
            iv = t - self.t_zero - frames[-1][2] if frames else None  # first: after a gap
            dropped = 0 if iv is None else missed_refreshes(iv, self.D)
            ms = None if iv is None else iv * 1e3
            frames.append((trial, len(frames), t - self.t_zero, ms, dropped, content, phase))

        if self.dot_colour is not None and hasattr(stim, "dot_colour"):
            stim.dot_colour = self.dot_colour
        stim.prepare(self.win)
        self.trial_info = (trial, self.trial_info[1])
        if self.eye is not None:  # gaze-contingent fixation ([eyetracking])
            from experiments.eyetracking import fixation_check

            self.fixation_result = fixation_check(self, self.eye, trial, log)
        self._timed(lambda: self.fixation.draw(), tl["fixation_s"], "fixation", log)
        respond_now = tl["respond_during_stimulus"]
        keys = list(opts["keys"]) + ([catch_key] if catch_key else [])
        self.catch_key = catch_key
        self.kb.clearEvents()
        # stimulus: refresh k shows content time k * D (DESIGN.md 7)
        target = self.predicted_flip()
        t0, k, flips = target, 0, []
        response, key_time, injected = None, None, False
        live_keys, seen = list(getattr(stim, "interactive_keys", ())), set()
        self.mark("onset")
        while k * self.D < stim.duration_s:
            if live_keys:  # late poll: a key is shown at the next flip (latency < 1.5 D)
                from experiments.live.selftest import poll_keys

                wait_until(target - stim.draw_lead_s, self.core.getTime)
                for name, t_down in poll_keys(self.kb, live_keys, seen):
                    stim.on_key(name, t_down, len(flips))
            stim.draw(len(flips), k * self.D)
            t = self.flip(target, stimulus=True)
            if not flips:
                t0 = t
                if respond_now and answer is not None and self.inject:
                    self._inject(answer, target_side, t0)
                    injected = True
            flips.append(t)
            log(t, "stimulus", k * self.D)
            if respond_now:
                response, key_time = self._poll(keys, stim, len(flips))
                if response is not None:
                    self.mark_response(key_time)  # sent as soon as it is read
                    break
            target = self.predicted_flip()
            k = int(round((target - t0) / self.D))
        self.mark("offset")
        offset = self._timed(lambda: None, tl["blank_s"], "blank", log)
        self.choice = stim if opts["method"] == "mouse" else None  # clicked after the blank
        stats = stimulus_stats([None if f[3] is None else f[3] / 1e3 for f in frames
                                if f[6] == "stimulus"], self.D)  # fmt: skip
        if answer is not None and not self.inject:  # direct: the model's answer and time
            r_onset = t0 if respond_now else self._respond(None, None, True, log, once=True)[2]
            response, key_time = answer.value, r_onset + answer.rt_s
        elif response is None:
            response, key_time, r_onset = self._respond(answer, target_side, injected, log)
            self.mark_response(key_time)  # a direct answer (above) has no key press to mark
        else:
            r_onset = t0
        stim.close()
        self.choice = None
        rt = None if key_time is None else key_time - t0
        rt_prompt = None if key_time is None or respond_now else key_time - r_onset
        if tl["rt_reference"] == "prompt":
            rt = rt_prompt
        if tl["feedback_s"] > 0 and target_side is not None and response is not None:
            self.text.text = "correct" if response == target_side else "wrong"
            self._timed(lambda: self.text.draw(), tl["feedback_s"], "feedback", log)
        return TrialResult(t0 - self.t_zero, offset - self.t_zero, r_onset - self.t_zero,
                           response, rt, stats, frames, rt_prompt)  # fmt: skip

    def _timed(self, draw, duration_s: float, phase: str, log) -> float:
        """Flip ``draw`` for ``duration_s`` (at least one flip); return the first flip time."""
        target = self.predicted_flip()
        first = None
        while first is None or target - first < duration_s - 0.25 * self.D:
            draw()
            t = self.flip(target)
            first = t if first is None else first
            log(t, phase, None)
            target = self.predicted_flip()
        return first

    def _value(self, name: str, keys: list[str]):
        if self.catch_key is not None:
            return name  # a catch trial's answer is the key pressed (scored against its key)
        return key_value(self.design.response, self.design.response_opts, keys.index(name))

    def _poll(self, keys: list[str], stim: TrialStimulus, frame: int):
        """The first answer key since the last poll, and its key-down time.

        Keys are taken once released (``waitRelease=True``): with ``waitRelease=False`` a
        press whose release arrives before the next poll is never reported (PsychoPy
        2026.2.5 marks the same KeyPress released). The time is still the key-down time.
        """
        for key in self.kb.getKeys(keys + ["escape"], waitRelease=True):
            if key.name == "escape":
                raise SessionAborted
            stim.on_key(key.name, key.tDown, frame)
            return self._value(key.name, keys), key.tDown
        return None, None

    def _respond(self, answer: Answer | None, target_side, injected: bool, log,
                 once: bool = False):  # fmt: skip
        """The response window: keys (and the slider); returns value, key time, onset.

        ``once``: show it for one flip only (the answer is taken directly).
        """
        from psychopy import visual

        opts = self.design.response_opts
        catch = self.catch_key
        keys = list(opts["keys"]) + ([catch] if catch else [])
        slider = None
        n = points(opts)
        if opts["method"] in ("slider", "vas"):
            w = self.win.size[0] * 0.6
            vas = opts["method"] == "vas"
            slider = visual.Slider(self.win, ticks=[1, n] if vas else list(range(1, n + 1)),
                                   labels=opts["labels"], granularity=0 if vas else 1,
                                   style="rating", size=(w, 30), pos=(0, -100), units="pix",
                                   labelHeight=18)  # fmt: skip
            self.slider = slider
        choice = self.choice
        if choice is not None:
            self.mouse.clickReset()
        self.text.text = self._prompt()
        if catch:
            self.text.text = self.design.catch["text"]
        if not self.design.timeline["respond_during_stimulus"]:
            self.kb.clearEvents()  # else a key since the onset still counts
        window = self.design.timeline["response_window_s"]
        target = self.predicted_flip()
        onset = None
        while onset is None or self.core.getTime() - onset < window:
            self.text.draw()
            if slider is not None:
                slider.draw()
            if choice is not None:
                choice.draw_last()
            t = self.flip(target)
            log(t, "response", None)
            if onset is None:
                onset = t
                if choice is not None:
                    self.mouse.clickReset()  # press times from here (Mouse.getPressed)
                if once:
                    return None, None, onset
                if answer is not None and not injected:
                    self._inject(answer, target_side, onset)
            value, key_time = self._poll(keys, _NoStimulus(), 0)
            if value is None and slider is not None and slider.getRating() is not None:
                r = float(slider.getRating())
                value, key_time = (round(r, 2) if opts["method"] == "vas" else int(r)), t
            if value is None and choice is not None:
                hit = choice.clicked(self.mouse)
                if hit is not None:
                    names = positions(self.design.response, opts["alternatives"])
                    _, times = self.mouse.getPressed(getTime=True)
                    value, key_time = names[hit], onset + float(times[0])
            if value is not None:
                return value, key_time, onset
            target = self.predicted_flip()
        return None, None, onset

    def _prompt(self) -> str:
        """The design's question (and, with counterbalanced keys, each key's answer)."""
        opts = self.design.response_opts
        mapping = prompt(self.design.response, opts)
        if not opts["question"]:
            return mapping
        cbk = self.design.counterbalance.get("keys", "none")
        return opts["question"] + (f"\n{mapping}" if cbk != "none" else "")

    # -- the simulated observer through the real input path ------------------------------

    def tick_xy(self, value: int) -> tuple[int, int]:
        """Screen pixel of the slider tick ``value`` (for xdotool)."""
        s = self.slider
        frac = (float(value) - 1) / (points(self.design.response_opts) - 1)
        x = s.pos[0] + (frac - 0.5) * s.size[0]
        wx, wy = self.win.winHandle.get_location()
        w, h = self.win.size
        return int(round(wx + w / 2 + x)), int(round(wy + h / 2 - s.pos[1]))

    def _inject(self, answer: Answer, target_side, t_ref: float) -> None:
        """Type (or click) the answer with xdotool at ``t_ref + answer.rt_s``."""
        delay = max(0.0, t_ref + answer.rt_s - self.core.getTime())
        opts = self.design.response_opts
        catch = self.catch_key
        if catch is None and opts["method"] in ("slider", "vas", "mouse"):
            if opts["method"] == "mouse":
                x, y = self.choice_xy(answer.value)
            else:
                x, y = self.tick_xy(answer.value)
            _xdotool(["mousemove", str(x), str(y), "sleep", f"{delay:.4f}", "mousedown", "1",
                      "sleep", "0.05", "mouseup", "1"])  # fmt: skip
            return
        key = answer.value if catch is not None else answer_key(self.design.response, opts,
                                                               answer.value)  # fmt: skip
        _xdotool(["sleep", f"{delay:.4f}", "key", str(key)])

    def choice_xy(self, value) -> tuple[int, int]:
        """Screen pixel of the centre of the stimulus at answer ``value`` (for xdotool)."""
        names = positions(self.design.response, self.design.response_opts["alternatives"])
        x, y = self.choice.centre_px(self.win, names.index(value))
        wx, wy = self.win.winHandle.get_location()
        w, h = self.win.size
        return int(round(wx + w / 2 + x)), int(round(wy + h / 2 - y))


class _NoStimulus:
    def on_key(self, key: str, key_time_s: float, frame: int) -> None:
        """Keys in the response window change no stimulus."""


def _xdotool(args: list[str]) -> None:
    subprocess.Popen(["xdotool", *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
