"""Reading one motion file of any supported format, by its suffix."""

from __future__ import annotations

from pathlib import Path

from synergy_core.errors import DataFormatError

MOTION_SUFFIXES = {
    ".bvh": "bvh",
    ".txt": "deepmimic",
    ".json": "deepmimic",
    ".amc": "asf/amc",
    ".npz": "body-npz",
}
MARKER_SUFFIXES = {".c3d": "c3d"}


def read_motion(path: str | Path, format: str | None = None, name: str | None = None):
    """Read one motion file.

    Parameters
    ----------
    path : path-like
    format : {"bvh", "deepmimic", "asf/amc", "body-npz"}, optional
        Guessed from the suffix when omitted. An AMC motion takes its skeleton from the
        ASF file beside it (:func:`synergy_core.io.asfamc.find_asf`).
    name : str, optional
        Clip name (default: file stem).
    """
    path = Path(path)
    fmt = format or MOTION_SUFFIXES.get(path.suffix.lower())
    if fmt == "bvh":
        from synergy_core.io.bvh import read_bvh

        motion = read_bvh(path)
        return motion if name is None else _renamed(motion, name)
    if fmt == "deepmimic":
        from synergy_core.io.deepmimic import read_deepmimic

        return read_deepmimic(path, name=name)
    if fmt == "asf/amc":
        from synergy_core.io.asfamc import find_asf, read_asf_amc

        return read_asf_amc(find_asf(path), path, name=name)
    if fmt == "body-npz":
        from synergy_core.io.bodies_npz import read_body_npz

        return read_body_npz(path, name=name)
    raise DataFormatError(
        f"{path}: unknown motion format (suffix {path.suffix!r}); "
        f"supported: {', '.join(sorted(MOTION_SUFFIXES | MARKER_SUFFIXES))}"
    )


def _renamed(motion, name: str):
    from dataclasses import replace

    return replace(motion, name=name)


def read_any(path: Path):
    """One motion (BVH, DeepMimic, ASF/AMC, body-frame NPZ) or marker (C3D) file."""
    if path.suffix.lower() == ".c3d":
        from synergy_core.io.c3d import read_c3d

        return read_c3d(path)
    return read_motion(path)
