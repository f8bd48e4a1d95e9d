"""Readers: session files (BIDS behavioural TSV + JSON sidecar) into one tidy table.

The layout and columns are fixed by the sessions' output contract (the sessions
section of README.md; :mod:`experiments.bids` writes them)::

    DIR/sub-ID/ses-N/beh/sub-ID_ses-N_task-TASK_beh.tsv   (+ .json sidecar)
    DIR/sub-ID/ses-N/beh/sub-ID_ses-N_task-TASK_frames.tsv

Rows are appended per trial, so a session killed mid-write can end in a cut row:
the complete trials are used and the cut is reported (:attr:`SessionInfo.cut`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.errors import AnalysisError

#: The fixed trial columns, in file order (the design's factors follow them).
TRIAL_COLUMNS = [
    "participant", "session", "block", "trial", "task", "stimulus", "stimulus_sha256",
    "onset_s", "offset_s", "response", "rt_s", "correct", "n_frames", "n_dropped",
    "frame_interval_ms_mean", "frame_interval_ms_max",
]
NUMERIC_COLUMNS = [
    "trial", "onset_s", "offset_s", "rt_s", "n_frames", "n_dropped",
    "frame_interval_ms_mean", "frame_interval_ms_max",
]
RESPONSE_KINDS = ("rating", "2afc", "nafc", "yesno", "staircase")
_TRUE = {"1", "1.0", "true", "yes"}
_FALSE = {"0", "0.0", "false", "no"}


@dataclass
class SessionInfo:
    """What one session file says about itself.

    Attributes
    ----------
    file : Path
        The trial TSV.
    design : str
        ``Design.name`` of the sidecar.
    design_sha256 : str
        Checksum of the design TOML the session ran.
    response : str
        ``rating``, ``2afc``, ``yesno`` or ``staircase``.
    factors : dict
        Factor name -> list of levels, in the design's order.
    observer : dict or None
        The simulated observer's true parameters (``None`` for a human).
    software : dict
        ``SoftwareVersions`` of the sidecar.
    display : dict
        ``Display`` of the sidecar.
    n_trials : int
        Complete trial rows read.
    cut : str or None
        A description of the incomplete last row when the file ends mid-row.
    """

    file: Path
    design: str
    design_sha256: str
    response: str
    factors: dict
    observer: dict | None
    software: dict
    display: dict
    n_trials: int
    cut: str | None = None
    extras: list[str] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def target(self) -> tuple[str, str] | None:
        """``(factor, level)`` of the design's target (the recorded walker), if stated."""
        target = self.meta.get("target")
        if isinstance(target, dict) and len(target) == 1:
            ((factor, level),) = target.items()
            return str(factor), str(level)
        # a sidecar written before the sessions recorded Design.target (2AFC): the
        # trial's factor column holds the foil; the target is named by its role
        choice = (self.observer or {}).get("choice") or {}
        if self.response == "2afc" and choice.get("factor") in self.factors:
            return str(choice["factor"]), "target"
        return None

    def intensity(self) -> str | None:
        """The column holding the stimulus intensity of forced-choice trials, if any."""
        for key in ("intensity", "staircase_factor"):
            if self.meta.get(key):
                return str(self.meta[key])
        if "staircase_intensity" in self.extras:
            return "staircase_intensity"
        return None


def find_sessions(path: str | Path) -> list[Path]:
    """Trial TSVs under ``path`` (a session folder tree or one ``*_beh.tsv`` file)."""
    path = Path(path)
    if not path.exists():
        raise AnalysisError(f"{path}: no such file or folder")
    if path.is_file():
        if not path.name.endswith("_beh.tsv"):
            raise AnalysisError(f"{path}: not a session trial file (*_beh.tsv)")
        return [path]
    files = sorted(path.rglob("*_beh.tsv"))
    if not files:
        raise AnalysisError(
            f"{path}: no sessions found (expected sub-ID/ses-N/beh/sub-ID_ses-N_task-TASK_beh.tsv)"
        )
    return files


def _read_sidecar(tsv: Path) -> dict:
    js = tsv.with_suffix(".json")
    if not js.is_file():
        raise AnalysisError(f"{tsv}: its sidecar {js.name} is missing")
    try:
        side = json.loads(js.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise AnalysisError(f"{js}: not valid JSON ({err})") from None
    if not isinstance(side, dict):
        raise AnalysisError(f"{js}: the sidecar must be a JSON object, not a "
                            f"{type(side).__name__}")
    design = side.get("Design")
    if not isinstance(design, dict):
        raise AnalysisError(f"{js}: key 'Design' missing or not an object")
    for key in ("name", "sha256", "factors", "response"):
        if key not in design:
            raise AnalysisError(f"{js}: key 'Design.{key}' missing")
    if design["response"] not in RESPONSE_KINDS:
        raise AnalysisError(
            f"{js}: 'Design.response' is {design['response']!r}; expected one of {RESPONSE_KINDS}"
        )
    if not isinstance(design["factors"], dict):
        raise AnalysisError(f"{js}: 'Design.factors' must map factor names to level lists")
    return side


def _software(side: dict) -> dict:
    """Software versions: ``Software`` (a BIDS sidecar: ``SoftwareVersions`` is a string),
    or the ``SoftwareVersions`` object of sidecars written before."""
    for key in ("Software", "SoftwareVersions"):
        if isinstance(side.get(key), dict):
            return side[key]
    return {}


def _read_rows(tsv: Path) -> tuple[pd.DataFrame, str | None]:
    """The complete rows of a trial TSV (all strings) and a note on a cut last row."""
    try:
        text = tsv.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise AnalysisError(f"{tsv}: cannot read ({err})") from None
    lines = text.split("\n")
    if not lines or not lines[0].strip():
        raise AnalysisError(f"{tsv}: empty file (no header line)")
    header = lines[0].rstrip("\r").split("\t")
    body = lines[1:]
    cut = None
    if body and body[-1] == "":
        body = body[:-1]  # the file ends with a newline: every row is complete
    elif body:
        partial = body.pop()
        cut = (
            f"{tsv}: last row cut off mid-row after {len(body)} complete trials "
            f"({len(partial.split(chr(9)))} of {len(header)} fields written); "
            "the complete trials are used"
        )
    for i, line in enumerate(body, start=2):
        n = len(line.rstrip("\r").split("\t"))
        if n != len(header):
            raise AnalysisError(
                f"{tsv}: line {i} has {n} fields, the header has {len(header)}"
            )
    table = pd.read_csv(
        StringIO("\n".join([lines[0], *body]) + "\n"), sep="\t", dtype=str,
        keep_default_na=False, na_filter=False,
    )
    return table, cut


def _check_columns(tsv: Path, columns: list[str], factors: dict) -> list[str]:
    """Check the contract's column order; return the extra columns."""
    head = columns[: len(TRIAL_COLUMNS)]
    if head != TRIAL_COLUMNS:
        missing = [c for c in TRIAL_COLUMNS if c not in columns]
        if missing:
            raise AnalysisError(f"{tsv}: missing trial columns {missing}")
        raise AnalysisError(
            f"{tsv}: trial columns out of order; expected {TRIAL_COLUMNS} first, got {head}"
        )
    rest = columns[len(TRIAL_COLUMNS):]
    missing = [f for f in factors if f not in rest]
    if missing:
        raise AnalysisError(f"{tsv}: design factor columns {missing} missing")
    return [c for c in rest if c not in factors]


def _to_bool(values: pd.Series, tsv: Path, column: str) -> pd.Series:
    low = values.str.strip().str.lower()
    bad = ~low.isin(_TRUE | _FALSE | {"n/a", ""})
    if bad.any():
        raise AnalysisError(
            f"{tsv}: column '{column}' has {values[bad].iloc[0]!r}; expected 1/0, true/false or n/a"
        )
    out = pd.Series(np.nan, index=values.index)
    out[low.isin(_TRUE)] = 1.0
    out[low.isin(_FALSE)] = 0.0
    return out


def _typed(table: pd.DataFrame, tsv: Path) -> pd.DataFrame:
    table = table.replace({"n/a": np.nan, "": np.nan})
    for col in NUMERIC_COLUMNS:
        num = pd.to_numeric(table[col], errors="coerce")
        bad = num.isna() & table[col].notna()
        if bad.any():
            raise AnalysisError(
                f"{tsv}: column '{col}' has {table.loc[bad, col].iloc[0]!r} "
                f"on trial row {int(np.flatnonzero(bad.to_numpy())[0]) + 1}; expected a number"
            )
        table[col] = num
    raw = table["correct"].fillna("n/a").astype(str)
    table["correct"] = _to_bool(raw, tsv, "correct")
    return table


def scale_points(design: dict) -> int:
    """Points of the design's rating scale (``Design.response_options.points``, else 7)."""
    opts = design.get("response_options")
    points = opts.get("points", 7) if isinstance(opts, dict) else 7
    if isinstance(points, bool) or not isinstance(points, int) or not 2 <= points <= 11:
        raise AnalysisError(f"Design.response_options.points: {points!r} is not 2..11")
    return points


def load_sessions(
    path: str | Path, manifest: str | Path | None = None, with_info: bool = False
) -> pd.DataFrame | tuple[pd.DataFrame, list[SessionInfo]]:
    """Every session under ``path`` as one tidy table, one row per trial.

    Parameters
    ----------
    path : path-like
        A folder of sessions (searched recursively for ``*_beh.tsv``) or one trial TSV.
    manifest : path-like, optional
        A stimulus ``manifest.csv`` (``synergy stimuli batch``); its factor columns that
        the trial files lack are joined on ``stimulus_sha256`` == ``sha256``.
    with_info : bool
        Also return the per-session :class:`SessionInfo` list.

    Returns
    -------
    DataFrame
        The contract's trial columns, the design's factor columns (categorical, levels
        in the design's order), the extras, plus ``design`` (design name),
        ``response_kind`` and ``source_file``. ``correct`` is 1.0 / 0.0 / NaN.

    Raises
    ------
    AnalysisError
        No sessions, a malformed file, mixed designs, mismatched columns or duplicate
        trials; the message names the file.
    """
    files = find_sessions(path)
    tables, infos = [], []
    for tsv in files:
        side = _read_sidecar(tsv)
        design = side["Design"]
        table, cut = _read_rows(tsv)
        extras = _check_columns(tsv, list(table.columns), design["factors"])
        table = _typed(table, tsv)
        info = SessionInfo(
            file=tsv, design=str(design["name"]), design_sha256=str(design["sha256"]),
            response=design["response"], factors={k: list(v) for k, v in design["factors"].items()},
            observer=side.get("SimulatedObserver"), software=_software(side),
            display=side.get("Display", {}), n_trials=len(table), cut=cut, extras=extras,
            meta=design,
        )
        first = infos[0] if infos else None
        if first is not None and (info.design_sha256, info.design) != (
            first.design_sha256, first.design
        ):
            raise AnalysisError(
                f"{tsv}: sidecar is from design {info.design!r} (sha256 {info.design_sha256[:12]}),"
                f" but {first.file} is from {first.design!r} (sha256 {first.design_sha256[:12]}):"
                " mixed designs; analyse one design per folder"
            )
        if first is not None and list(table.columns) != list(tables[0].columns[:-3]):
            raise AnalysisError(
                f"{tsv}: columns {list(table.columns)} differ from those of {first.file}"
            )
        table["design"] = info.design
        table["response_kind"] = info.response
        table["source_file"] = str(tsv)
        tables.append(table)
        infos.append(info)
    data = pd.concat(tables, ignore_index=True)
    if data.empty:
        raise AnalysisError(f"{path}: the sessions hold no complete trial")
    # the rating scale's points (2..11 keys; 7 for sidecars from before the kinds)
    points = {str(i.file): scale_points(i.meta) for i in infos}
    data["scale_points"] = data["source_file"].map(points)
    key = ["participant", "session", "task", "trial"]
    dup = data.duplicated(key, keep=False)
    if dup.any():
        row = data[dup].iloc[0]
        files_dup = sorted(set(data.loc[dup & (data[key] == row[key]).all(axis=1), "source_file"]))
        raise AnalysisError(
            f"{', '.join(files_dup)}: duplicate trial {int(row['trial'])} of participant "
            f"{row['participant']!r}, session {row['session']!r}, task {row['task']!r}"
        )
    if manifest is not None:
        data = join_manifest(data, manifest)
    for name, levels in infos[0].factors.items():
        data[name] = _categorical(data[name], levels, infos[0].file, name)
    data["participant"] = data["participant"].astype("category")
    data = data.sort_values(["participant", "session", "task", "trial"], ignore_index=True)
    return (data, infos) if with_info else data


def _categorical(values: pd.Series, levels: list, tsv: Path, name: str) -> pd.Categorical:
    if levels and all(isinstance(v, int | float) and not isinstance(v, bool) for v in levels):
        # numeric levels: the files write them with their own precision (0.5 -> 0.500000)
        by_value = {float(v): str(v) for v in levels}
        num = pd.to_numeric(values, errors="coerce")
        mapped = num.map(by_value)
        values = mapped.where(mapped.notna(), values)
    levels = [str(v) for v in levels]
    unknown = sorted(set(values.dropna().astype(str)) - set(levels))
    if unknown:
        raise AnalysisError(
            f"{tsv}: factor '{name}' has levels {unknown} that the design does not list ({levels})"
        )
    return pd.Categorical(values.astype("string"), categories=levels)


def join_manifest(data: pd.DataFrame, manifest: str | Path) -> pd.DataFrame:
    """Join a stimulus manifest's columns that ``data`` lacks, on the stimulus checksum."""
    manifest = Path(manifest)
    try:
        man = pd.read_csv(manifest, dtype=str, keep_default_na=False)
    except (OSError, pd.errors.ParserError) as err:
        raise AnalysisError(f"{manifest}: cannot read the manifest ({err})") from None
    if "sha256" not in man.columns:
        raise AnalysisError(f"{manifest}: column 'sha256' missing")
    if man["sha256"].duplicated().any():
        raise AnalysisError(f"{manifest}: duplicate sha256 values")
    new = [c for c in man.columns if c not in data.columns and c != "sha256"]
    man = man[["sha256", *new]].rename(columns={"path": "stimulus_path"}, errors="ignore")
    missing = ~data["stimulus_sha256"].isin(man["sha256"]) & data["stimulus_sha256"].notna()
    if missing.any():
        raise AnalysisError(
            f"{manifest}: stimulus {data.loc[missing, 'stimulus'].iloc[0]!r} (sha256 "
            f"{data.loc[missing, 'stimulus_sha256'].iloc[0][:12]}) is not in the manifest"
        )
    out = data.merge(man, how="left", left_on="stimulus_sha256", right_on="sha256")
    return out.drop(columns="sha256")


def load_frames(tsv: str | Path) -> pd.DataFrame:
    """The frame-timing TSV of a session (``trial, frame, flip_s, interval_ms, dropped, ...``).

    ``tsv`` may be the trial TSV (``*_beh.tsv``); its ``*_frames.tsv`` is read.
    """
    tsv = Path(tsv)
    if tsv.name.endswith("_beh.tsv"):
        tsv = tsv.with_name(tsv.name[: -len("_beh.tsv")] + "_frames.tsv")
    if not tsv.is_file():
        raise AnalysisError(f"{tsv}: frame-timing file missing")
    table, _ = _read_rows(tsv)
    for col in ("trial", "frame", "flip_s", "interval_ms", "dropped", "content_time_s"):
        if col not in table.columns:
            raise AnalysisError(f"{tsv}: column '{col}' missing")
        table[col] = pd.to_numeric(table[col].replace("n/a", np.nan), errors="coerce")
    return table
