"""TOML configuration and numbers validated on entry: every error names the key or option.

:class:`Table` wraps one TOML table with its place in the file (``path [group] #2``), reads
typed values with defaults and checks, and refuses unknown keys (:meth:`Table.done`).

Numbers a user gives (command-line options, TOML keys, file headers) pass :func:`check`
or an :func:`option` type, so a non-finite, non-positive or absurd value stops the command
with one line naming the option or key and the accepted range (``argument --fps: '1e6'
is not a finite number from 1 to 1000``), instead of a traceback later or a silently
wrong result; :func:`fits_in_memory` refuses up front what would not fit, saying how much
it would need.
"""

from __future__ import annotations

import argparse
import math
import os
import tomllib
from pathlib import Path

import numpy as np

from synergy_core.errors import ConfigError, SynergyError

#: Largest crowd simulation rate, Hz, and scenario duration, seconds (one day): here, not in
#: ``synergy_core.crowd.scenario``, so ``synergy simulate --duration`` is checked by a parser
#: that does not import the crowd package.
MAX_FPS = 1000.0
MAX_DURATION_S = 86400.0


class Table:
    """A TOML table with the file and key path for error messages."""

    def __init__(self, data: dict, where: str) -> None:
        self.data = data
        self.where = where
        self.used: set[str] = set()

    def err(self, name: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.where}: key '{name}' {problem}")

    def get(self, name: str, kind, default=..., check=None, problem: str = ""):
        self.used.add(name)
        if name not in self.data:
            if default is ...:
                raise self.err(name, "is required")
            return default
        value = self.data[name]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.err(name, f"must be {names}, got {value!r}")
        if check is not None and not check(value):
            raise self.err(name, f"{problem}, got {value!r}")
        return value

    def points(self, name: str, default=...) -> np.ndarray | None:
        value = self.get(name, list, default)
        if value is None:
            return None
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise self.err(name, "must be a list of [x, z] pairs of numbers") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
            raise self.err(name, f"must be a list of [x, z] pairs of numbers, got {value!r}")
        return arr

    def point(self, name: str, default=...) -> np.ndarray:
        """One floor point ``[x, z]`` in metres, shape (2,)."""
        value = self.get(name, list, default)
        arr = (
            np.asarray(value, dtype=float)
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            else np.zeros(0)
        )
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise self.err(name, f"must be a point [x, z] of two numbers (metres), got {value!r}")
        return arr

    def table(self, name: str, required: bool = False) -> Table:
        self.used.add(name)
        value = self.data.get(name, None)
        if value is None:
            if required:
                raise self.err(name, "(a table) is required")
            value = {}
        if not isinstance(value, dict):
            raise self.err(name, "must be a table")
        return Table(value, f"{self.where} [{name}]")

    def tables(self, name: str) -> list[Table]:
        self.used.add(name)
        value = self.data.get(name, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.err(name, "must be an array of tables [[...]]")
        return [Table(v, f"{self.where} [[{name}]] #{i + 1}") for i, v in enumerate(value)]

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(f"{self.where}: unknown key(s) {unknown}")


class RangeError(SynergyError, ValueError):
    """A number is not finite, of the wrong kind, or outside its accepted range."""


class MemoryLimitError(SynergyError, MemoryError):
    """A request would need more memory than the machine has available."""


def _range_text(lo: float | None, hi: float | None, lo_open: bool, integer: bool) -> str:
    kind = "an integer" if integer else "a finite number"
    if lo is not None and hi is not None:
        if lo_open:
            return f"{kind} above {lo:g} and up to {hi:g}"
        return f"{kind} from {lo:g} to {hi:g}"
    if lo is not None:
        return f"{kind} {'above' if lo_open else 'of at least'} {lo:g}"
    if hi is not None:
        return f"{kind} up to {hi:g}"
    return kind


def check(
    value,
    name: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    integer: bool = False,
):
    """Return ``value`` (as float, or int with ``integer``) if it is in range.

    Parameters
    ----------
    value : int, float or str
        The number (a string is parsed).
    name : str
        What to call it in the message: ``--fps``, ``render.duration_s``, ``file.c3d:
        header rate``.
    lo, hi : float, optional
        Accepted range, inclusive (``lo`` exclusive with ``lo_open``).
    integer : bool
        Only whole numbers are accepted.

    Raises
    ------
    RangeError
        Naming ``name``, the value and the accepted range.
    """
    expect = _range_text(lo, hi, lo_open, integer)
    if isinstance(value, bool):
        raise RangeError(f"{name} {value!r}: must be {expect}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RangeError(f"{name} {value!r}: must be {expect}") from None
    bad = not math.isfinite(number)
    bad = bad or (lo is not None and (number <= lo if lo_open else number < lo))
    bad = bad or (hi is not None and number > hi)
    if integer and not bad:
        bad = number != int(number)
    if bad:
        raise RangeError(f"{name} {value!r}: must be {expect}")
    return int(number) if integer else number


def option(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    integer: bool = False,
):
    """An ``argparse`` ``type=`` callable applying :func:`check` (argparse names the option)."""

    def parse(text: str):
        try:
            return check(text, "value", lo, hi, lo_open=lo_open, integer=integer)
        except RangeError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {_range_text(lo, hi, lo_open, integer)}"
            ) from None

    parse.__name__ = "integer" if integer else "number"
    parse.accepted = (lo, hi, lo_open, integer)  # read by the tests of every option
    return parse


def available_bytes() -> int:
    """Memory the system can give now (``MemAvailable``), bytes."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def fits_in_memory(n_bytes: float, what: str) -> None:
    """Refuse up front a request needing more than the available memory.

    Raises
    ------
    MemoryLimitError
        Saying what needs how much and how much is available.
    """
    free = available_bytes()
    if n_bytes > free:
        raise MemoryLimitError(
            f"{what} would need {n_bytes / 2**30:.3g} GiB of memory; {free / 2**30:.3g} GiB "
            "is available. Ask for less (shorter, fewer, smaller)."
        )


def read_toml(path: Path, what: str) -> dict:
    """The tables of a TOML file; a missing file or bad TOML is one error naming the file.

    Parameters
    ----------
    path : Path
    what : str
        What the file is, for the message (``"design"``: "design file not found").

    Raises
    ------
    ConfigError
    """
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: {what} file not found") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from None
