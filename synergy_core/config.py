"""TOML configuration validated on load: every error names the file and the key.

:class:`Table` wraps one TOML table with its place in the file (``path [group] #2``), reads
typed values with defaults and checks, and refuses unknown keys (:meth:`Table.done`).
"""

from __future__ import annotations

import numpy as np

from synergy_core.errors import ConfigError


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

