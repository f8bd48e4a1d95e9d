"""``synergy stimuli``: render one clip, render a designed stimulus set, export markers.

- ``synergy stimuli render INPUT --out FILE.mp4 --mode avatar|pointlight ...``
- ``synergy stimuli batch DESIGN.toml --out DIR [--jobs N] [--scheduler ADDRESS]``
- ``synergy stimuli markers INPUT --out FILE.c3d|FILE.csv``

INPUT is a crowd run file (``run.npz`` of ``synergy simulate``), a motion file (BVH,
DeepMimic) or ``dataset:clip`` such as ``deepmimic:humanoid3d_walk``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stimuli.limits import RENDER_RANGES, check_clip_memory
from stimuli.options import add_options as add_biomotion_options
from stimuli.pointlight import CONDITIONS
from synergy_core.cli.data_map import add_joint_map_option, add_reading_options, joint_map_of
from synergy_core.cli.progress import Progress, counted
from synergy_core.config import option
from synergy_core.errors import SynergyError


class UsageError(SynergyError, ValueError):
    """A command-line value is malformed."""


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT, got {text!r}") from None
    (wlo, whi, _, _), (hlo, hhi, _, _) = RENDER_RANGES["width"], RENDER_RANGES["height"]
    if not (wlo <= w <= whi and hlo <= h <= hhi):
        raise argparse.ArgumentTypeError(
            f"size {text!r}: width {wlo}-{whi} and height {hlo}-{hhi} pixels"
        )
    return w, h


def _range(key: str):
    """The ``type=`` of an option with the accepted range of design key ``render.KEY``."""
    lo, hi, lo_open, integer = RENDER_RANGES[key]
    return option(lo, hi, lo_open=lo_open, integer=integer)


def _view(text: str) -> str:
    """A named viewpoint, or degrees from -360 to 360."""
    try:
        float(text)
    except ValueError:
        return text
    return str(option(-360.0, 360.0)(text))


def register(sub) -> None:
    """Add ``synergy stimuli`` and its subcommands."""
    p = sub.add_parser("stimuli", help="render walkers and crowds, batch stimulus sets, markers")
    p.set_defaults(func=lambda args: p.print_help() or 0)
    s = p.add_subparsers(dest="stimuli_command", metavar="SUBCOMMAND")

    r = s.add_parser("render", help="render one clip or crowd run to MP4 or PNG frames")
    r.add_argument("input", help="run.npz, a motion file, or dataset:clip")
    r.add_argument("--out", required=True, help="FILE.mp4, or a folder for PNG frames")
    r.add_argument("--mode", choices=("avatar", "pointlight"), default="avatar")
    r.add_argument("--condition", choices=CONDITIONS, default="upright",
                   help="point-light condition (avatars: upright or inverted)")  # fmt: skip
    r.add_argument("--size", type=_size, default=(640, 480), help="WIDTHxHEIGHT (640x480)")
    r.add_argument("--fps", type=_range("fps"), help="output frame rate (default: the input's)")
    r.add_argument("--duration", type=_range("duration_s"),
                   help="seconds; loops a periodic clip if longer")  # fmt: skip
    r.add_argument("--camera", choices=("fixed", "orbit", "follow"), default="follow")
    r.add_argument("--view", type=_view, default="oblique",
                   help="front, oblique, side, back or degrees")  # fmt: skip
    r.add_argument("--elevation", type=_range("elevation_deg"), default=10.0,
                   help="camera elevation, degrees")  # fmt: skip
    r.add_argument("--orthographic", action="store_true", help="orthographic projection")
    r.add_argument("--dot-radius", type=_range("dot_radius_px"), default=4.0,
                   help="point-light dot radius, px")  # fmt: skip
    r.add_argument("--markers", help="point-light marker set: 13 (default), 15 (Troje's: "
                   "also neck and pelvis) or comma-separated marker labels")
    r.add_argument("--no-floor", action="store_true")
    r.add_argument("--shadows", action="store_true")
    r.add_argument("--antialias", choices=("msaa", "none"), default="msaa")
    r.add_argument("--supersample", type=_range("supersample"), default=1)
    r.add_argument("--seed", type=option(0, 2**32 - 1, integer=True), default=0,
                   help="seed of the scrambled conditions")  # fmt: skip
    add_biomotion_options(r)
    r.add_argument("--force", action="store_true",
                   help="replace an existing file or a folder of PNG frames")  # fmt: skip
    add_joint_map_option(r)
    add_reading_options(r)
    r.set_defaults(func=_render)

    b = s.add_parser("batch", help="render every cell of a design TOML, with manifest.csv")
    b.add_argument("design", help="design TOML (see stimuli/designs/example.toml)")
    b.add_argument("--out", required=True, help="output folder")
    b.add_argument("--jobs", type=option(1, 256, integer=True), default=1,
                   help="parallel worker processes")  # fmt: skip
    b.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(func=_batch)

    m = s.add_parser("markers", help="export point-light markers as C3D or CSV")
    m.add_argument("input", help="run.npz, a motion file, or dataset:clip")
    m.add_argument("--out", required=True, help="FILE.c3d or FILE.csv")
    m.add_argument("--avatar", type=option(0, 10**6, integer=True), default=0,
                   help="which avatar of a crowd run")  # fmt: skip
    add_joint_map_option(m)
    add_reading_options(m)
    m.set_defaults(func=_markers)


def _render(args) -> int:
    from stimuli.camera import CameraRig, Projection
    from stimuli.figures import load_figures
    from stimuli.options import configure as configure_biomotion
    from stimuli.outputs import claim, exact_rate
    from stimuli.render import Look, render_frames
    from stimuli.video import write_video
    from synergy_core.body.markers import marker_labels

    mp4 = Path(args.out).suffix.lower() == ".mp4"
    out = claim(args.out, args.force, folder=not mp4)
    figures = load_figures(args.input, joint_map_of(args))
    fps = figures.fps if args.fps is None else args.fps
    if mp4:
        exact_rate(fps, "--fps" if args.fps is not None else f"{args.input}: frame rate")
    seconds = figures.duration_s if args.duration is None else args.duration
    n_frames = seconds * fps
    check_clip_memory(n_frames, figures.n_avatars, len(figures.names), f"{n_frames:.0f} frames")
    if args.fps is not None:
        figures = figures.resampled(args.fps)
    if args.duration is not None:
        figures = figures.repeated(max(1, int(round(args.duration * figures.fps))))
    look = Look(
        mode=args.mode,
        condition=args.condition,
        dot_radius_px=args.dot_radius,
        markers=None if args.markers is None else marker_labels(args.markers),
        floor=not args.no_floor,
        shadows=args.shadows,
        antialias=args.antialias,
        supersample=args.supersample,
    )
    try:
        view: str | float = float(args.view)
    except ValueError:
        view = args.view
    rig = CameraRig(
        args.camera,
        viewpoint=view,
        elevation_deg=args.elevation,
        projection=Projection("orthographic" if args.orthographic else "perspective"),
    )
    w, h = args.size
    figures, look, rig, extra = configure_biomotion(args, figures, look, rig)
    frames = render_frames(figures, rig, w, h, look, seed=args.seed, **extra)
    shown = counted(frames, figures.n_frames, Progress("frames rendered"))
    info = write_video(shown, out, figures.fps)
    print(
        f"wrote {info.path} ({info.frames} frames, {info.width}x{info.height}, "
        f"{info.fps:g} fps, {info.duration_s:.2f} s, sha256 {info.sha256[:12]})"
    )
    return 0


def _batch(args) -> int:
    from stimuli.batch import run_batch
    from stimuli.design import load_design

    design = load_design(args.design)
    try:
        manifest = run_batch(
            design, args.out, jobs=args.jobs, scheduler=args.scheduler,
            progress=not args.no_progress,
        )  # fmt: skip
    except KeyboardInterrupt as stop:
        from stimuli.batch import MANIFEST, read_manifest

        listed = len(read_manifest(Path(args.out))) if (Path(args.out) / MANIFEST).exists() else 0
        print(f"synergy: interrupted ({str(stop) or 'Ctrl-C'}): {listed} of {len(design.cells())} "
              f"files finished and listed in {Path(args.out) / MANIFEST}; run the same "
              "command again to resume", file=sys.stderr)  # fmt: skip
        return 130
    print(f"{len(design.cells())} files listed in {manifest}")
    return 0


def _markers(args) -> int:
    from stimuli.figures import load_figures
    from synergy_core.body.markers import Markers, point_light_set
    from synergy_core.io.c3d import write_c3d, write_marker_csv

    figures = load_figures(args.input, joint_map_of(args))
    if not 0 <= args.avatar < figures.n_avatars:
        raise UsageError(f"--avatar {args.avatar}: the input has {figures.n_avatars} avatar(s)")
    marker_set = point_light_set(figures.skeleton())
    markers = Markers(
        labels=marker_set.labels,
        positions=marker_set.positions(figures.positions[:, args.avatar]),
        fps=figures.fps,
        name=Path(str(args.input)).stem,
    )
    suffix = Path(args.out).suffix.lower()
    if suffix == ".c3d":
        write_c3d(markers, args.out)
    elif suffix == ".csv":
        write_marker_csv(markers, args.out)
    else:
        raise UsageError(f"--out {args.out}: use a .c3d or .csv file name")
    print(f"wrote {args.out} ({markers.n_markers} markers, {markers.n_frames} frames)")
    return 0
