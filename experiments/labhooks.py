"""The lab devices of a session: event markers, the eye tracker, the monitor record.

:class:`LabHooks` is what ``Session.run`` calls around each trial when the design has a
``[triggers]`` or ``[eyetracking]`` table: it opens the marker sender
(``experiments.triggers``) and the ioHub eye tracker (``experiments.eyetracking``) on the
session's ``Display``, queues the block-start marker and runs the calibration before each
block, writes the trial's markers to the events file and the tracker's samples to
``sourcedata/`` before the trial row is committed, and gives the sidecar its entries.
"""

from __future__ import annotations

from pathlib import Path

#: Trial columns added by an eye-tracked design.
EYE_COLUMNS = ("fixation_tries", "fixation_ok")


#: Eye tracker -> the PsychoPy plugin (import name, pip name) its ioHub device needs.
PLUGINS = {
    "eyelink": ("psychopy_eyetracker_sr_research", "psychopy-eyetracker-sr-research"),
    "tobii": ("psychopy_eyetracker_tobii", "psychopy-eyetracker-tobii"),
    "gazepoint": ("psychopy_eyetracker_gazepoint", "psychopy-eyetracker-gazepoint"),
}


def check_devices(design) -> None:
    """Before the window opens: the eye tracker's plugin is installed, a port node exists.

    Raises
    ------
    experiments.eyetracking.EyeTrackingError, experiments.triggers.TriggerError
        One line naming the design key and what is missing.
    """
    import importlib.util

    eye = design.eyetracking
    if eye and eye["device"] in PLUGINS:
        module, package = PLUGINS[eye["device"]]
        if importlib.util.find_spec(module) is None:
            from experiments.eyetracking import EyeTrackingError

            raise EyeTrackingError(f"{design.path}: [eyetracking] device {eye['device']!r} "
                                   f"needs PsychoPy's plugin: pip install {package}")  # fmt: skip
    t = design.triggers
    node = {"parallel": t.get("address"), "serial": t.get("port")}.get(t.get("backend"))
    if isinstance(node, str) and node.startswith("/") and not Path(node).exists():
        from experiments.triggers import TriggerError

        key = "address" if t["backend"] == "parallel" else "port"
        raise TriggerError(f"{design.path}: [triggers] {key} {node!r}: no such device")


def describe(design) -> list[str]:
    """Lines ``synergy experiment check`` prints about the design's lab tables."""
    out = []
    t, e, m = design.triggers, design.eyetracking, design.monitor
    if t:
        codes = ", ".join(f"{k} {v}" for k, v in t["codes"].items())
        where = {"lsl": f"LSL stream {t['stream_name']!r}", "parallel": f"parallel port "
                 f"{t['address']!r}", "serial": f"serial port {t['port']!r}",
                 "none": "events file only"}[t["backend"]]  # fmt: skip
        out.append(f"markers: {where} (codes {codes})")
    if e:
        when = "before each block" if e["calibrate"] == "block" else "never"
        out.append(f"eye tracking: {e['device']}, calibration {when}, fixation within "
                   f"{e['fixation_radius_deg']:g} deg for {e['fixation_ms']:g} ms, "
                   f"{e['max_tries']} tries")  # fmt: skip
    if m is not None:
        kind = "fitted to the measured table" if m.table else "given"
        out.append(f"monitor: {m.name} ({m.path.name}), {m.width_cm:g} cm at {m.distance_cm:g}"
                   f" cm, {m.resolution[0]}x{m.resolution[1]}, gamma {m.gamma:.2f} ({kind}), "
                   f"{m.luminance_min:g}-{m.luminance_max:g} cd/m^2")  # fmt: skip
    return out


def columns(design) -> list[str]:
    """Trial TSV columns the design's lab tables add."""
    return list(EYE_COLUMNS) if design.eyetracking else []


class LabHooks:
    """Markers, eye tracker and their files for one run of a session.

    Parameters
    ----------
    session : experiments.session.Session
    display : experiments.presentation.Display
    """

    def __init__(self, session, display):
        self.session, self.display = session, display
        design = session.design
        paths = session.paths
        self.events = None
        self.block = None
        done = {row["trial"] for row in session.completed}
        if design.triggers:
            from experiments.triggers import EventsFile, MarkerSender

            display.triggers = MarkerSender(design.triggers, display.core.getTime)
            self.events = EventsFile(paths.folder, paths.stem, done if session.resume else None,
                                     durable=session.durable)  # fmt: skip
            self.events.write_sidecar(display.triggers.sidecar(display.t_zero))
        if design.eyetracking:
            from experiments.eyetracking import EyeTracker

            root = Path(paths.folder).parent.parent.parent  # the dataset (sub-P/ses-S/beh)
            sub, ses = Path(paths.folder).parent.parent.name, Path(paths.folder).parent.name
            folder = root / "sourcedata" / sub / ses / "eyetrack"
            display.eye = EyeTracker(design.eyetracking, display.win, folder, paths.stem,
                                     display.t_zero, done if session.resume else None)  # fmt: skip
        if display.triggers is not None:
            display.triggers.wait_for_consumer()

    def sidecar(self) -> dict:
        """Entries of the beh sidecar's ``Display`` and top level."""
        d = self.display
        out = {}
        if d.dot_colour is not None:
            out["dot_luminance_cd_m2"] = d.design.display["dot_luminance_cd_m2"]
            out["dot_colour_rgb"] = list(d.dot_colour)
        if d.triggers is not None:
            out["Triggers"] = d.triggers.sidecar(d.t_zero) | {"events": self.events.path.name}
        if d.eye is not None:
            out["EyeTracking"] = d.eye.sidecar()
        return out

    def before_trial(self, plan) -> None:
        """Block start: the marker at the next flip, the calibration (``calibrate = block``)."""
        d = self.display
        trial = plan.trial
        d.trial_info = (trial.index, trial.block)
        if trial.block == self.block:
            return
        self.block = trial.block
        if d.eye is not None and d.eye.spec["calibrate"] == "block":
            d.eye.calibrate(trial.index, d.core.getTime, press_space=self.session.observer
                            is not None)  # fmt: skip
            d.last_flip = d.core.getTime()
        d.mark("block")

    def after_trial(self, plan) -> dict:
        """Write the trial's markers and gaze data; the extra trial columns."""
        d = self.display
        if self.events is not None:
            self.events.write(d.triggers.take())
        extras = {}
        if d.eye is not None:
            d.eye.drain(plan.trial.index)
            tries, ok = d.fixation_result
            extras = {"fixation_tries": tries, "fixation_ok": ok}
        return extras

    def close(self) -> None:
        d = self.display
        try:
            if d.eye is not None:
                d.eye.close()
        finally:
            if d.triggers is not None:
                d.triggers.close()
            if self.events is not None:
                self.events.close()
