"""Eye tracking through PsychoPy's ioHub: calibration, gaze-contingent fixation, samples.

A design's ``[eyetracking]`` table::

    [eyetracking]
    device = "mousegaze"        # mousegaze (simulated, ioHub) | eyelink | tobii | gazepoint
    calibrate = "block"         # block: the tracker's setup procedure before each block; never
    calibration = "THREE_POINTS"   # THREE_POINTS | FIVE_POINTS | NINE_POINTS | THIRTEEN_POINTS
    sampling_rate = 50          # Hz, the tracker's runtime setting
    fixation_radius_deg = 2.0   # gaze within R degrees of the cross ...
    fixation_ms = 300           # ... for T ms starts the trial;
    fixation_timeout_s = 2.0    # else, after this long, the fixation is shown again,
    max_tries = 3               # at most this often (then the trial runs, fixation_ok = 0)
    settings = {}               # more ioHub device settings (e.g. model_name, serial_number)

:class:`EyeTracker` starts the ioHub server with the device (``launchHubServer`` with the
experiment's window), records while the session runs and drains the tracker's events
after each trial into the dataset's ``sourcedata/sub-P/ses-S/eyetrack/`` (BIDS has no
suffix for these: the ``bids`` layout lists ``sourcedata/`` as not validated):
``<stem>_gaze.tsv.gz`` (every sample: session-clock time, trial, gaze in window pixels
from the centre, y up, pupil) and ``<stem>_gazeevents.tsv`` (fixations, saccades,
blinks from the tracker; calibrations and fixation-check tries from the session).
ioHub's time base is PsychoPy's clock, the session clock of the trial and frames files.
"""

from __future__ import annotations

import gzip
import math
import os
from pathlib import Path

from synergy_core import SynergyError
from synergy_core.config import RangeError, check

KEYS = {"device", "calibrate", "calibration", "sampling_rate", "fixation_radius_deg",
        "fixation_ms", "fixation_timeout_s", "max_tries", "settings"}  # fmt: skip
#: Design device name -> ioHub device class path.
DEVICES = {
    "mousegaze": "eyetracker.hw.mouse.EyeTracker",
    "eyelink": "eyetracker.hw.sr_research.eyelink.EyeTracker",
    "tobii": "eyetracker.hw.tobii.EyeTracker",
    "gazepoint": "eyetracker.hw.gazepoint.gp3.EyeTracker",
}
CALIBRATIONS = ("THREE_POINTS", "FIVE_POINTS", "NINE_POINTS", "THIRTEEN_POINTS")
#: Key -> (default, lowest, highest, lowest excluded, integer).
NUMBERS = {
    "sampling_rate": (50, 1, 10000, False, True),
    "fixation_radius_deg": (2.0, 0.0, 45.0, True, False),
    "fixation_ms": (300.0, 0.0, 60000.0, False, False),
    "fixation_timeout_s": (2.0, 0.0, 600.0, True, False),
    "max_tries": (3, 1, 100, False, True),
}
SAMPLE_COLUMNS = ("time_s", "trial", "gaze_x_px", "gaze_y_px", "pupil", "status")
EVENT_COLUMNS = ("time_s", "trial", "event", "duration_s", "gaze_x_px", "gaze_y_px", "detail")
SAMPLE_TYPES = ("MonocularEyeSampleEvent", "BinocularEyeSampleEvent")


class EyeTrackingError(SynergyError, RuntimeError):
    """The eye tracker cannot be started or calibrated (the message says which)."""


def check_eyetracking(path: Path, raw: dict | None) -> dict:
    """The validated ``[eyetracking]`` table, defaults filled in ({} when absent).

    Raises
    ------
    experiments.design.DesignError
        Naming the file and the key.
    """
    from experiments.design import fail

    if raw is None:
        return {}
    e = dict(raw)
    device = e.get("device")
    if device not in DEVICES:
        fail(path, "eyetracking.device", f"{device!r}: use one of {', '.join(DEVICES)}")
    out = {"device": device}
    for key, values in (("calibrate", ("block", "never")), ("calibration", CALIBRATIONS)):
        value = e.get(key, values[0])
        if value not in values:
            fail(path, f"eyetracking.{key}", f"{value!r}: use one of {', '.join(values)}")
        out[key] = value
    for key, (default, lo, hi, lo_open, integer) in NUMBERS.items():
        value = e.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            fail(path, f"eyetracking.{key}", f"must be a number, got {value!r}")
        try:
            out[key] = check(value, "", lo, hi, lo_open=lo_open, integer=integer)
        except RangeError as err:
            fail(path, f"eyetracking.{key}", str(err).strip())
    settings = e.get("settings", {})
    if not isinstance(settings, dict):
        fail(path, "eyetracking.settings", "must be a table of ioHub device settings")
    out["settings"] = settings
    return out


def device_config(spec: dict) -> dict:
    """The ioHub device configuration of a validated ``[eyetracking]`` table."""
    rate = int(spec["sampling_rate"])
    cfg = {
        "name": "tracker",
        "runtime_settings": {"sampling_rate": rate},
        # samples are drained after each trial: ioHub's largest buffer (8192 events)
        "event_buffer_length": 8192,
        "calibration": {"type": spec["calibration"], "auto_pace": True,
                        "target_duration": 1.0, "target_delay": 0.5},  # fmt: skip
    }
    if spec["device"] == "mousegaze":
        cfg["controls"] = {"move": [], "blink": ["LEFT_BUTTON", "RIGHT_BUTTON"],
                           "saccade_threshold": 0.5}  # fmt: skip
    for key, value in spec["settings"].items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            cfg[key] = cfg[key] | value
        else:
            cfg[key] = value
    return {DEVICES[spec["device"]]: cfg}


def _gaze(ev) -> tuple[float, float]:
    for prefix in ("", "right_", "left_"):
        x = getattr(ev, f"{prefix}gaze_x", None)
        if x is not None:
            return float(x), float(getattr(ev, f"{prefix}gaze_y"))
    return math.nan, math.nan


def _cell(v) -> str:
    from experiments.bids import format_value

    return format_value(v)


class EyeTracker:
    """An ioHub eye tracker for one session, its samples and events on disk.

    Parameters
    ----------
    spec : dict
        The validated ``[eyetracking]`` table.
    win : psychopy.visual.Window
    folder : Path
        ``sourcedata/sub-P/ses-S/eyetrack`` of the dataset (created).
    stem : str
        File name stem, ``sub-P_ses-S_task-T``.
    t_zero : float
        Session start on PsychoPy's clock (times in the files are from it).
    """

    def __init__(self, spec: dict, win, folder: Path, stem: str, t_zero: float,
                 done: set | None = None):  # fmt: skip
        from psychopy.iohub import launchHubServer

        self.spec, self.win, self.t_zero = spec, win, t_zero
        folder.mkdir(parents=True, exist_ok=True)
        self.samples_path = folder / f"{stem}_gaze.tsv.gz"
        self.events_path = folder / f"{stem}_gazeevents.tsv"
        if done is not None:  # resuming: the unfinished trial's rows go (it runs again)
            keep_trials(self.samples_path, done)
            keep_trials(self.events_path, done)
        try:
            self.io = launchHubServer(window=win, **device_config(spec))
        except Exception as err:  # ioHub reports device failures as many types
            raise EyeTrackingError(f"[eyetracking] device {spec['device']!r}: ioHub could "
                                   f"not start it ({err})") from None  # fmt: skip
        self.tracker = self.io.getDevice("tracker")
        if self.tracker is None or not hasattr(self.tracker, "setRecordingState"):
            self.io.quit()
            raise EyeTrackingError(f"[eyetracking] device {spec['device']!r}: ioHub started "
                                   "without it (its settings were refused, or its PsychoPy "
                                   "plugin is not installed)")  # fmt: skip
        new = not self.events_path.exists()
        self._events = open(self.events_path, "a", encoding="utf-8", newline="\n")  # noqa: SIM115
        if new:
            self._write_events(["\t".join(EVENT_COLUMNS)])
        if not self.samples_path.exists():
            self._append_samples(["\t".join(SAMPLE_COLUMNS)])
        self.pending: list[str] = []
        self.n_samples = 0
        self.tracker.setRecordingState(True)

    # -- files ---------------------------------------------------------------------

    def _write_events(self, lines: list[str]) -> None:
        self._events.write("".join(ln + "\n" for ln in lines))
        self._events.flush()
        os.fsync(self._events.fileno())

    def _append_samples(self, lines: list[str]) -> None:
        """A gzip member per call (a multi-member gzip reads as one file)."""
        with open(self.samples_path, "ab") as f:
            f.write(gzip.compress("".join(ln + "\n" for ln in lines).encode()))
            f.flush()
            os.fsync(f.fileno())

    def note(self, trial: int, event: str, t: float, detail: str = "",
             duration: float | None = None, gaze=(None, None)) -> None:  # fmt: skip
        """Record a session event (calibration, fixation try) at session-clock time ``t``."""
        row = [t - self.t_zero, trial, event, duration, gaze[0], gaze[1], detail]
        self.pending.append("\t".join(_cell(v) for v in row))

    def drain(self, trial: int) -> int:
        """Write the tracker's samples and events since the last drain; return the samples."""
        samples = []
        for ev in self.tracker.getEvents():
            kind = type(ev).__name__.removesuffix("NT")
            x, y = _gaze(ev)
            t = float(ev.time) - self.t_zero
            if kind in SAMPLE_TYPES:
                pupil = getattr(ev, "pupil_measure1", getattr(ev, "right_pupil_measure1", None))
                row = [t, trial, x, y, pupil, getattr(ev, "status", None)]
                samples.append("\t".join(_cell(v) for v in row))
            else:
                dur = getattr(ev, "duration", None)
                row = [t, trial, kind.removesuffix("Event"), dur, x, y, ""]
                self.pending.append("\t".join(_cell(v) for v in row))
        if samples:
            self._append_samples(samples)
        if self.pending:
            self._write_events(self.pending)
            self.pending = []
        self.n_samples += len(samples)
        return len(samples)

    # -- calibration and fixation --------------------------------------------------------

    def calibrate(self, trial: int, clock, press_space: bool = False) -> None:
        """The tracker's setup procedure (PsychoPy's ``EyetrackerCalibration``).

        ``press_space``: a simulated participant; xdotool presses the space bar that the
        procedure's start and end screens wait for.
        """
        import subprocess

        from psychopy import visual
        from psychopy.hardware.eyetracker import EyetrackerCalibration

        self.tracker.setRecordingState(False)
        start = clock()
        target = visual.TargetStim(self.win, radius=20, innerRadius=5, lineWidth=2,
                                   fillColor="grey", borderColor="white",
                                   innerFillColor="green", innerBorderColor="black",
                                   units="pix")  # fmt: skip
        calib = EyetrackerCalibration(self.win, self.tracker, target, units="pix",
                                      colorSpace="rgb", progressMode="time", targetDur=1.0,
                                      targetLayout=self.spec["calibration"],
                                      randomisePos=False, targetDelay=0.5)  # fmt: skip
        keys = None
        if press_space:
            keys = subprocess.Popen(["xdotool", "key", "--repeat", "600", "--delay", "500",
                                     "space"], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)  # fmt: skip
        try:
            calib.run()
        finally:
            if keys is not None:
                keys.terminate()
                keys.wait()
        result = calib.last
        # the procedure drew in ioHub's own window: make the session's window current again
        self.win.winHandle.switch_to()
        visual.globalVars.currWindow = None
        self.win._setCurrent()
        self.note(trial, "calibration", start, str(result), clock() - start)
        self.tracker.setRecordingState(True)
        if isinstance(result, dict) and result.get("RESULT") == "CALIBRATION_ABORTED":
            from experiments.presentation import SessionAborted

            self.drain(trial)
            raise SessionAborted
        if not (isinstance(result, dict) and result.get("RESULT") == "CALIBRATION_OK"):
            raise EyeTrackingError(f"[eyetracking] device {self.spec['device']!r}: the "
                                   f"calibration failed ({result})")  # fmt: skip

    def gaze(self) -> tuple[float, float] | None:
        """The last gaze position (window pixels from the centre), None without one."""
        pos = self.tracker.getLastGazePosition()
        if pos is None or not isinstance(pos, list | tuple) or len(pos) < 2:
            return None
        return float(pos[0]), float(pos[1])

    def sidecar(self) -> dict:
        return {"device": self.spec["device"], "iohub_device": DEVICES[self.spec["device"]],
                **{k: self.spec[k] for k in ("calibrate", "calibration", "sampling_rate",
                   "fixation_radius_deg", "fixation_ms", "fixation_timeout_s", "max_tries")},
                "samples": self.samples_path.name, "events": self.events_path.name,
                "gaze_units": "window pixels from the centre, y up",
                "time": "s from the session start (the trial file's clock)"}  # fmt: skip

    def close(self, trial: int = 0) -> None:
        try:
            self.tracker.setRecordingState(False)
            self.drain(trial)
        finally:
            self._events.close()
            self.io.quit()


def _whole_members(data: bytes) -> bytes:
    """The text of the complete gzip members of ``data`` (a member cut by a kill: none)."""
    import zlib

    out = b""
    while data:
        member = zlib.decompressobj(wbits=31)
        try:
            text = member.decompress(data)
        except zlib.error:
            break
        if not member.eof:
            break
        out += text
        data = member.unused_data
    return out


def keep_trials(path: Path, done: set) -> None:
    """Keep the header and the rows of trials in ``done`` (column 2) of a gaze file.

    Rows of an unfinished trial and a line cut by a kill are dropped; the file is
    rewritten atomically (gzip stays gzip). Nothing happens when ``path`` does not exist.
    """
    from synergy_core.atomic import atomic_path

    if not path.exists():
        return
    gz = path.suffix == ".gz"
    raw = _whole_members(path.read_bytes()) if gz else path.read_bytes()
    lines = raw.decode(errors="replace").split("\n")
    lines = lines[:-1]  # the last piece has no newline: empty, or cut
    width = len(lines[0].split("\t")) if lines else 0
    keep = lines[:1] + [ln for ln in lines[1:]
                        if len(ln.split("\t")) == width and ln.split("\t")[1] in done]  # fmt: skip
    text = "".join(ln + "\n" for ln in keep).encode()
    with atomic_path(path) as tmp:
        tmp.write_bytes(gzip.compress(text) if gz else text)


def fixation_check(display, eye: EyeTracker, trial: int, log) -> tuple[int, bool]:
    """Show the cross until the gaze stays within R deg for T ms; repeat up to max tries.

    Each try lasts at most ``fixation_timeout_s``; a failed try is followed by the next
    (the cross shown again). Returns (tries, ok); every flip is logged as phase
    ``fixation_check``.
    """
    from experiments.live.draw import pixels_per_degree

    spec = eye.spec
    radius = spec["fixation_radius_deg"] * pixels_per_degree(display.win)
    need = spec["fixation_ms"] / 1e3
    for attempt in range(1, int(spec["max_tries"]) + 1):
        began, inside_since, gaze = None, None, None
        while True:
            display.fixation.draw()
            t = display.flip(display.predicted_flip())
            if display.kb.getKeys(["escape"], waitRelease=True):
                from experiments.presentation import SessionAborted

                raise SessionAborted
            log(t, "fixation_check", None)
            began = t if began is None else began
            gaze = eye.gaze()
            inside = gaze is not None and math.hypot(*gaze) <= radius
            inside_since = (inside_since or t) if inside else None
            if inside and t - inside_since >= need:
                eye.note(trial, "fixation_ok", began, f"try {attempt}", t - began, gaze)
                return attempt, True
            if t - began >= spec["fixation_timeout_s"]:
                break
        eye.note(trial, "fixation_failed", began, f"try {attempt}", t - began,
                 gaze or (None, None))  # fmt: skip
    return int(spec["max_tries"]), False
