"""How figures look: the render settings shared by the offline renderer and live displays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stimuli.masks import KINDS as MASKS
from stimuli.pointlight import CONDITIONS
from synergy_core.errors import SynergyError

MODES = ("avatar", "pointlight")
BODIES = ("smooth", "capsules")
GROUNDS = ("grid", "plain")

#: Avatar colours (RGB 0..1), cycled over the avatars.
PALETTE = (
    (0.85, 0.33, 0.20),
    (0.20, 0.47, 0.80),
    (0.30, 0.70, 0.35),
    (0.90, 0.70, 0.15),
    (0.60, 0.35, 0.75),
    (0.15, 0.70, 0.70),
    (0.85, 0.45, 0.65),
    (0.55, 0.55, 0.55),
)
#: Direction the key light shines in (world frame): from above, front-left.
LIGHT_DIRECTION = np.array([-0.4, -1.0, -0.6])


class RenderError(SynergyError, ValueError):
    """Impossible render settings."""


@dataclass(frozen=True)
class Look:
    """How figures look.

    Parameters
    ----------
    mode : {"avatar", "pointlight"}
    condition : str
        Point-light condition (``stimuli.pointlight.CONDITIONS``); avatars accept
        ``upright`` and ``inverted``.
    dot_radius_px : float
        Point-light dot radius, pixels.
    markers : tuple of str, optional
        Point-light markers to show, labels of
        :func:`synergy_core.body.markers.point_light_set` (head, left_shoulder, ...);
        default all 13.
    colours : tuple of RGB tuples, optional
        Avatar colours (0..1), cycled over avatars; default ``PALETTE``.
    floor, shadows : bool
        Draw a floor plane (y = 0) / directional-light shadows (avatar mode).
    light_intensity : float
        Directional light intensity (pyrender units).
    ambient : float
        Ambient light level, 0..1.
    background : RGB tuple
        Background colour of avatar scenes, 0..1 (point-light displays are black).
    shading : {"lambert", "pbr"}
        ``lambert``: the lean shader of ``stimuli/shaders`` (diffuse + ambient, one
        bilinear shadow tap), several times cheaper per pixel on the CPU rasteriser;
        ``pbr``: pyrender's physically based shader with 3x3 PCF shadows.
    antialias : {"msaa", "none"}
        ``msaa``: pyrender's 4x multisampled framebuffer (smooth edges; on the CPU
        rasteriser it costs 2 to 3 times the frame time); ``none``: one sample per pixel.
    supersample : int
        Further anti-aliasing by rendering ``supersample`` times larger and averaging
        blocks (works on every platform, OSMesa included).
    segments : int
        Subdivisions around each capsule or tube.
    body : {"smooth", "capsules"}
        ``smooth``: one skinned tube mesh per avatar (``stimuli.skin``); ``capsules``:
        one capsule per bone (``stimuli.puppet``).
    ground : {"grid", "plain"}
        Checkerboard ground of 1 m tiles (depth cue) or a plain grey floor.
    dot_level : int
        Grey level 0..255 of point-light dots (``stimuli.monitor.Monitor.level_of``).
    lifetime_frames : int, optional
        Limited-lifetime dots (``stimuli.lifetime``): each of ``n_dots`` dots per walker
        lives this many frames at one place on a limb; None shows the markers.
    n_dots : int
        Limited-lifetime dots per walker.
    mask : {"scrambled", "random"}, optional
        Noise mask (``stimuli.masks``) of ``mask_dots`` dots in a region ``mask_scale``
        times the walkers' box.
    occlusion : bool
        Hide marker dots behind the walker's own body (``stimuli.occlusion``).
    """

    mode: str = "avatar"
    condition: str = "upright"
    dot_radius_px: float = 3.0
    markers: tuple[str, ...] | None = None
    colours: tuple[tuple[float, float, float], ...] = PALETTE
    floor: bool = True
    shadows: bool = False
    light_intensity: float = 3.0
    ambient: float = 0.35
    background: tuple[float, float, float] = (0.62, 0.66, 0.70)
    shading: str = "lambert"
    antialias: str = "msaa"
    supersample: int = 1
    segments: int = 12
    body: str = "smooth"
    ground: str = "grid"
    dot_level: int = 255
    lifetime_frames: int | None = None
    n_dots: int = 8
    mask: str | None = None
    mask_dots: int = 50
    mask_scale: float = 2.0
    occlusion: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise RenderError(f"mode must be one of {MODES}, got {self.mode!r}")
        allowed = CONDITIONS if self.mode == "pointlight" else ("upright", "inverted")
        if self.condition not in allowed:
            raise RenderError(
                f"condition {self.condition!r} is not available in {self.mode} mode; use {allowed}"
            )
        if self.shading not in ("lambert", "pbr"):
            raise RenderError(f"shading must be 'lambert' or 'pbr', got {self.shading!r}")
        if self.antialias not in ("msaa", "none"):
            raise RenderError(f"antialias must be 'msaa' or 'none', got {self.antialias!r}")
        if self.supersample < 1 or self.segments < 4 or self.segments % 2:
            raise RenderError("supersample must be >= 1 and segments an even number >= 4")
        if self.dot_radius_px <= 0 or not self.colours:
            raise RenderError("dot_radius_px must be positive and colours non-empty")
        if self.body not in BODIES or self.ground not in GROUNDS:
            raise RenderError(f"body must be one of {BODIES} and ground one of {GROUNDS}")
        if not 0 <= self.dot_level <= 255:
            raise RenderError(f"dot_level must be within 0..255, got {self.dot_level}")
        if self.lifetime_frames is not None and (self.lifetime_frames < 1 or self.n_dots < 1):
            raise RenderError("limited lifetime needs lifetime_frames >= 1 and n_dots >= 1")
        if self.mask is not None and (self.mask not in MASKS or self.mask_dots < 1):
            raise RenderError(f"mask must be one of {MASKS} with mask_dots >= 1")
