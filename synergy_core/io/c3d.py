"""C3D marker files (Vicon and most optical systems) through ``ezc3d``.

``ezc3d`` is the maintained C++ reader/writer with Python bindings (prebuilt
wheels); it handles the binary variants (Intel/DEC/MIPS floats, integer and float
point storage, parameter groups) that a small parser of our own would not. It is
an optional extra (``pip install 'synergy-lab[c3d]'``) and imported lazily.

Conventions of the :class:`~synergy_core.body.markers.Markers` returned: metres (from
the ``POINT:UNITS`` parameter), y up. C3D files are usually z up (Vicon: the
``POINT:Y_SCREEN`` parameter is ``+Z``); they are turned into y up with
``(x, y, z) -> (x, z, -y)``, a proper rotation. Gaps (a negative residual, which
ezc3d reads as NaN, or all three coordinates exactly zero, the other common
encoding) become NaN, are counted in ``Markers.gaps`` and reported with a
:class:`MarkerGapWarning`.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from synergy_core.atomic import atomic_path
from synergy_core.body.markers import MarkerError, Markers
from synergy_core.errors import DataFormatError, OutputError, require
from synergy_core.io.given import given_units, given_up
from synergy_core.io.plausible import check_positions

UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
#: Address space of the parsing child beyond 64 times the file's size (bytes).
CHILD_MEMORY_BYTES = 4 << 30
# (x, y, z) z-up -> (x, z, -y) y-up, and back
_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class MarkerGapWarning(UserWarning):
    """Some markers are missing in some frames (the gaps are NaN)."""


def _ezc3d():
    return require("ezc3d", "c3d", "reading and writing C3D marker files")


def _parse(path: Path) -> tuple[np.ndarray, dict[str, list]]:
    """Points (4, M, F) and ``POINT`` parameters of ``path``, parsed by ezc3d in a child
    process (:mod:`synergy_core.io.c3d_child`) under a memory limit and a timeout, so that
    a crash of the native parser is one line naming the file, not the end of the caller.

    Raises
    ------
    DataFormatError
    """
    size = path.stat().st_size
    limit = CHILD_MEMORY_BYTES + 64 * size
    timeout = 20.0 + size / 1e6
    # run as a script: the child imports numpy and ezc3d, not synergy_core (0.2 s less)
    command = [sys.executable, str(Path(__file__).with_name("c3d_child.py")), str(path),
               str(limit)]  # fmt: skip
    try:
        proc = subprocess.run(command, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise DataFormatError(f"{path}: not a readable C3D file (ezc3d did not finish "
                              f"reading it within {timeout:.0f} s)") from None  # fmt: skip
    if proc.returncode < 0:
        name = signal.Signals(-proc.returncode).name
        raise DataFormatError(f"{path}: not a readable C3D file (ezc3d crashed reading it: "
                              f"{name}; the file is corrupt)")  # fmt: skip
    if proc.returncode != 0:
        lines = proc.stderr.decode("utf-8", "replace").strip().splitlines() or ["no message"]
        raise DataFormatError(f"{path}: not a readable C3D file ({lines[-1][:300]})")
    head, _, body = proc.stdout.partition(b"\n")
    params = json.loads(head)
    return np.load(io.BytesIO(body), allow_pickle=False), params


def _parameter(params: dict[str, list], group: str, name: str):
    return params.get(name) if group == "POINT" else None


def _check_not_truncated(path: Path) -> None:
    """Compare the file size with the data size its header announces.

    ezc3d 1.7.2 does not return on a file cut inside its data section, so this is
    checked first. Header words (16-bit, 1-based): 1 parameter block, 2 points,
    3 analog values per frame, 4 and 5 first and last frame, 7-8 scale (negative:
    4-byte floats, else 2-byte integers), 9 first data block (512-byte blocks).
    """
    try:
        with open(path, "rb") as f:
            header = f.read(512)
            size = os.fstat(f.fileno()).st_size
            f.seek(max(header[0] - 1, 0) * 512 + 3 if header else 0)
            processor = f.read(1)
    except OSError as err:
        raise DataFormatError(f"{path}: cannot read file ({err.strerror or err})") from err
    if len(header) < 512 or header[1] != 0x50:
        raise DataFormatError(f"{path}: not a C3D file (no 512-byte header with key 0x50)")
    # processor type 84 Intel, 85 DEC (little-endian integers), 86 MIPS (big-endian)
    big = processor == bytes([86])
    words = np.frombuffer(header[:20], dtype=">u2" if big else "<u2").astype(int)
    # sign bit of the scale: IEEE little-endian in byte 3, DEC in byte 1, big-endian in byte 0
    sign_byte = {84: 15, 85: 13, 86: 12}.get(processor[0] if processor else 84, 15)
    is_float = header[sign_byte] & 0x80
    n_points, n_analog, first, last, data_block = (int(w) for w in words[[1, 2, 3, 4, 8]])
    frames = max(last - first + 1, 0)
    needed = (data_block - 1) * 512 + frames * (4 * n_points + n_analog) * (4 if is_float else 2)
    if size < needed:
        raise DataFormatError(
            f"{path}: truncated: the header announces {frames} frames of {n_points} points "
            f"({needed} bytes), the file has {size} bytes"
        )


def read_c3d(path: str | Path, up: str = "auto", repair: bool = False) -> Markers:
    """Read the 3-D points of a C3D file.

    Parameters
    ----------
    path : path-like
    up : {"auto", "y", "z"}
        The file's vertical axis; ``"auto"`` reads ``POINT:Y_SCREEN`` (``+Y`` means
        y up) and assumes z up (the Vicon convention) otherwise. A command's ``--up``
        and ``--units`` (:mod:`synergy_core.io.given`) override the file's axis and
        ``POINT:UNITS``.
    repair : bool
        Interpolate physically impossible frames (a marker kilometres away or jumping
        faster than 1000 m/s) and warn, instead of refusing the file
        (:func:`synergy_core.io.plausible.check_positions`).

    Returns
    -------
    Markers
        Positions (F, M, 3) in metres, y up, NaN in gaps. ``provenance`` holds
        ``source``, ``format`` ("c3d"), ``units`` and ``up`` of the file.

    Raises
    ------
    DataFormatError
        For an unreadable or truncated file, unknown units, no points, repeated
        labels, or a marker that is missing in every frame (named in the message).
    """
    path = Path(path)
    if up not in ("auto", "y", "z"):
        raise DataFormatError(f"{path}: up must be 'auto', 'y' or 'z', got {up!r}")
    _ezc3d()
    _check_not_truncated(path)
    points, c3d = _parse(path)  # (4, M, F) and the POINT parameters
    labels = [str(s).strip() for s in (_parameter(c3d, "POINT", "LABELS") or [])]
    for extra in ("LABELS2", "LABELS3", "LABELS4"):  # more than 255 markers
        labels += [str(s).strip() for s in (_parameter(c3d, "POINT", extra) or [])]
    n_markers, n_frames = points.shape[1], points.shape[2]
    if n_markers == 0 or n_frames == 0:
        raise DataFormatError(f"{path}: no 3-D points ({n_markers} markers, {n_frames} frames)")
    if len(labels) < n_markers:
        raise DataFormatError(
            f"{path}: POINT:LABELS names {len(labels)} markers, the data has {n_markers}"
        )
    labels = labels[:n_markers]
    units_raw = _parameter(c3d, "POINT", "UNITS")
    units = str(units_raw[0]).strip().lower() if units_raw else ""
    units = given_units("auto") if given_units("auto") != "auto" else units  # --units wins
    if units not in UNIT_SCALES:
        raise DataFormatError(
            f"{path}: parameter POINT:UNITS is {units!r}; expected one of {', '.join(UNIT_SCALES)}"
        )
    rate_raw = _parameter(c3d, "POINT", "RATE")
    fps = float(rate_raw[0]) if rate_raw is not None and len(rate_raw) else 0.0
    if not 0.1 <= fps <= 1e5:
        raise DataFormatError(
            f"{path}: parameter POINT:RATE is {rate_raw!r}; expected a rate of 0.1 to 1e5 Hz"
        )
    up = given_up(up)
    if up == "auto":
        screen = _parameter(c3d, "POINT", "Y_SCREEN")
        up = "y" if screen and str(screen[0]).strip().upper() == "+Y" else "z"
    xyz = np.ascontiguousarray(np.transpose(points[:3], (2, 1, 0)))  # (F, M, 3)
    gap = np.isnan(xyz).any(axis=2) | np.all(xyz == 0.0, axis=2)
    xyz[gap] = np.nan
    xyz *= UNIT_SCALES[units]
    if up == "z":
        xyz = xyz @ _Z_UP_TO_Y_UP.T
    xyz = check_positions(str(path), xyz, fps, "a marker", gaps=True, repair=repair)
    empty = [label for label, g in zip(labels, gap.all(axis=0), strict=True) if g]
    if empty:
        raise DataFormatError(
            f"{path}: marker(s) {', '.join(empty)} missing in every frame (all NaN or zero)"
        )
    try:
        markers = Markers(
            labels=tuple(labels),
            positions=xyz,
            fps=fps,
            name=path.stem,
            provenance={"source": str(path), "format": "c3d", "units": units, "up": up},
        )
    except MarkerError as err:  # e.g. repeated labels
        raise DataFormatError(f"{path}: POINT:LABELS: {err}") from None
    gaps = {label: n for label, n in markers.gaps.items() if n}
    if gaps:
        listed = ", ".join(f"{label} ({n} frames)" for label, n in gaps.items())
        warnings.warn(
            f"{path}: {len(gaps)} of {n_markers} markers have gaps (set to NaN): {listed}",
            MarkerGapWarning,
            stacklevel=2,
        )
    return markers


def write_c3d(markers: Markers, path: str | Path, units: str = "mm") -> None:
    """Write markers as a C3D file (z up, Vicon convention), atomically.

    Gaps (NaN) are written as the C3D gap code (residual -1, coordinates 0).

    Parameters
    ----------
    markers : Markers
        Positions in metres, y up.
    path : path-like
    units : {"mm", "cm", "m"}
        ``POINT:UNITS`` of the file.
    """
    path = Path(path)
    if units not in UNIT_SCALES:
        raise DataFormatError(f"{path}: unknown units {units!r}; use mm, cm or m")
    ezc3d = _ezc3d()
    xyz = markers.positions @ _Z_UP_TO_Y_UP / UNIT_SCALES[units]  # y-up metres -> z-up units
    gap = np.isnan(xyz).any(axis=2)  # (F, M)
    points = np.ones((4, markers.n_markers, markers.n_frames))
    points[:3] = np.where(gap[..., None], 0.0, xyz).transpose(2, 1, 0)
    residuals = np.where(gap.T, -1.0, 0.0)[None]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(markers.fps)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(markers.labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    c3d.add_parameter("POINT", "X_SCREEN", "+X")
    c3d.add_parameter("POINT", "Y_SCREEN", "+Z")
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {
        "residuals": residuals,
        "camera_masks": np.zeros((7, markers.n_markers, markers.n_frames), dtype=bool),
    }
    try:
        with atomic_path(path, suffix=".c3d") as tmp:
            c3d.write(str(tmp))
            _check_written(tmp, points[:3], ~gap.T, path)
    except OSError as err:
        if isinstance(err, OutputError):
            raise
        raise OutputError(f"{path}: {err.strerror or err}") from None


def _check_written(tmp: Path, points: np.ndarray, valid: np.ndarray, path: Path) -> None:
    """Read a written C3D back: complete (size), and every point as written.

    ezc3d reports no write error (a full disk or a file-size limit leaves a short
    file), so the file is checked before it gets its final name. ``points`` (3, M, F)
    in file units, ``valid`` (M, F) False at gaps.
    """
    try:
        _check_not_truncated(tmp)
        back = np.asarray(_ezc3d().c3d(str(tmp))["data"]["points"], dtype=float)[:3]
    except (DataFormatError, RuntimeError, OSError) as err:
        raise OutputError(f"{path}: the written file does not read back complete ({err}); "
                          "is the disk full or a file-size limit reached?") from None  # fmt: skip
    scale = max(1.0, float(np.abs(points).max()))
    if back.shape != points.shape or not np.allclose(
        back[:, valid], points[:, valid], rtol=1e-6, atol=1e-6 * scale
    ):
        raise OutputError(f"{path}: the written file reads back different points (cut short: "
                          "is the disk full or a file-size limit reached?)")  # fmt: skip


def marker_table(markers: Markers) -> pd.DataFrame:
    """Tidy table, one row per frame and marker: frame, time_s, marker, x, y, z (metres)."""
    F, M = markers.n_frames, markers.n_markers
    xyz = markers.positions.reshape(F * M, 3)
    return pd.DataFrame(
        {
            "frame": np.repeat(np.arange(F), M),
            "time_s": np.repeat(markers.times, M),
            "marker": np.tile(np.array(markers.labels, dtype=object), F),
            "x": xyz[:, 0],
            "y": xyz[:, 1],
            "z": xyz[:, 2],
        }
    )


def write_marker_csv(markers: Markers, path: str | Path) -> None:
    """Write :func:`marker_table` as CSV, atomically (gaps are empty cells)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        marker_table(markers).to_csv(tmp, index=False, float_format="%.9g")
