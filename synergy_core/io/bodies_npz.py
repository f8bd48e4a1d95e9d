"""Reader for body-frame motion files: NumPy ``.npz`` with each body's world pose per frame.

This is the motion format of Isaac Lab's AMP tasks (``isaaclab_tasks/direct/humanoid_amp/
motions/*.npz``), written for any articulated skeleton:

=================== ============ =========================================
key                 shape        content
=================== ============ =========================================
``fps``             ()           frame rate (Hz)
``body_names``      (B,)         body names, parents before children
``body_positions``  (F, B, 3)    world position of each body's frame origin
``body_rotations``  (F, B, 4)    world orientation, quaternion (w, x, y, z)
=================== ============ =========================================

Other keys (DOF angles, velocities) are ignored. Each body's frame origin is the joint by
which it hangs from its parent, so bodies become joints: the Isaac Lab humanoid's
``right_thigh`` is the right hip, ``right_shin`` the knee, ``right_foot`` the ankle, and its
``head`` body starts at the neck (the head point of a point-light display sits there).
The file holds no tree: each body's parent is the earlier body in whose frame it stays at
a fixed offset (a rigid tree), the nearest one when several do (a joint that never moves).
Local rotations are ``R_parent^T R_body`` and offsets ``R_parent^T (x_body - x_parent)``
(forward kinematics, DESIGN.md section 1, then gives the file's positions back).
Lengths are in the file's unit (metres for Isaac Lab; ``units="auto"`` detects it from
the rest skeleton, :func:`synergy_core.io.bvh.detect_units`) and axes as in the file
(Isaac Lab is z up: :func:`synergy_core.io.datasets.load_motions` turns it upright).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from synergy_core.body.motion import Motion
from synergy_core.body.rotations import quat_to_matrix
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError
from synergy_core.io.bvh import UNIT_SCALES, detect_units
from synergy_core.io.given import given_units
from synergy_core.io.plausible import check_positions

KEYS = ("fps", "body_names", "body_positions", "body_rotations")
RIGID_M = 0.005  # a child's origin moves less than this in its parent's frame, metres
TIE_M = 1e-5  # parents this close in spread are equally rigid: the nearest wins


def is_body_npz(path: str | Path) -> bool:
    """Whether ``path`` is an ``.npz`` file with the keys of a body-frame motion (a folder
    of one's own files may also hold other ``.npz`` files: models, crowd runs)."""
    try:
        with np.load(path, allow_pickle=False) as doc:
            return set(KEYS) <= set(doc.files)
    except (OSError, ValueError, zipfile.BadZipFile):
        return False


def _arrays(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as doc:
            missing = [k for k in KEYS if k not in doc.files]
            if missing:
                raise DataFormatError(
                    f"{path}: not a body-frame motion file: no {', '.join(missing)} "
                    f"(expected keys {', '.join(KEYS)})"
                )
            return {k: doc[k] for k in KEYS}
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise DataFormatError(f"{path}: not a NumPy .npz file ({err})") from err


def _checked(path: Path, a: dict[str, np.ndarray]) -> tuple[float, tuple[str, ...]]:
    names = tuple(str(n) for n in np.atleast_1d(a["body_names"]))
    B = len(names)
    pos, quat = a["body_positions"], a["body_rotations"]
    if B < 2 or len(set(names)) != B:
        raise DataFormatError(f"{path}: body_names must be at least two distinct names")
    if pos.ndim != 3 or pos.shape[1:] != (B, 3) or pos.shape[0] < 2:
        raise DataFormatError(f"{path}: body_positions must be (F >= 2, {B}, 3), got {pos.shape}")
    if quat.shape != pos.shape[:2] + (4,):
        raise DataFormatError(f"{path}: body_rotations must be {pos.shape[:2] + (4,)}, "
                              f"got {quat.shape}")
    for key in ("body_positions", "body_rotations"):
        if not np.issubdtype(a[key].dtype, np.number):
            raise DataFormatError(f"{path}: {key} is not numeric ({a[key].dtype})")
        bad = np.argwhere(~np.isfinite(a[key]))
        if bad.size:
            raise DataFormatError(f"{path}: {key}: frame {bad[0, 0]} body {names[bad[0, 1]]} "
                                  "is not finite")
    norms = np.linalg.norm(quat, axis=-1)
    if np.any(norms < 1e-6):
        f, b = np.argwhere(norms < 1e-6)[0]
        raise DataFormatError(f"{path}: body_rotations: frame {f} body {names[b]}: zero "
                              "quaternion")
    try:
        fps = float(a["fps"])
    except (TypeError, ValueError) as err:
        raise DataFormatError(f"{path}: fps is not a number ({err})") from err
    if not 0.1 <= fps <= 1e4:
        raise DataFormatError(f"{path}: fps {fps:g}: expected 0.1 to 10000 Hz")
    return fps, names


def _tree(path: Path, names: tuple[str, ...], pos: np.ndarray, rot: np.ndarray):
    """Parents (B,) and offsets (B, 3) of the rigid tree the bodies form."""
    B = len(names)
    parents = np.full(B, -1)
    offsets = np.zeros((B, 3))
    for j in range(1, B):
        # origin of body j in the frame of every earlier body k, per frame: (F, j, 3)
        local = np.einsum("fkij,fki->fkj", rot[:, :j], pos[:, j, None] - pos[:, :j])
        centre = np.median(local, axis=0)
        spread = np.linalg.norm(local - centre, axis=-1).max(axis=0)
        if spread.min() > RIGID_M:
            k = int(np.argmin(spread))
            raise DataFormatError(
                f"{path}: body {names[j]} keeps no fixed offset from an earlier body (closest "
                f"{names[k]}, moving {spread[k] * 100:.1f} cm): not a rigid tree with parents "
                "before children"
            )
        rigid = np.flatnonzero(spread <= spread.min() + TIE_M)
        k = int(rigid[np.argmin(np.linalg.norm(centre[rigid], axis=1))])
        parents[j], offsets[j] = k, centre[k]
    return parents, offsets


def read_body_npz(path: str | Path, units: str = "auto", name: str | None = None) -> Motion:
    """Read a body-frame motion file (Isaac Lab AMP ``.npz``).

    Parameters
    ----------
    path : path-like
    units : {"auto", "m", "cm", "mm", "in"}
        Length unit of the file; ``"auto"`` detects it from the rest skeleton (or takes
        the command's ``--units``, :mod:`synergy_core.io.given`).
    name : str, optional
        Clip name (default: file stem).

    Returns
    -------
    Motion
        One joint per body (names as in the file), lengths in metres, the file's axes.
        ``provenance`` holds ``source``, ``format`` ("body-npz") and ``units``.

    Raises
    ------
    DataFormatError
        Naming the file (and key, frame or body) for a missing key, a wrong shape, a
        non-finite value, a zero quaternion, an absurd frame rate, bodies that do not form
        a rigid tree, or an unknown unit.
    """
    path = Path(path)
    units = given_units(units)
    if units != "auto" and units not in UNIT_SCALES:
        raise DataFormatError(f"{path}: unknown units {units!r}; use auto, "
                              f"{', '.join(UNIT_SCALES)}")
    a = _arrays(path)
    fps, names = _checked(path, a)
    pos = a["body_positions"].astype(float)
    world = quat_to_matrix(a["body_rotations"])  # normalised there
    parents, offsets = _tree(path, names, pos, world)
    if units == "auto":
        units = detect_units(offsets, parents)
    scale = UNIT_SCALES[units]
    local = world.copy()
    local[:, 1:] = np.swapaxes(world[:, parents[1:]], -1, -2) @ world[:, 1:]
    skeleton = Skeleton(names=names, parents=parents, offsets=offsets * scale,
                        end_site=np.zeros(len(names), dtype=bool))
    return Motion(
        skeleton=skeleton,
        fps=fps,
        root_positions=check_positions(str(path), pos[:, 0] * scale, fps, "the root"),
        rotations=local,
        name=name or path.stem,
        provenance={"source": str(path), "format": "body-npz", "units": units},
    )
