"""Biological-motion options of ``synergy stimuli render`` (and their batch factors).

``--treadmill`` (walk in place, :mod:`stimuli.placement`), ``--azimuth DEG`` (facing
direction relative to the viewer), ``--lifetime FRAMES --dots N`` (limited-lifetime
dots, :mod:`stimuli.lifetime`), ``--mask scrambled|random --mask-dots N`` (noise masks,
:mod:`stimuli.masks`), ``--monitor MONITOR.toml`` with ``--dot-deg`` and
``--dot-luminance`` (visual angle and luminance, :mod:`stimuli.monitor`),
``--occlusion`` (dots hidden behind the body, :mod:`stimuli.occlusion`),
``--fourier-out FILE`` (Troje's Fourier walker, :mod:`stimuli.fourier`), ``--body``,
``--ground``, ``--scenario`` (columns, goals and corridors drawn, :mod:`stimuli.scene`)
and ``--distance`` (fixes the camera distance; otherwise the camera frames the crowd).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from stimuli.camera import CameraRig
from stimuli.limits import bio_option
from stimuli.look import BODIES, GROUNDS, Look
from stimuli.masks import KINDS
from synergy_core.errors import SynergyError

if TYPE_CHECKING:
    from stimuli.figures import Figures

#: Clips shorter than this (seconds) are one gait cycle for ``--fourier-out``.
ONE_CYCLE_S = 2.0


class OptionError(SynergyError, ValueError):
    """Biological-motion options that do not go together."""


def add_options(r) -> None:
    """Add the options to the ``render`` parser ``r``."""
    r.add_argument("--treadmill", action="store_true", help="walk in place (root motion removed)")
    r.add_argument("--azimuth", type=bio_option("azimuth"), metavar="DEG",
                   help="facing direction: 0 towards the viewer, 90 walking to the viewer's "
                        "right, -90 left, 180 away (overrides --view)")  # fmt: skip
    r.add_argument("--lifetime", type=bio_option("lifetime"), metavar="FRAMES",
                   help="limited-lifetime dots on the limbs, each living FRAMES frames")
    r.add_argument("--dots", type=bio_option("dots"), default=8, metavar="N",
                   help="limited-lifetime dots per walker (default 8)")
    r.add_argument("--mask", choices=KINDS, help="point-light noise mask")
    r.add_argument("--mask-dots", type=bio_option("mask_dots"), default=50, metavar="N",
                   help="mask dots (50)")
    r.add_argument("--mask-scale", type=bio_option("mask_scale"), default=2.0,
                   help="mask region relative to the walker's box (2.0)")
    r.add_argument("--occlusion", action="store_true",
                   help="hide point-light dots behind the walker's own body")
    r.add_argument("--monitor", metavar="MONITOR.toml", help="monitor for sizes in degrees")
    r.add_argument("--dot-deg", type=bio_option("dot_deg"), metavar="DEG",
                   help="dot diameter in degrees of visual angle (needs --monitor)")
    r.add_argument("--dot-luminance", type=bio_option("dot_luminance"), metavar="CD_M2",
                   help="dot luminance in cd/m^2 (needs --monitor)")
    r.add_argument("--fourier-out", metavar="FILE",
                   help="also write the walker as Troje's Fourier representation (BML text)")
    r.add_argument("--harmonics", type=bio_option("harmonics"), default=8,
                   help="harmonics of --fourier-out (8)")
    r.add_argument("--body", choices=BODIES, default="smooth", help="avatar body (smooth)")
    r.add_argument("--ground", choices=GROUNDS, default="grid", help="floor (grid)")
    r.add_argument("--scenario", help="draw this scenario's columns, goals and corridors")
    r.add_argument("--distance", type=bio_option("distance"), metavar="M",
                   help="camera distance in metres (default: frame every avatar)")


def configure(args, figures: Figures, look: Look, rig: CameraRig):
    """Apply the options to the figures, look and camera of one render.

    Returns
    -------
    figures : Figures
        In place on a treadmill if asked for.
    look : Look
    rig : CameraRig
    extra : dict
        ``layout`` and ``belt`` keyword arguments of :func:`stimuli.render.render_frames`.
    """
    pointlight_only = {
        "--lifetime": args.lifetime,
        "--mask": args.mask,
        "--dot-deg": args.dot_deg,
        "--dot-luminance": args.dot_luminance,
        "--occlusion": args.occlusion or None,
    }
    for flag, value in pointlight_only.items():
        if value is not None and look.mode != "pointlight":
            raise OptionError(f"{flag} needs --mode pointlight")
    if (args.dot_deg is not None or args.dot_luminance is not None) and args.monitor is None:
        raise OptionError("--dot-deg and --dot-luminance need --monitor MONITOR.toml")
    changes: dict = {"body": args.body, "ground": args.ground, "n_dots": args.dots,
                     "lifetime_frames": args.lifetime, "mask": args.mask,
                     "mask_dots": args.mask_dots, "mask_scale": args.mask_scale,
                     "occlusion": args.occlusion}  # fmt: skip
    if args.monitor is not None:
        from stimuli.monitor import load_monitor

        monitor = load_monitor(args.monitor)
        if args.dot_deg is not None:
            if not args.dot_deg > 0:
                raise OptionError(f"--dot-deg must be positive, got {args.dot_deg}")
            changes["dot_radius_px"] = monitor.deg_to_px(args.dot_deg) / 2.0
        if args.dot_luminance is not None:
            changes["dot_level"] = monitor.level_of(args.dot_luminance)
    look = replace(look, **changes)
    rig = place_camera(rig, args.azimuth, args.distance)
    extra: dict = {}
    if args.treadmill:
        figures, extra["belt"] = on_treadmill(figures)
    if args.scenario is not None:
        from stimuli.scene import Layout

        extra["layout"] = Layout.from_scenario(args.scenario)
    if args.fourier_out is not None:
        walker = fourier_walker(figures, args.harmonics)
        walker.write(args.fourier_out)
        print(f"wrote {args.fourier_out} (Fourier walker, {walker.n_harmonics} harmonics, "
              f"period {walker.period_s:.3f} s)")  # fmt: skip
    return figures, look, rig, extra


def place_camera(rig: CameraRig, azimuth_deg: float | None, distance: float | None) -> CameraRig:
    """The rig with an azimuth (walker's facing direction) and fit framing unless the
    distance is given."""
    from stimuli.placement import viewpoint_of_azimuth

    if azimuth_deg is not None:
        rig = replace(rig, viewpoint=viewpoint_of_azimuth(azimuth_deg))
    if distance is not None and not distance > 0:
        raise OptionError(f"--distance must be positive, got {distance}")
    return replace(rig, distance=distance, framing="sphere" if distance else "fit")


def on_treadmill(figures: Figures) -> tuple[Figures, np.ndarray]:
    """Figures walking in place and the belt offset (F, 3) of the ground."""
    from stimuli.figures import Figures
    from stimuli.placement import treadmill

    positions, belt = treadmill(figures.positions)
    return Figures(positions, figures.parents, figures.names, figures.fps), belt


def fourier_walker(figures: Figures, n_harmonics: int):
    """Troje's Fourier representation of the first avatar's point-light markers, in place.

    The period is estimated from the dots (:func:`stimuli.pointlight.estimate_period`);
    a clip shorter than ``ONE_CYCLE_S`` is taken as one gait cycle (a DeepMimic clip, a
    synthesised cycle) and looped to three cycles first.
    """
    from stimuli.figures import Figures
    from stimuli.fourier import encode
    from stimuli.placement import treadmill
    from stimuli.pointlight import estimate_period
    from stimuli.render import point_light_markers
    from synergy_core.body.markers import point_light_set

    one = Figures(treadmill(figures.positions[:, :1])[0], figures.parents, figures.names,
                  figures.fps)  # fmt: skip
    if one.duration_s < ONE_CYCLE_S:  # one gait cycle: looped (continuing) to three
        one = one.repeated(3 * one.period_frames())
    markers = point_light_markers(one)
    period_s = estimate_period(markers, one.fps)
    labels = point_light_set(one.skeleton()).labels
    most = (int(np.floor(period_s * one.fps + 1e-9)) - 1) // 2
    return encode(markers[:, 0], one.fps, period_s, min(n_harmonics, most), labels)
