"""Monitor descriptions: sizes in degrees of visual angle, luminance to pixel levels.

A dot or figure of size s seen from distance d subtends ``2 atan(s / 2d)`` (DESIGN.md
section 7); a monitor of width ``width_cm`` showing ``resolution[0]`` pixels across
has ``resolution[0] / width_cm`` pixels per centimetre. A monitor TOML::

    [monitor]
    name = "lab-1"
    width_cm = 53.0              # visible width of the picture
    distance_cm = 57.0           # eye to screen
    resolution = [1920, 1080]    # pixels
    gamma = 2.2                  # display gamma (L = L_max * (v / 255) ** gamma)
    max_luminance_cd_m2 = 100.0  # luminance of full white
    min_luminance_cd_m2 = 0.0    # luminance of black

A rendered stimulus shown pixel for pixel on this monitor then has the sizes asked
for here. The live presentation (PsychoPy) uses the same :class:`Monitor` to convert
the renderer's pixel positions into its own units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from synergy_core.config import read_toml
from synergy_core.errors import ConfigError

KEYS = ("name", "width_cm", "distance_cm", "resolution", "gamma",
        "max_luminance_cd_m2", "min_luminance_cd_m2")  # fmt: skip


@dataclass(frozen=True)
class Monitor:
    """A display seen from a viewing distance.

    Parameters
    ----------
    width_cm : float
        Visible width of the picture, centimetres.
    distance_cm : float
        Viewing distance, centimetres.
    resolution : tuple of int
        (width, height) in pixels.
    gamma : float
        Display gamma.
    max_luminance_cd_m2, min_luminance_cd_m2 : float
        Luminance of full white and of black, cd/m^2.
    name : str
    """

    width_cm: float
    distance_cm: float
    resolution: tuple[int, int]
    gamma: float = 2.2
    max_luminance_cd_m2: float = 100.0
    min_luminance_cd_m2: float = 0.0
    name: str = "monitor"

    @property
    def px_per_cm(self) -> float:
        return self.resolution[0] / self.width_cm

    def deg_to_cm(self, deg: float) -> float:
        """Size on the screen (cm) that subtends ``deg`` degrees: ``2 d tan(deg / 2)``."""
        return 2.0 * self.distance_cm * math.tan(math.radians(deg) / 2.0)

    def cm_to_deg(self, cm: float) -> float:
        """Visual angle (degrees) of ``cm`` centimetres on the screen: ``2 atan(s / 2d)``."""
        return math.degrees(2.0 * math.atan(cm / (2.0 * self.distance_cm)))

    def deg_to_px(self, deg: float) -> float:
        """Pixels on the screen that subtend ``deg`` degrees (centred on the line of sight)."""
        return self.deg_to_cm(deg) * self.px_per_cm

    def px_to_deg(self, px: float) -> float:
        return self.cm_to_deg(px / self.px_per_cm)

    def level_of(self, luminance_cd_m2: float) -> int:
        """Pixel level 0..255 that shows ``luminance_cd_m2`` (inverse gamma)."""
        lo, hi = self.min_luminance_cd_m2, self.max_luminance_cd_m2
        if not lo <= luminance_cd_m2 <= hi:
            raise ConfigError(
                f"luminance {luminance_cd_m2:g} cd/m^2 is outside the monitor's range "
                f"[{lo:g}, {hi:g}]"
            )
        return int(round(255.0 * ((luminance_cd_m2 - lo) / (hi - lo)) ** (1.0 / self.gamma)))


def load_monitor(path: str | Path) -> Monitor:
    """Read and validate a monitor TOML; errors name the file and the key.

    Raises
    ------
    ConfigError
    """
    path = Path(path)
    raw = read_toml(path, "monitor")
    table = raw.get("monitor")
    if not isinstance(table, dict) or set(raw) != {"monitor"}:
        raise ConfigError(f"{path}: needs exactly one [monitor] table")
    for key in table:
        if key not in KEYS:
            raise ConfigError(f"{path}: [monitor.{key}] unknown key; keys are {', '.join(KEYS)}")

    def number(key: str, default: float | None = None, low: float = 0.0,
               high: float = 1e4) -> float:  # fmt: skip
        value = table.get(key, default)
        if value is None:
            raise ConfigError(f"{path}: [monitor.{key}] is required")
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or not low <= value <= high:
            raise ConfigError(f"{path}: [monitor.{key}] must be a finite number from {low:g} "
                              f"to {high:g}, got {value!r}")  # fmt: skip
        return float(value)

    res = table.get("resolution")
    if (
        not isinstance(res, list)
        or len(res) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in res)
    ):
        raise ConfigError(f"{path}: [monitor.resolution] must be [width, height] in pixels")
    width, distance = number("width_cm"), number("distance_cm")
    if width == 0 or distance == 0:
        raise ConfigError(f"{path}: [monitor.width_cm] and distance_cm must be positive")
    lo, hi = number("min_luminance_cd_m2", 0.0), number("max_luminance_cd_m2", 100.0)
    if hi <= lo:
        raise ConfigError(f"{path}: [monitor.max_luminance_cd_m2] must exceed the minimum")
    gamma = number("gamma", 2.2, high=10.0)
    if gamma == 0:
        raise ConfigError(f"{path}: [monitor.gamma] must be positive")
    name = table.get("name", path.stem)
    if not isinstance(name, str):
        raise ConfigError(f"{path}: [monitor.name] must be a string")
    return Monitor(width, distance, (res[0], res[1]), gamma, hi, lo, name)
