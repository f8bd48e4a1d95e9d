"""Reading a crowd run file (``run.npz`` of ``synergy simulate``), checked on load.

A run file that was edited, truncated, written by another program or by a broken run
is refused with one line naming the file and the key (``run.npz: key 'positions':
frame 12, avatar 3 is not finite``), before anything is rendered: every key the
renderer uses must be there with the right shape and type, positions finite and
within :data:`~synergy_core.io.plausible.MAX_EXTENT_M` of the origin, parents a tree
over the joints, the frame rate one a recording can have; the per-frame keys that are
present (``times``, ``roots``, ``headings``, ``phases``) must agree with the positions'
frames and avatars and be finite.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from synergy_core.errors import DataFormatError
from synergy_core.io.plausible import MAX_EXTENT_M

#: The keys the renderer needs.
RUN_KEYS = ("positions", "parents", "joint_names", "fps")
#: Frame rates a run can be recorded at, Hz (those the motion readers accept).
FPS_RANGE = (0.1, 1.0e4)
#: Per-frame keys checked where present: trailing shape after (F, N).
PER_FRAME = {"times": None, "roots": (3,), "headings": (), "phases": ()}


class RunFileError(DataFormatError):
    """A run file is missing a key or holds values no run can have."""


def read_run(path: str | Path) -> dict[str, np.ndarray]:
    """The checked arrays of a run file.

    Returns
    -------
    dict
        ``positions`` (F, N, J, 3) float64 metres, ``parents`` (J,) int, ``joint_names``
        (J,) str, ``fps`` float Hz.

    Raises
    ------
    RunFileError
        Naming the file and the key.
    """
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"{path}: no such run file")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in RUN_KEYS if k not in z.files]
            if missing:
                raise RunFileError(
                    f"{path}: run file lacks the key(s) {', '.join(missing)}; expected "
                    f"{', '.join(RUN_KEYS)} (a run simulated with a body)"
                )
            arrays = {k: z[k] for k in (*RUN_KEYS, *PER_FRAME) if k in z.files}
    except RunFileError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as err:
        # not a zip, truncated, corrupt, object arrays
        raise RunFileError(f"{path}: not a readable run file ({err})") from err
    return _checked(path, arrays)


def _checked(path: Path, a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    def bad(key: str, what: str) -> RunFileError:
        return RunFileError(f"{path}: key '{key}' {what}")

    pos = a["positions"]
    if pos.ndim != 4 or pos.shape[-1] != 3 or min(pos.shape) < 1:
        raise bad("positions", f"has shape {pos.shape}; expected (frames, avatars, joints, 3)")
    if pos.dtype.kind != "f":
        raise bad("positions", f"has type {pos.dtype}; expected floating-point metres")
    F, N, J, _ = pos.shape
    _finite_within(path, "positions", pos, MAX_EXTENT_M)
    parents = a["parents"]
    if parents.shape != (J,) or parents.dtype.kind not in "iu":
        raise bad("parents", f"has shape {parents.shape} and type {parents.dtype}; expected "
                  f"{J} integers (one per joint of positions)")  # fmt: skip
    own = np.arange(J)
    if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= own[1:]):
        raise bad("parents", "is not a tree over the joints (the first joint's parent must "
                  "be -1, every other joint's an earlier joint)")  # fmt: skip
    names = a["joint_names"]
    if names.shape != (J,) or names.dtype.kind not in "US":
        raise bad("joint_names", f"has shape {names.shape} and type {names.dtype}; expected "
                  f"{J} joint names")  # fmt: skip
    fps = a["fps"]
    lo, hi = FPS_RANGE
    if fps.shape != () or fps.dtype.kind not in "iuf" or not lo <= float(fps) <= hi:
        raise bad("fps", f"is {fps.tolist()!r}; expected one frame rate from {lo:g} to "
                  f"{hi:g} Hz")  # fmt: skip
    for key, tail in PER_FRAME.items():
        if key not in a:
            continue
        want = (F,) if tail is None else (F, N, *tail)
        if a[key].shape != want or a[key].dtype.kind != "f":
            raise bad(key, f"has shape {a[key].shape} and type {a[key].dtype}; expected "
                      f"floats of shape {want} (the frames and avatars of positions)")  # fmt: skip
        _finite_within(path, key, a[key], np.inf)
    if "times" in a and F > 1 and not np.all(np.diff(a["times"]) > 0):
        raise bad("times", "does not increase from frame to frame")
    return {"positions": pos.astype(float), "parents": parents.astype(int),
            "joint_names": names.astype(str), "fps": float(fps)}  # fmt: skip


def _finite_within(path: Path, key: str, values: np.ndarray, limit: float) -> None:
    """Refuse a non-finite value or one beyond ``limit``, naming the frame (and avatar)."""
    with np.errstate(invalid="ignore"):
        wrong = ~np.isfinite(values) | (np.abs(values) > limit)
    if wrong.any():
        where = np.argwhere(wrong)[0]
        at = f"frame {where[0]}" + (f", avatar {where[1]}" if values.ndim > 1 else "")
        value = float(values[tuple(where)])
        rule = "finite" if np.isinf(limit) else f"finite and within {limit:g} m of the origin"
        raise RunFileError(f"{path}: key '{key}': {at} is {value!r}; expected {rule}")
