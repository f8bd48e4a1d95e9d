"""Calibrated displays: a monitor TOML, validated on load, that feeds PsychoPy's Monitor.

A monitor file (``[display] monitor = "lab.toml"`` in a design, relative to the design)::

    [monitor]
    name = "lab-lcd"
    width_cm = 53.1          # visible width of the screen
    distance_cm = 57.0       # eye to screen
    resolution = [1920, 1080]
    gamma = 2.2              # or a measured table:
    # gamma_table = { levels = [0.0, 0.25, 0.5, 0.75, 1.0],
    #                 luminance = [0.4, 6.1, 27.0, 66.3, 121.0] }   # cd/m^2
    min_luminance_cd_m2 = 0.4   # at colour value -1 (black)
    max_luminance_cd_m2 = 121.0 # at colour value +1 (white)

:func:`load_monitor` is psychopy-free (``synergy experiment check`` validates it);
:meth:`MonitorSpec.apply` writes it into a ``psychopy.monitors.Monitor`` (setWidth,
setDistance, setSizePix, setGammaGrid with the gamma fitted by PsychoPy's
``GammaCalculator`` for a measured table), and :meth:`MonitorSpec.colour` turns a
luminance in cd/m^2 into PsychoPy's colour value through that gamma (the Monitor's
``lineariseLums``). The window's own gamma ramp is left as the system has it: the
linearisation is done in software, for the luminances a design asks for.

The keys are those of ``stimuli.monitor`` (the renderer's ``--monitor`` file), so one
file with a gamma number serves both; a measured ``gamma_table`` and the luminance range
are required here (a calibrated display), where the renderer assumes defaults.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from synergy_core import SynergyError
from synergy_core.config import RangeError, check

KEYS = {"name", "width_cm", "distance_cm", "resolution", "gamma", "gamma_table",
        "min_luminance_cd_m2", "max_luminance_cd_m2"}  # fmt: skip
#: Key -> (lowest, highest, lowest excluded).
RANGES = {
    "width_cm": (0.0, 1000.0, True),
    "distance_cm": (0.0, 10000.0, True),
    "gamma": (0.1, 10.0, False),
    "min_luminance_cd_m2": (0.0, 100000.0, False),
    "max_luminance_cd_m2": (0.0, 100000.0, True),
}


class MonitorError(SynergyError, ValueError):
    """A monitor file is invalid; the message names the file and the key."""


def _fail(path: Path, key: str, problem: str):
    raise MonitorError(f"{path}: [monitor.{key}] {problem}")


def _number(path: Path, key: str, value, lo, hi, lo_open=False, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        _fail(path, key, f"must be a number, got {value!r}")
    try:
        return check(value, "", lo, hi, lo_open=lo_open, integer=integer)
    except RangeError as err:
        _fail(path, key, str(err).strip())


@dataclass(frozen=True)
class MonitorSpec:
    """A validated monitor description.

    Attributes
    ----------
    path : Path
    name : str
    width_cm, distance_cm : float
    resolution : tuple of int
        Screen pixels (width, height).
    gamma : float
        The gamma of ``L = Lmin + (Lmax - Lmin) v**gamma`` (v = level 0..1), given or
        fitted to ``gamma_table`` by PsychoPy's ``GammaCalculator``.
    luminance_min, luminance_max : float
        cd/m^2 at black and white (file keys ``min_luminance_cd_m2``,
        ``max_luminance_cd_m2``, as in ``stimuli.monitor``).
    table : tuple of (levels, luminance) or None
        The measured gamma table, when one was given.
    """

    path: Path
    name: str
    width_cm: float
    distance_cm: float
    resolution: tuple[int, int]
    gamma: float
    luminance_min: float
    luminance_max: float
    table: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    def geometry(self, mon) -> None:
        """Write width, distance and resolution into a ``psychopy.monitors.Monitor``."""
        mon.setWidth(self.width_cm)
        mon.setDistance(self.distance_cm)
        mon.setSizePix(list(self.resolution))

    def check_window(self, size, fullscreen: bool) -> None:
        """A full-screen window must have the monitor's resolution (else sizes in degrees
        would be wrong); raises ``experiments.timing.DisplayError`` naming the file."""
        if fullscreen and tuple(int(v) for v in size) != self.resolution:
            from experiments.timing import DisplayError

            w, h = self.resolution
            raise DisplayError(f"{self.path}: [monitor.resolution] is {w}x{h} but the screen "
                               f"is {int(size[0])}x{int(size[1])}: set the screen's resolution "
                               "or correct the monitor file")  # fmt: skip

    def apply(self, mon) -> None:
        """Write geometry and calibration into a ``psychopy.monitors.Monitor``."""
        self.geometry(mon)
        grid = [[self.luminance_min, self.luminance_max, self.gamma, 0.0, 0.0, 0.0]] * 4
        mon.setGamma(self.gamma)
        mon.setGammaGrid(grid)
        mon.setLineariseMethod(1)  # y = a + (b x)^gamma, inverted by lineariseLums
        if self.table is not None:
            mon.setLevelsPre([255.0 * v for v in self.table[0]])
            mon.setLumsPre([list(self.table[1])] * 4)

    def monitor(self):
        """A new ``psychopy.monitors.Monitor`` of this description (not saved)."""
        from psychopy import logging, monitors

        level = logging.console.level
        logging.console.setLevel(logging.ERROR)  # "not found ... temporary": as intended
        try:
            mon = monitors.Monitor(self.name, autoLog=False)
        finally:
            logging.console.setLevel(level)
        self.apply(mon)
        return mon

    def check_luminance(self, luminance) -> None:
        """Raise :class:`MonitorError` unless ``luminance`` (cd/m^2) is in the range."""
        lo, hi = self.luminance_min, self.luminance_max
        number = isinstance(luminance, int | float) and not isinstance(luminance, bool)
        if not (number and math.isfinite(luminance) and lo <= luminance <= hi):
            raise MonitorError(f"{self.path}: a luminance of {luminance!r} cd/m^2 is outside "
                               f"this monitor's range [{lo:g}, {hi:g}]")  # fmt: skip

    def colour(self, luminance: float, mon=None) -> float:
        """PsychoPy colour value (-1..1) that shows ``luminance`` cd/m^2.

        Through the Monitor's ``lineariseLums`` (inverse gamma); a luminance outside
        the monitor's range raises :class:`MonitorError` naming it.
        """
        self.check_luminance(luminance)
        lo, hi = self.luminance_min, self.luminance_max
        mon = mon or self.monitor()
        fraction = (float(luminance) - lo) / (hi - lo)  # lineariseLums takes 0..1 of the range
        level = float(mon.lineariseLums([fraction])[0])
        return 2.0 * min(1.0, max(0.0, level)) - 1.0

    def luminance(self, colour: float) -> float:
        """cd/m^2 shown by PsychoPy colour value ``colour`` (PsychoPy's ``gammaFun``)."""
        from psychopy.monitors.calibTools import gammaFun

        level = (float(colour) + 1.0) / 2.0
        return float(gammaFun([level], self.luminance_min, self.luminance_max, self.gamma)[0])

    def sidecar(self) -> dict:
        """What the session sidecar records of the monitor used."""
        out = {"file": self.path.name, "name": self.name, "width_cm": self.width_cm,
               "distance_cm": self.distance_cm, "resolution": list(self.resolution),
               "gamma": self.gamma, "min_luminance_cd_m2": self.luminance_min,
               "max_luminance_cd_m2": self.luminance_max}  # fmt: skip
        if self.table is not None:
            out["gamma_table"] = {"levels": list(self.table[0]),
                                  "luminance": list(self.table[1])}  # fmt: skip
        return out


def _table(path: Path, raw) -> tuple[tuple[float, ...], tuple[float, ...]]:
    key = "gamma_table"
    if not isinstance(raw, dict) or set(raw) != {"levels", "luminance"}:
        _fail(path, key, "must be { levels = [...], luminance = [...] } (levels 0..1, cd/m^2)")
    levels, lums = raw["levels"], raw["luminance"]
    for name, values in (("levels", levels), ("luminance", lums)):
        if not isinstance(values, list) or len(values) < 3:
            _fail(path, f"{key}.{name}", "needs a list of at least 3 numbers")
    if len(levels) != len(lums):
        _fail(path, key, f"{len(levels)} levels but {len(lums)} luminances")
    lv = [_number(path, f"{key}.levels", v, 0.0, 1.0) for v in levels]
    lm = [_number(path, f"{key}.luminance", v, 0.0, 100000.0) for v in lums]
    if lv[0] != 0.0 or lv[-1] != 1.0:
        _fail(path, f"{key}.levels", "must start at 0 (black) and end at 1 (white)")
    if any(b <= a for a, b in zip(lv, lv[1:], strict=False)):
        _fail(path, f"{key}.levels", "must increase")
    if any(b <= a for a, b in zip(lm, lm[1:], strict=False)):
        _fail(path, f"{key}.luminance", "must increase with the level (a monotonic display)")
    return tuple(lv), tuple(lm)


def _fit_gamma(levels, lums) -> float:
    """Gamma of a measured table, fitted by PsychoPy's ``GammaCalculator``."""
    from psychopy.monitors import GammaCalculator

    calc = GammaCalculator(inputs=list(levels), lums=list(lums), eq=1)
    return float(calc.gamma)


def load_monitor(path: str | Path) -> MonitorSpec:
    """Read and validate a monitor TOML.

    Raises
    ------
    MonitorError
        One line naming the file and the key.
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise MonitorError(f"{path}: monitor file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise MonitorError(f"{path}: not valid TOML ({err})") from None
    if set(raw) != {"monitor"} or not isinstance(raw["monitor"], dict):
        raise MonitorError(f"{path}: needs one table [monitor] and nothing else")
    m = raw["monitor"]
    for key in m:
        if key not in KEYS:
            _fail(path, key, f"unknown key; keys are {', '.join(sorted(KEYS))}")
    for key in ("width_cm", "distance_cm", "resolution"):
        if key not in m:
            _fail(path, key, "missing")
    name = m.get("name", path.stem)
    if not isinstance(name, str) or not name:
        _fail(path, "name", f"must be a non-empty string, got {name!r}")
    values = {k: _number(path, k, m[k], *r) for k, r in RANGES.items() if k in m}
    res = m["resolution"]
    if not isinstance(res, list) or len(res) != 2:
        _fail(path, "resolution", f"must be [width, height] in pixels, got {res!r}")
    res = tuple(int(_number(path, "resolution", v, 1, 20000, integer=True)) for v in res)
    if ("gamma" in m) == ("gamma_table" in m):
        _fail(path, "gamma", "give either gamma (a number) or gamma_table (measured), one of them")
    table = None
    if "gamma_table" in m:
        table = _table(path, m["gamma_table"])
        ends = (("min_luminance_cd_m2", table[1][0]), ("max_luminance_cd_m2", table[1][-1]))
        for key, value in ends:
            given = values.setdefault(key, value)
            if abs(given - value) > 0.01 * max(abs(value), 1e-9):
                _fail(path, key, f"{given:g} disagrees with the gamma table's {value:g} cd/m^2")
        gamma = _fit_gamma(*table)
    else:
        gamma = values["gamma"]
        for key in ("min_luminance_cd_m2", "max_luminance_cd_m2"):
            if key not in values:
                _fail(path, key, "missing (cd/m^2, measured with a photometer)")
    if values["max_luminance_cd_m2"] <= values["min_luminance_cd_m2"]:
        _fail(path, "max_luminance_cd_m2", "must be above min_luminance_cd_m2")
    lo, hi = values["min_luminance_cd_m2"], values["max_luminance_cd_m2"]
    return MonitorSpec(path, name, values["width_cm"], values["distance_cm"], res, gamma, lo, hi,
                       table)  # fmt: skip
