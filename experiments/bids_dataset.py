"""The BIDS dataset around the sessions: description, participants, ``.bidsignore``.

``--out DIR`` is a BIDS dataset root. Every session adds to it, under one lock
(``DIR/.synergy-dataset.lock``: sessions of different participants may run at once):

- ``dataset_description.json`` and ``README`` (created when missing, never replaced);
- ``participants.tsv`` + ``participants.json``: one row per participant, its demographics
  (asked in the dialog or given with ``--participant-info KEY=VALUE``) merged in;
- ``.bidsignore``: the session files that BIDS has no suffix for (:data:`BIDSIGNORE`);
  other writers add their own patterns with :func:`ignore`.

Every file is written to a temporary name and renamed.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

from experiments.bids import SessionError, format_value
from experiments.sessionlock import FileLock
from synergy_core.atomic import atomic_path

BIDS_VERSION = "1.9.0"
#: Session files without a BIDS suffix, listed in ``.bidsignore`` (one glob a line).
BIDSIGNORE = ("*_frames.tsv", "*_frames.json", "*_log.txt", "*_psychopy.csv")
LOCK_NAME = ".synergy-dataset.lock"
_KEY = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def dataset_lock(root: Path) -> FileLock:
    """The lock of the dataset-level files (waits up to 30 s for another session)."""
    return FileLock(Path(root) / LOCK_NAME, "the dataset's participants and description",
                    wait_s=30.0)  # fmt: skip


def _read_json(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise SessionError(f"{path}: not valid JSON ({err}); fix or move it") from None
    if not isinstance(doc, dict):
        raise SessionError(f"{path}: must hold a JSON object")
    return doc


def _write_json(path: Path, doc: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


def describe(root: Path, design, version: str) -> None:
    """Create ``dataset_description.json`` and ``README`` when missing; check an existing one."""
    path = root / "dataset_description.json"
    if path.exists():
        if "BIDSVersion" not in _read_json(path):
            raise SessionError(f"{path}: key 'BIDSVersion' missing; this is not a BIDS dataset")
    else:
        doc = {
            "Name": design.dataset_name or design.title,
            "BIDSVersion": BIDS_VERSION,
            "DatasetType": "raw",
            **({"Authors": list(design.authors)} if design.authors else {}),
            "GeneratedBy": [{"Name": "synergy-lab", "Version": version,
                             "Description": f"synergy experiment, design {design.path.name} "
                                            f"(sha256 {design.sha256[:12]})"}],
        }  # fmt: skip
        _write_json(path, doc)
    readme = root / "README"
    if not readme.exists() and not any(root.glob("README.*")):
        with atomic_path(readme) as tmp:
            tmp.write_text(
                f"{design.dataset_name or design.title}\n\nBehavioural sessions of the "
                f"synergy-lab design {design.path.name} (task-{design.name}), one folder per "
                "participant and session. Per trial: *_beh.tsv (described by *_beh.json); per "
                "flip: *_frames.tsv; PsychoPy's log and a PsychoPy wide CSV beside them.\n"
            )


def ignore(root: Path, patterns: tuple[str, ...] | list[str]) -> None:
    """Add ``patterns`` to ``root/.bidsignore`` (lines already there are kept)."""
    path = Path(root) / ".bidsignore"
    have = path.read_text(encoding="utf-8").splitlines() if path.exists() else []
    new = [p for p in patterns if p not in have]
    if new:
        with atomic_path(path) as tmp:
            tmp.write_text("".join(ln + "\n" for ln in have + new), encoding="utf-8")


def parse_info(items: list[str], fields: dict) -> dict:
    """``--participant-info KEY=VALUE`` items -> {key: value}, checked.

    Keys are column names (a letter, then letters, digits, ``_``); a field the design
    lists with choices takes only those.
    """
    info: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not _KEY.fullmatch(key) or key == "participant_id":
            raise SessionError(
                f"--participant-info {item!r}: use KEY=VALUE with a key of letters, digits "
                "and '_' (starting with a letter), not participant_id"
            )
        info[key] = value
    return check_info(info, fields, "--participant-info")


def check_info(info: dict, fields: dict, where: str) -> dict:
    """Demographics as text, one line each; choices of the design's fields respected."""
    out = {}
    for key, value in info.items():
        text = "" if value is None else str(value).strip()
        if not _KEY.fullmatch(str(key)) or key == "participant_id":
            raise SessionError(f"{where}: {key!r} is not a column name (letters, digits, '_')")
        if any(c in text for c in "\t\n\r"):
            raise SessionError(f"{where}: {key} {text!r} holds a tab or a line break")
        choices = fields.get(key)
        if isinstance(choices, list) and text and text not in [str(c) for c in choices]:
            raise SessionError(f"{where}: {key} {text!r} is not one of {choices}")
        out[str(key)] = text
    return out


def _read_participants(path: Path) -> tuple[list[str], list[dict]]:
    if not path.exists():
        return ["participant_id"], []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SessionError(f"{path}: cannot read ({err})") from None
    rows = list(csv.reader(io.StringIO(text), delimiter="\t"))
    if not rows or not rows[0] or rows[0][0] != "participant_id":
        raise SessionError(f"{path}: its first column must be participant_id")
    head = rows[0]
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(head):
            raise SessionError(f"{path}: line {i} has {len(r)} fields, the header {len(head)}")
    return head, [dict(zip(head, r, strict=True)) for r in rows[1:]]


def add_participants(root: Path, infos: dict, fields: dict) -> None:
    """Merge ``{label: {key: value}}`` into ``participants.tsv`` and ``.json`` (locked).

    A participant already listed keeps its row; values given now fill or replace its
    columns (an empty value changes nothing); new columns are added (``n/a`` elsewhere).
    """
    root = Path(root)
    tsv, js = root / "participants.tsv", root / "participants.json"
    head, rows = _read_participants(tsv)
    by_id = {r["participant_id"]: r for r in rows}
    for label, info in infos.items():
        row = by_id.get(f"sub-{label}")
        if row is None:
            row = {"participant_id": f"sub-{label}"}
            rows.append(row)
            by_id[row["participant_id"]] = row
        for key, value in info.items():
            if key not in head:
                head.append(key)
            if value not in ("", None):
                row[key] = str(value)
    lines = ["\t".join(head)] + [
        "\t".join(format_value(r.get(c) if r.get(c) not in ("", None) else None) for c in head)
        for r in rows
    ]
    with atomic_path(tsv) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    doc = _read_json(js) if js.exists() else {}
    doc.setdefault("participant_id", {"Description": "Participant label (sub-<label>)"})
    for key in head[1:]:
        if key in doc:
            continue
        entry: dict = {"Description": f"{key}, as given by the participant (dialog or "
                                      "--participant-info)"}  # fmt: skip
        if isinstance(fields.get(key), list):
            entry["Levels"] = {str(c): str(c) for c in fields[key]}
        doc[key] = entry
    _write_json(js, doc)


def register(root: Path, design, version: str, infos: dict) -> None:
    """Everything a session adds at the dataset level, under the dataset lock."""
    root = Path(root)
    with dataset_lock(root).held_for():
        describe(root, design, version)
        ignore(root, BIDSIGNORE)
        add_participants(root, infos, dict(design.participant_fields))
