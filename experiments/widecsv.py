"""The session as a PsychoPy user knows it: ``ExperimentHandler``'s wide CSV.

PsychoPy's own ``data.ExperimentHandler`` holds one entry per finished trial (the trial
TSV's columns, in its order, plus ``thisRow.t``, ``notes`` and the ``extraInfo`` columns
``date``, ``expName``, ``psychopyVersion``, ``frameRate``) and writes them with
``saveAsWideText``. PsychoPy itself saves only at exit, and nothing on SIGTERM or
SIGKILL; here the whole file is written after every trial to a temporary name and
renamed, so it is never half-written, and on ``--resume`` it is rebuilt from the trial
TSV (which stays the record: the CSV is a view of it). Comma-separated, UTF-8 with a BOM
(as PsychoPy writes it): ``pandas.read_csv`` reads it.
"""

from __future__ import annotations

from pathlib import Path

from synergy_core.atomic import atomic_path


class WideCSV:
    """A crash-safe ``ExperimentHandler`` wide CSV of one session.

    Parameters
    ----------
    path : Path
        The CSV (``*_psychopy.csv``, listed in ``.bidsignore``).
    task : str
        ``expName``.
    extra : dict
        ``extraInfo`` columns added to every row (date, psychopyVersion, frameRate).
    """

    def __init__(self, path: Path, task: str, extra: dict):
        from psychopy import data

        self.path = Path(path)
        self.exp = data.ExperimentHandler(
            name=task, extraInfo={"expName": task, **extra}, savePickle=False,
            saveWideText=False, dataFileName=str(self.path.with_suffix("")), autoLog=False,
        )  # fmt: skip
        self.exp.abort()  # nothing at exit: this class saves

    def add(self, row: dict, t: float | None = None) -> None:
        """One finished trial (column -> text, in the trial TSV's order)."""
        if t is not None:
            self.exp.addData("thisRow.t", round(float(t), 6))
        for key, value in row.items():
            self.exp.addData(key, value)
        self.exp.nextEntry()

    def save(self) -> Path:
        """Write every entry so far (temporary name, then renamed)."""
        with atomic_path(self.path, suffix=".csv") as tmp:
            tmp.unlink()  # a new name: PsychoPy warns when it overwrites
            self.exp.saveAsWideText(str(tmp), delim=",", sortColumns=False)
            if not tmp.stat().st_size:
                raise OSError(f"{self.path}: PsychoPy wrote an empty file")
        return self.path


def row_end(row: dict) -> float | None:
    """The session time a trial row ends at (its offset or its answer, the later)."""
    times = []
    for key in ("offset_s", "onset_s"):
        try:
            times.append(float(row[key]))
        except (KeyError, TypeError, ValueError):
            pass
    try:
        times.append(float(row["onset_s"]) + float(row["rt_s"]))
    except (KeyError, TypeError, ValueError):
        pass
    return max(times) if times else None
