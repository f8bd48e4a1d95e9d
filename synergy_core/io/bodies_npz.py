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

import math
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
from synergy_core.io.syntax import check_motion_size

KEYS = ("fps", "body_names", "body_positions", "body_rotations")
RIGID_M = 0.005  # a child's origin moves less than this in its parent's frame, metres
TIE_M = 1e-5  # parents this close in spread are equally rigid: the nearest wins
#: Largest array read (bytes uncompressed): an hour at 120 Hz of 100 bodies is 1.4 GB.
MAX_MEMBER_BYTES = 2 << 30
# frames of the first pass of the tree inference (candidates for each body's parent)
_PROBE_FRAMES = 8


def is_body_npz(path: str | Path) -> bool:
    """Whether ``path`` is an ``.npz`` file with the keys of a body-frame motion (a folder
    of one's own files may also hold other ``.npz`` files: models, crowd runs). Only the
    zip directory is read."""
    try:
        with zipfile.ZipFile(path) as z:
            return set(KEYS) <= {n.removesuffix(".npy") for n in z.namelist()}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):
        return False


def _arrays(path: Path) -> dict[str, np.ndarray]:
    """The four arrays, each checked before any space is allocated for it: the member's
    declared size against :data:`MAX_MEMBER_BYTES` (zip bombs) and its ``.npy`` header's
    shape and dtype against that size (headers that lie)."""
    try:
        with zipfile.ZipFile(path) as z:
            members = {n.removesuffix(".npy"): n for n in z.namelist()}
            missing = [k for k in KEYS if k not in members]
            if missing:
                raise DataFormatError(
                    f"{path}: not a body-frame motion file: no {', '.join(missing)} "
                    f"(expected keys {', '.join(KEYS)})"
                )
            return {k: _member(path, z, k, members[k]) for k in KEYS}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, NotImplementedError) as err:
        if isinstance(err, DataFormatError):
            raise
        raise DataFormatError(f"{path}: not a NumPy .npz file ({err})") from None


def _member(path: Path, z: zipfile.ZipFile, key: str, member: str) -> np.ndarray:
    info = z.getinfo(member)
    if info.file_size > MAX_MEMBER_BYTES:
        raise DataFormatError(f"{path}: {key} declares {info.file_size} bytes uncompressed "
                              f"(limit {MAX_MEMBER_BYTES})")  # fmt: skip
    with z.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise DataFormatError(f"{path}: {key}: .npy format version {version} is not read")
        if dtype.hasobject or dtype.names is not None or dtype.subdtype is not None:
            raise DataFormatError(f"{path}: {key} has dtype {dtype}; expected plain numbers "
                                  "or names")  # fmt: skip
        nbytes = math.prod(shape) * dtype.itemsize  # Python ints: no overflow
        if nbytes > info.file_size:
            raise DataFormatError(f"{path}: {key}: the header declares shape {shape} of "
                                  f"{dtype} ({nbytes} bytes); the member holds "
                                  f"{info.file_size} bytes")  # fmt: skip
        data = f.read(nbytes)
    if len(data) != nbytes:
        raise DataFormatError(f"{path}: {key}: truncated ({len(data)} of {nbytes} bytes)")
    flat = np.frombuffer(data, dtype=dtype)
    return flat.reshape(shape[::-1]).T if fortran else flat.reshape(shape)


def _checked(path: Path, a: dict[str, np.ndarray]) -> tuple[float, tuple[str, ...]]:
    given = a["body_names"]
    if given.dtype.kind not in "US" or given.ndim != 1:
        raise DataFormatError(f"{path}: body_names must be a list of names, got "
                              f"{given.dtype} of shape {given.shape}")  # fmt: skip
    names = tuple(str(n) for n in given)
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
        if a[key].dtype.kind not in "fiu":  # no bool, no complex (its imaginary part)
            raise DataFormatError(f"{path}: {key} is not real numbers ({a[key].dtype})")
        bad = np.argwhere(~np.isfinite(a[key]))
        if bad.size:
            raise DataFormatError(f"{path}: {key}: frame {bad[0, 0]} body {names[bad[0, 1]]} "
                                  "is not finite")
    norms = np.linalg.norm(quat, axis=-1)
    if np.any(norms < 1e-6):
        f, b = np.argwhere(norms < 1e-6)[0]
        raise DataFormatError(f"{path}: body_rotations: frame {f} body {names[b]}: zero "
                              "quaternion")
    if a["fps"].dtype.kind not in "fiu" or a["fps"].size != 1:
        raise DataFormatError(f"{path}: fps must be one number, got {a['fps'].dtype} of "
                              f"shape {a['fps'].shape}")  # fmt: skip
    fps = float(a["fps"].reshape(()))
    if not 0.1 <= fps <= 1e4:
        raise DataFormatError(f"{path}: fps {fps:g}: expected 0.1 to 10000 Hz")
    return fps, names


def _spread(rot: np.ndarray, child: np.ndarray, bodies: np.ndarray):
    """Offsets of ``child`` (F, 3) in the frames of ``bodies`` (rotations (F, k, 3, 3),
    origins (F, k, 3)): their medians over the frames (k, 3) and spreads (k,), the
    largest distance of a frame's offset from the median."""
    local = np.einsum("fkij,fki->fkj", rot, child[:, None] - bodies)
    centre = np.median(local, axis=0)
    return centre, np.linalg.norm(local - centre, axis=-1).max(axis=0)


def _steady(pos: np.ndarray, limit: float, block: int = 64):
    """For each body j >= 1, the earlier bodies whose distance from it varies by at most
    ``limit`` over the frames of ``pos`` (P, B, 3); computed ``block`` bodies at a time."""
    B = pos.shape[1]
    for j0 in range(1, B, block):
        j1 = min(B, j0 + block)
        dist = np.linalg.norm(pos[:, j0:j1, None] - pos[:, None, :j1], axis=-1)  # (P, b, j1)
        steady = np.ptp(dist, axis=0) <= limit
        steady &= np.arange(j1)[None] < np.arange(j0, j1)[:, None]
        for i in range(j1 - j0):
            yield j0 + i, np.flatnonzero(steady[i])


def _tree(path: Path, names: tuple[str, ...], pos: np.ndarray, rot: np.ndarray):
    """Parents (B,) and offsets (B, 3) of the rigid tree the bodies form.

    Three passes per body, so that 3,000 bodies of 50 frames take seconds, not minutes
    (every earlier body over every frame is O(B^2 F)). A body within ``s`` of a fixed
    offset from its parent keeps its distance to it within ``2 s``: on
    :data:`_PROBE_FRAMES` frames spread over the clip, only bodies whose distance varies
    less are candidates. On those frames, a parent's spread is at most (1 + sqrt 3) times
    its spread over all frames (each coordinate of the few frames' median lies within the
    spread of the whole median): only bodies under that bound are checked on every
    frame. The result is the same as checking every earlier body on every frame.
    """
    B, F = len(names), len(pos)
    probe = np.unique(np.linspace(0, F - 1, min(F, _PROBE_FRAMES)).round().astype(int))
    limit = (RIGID_M + TIE_M) * 1.01
    few_pos, few_rot = pos[probe], rot[probe]
    parents = np.full(B, -1)
    offsets = np.zeros((B, 3))
    for j, cand in _steady(few_pos, 2 * limit):
        _, rough = _spread(few_rot[:, cand], few_pos[:, j], few_pos[:, cand])
        cand = cand[rough <= (1 + np.sqrt(3)) * limit]
        centre, spread = _spread(rot[:, cand], pos[:, j], pos[:, cand])
        if not cand.size or spread.min() > RIGID_M:
            centre, spread = _spread(rot[:, :j], pos[:, j], pos[:, :j])  # (an error: once)
            k = int(np.argmin(spread))
            raise DataFormatError(
                f"{path}: body {names[j]} keeps no fixed offset from an earlier body (closest "
                f"{names[k]}, moving {spread[k] * 100:.1f} cm): not a rigid tree with parents "
                "before children"
            )
        rigid = np.flatnonzero(spread <= spread.min() + TIE_M)
        best = int(rigid[np.argmin(np.linalg.norm(centre[rigid], axis=1))])
        parents[j], offsets[j] = cand[best], centre[best]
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
    check_motion_size(path, a["body_positions"].shape[0], len(names))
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
