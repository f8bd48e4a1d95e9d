"""Simulated sessions through the real writer: ``synergy experiment simulate`` in a subprocess.

The analysis never imports ``experiments``: power and recovery write session files with
the sessions' own command (CONTRACTS.md, "Headless simulation for analysis") and read
them back with :func:`analysis.io.load_sessions`, exactly as a lab's data would be read.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

from analysis.errors import AnalysisError

#: The ``synergy`` command of this interpreter (works without the console script on PATH).
SYNERGY = [sys.executable, "-c", "import sys; from synergy_core.cli import main; sys.exit(main())"]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace('"', '\\"') + '"'
    return repr(value)


def simulate_sessions(design: str | Path, out: str | Path, participants: int, seed: int,
                      overrides: dict | None = None, timeout_s: float = 600.0) -> Path:  # fmt: skip
    """Run ``synergy experiment simulate DESIGN --out OUT --participants N --seed S``.

    Parameters
    ----------
    design : path-like
        Experiment design TOML.
    out : path-like
        Folder for the session files (must not hold these sessions yet).
    participants : int
    seed : int
    overrides : dict, optional
        Dotted key -> value, passed as ``--set key=value`` (TOML values).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    AnalysisError
        When the command is unavailable or fails (its last error line is quoted).
    """
    cmd = [*SYNERGY, "experiment", "simulate", str(design), "--out", str(out),
           "--participants", str(participants), "--seed", str(seed)]  # fmt: skip
    for key, value in (overrides or {}).items():
        cmd += ["--set", f"{key}={_toml_value(value)}"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise AnalysisError(
            f"synergy experiment simulate {design}: no result in {timeout_s:g} s"
        ) from None
    if done.returncode != 0:
        lines = [ln for ln in (done.stderr + done.stdout).splitlines() if ln.strip()]
        raise AnalysisError(
            f"synergy experiment simulate {design} failed (exit {done.returncode}): "
            f"{lines[-1] if lines else 'no message'}"
        )
    return Path(out)


def read_design(path: str | Path) -> dict:
    """The raw tables of a design TOML (the analysis reads ``experiment``, ``factors``,
    ``observer`` and ``staircase``; validation is the sessions' job)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise AnalysisError(f"{path}: design file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise AnalysisError(f"{path}: not valid TOML ({err})") from None
    if "observer" not in raw:
        raise AnalysisError(f"{path}: [observer] missing: the simulated observer needs it")
    if raw.get("experiment", {}).get("response") not in ("rating", "2afc", "yesno", "staircase"):
        raise AnalysisError(
            f"{path}: [experiment.response] must be rating, 2afc, yesno or staircase"
        )
    return raw
