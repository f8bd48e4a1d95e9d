"""Helpers of the experiments tests: a synthetic video set with known frames, designs.

Synthetic stimuli only where the ground truth must be known: frame i of every video is
uniformly grey at level 4 i (so the frame on screen can be read back), 60 fps.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parent.parent
SYNERGY = [sys.executable, "-c", "import sys; from synergy_core.cli import main; "
           "sys.exit(main(sys.argv[1:]))"]  # fmt: skip


def video_set(folder: Path, levels: dict, seconds: float = 0.5, fps: float = 60.0) -> Path:
    """Write one MP4 per crossing of ``levels`` (factor -> list) and ``manifest.csv``."""
    import itertools

    from stimuli.video import write_video

    folder.mkdir(parents=True, exist_ok=True)
    n = int(round(seconds * fps))
    frames = [np.full((48, 64, 3), 4 * i, np.uint8) for i in range(n)]
    rows = []
    names = list(levels)
    for combo in itertools.product(*levels.values()):
        name = "_".join(f"{k}-{v}" for k, v in zip(names, combo, strict=True)) + ".mp4"
        info = write_video(frames, folder / name, fps)
        rows.append({"path": name, "sha256": info.sha256, "frames": n, "fps": fps,
                     "duration_s": n / fps, **dict(zip(names, combo, strict=True))})  # fmt: skip
    with open(folder / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return folder / "manifest.csv"


def design_file(path: Path, body: str) -> Path:
    """Write a design TOML."""
    path.write_text(body)
    return path


RATING = """
[experiment]
name = "synth"
seed = 11
response = "rating"

[display]
refresh_hz = 60.0
window = "400x300"
stimulus_height_deg = 5.0

[stimuli]
manifest = "{manifest}"

[factors]
source = ["original", "pca"]
display = ["avatar"]

[[blocks]]
name = "main"
repeats = {repeats}

[timeline]
fixation_s = {fixation}
blank_s = 0.05
response_window_s = 3.0
respond_during_stimulus = {during}

[response]
method = "{method}"

[observer.rating]
factor = "source"
means = {{ original = 5.5, pca = 2.5 }}

[observer.rt]
shift_s = 0.15
mu = -1.6
sigma = 0.5
"""


def rating_design(folder: Path, manifest: Path, repeats: int = 3, method: str = "keys",
                  during: bool = False, fixation: float = 0.1) -> Path:  # fmt: skip
    """A 2-condition rating design on the synthetic set (``during``: answer while shown)."""
    body = RATING.format(manifest=manifest, repeats=repeats, method=method,
                         during=str(during).lower(), fixation=fixation)  # fmt: skip
    return design_file(folder / f"rating-{method}-{repeats}.toml", body)


def synergy(*args, env_extra: dict | None = None, timeout: float = 240.0):
    """Run ``synergy ARGS`` in a child process; return the CompletedProcess."""
    env = dict(os.environ) | (env_extra or {})
    return subprocess.run([*SYNERGY, *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=timeout)  # fmt: skip


def read_tsv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f, delimiter="\t"))
