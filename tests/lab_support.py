"""Helpers of the lab tests (markers, eye tracking, monitors): designs on the synthetic set.

The synthetic video set of ``experiments_support`` (known frames); a monitor file whose
gamma table comes from a known gamma (the ground truth of the round trip).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from experiments_support import rating_design, video_set

#: Gamma and luminance range of the synthetic monitor's measured table.
GAMMA, LUM_MIN, LUM_MAX = 2.3, 0.4, 118.0


def monitor_text(levels: int = 9, **replace: str) -> str:
    """A monitor TOML with a gamma table measured on a display of gamma GAMMA."""
    lv = np.linspace(0.0, 1.0, levels)
    lum = LUM_MIN + (LUM_MAX - LUM_MIN) * lv**GAMMA
    text = (
        "[monitor]\n"
        'name = "testlab"\n'
        "width_cm = 53.0\n"
        "distance_cm = 57.0\n"
        "resolution = [1920, 1080]\n"
        f"gamma_table = {{ levels = [{', '.join(f'{v:.6f}' for v in lv)}], "
        f"luminance = [{', '.join(f'{v:.6f}' for v in lum)}] }}\n"
    )
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return text


def lab_design(folder: Path, tables: str, repeats: int = 1, name: str = "lab") -> Path:
    """The synthetic rating design with a monitor file and extra ``tables`` (TOML text)."""
    folder.mkdir(parents=True, exist_ok=True)
    manifest = folder / "stim" / "manifest.csv"
    if not manifest.exists():
        video_set(folder / "stim", {"source": ["original", "pca"], "display": ["avatar"]},
                  seconds=0.3)  # fmt: skip
    (folder / "lab-monitor.toml").write_text(monitor_text())
    path = rating_design(folder, manifest, repeats=repeats)
    text = path.read_text().replace("stimulus_height_deg = 5.0",
                                    'stimulus_height_deg = 5.0\nmonitor = "lab-monitor.toml"')
    out = folder / f"{name}.toml"
    out.write_text(text + "\n" + tables)
    path.unlink()
    return out


def session_files(out: Path, participant: str, task: str = "synth", session: str = "1") -> dict:
    """Paths of a session's files by suffix (beh, json, frames, events, events_json)."""
    beh = out / f"sub-{participant}" / f"ses-{session}" / "beh"
    stem = f"sub-{participant}_ses-{session}_task-{task}"
    return {"beh": beh / f"{stem}_beh.tsv", "json": beh / f"{stem}_beh.json",
            "frames": beh / f"{stem}_frames.tsv", "events": beh / f"{stem}_events.tsv",
            "events_json": beh / f"{stem}_events.json",
            "eye": out / "sourcedata" / f"sub-{participant}" / f"ses-{session}" / "eyetrack",
            "stem": stem}  # fmt: skip
