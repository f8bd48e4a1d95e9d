"""Session files in the BIDS behavioural layout, written so that no answered trial is lost.

``DIR`` (``--out``) is a BIDS dataset (:mod:`experiments.bids_dataset`: description,
participants, ``.bidsignore``). ``DIR/sub-<id>/ses-<n>/beh/sub-<id>_ses-<n>_task-<task>_`` +
``beh.tsv`` (one row per trial), ``beh.json`` (sidecar: the columns described under their
names, task metadata, design, software, display, simulated observer), ``frames.tsv`` +
``frames.json`` (every flip of every trial), ``log.txt`` (PsychoPy's log, appended on
resume) and ``psychopy.csv`` (the session as PsychoPy's ``ExperimentHandler`` writes it,
:mod:`experiments.widecsv`); BIDS has no suffix for the last four, so ``.bidsignore``
lists them. Each trial's frame rows and then its trial row are appended, flushed and
fsync'd when the trial ends, so a session killed at any moment (SIGKILL included) keeps
every finished trial; the trial row is the commit mark. A session folder that holds a
trial file is never overwritten: it is resumed (``resume=True``) or refused, and one
process at a time writes it (:mod:`experiments.sessionlock`).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from synergy_core import SynergyError
from synergy_core.atomic import atomic_path

COLUMNS = (
    "participant", "session", "block", "trial", "task", "stimulus", "stimulus_sha256",
    "onset_s", "offset_s", "response", "rt_s", "correct", "n_frames", "n_dropped",
    "frame_interval_ms_mean", "frame_interval_ms_max",
)  # fmt: skip
FRAME_COLUMNS = ("trial", "frame", "flip_s", "interval_ms", "dropped", "content_time_s", "phase")
DESCRIPTIONS = {
    "participant": ("Participant label (BIDS sub-<label>)", None),
    "session": ("Session label (BIDS ses-<label>)", None),
    "block": ("Block name; 'practice' for practice trials", None),
    "trial": ("1-based index of the trial in the session's full order (practice included)", None),
    "task": ("Task label (the design's experiment.name)", None),
    "stimulus": ("Stimulus file, relative to its manifest (2AFC: the foil)", None),
    "stimulus_sha256": ("SHA-256 of the stimulus file, as checked before the session", None),
    "onset_s": ("Flip time of the stimulus's first frame, from the session start", "s"),
    "offset_s": ("Flip time of the first frame after the stimulus, from the session start", "s"),
    "response": ("Answer: rating 1..7, left/right (2AFC: first/second in time when "
                 "sequential), yes/no; n/a when none came in the response window", None),
    "rt_s": ("Reaction time from the stimulus onset flip (keyboard 'ptb' key-down time)", "s"),
    "correct": ("1 if the answer was correct, 0 if not; n/a for ratings", None),
    "n_frames": ("Stimulus frames flipped between onset and offset", None),
    "n_dropped": ("Refreshes missed during the stimulus: for each flip more than 1.5 refresh "
                  "intervals after the previous one, round(interval / D) - 1", None),
    "frame_interval_ms_mean": ("Mean interval between stimulus flips", "ms"),
    "frame_interval_ms_max": ("Largest interval between stimulus flips", "ms"),
    "trial_type": ("practice or main", None),
    "response_onset_s": ("Flip time at which responses were first accepted", "s"),
    "target_stimulus": ("2AFC / staircase: the target stimulus file", None),
    "target_sha256": ("SHA-256 of the target stimulus file", None),
    "target_side": ("2AFC: where the target was (left/right; first/second = left/right)", None),
    "staircase_intensity": ("Level of the staircase factor the staircase asked for", None),
    "answered_by": ("human, or simulated (direct) / simulated-xdotool (injected input)", None),
    "fixation_tries": ("[eyetracking]: tries of the gaze-contingent fixation check", None),
    "fixation_ok": ("[eyetracking]: 1 if the gaze held the cross, 0 if every try failed", None),
}  # fmt: skip
_LABEL = re.compile(r"[A-Za-z0-9]+")  # matched whole (fullmatch: no newline)


class SessionError(SynergyError, RuntimeError):
    """A session cannot start or resume (the message says why and names the path)."""


def check_label(kind: str, label: str) -> str:
    """A BIDS label: letters and digits only (no path characters)."""
    if not _LABEL.fullmatch(str(label)):
        raise SessionError(
            f"--{kind} {label!r}: a BIDS label has letters and digits only (no '/', '-', '_', '.')"
        )
    return str(label)


@dataclass(frozen=True)
class SessionPaths:
    """Paths of one session's files."""

    folder: Path
    stem: str

    @classmethod
    def of(cls, out: str | Path, participant: str, session: str, task: str) -> SessionPaths:
        p, s = check_label("participant", participant), check_label("session", session)
        folder = Path(out) / f"sub-{p}" / f"ses-{s}" / "beh"
        return cls(folder, f"sub-{p}_ses-{s}_task-{check_label('task', task)}")

    @property
    def root(self) -> Path:
        """The BIDS dataset root (``--out``)."""
        return self.folder.parent.parent.parent

    @property
    def lock(self) -> Path:
        """The session's lock file (a dot file: BIDS tools skip it)."""
        return self.folder / f".{self.stem}.lock"

    @property
    def frames_sidecar(self) -> Path:
        return self.folder / f"{self.stem}_frames.json"

    @property
    def wide_csv(self) -> Path:
        return self.folder / f"{self.stem}_psychopy.csv"

    @property
    def trials(self) -> Path:
        return self.folder / f"{self.stem}_beh.tsv"

    @property
    def sidecar(self) -> Path:
        return self.folder / f"{self.stem}_beh.json"

    @property
    def frames(self) -> Path:
        return self.folder / f"{self.stem}_frames.tsv"

    @property
    def log(self) -> Path:
        return self.folder / f"{self.stem}_log.txt"


def check_target(paths: SessionPaths, resume: bool) -> bool:
    """Refuse to overwrite a session, or to resume none; return whether it exists."""
    exists = paths.trials.exists()
    if exists and not resume:
        raise SessionError(
            f"{paths.trials} already holds this session; use --resume to continue it, "
            "or another --session / --out"
        )
    if resume and not exists:
        raise SessionError(f"--resume: no session to resume at {paths.trials}")
    return exists


def format_value(value) -> str:
    """A TSV cell: 'n/a' for missing, 1/0 for booleans, 6 decimals for floats."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return f"{value:.6f}"
    return str(value).replace("\t", " ").replace("\n", " ")


def _complete_lines(path: Path) -> tuple[list[str], int]:
    """Lines of ``path`` up to its last newline, and the byte length they take."""
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    return data[:end].decode().splitlines(), end


class SessionWriter:
    """Appends trial and frame rows, each trial flushed and fsync'd as it ends.

    Parameters
    ----------
    paths : SessionPaths
    columns : sequence of str
        Trial TSV columns (``COLUMNS`` + design factors + extras).
    resume : bool
        Continue the session in ``paths`` (it must exist); else it must not exist.
    durable : bool
        fsync after each trial (True for every real session; simulations may skip it).

    Attributes
    ----------
    completed : list of dict
        Rows (column -> text) already in the trial file when resuming.
    """

    def __init__(self, paths: SessionPaths, columns: list[str], resume: bool = False,
                 durable: bool = True):  # fmt: skip
        self.paths = paths
        self.durable = durable
        self.columns = list(columns)
        self.completed: list[dict] = []
        exists = check_target(paths, resume)
        if resume:
            self._recover()
        else:
            paths.folder.mkdir(parents=True, exist_ok=True)
        self._trials = open(paths.trials, "a", encoding="utf-8", newline="\n")  # noqa: SIM115
        self._frames = open(paths.frames, "a", encoding="utf-8", newline="\n")  # noqa: SIM115
        if not exists:
            self._append(self._trials, ["\t".join(self.columns)])
            self._append(self._frames, ["\t".join(FRAME_COLUMNS)])

    def _recover(self) -> None:
        """Read the finished trials; cut a half-written last line and stale frame rows."""
        lines, end = _complete_lines(self.paths.trials)
        if not lines or lines[0].split("\t") != self.columns:
            raise SessionError(
                f"{self.paths.trials}: its columns are not this design's; it cannot be resumed"
            )
        self.completed = [dict(zip(self.columns, ln.split("\t"), strict=False)) for ln in lines[1:]]
        with open(self.paths.trials, "r+b") as f:
            f.truncate(end)
        done = {row["trial"] for row in self.completed}
        if self.paths.frames.exists():
            # frame rows precede their trial row: rows of an unfinished trial are a tail,
            # cut in place (the file is appended to, never replaced)
            data = self.paths.frames.read_bytes()
            end = pos = data.find(b"\n") + 1
            while (nl := data.find(b"\n", pos)) >= 0:
                if data[pos:nl].split(b"\t", 1)[0].decode() in done:
                    end = nl + 1
                pos = nl + 1
            with open(self.paths.frames, "r+b") as f:
                f.truncate(end)

    def _append(self, f, lines: list[str]) -> None:
        f.write("".join(ln + "\n" for ln in lines))
        f.flush()
        if self.durable:
            os.fsync(f.fileno())

    def write_trial(self, row: dict, frames: list[tuple] | list[str]) -> None:
        """Append one finished trial: its frame rows, then its trial row, both fsync'd.

        ``frames`` are tuples in FRAME_COLUMNS order, or lines already formatted.
        """
        if frames and not isinstance(frames[0], str):
            frames = ["\t".join(format_value(v) for v in fr) for fr in frames]
        self._append(self._frames, frames)
        self._append(self._trials, ["\t".join(format_value(row.get(c)) for c in self.columns)])

    def close(self) -> None:
        self._trials.close()
        self._frames.close()


#: Columns named like BIDS entities: the file name carries them (``sub-``, ``ses-``,
#: ``task-``); a sidecar key of that name would be read as metadata (pybids raises
#: ``BIDSConflictingValuesError``), so they are not described in the sidecar.
ENTITY_COLUMNS = ("participant", "session", "task")
FRAME_DESCRIPTIONS = {
    "trial": ("Trial index of the trial TSV", None),
    "frame": ("Flip number within the trial", None),
    "flip_s": ("Flip time from the session start (one clock across resumed runs)", "s"),
    "interval_ms": ("Time since the previous flip; n/a for a trial's first flip", "ms"),
    "dropped": ("Refreshes missed before this flip (0 = on time)", None),
    "content_time_s": ("Content time k*D shown by a stimulus frame, else n/a", "s"),
    "phase": ("Trial phase of the flip", None),
}  # fmt: skip
PHASES = ("fixation", "stimulus", "blank", "response", "feedback", "fixation_check")


def _described(desc: str, units: str | None) -> dict:
    return {"Description": desc} | ({"Units": units} if units else {})


def sidecar_columns(columns: list[str], factors: dict) -> dict:
    """Column name -> BIDS column description (Description, Units, Levels)."""
    doc: dict = {}
    for c in columns:
        if c in ENTITY_COLUMNS:
            continue
        if c in factors:
            doc[c] = {"Description": f"Design factor {c!r}",
                      "Levels": {str(v): str(v) for v in factors[c]}}  # fmt: skip
            continue
        doc[c] = _described(*DESCRIPTIONS.get(c, (f"Per-trial value {c!r} of the stimulus", None)))
    return doc


def write_sidecar(paths: SessionPaths, columns: list[str], factors: dict, top: dict) -> Path:
    """Write the trial and frame sidecars atomically: one entry per column plus ``top``."""
    bad = sorted(set(top) & set(ENTITY_COLUMNS))
    if bad:  # a programming error: these keys break BIDS readers
        raise ValueError(f"sidecar keys {bad} are BIDS entities")
    doc = sidecar_columns(columns, factors) | top
    with atomic_path(paths.sidecar) as tmp:
        tmp.write_text(json.dumps(doc, indent=2, default=str) + "\n")
    frames = {c: _described(*FRAME_DESCRIPTIONS[c]) for c in FRAME_COLUMNS}
    frames["phase"]["Levels"] = {p: f"{p} phase of the trial" for p in PHASES}
    frames["TaskName"] = top.get("TaskName")
    with atomic_path(paths.frames_sidecar) as tmp:
        tmp.write_text(json.dumps(frames, indent=2) + "\n")
    return paths.sidecar
