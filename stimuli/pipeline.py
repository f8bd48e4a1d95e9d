"""Main-job stage ``80-stimuli``: short MP4s of a crowd that synchronises.

Simulates the thesis scenario of three walkers coupled all-to-all above the
contraction bound (``thesis-1-all-to-all-fulfils``: they fall into step within a few
seconds) with online-synthesised bodies driven by the synergy model of the learn stage
(the quick model of the default dataset without one), saves the run file, and renders
it twice, as puppets and as point-light walkers, with the camera following the group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stimuli.camera import CameraRig
from stimuli.figures import Figures
from stimuli.render import Look, render_frames
from stimuli.video import write_mp4

SCENARIO = "thesis-1-all-to-all-fulfils"


def crowd_videos(
    out: Path,
    duration_s: float,
    size: tuple[int, int],
    fps: float = 30.0,
    body: str | None = None,
) -> dict:
    """Simulate the synchronising crowd, write its run file and two MP4s into ``out``.

    ``body``: the scenario's ``body`` value (default: the scenario's own, synthesised
    walkers of the quick model).

    Returns
    -------
    dict
        ``run``, ``avatar_mp4``, ``pointlight_mp4`` paths, ``sync_time_s`` (seconds, or
        None when the crowd did not synchronise within ``duration_s``).
    """
    from synergy_core import crowd as sc

    scen = sc.load(SCENARIO)
    if body is not None:
        scen.body = body
    crowd, record, metrics = sc.run(scen, duration_s=duration_s)
    run_path, _ = sc.save(out / f"{SCENARIO}.npz", scen, crowd, record, metrics)
    figures = Figures.from_run(run_path).resampled(fps)
    rig = CameraRig("follow", viewpoint=70.0, elevation_deg=15.0, follow_smoothing_s=1.0)
    w, h = size
    videos = {}
    for name, look in (
        ("avatar", Look(shadows=True)),
        ("pointlight", Look(mode="pointlight", dot_radius_px=max(2.0, h / 120))),
    ):
        path = out / f"crowd-sync-{name}.mp4"
        videos[f"{name}_mp4"] = write_mp4(render_frames(figures, rig, w, h, look), path, fps).path
    return {"run": run_path, **videos, "sync_time_s": metrics.get("sync_time_s")}


def stage(ctx) -> None:
    """Pipeline stage: write the crowd videos under ``ctx.out / "stimuli"``."""
    out = Path(ctx.out) / "stimuli"
    out.mkdir(parents=True, exist_ok=True)
    duration, size = (4.0, (320, 180)) if ctx.quick else (10.0, (640, 360))
    model_dir = ctx.results.get("learn", {}).get("model_dir")
    body = f"generator:{model_dir}" if model_dir else None
    result = crowd_videos(out, duration, size, body=body)
    ctx.results["stimuli"] = result
    sync = result["sync_time_s"]
    when = f"in step after {sync:.1f} s" if sync is not None and np.isfinite(sync) else "not yet"
    ctx.report(f"   three synthesised walkers coupled above the bound k > 1/3: {when}")
    ctx.report(f"   crowd run:       {result['run']}")
    ctx.report(f"   avatar video:    {result['avatar_mp4']}")
    ctx.report(f"   point-light:     {result['pointlight_mp4']}")
