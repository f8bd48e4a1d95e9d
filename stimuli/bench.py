"""``synergy bench render``: frames per second of the puppet renderer against a naive scene.

Both renderers draw the same capsules (same tessellation, colours, lights, floor,
anti-aliasing and camera) of the same walkers, side by side in one run:

- ours (``stimuli.render.AvatarRenderer``): one merged mesh for the whole crowd, one
  draw call, vertices of all capsules from one broadcast expression, uploaded in
  place, colour-only read-back, and (``--shading lambert``, the default) the lean
  diffuse shader instead of pyrender's PBR shader;
- naive: the straightforward scene with pyrender's defaults, one pyrender node per
  limb, the scene rebuilt every frame (``pyrender.Mesh.from_trimesh`` per limb, new
  ``Scene``), pyrender's PBR shader and its colour-and-depth read-back.

Each configuration is timed ``repeats`` times over ``frames`` frames after one warm-up
frame; the median frame rate and the median CPU time per frame are reported.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

import numpy as np

from synergy_core.config import option

if TYPE_CHECKING:
    from stimuli.figures import Figures


def crowd_of(walker: Figures, n: int, spacing_m: float = 1.0) -> Figures:
    """``n`` copies of a walker on a square grid, each starting at another phase."""
    from stimuli.figures import Figures  # (not at the top: the parser stays light)

    side = int(np.ceil(np.sqrt(n)))
    F = walker.n_frames
    copies = []
    for i in range(n):
        offset = np.array([(i % side) * spacing_m, 0.0, (i // side) * spacing_m])
        copies.append(np.roll(walker.positions[:, 0], shift=(7 * i) % F, axis=0) + offset)
    return Figures(np.stack(copies, axis=1), walker.parents, walker.names, walker.fps)


def register(sub) -> None:
    """Add ``synergy bench render``."""
    p = sub.add_parser(
        "render",
        help="frames per second of the puppet renderer vs a naive per-limb scene",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--frames", type=option(1, 10**5, integer=True),
                   default=10, help="frames per timed run (default 10)")  # fmt: skip
    p.add_argument("--repeats", type=option(1, 1000, integer=True),
                   default=3, help="timed runs per case (median)")  # fmt: skip
    p.add_argument(
        "--antialias", choices=("msaa", "none"), default="msaa", help="same for both renderers"
    )
    p.add_argument(
        "--shading", choices=("lambert", "pbr"), default="lambert", help="shader of ours"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from stimuli.bench_render import run_benchmark

    result = run_benchmark(args.frames, args.repeats, args.antialias, args.shading)
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"render benchmark ({result['platform']}, antialias {result['antialias']}, "
        f"shading {result['shading_ours']} vs pyrender's pbr, median of "
        f"{result['repeats']} x {result['frames']} frames)"
    )
    print(f"{'avatars':>8} {'size':>10} {'ours fps':>9} {'naive fps':>10} {'speedup':>8}")
    for key, ours in result["ours_fps"].items():
        n, size = key.split("_")
        naive = result["naive_fps"][key]
        print(f"{n:>8} {size:>10} {ours:>9.2f} {naive:>10.2f} {result['speedup_' + key]:>7.2f}x")
    return 0
