"""What a session records besides its trial rows: sidecars, one clock, the wide CSV, the lock.

:class:`SessionRecord` is a part of :class:`experiments.session.Session` (a mixin): the
BIDS sidecars (columns by name, task metadata, design, software, display, monitor,
session state), the session clock kept across resumed runs, PsychoPy's wide CSV and the
one-writer lock.
"""

from __future__ import annotations

import datetime
import functools
import json
import platform

import numpy as np

from experiments import catch as catch_trials
from experiments import counterbalance as cb
from experiments import responses
from experiments.bids import check_target, format_value, write_sidecar
from experiments.widecsv import row_end


@functools.cache
def software_versions() -> dict:
    """Versions for the sidecar (PsychoPy's from its metadata: no import needed)."""
    from importlib.metadata import version

    import synergy_core

    return {"synergy-lab": synergy_core.__version__, "psychopy": version("psychopy"),
            "python": platform.python_version(), "numpy": np.__version__}  # fmt: skip


class SessionRecord:
    """Sidecars, clock, wide CSV and lock of a :class:`~experiments.session.Session`."""

    def acquire(self) -> None:
        """Become the session's only writer (its folder and lock file are created).

        Raises
        ------
        experiments.sessionlock.SessionLockedError
            Another live process writes it (the message names its pid).
        """
        if self.lock.held:
            return
        self.lock.acquire()
        try:
            check_target(self.paths, self.resume)  # it may have changed since the check
        except BaseException:
            self.lock.release()
            raise

    def close(self) -> None:
        """Close the files and drop the lock."""
        if self.writer is not None:
            self.writer.close()
        self.lock.release()

    def _previous(self) -> dict:
        if not self.paths.sidecar.exists():
            return {}
        try:
            return json.loads(self.paths.sidecar.read_text())
        except (OSError, json.JSONDecodeError):
            return {}  # a sidecar is always renamed into place; a foreign one is replaced

    def sidecar(self, display: dict, completed: bool) -> None:
        """Write the trial and frame sidecars (BIDS: columns by name, task metadata)."""
        previous = self._previous().get("Session", {})
        started = previous.get("started")
        now = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        resumed = previous.get("resumed", [])
        if self.completed and not completed and started:
            resumed = resumed + [now]
        if self.observer is not None and self.stimset is not None:
            for row in self.stimset.rows:
                self.observer.stimulus_effect(row["path"])
        elif self.observer is not None:
            for plan in self.plans:
                self.observer.stimulus_effect(plan.stimulus.get("path", ""))
        d = self.design
        versions = software_versions()
        top = {
            "TaskName": d.name,
            "TaskDescription": d.title,
            "Instructions": d.instructions["text"] or d.title,
            "SoftwareVersions": ", ".join(f"{k} {v}" for k, v in versions.items()),
            "Software": versions,
            "Design": {
                "name": d.name, "file": d.path.name, "sha256": d.sha256,
                "factors": {k: list(v) for k, v in d.factors.items()},
                "response": d.response,
                "order_seed": d.order_seed(self.participant, self.session),
                "n_trials": len(self.plans),
                # the target condition ({factor: level}) of forced-choice and yes/no
                # designs, which the trial rows do not show (their column holds the foil)
                **({"target": dict(d.response_opts["target"])}
                   if d.response_opts.get("target") else {}),
            },  # fmt: skip
            "Stimuli": {"manifest": str(self.stimset.manifest) if self.stimset else None},
            "Display": display,
            "Monitor": {"width_cm": d.display["width_cm"], "distance_cm": d.display["distance_cm"],
                        "refresh_hz": d.display["refresh_hz"],
                        "stimulus_height_deg": d.display["stimulus_height_deg"]},  # fmt: skip
            "Session": {"started": started or now, "resumed": resumed, "completed": completed,
                        "clock_origin_unix": self.clock_origin,
                        "participant_info": self.participant_info},  # fmt: skip
            "SimulatedObserver": None if self.observer is None else self.observer.sidecar(),
        }
        opts = d.response_opts
        top["Design"]["response_options"] = {  # what the response column's values mean
            "keys": list(opts["keys"]), "method": opts["method"],
            **({"points": responses.points(opts), "labels": list(opts["labels"])}
               if d.response == "rating" else {}),
            **({"alternatives": opts["alternatives"]} if d.response == "nafc" else {}),
            "rt_reference": d.timeline["rt_reference"],
        }  # fmt: skip
        if self.assignment is not None:
            top["Counterbalance"] = self.assignment.sidecar(d.counterbalance)
        if d.catch:
            top["Catch"] = dict(d.catch)
        # descriptions of the design modules' columns (under their column names)
        descriptions = responses.DESCRIPTIONS | catch_trials.DESCRIPTIONS | cb.DESCRIPTIONS
        descriptions["stimuli_by_position"] = (
            "nafc: the stimulus files from the left (position 1 first), joined by ';'", None)
        for c in self.columns:
            if c in descriptions:
                desc, units = descriptions[c]
                top[c] = {"Description": desc} | ({"Units": units} if units else {})
        write_sidecar(self.paths, self.columns, d.factors, top)

    def _clock(self, wall_at_zero: float) -> float:
        """Seconds to add to this run's times so that a resumed session keeps one clock.

        The session's clock starts at its first run (``clock_origin_unix``); a resumed run
        continues it (wall-clock time since then, never before the last recorded trial).
        """
        last = max((t for t in map(row_end, self.completed) if t is not None), default=None)
        if self.clock_origin is None:
            if last is None:
                self.clock_origin = wall_at_zero
                return 0.0
            self.clock_origin = wall_at_zero - (last + 1.0)  # a session of an older version
        shift = wall_at_zero - self.clock_origin
        return shift if last is None else max(shift, last + 1e-3)

    def _open_wide(self, frame_rate: float | None) -> None:
        """The PsychoPy wide CSV, rebuilt from the trials already recorded."""
        from experiments.widecsv import WideCSV

        date = datetime.datetime.now().strftime("%Y-%m-%d_%Hh%M.%S")
        self.wide = WideCSV(self.paths.wide_csv, self.design.name,
                            {"date": date, "psychopyVersion": software_versions()["psychopy"],
                             "frameRate": frame_rate})  # fmt: skip
        for row in self.completed:
            self.wide.add(row, row_end(row))

    def _wide_row(self, row: dict, save: bool) -> None:
        text = {c: format_value(row.get(c)) for c in self.columns}
        self.wide.add(text, row_end(text))
        if save:
            self.wide.save()
