"""Main-job stage ``90-experiment``: a short naturalness-rating session, simulated observer.

The shipped design's 2 practice + 8 trials with ``--quick``, else 2 + 24 (about 1.5
minutes of presentation).

Runs ``synergy experiment run experiments/naturalness-rating.toml --simulate 1`` in a
child process (its PsychoPy window must not share the process with the stimuli stage's
offscreen OpenGL), headless under a private Xvfb when there is no display, and prints
where the data is. The stimulus set is rendered on first use; the synergy models it
needs are those of the learn stage (same command and seed) when the cache has none.
Each run of the main job adds a new session (``ses-1``, ``ses-2``, ...), never
overwriting one.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

DESIGN = Path(__file__).parent / "naturalness-rating.toml"
PARTICIPANT = "sim01"


def _seed_models(ctx) -> None:
    """Copy the learn stage's models into the stimulus cache of its dataset when it has
    none (models learned on one's own folder never stand in for the default dataset's)."""
    from experiments.stimset import MODEL_FILES, models_folder

    learned = ctx.results.get("learn", {}).get("model_dir")
    if learned is None:
        return
    cache = models_folder(str(ctx.dataset))
    for name in {Path(f).stem for f in MODEL_FILES.values()}:
        for suffix in (".npz", ".json"):
            src, dst = Path(learned) / f"{name}{suffix}", cache / f"{name}{suffix}"
            if src.exists() and not dst.exists():
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst)


def stage(ctx) -> None:
    """Pipeline stage: a simulated session under ``ctx.out / "experiment"``."""
    out = Path(ctx.out) / "experiment"
    previous = list((out / f"sub-{PARTICIPANT}").glob("ses-*"))
    session = 1 + max((int(p.name[4:]) for p in previous if p.name[4:].isdigit()), default=0)
    _seed_models(ctx)
    code = "import sys; from synergy_core.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["experiment", "run", str(DESIGN), "--participant", PARTICIPANT,
            "--session", str(session), "--out", str(out), "--simulate", "1"]  # fmt: skip
    if not ctx.quick:  # 3 x 8 main trials: enough for the analysis stage's models
        argv += ["--set", 'blocks=[{name = "main", repeats = 3}]']
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"synergy {' '.join(argv)} failed:\n{done.stderr[-2000:]}")
    for line in done.stdout.splitlines():
        ctx.report(f"   {line}")
    tsv = next((out / f"sub-{PARTICIPANT}" / f"ses-{session}" / "beh").glob("*_beh.tsv"))
    ctx.results["experiment"] = {"trials": tsv, "folder": out}
