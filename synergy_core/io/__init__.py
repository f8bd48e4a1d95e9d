"""Readers and writers of motion data.

- :func:`read_motion` reads one file (BVH, DeepMimic JSON) as a :class:`Motion`;
- :func:`load_source` reads a dataset name, a file or a folder of the user's files.
"""

from __future__ import annotations

from pathlib import Path

from synergy_core.errors import DataFormatError

MOTION_SUFFIXES = {".bvh": "bvh", ".txt": "deepmimic", ".json": "deepmimic"}
MARKER_SUFFIXES = {".c3d": "c3d"}


def read_motion(path: str | Path, format: str | None = None, name: str | None = None):
    """Read one motion file.

    Parameters
    ----------
    path : path-like
    format : {"bvh", "deepmimic"}, optional
        Guessed from the suffix when omitted.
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
    raise DataFormatError(
        f"{path}: unknown motion format (suffix {path.suffix!r}); "
        f"supported: {', '.join(sorted(MOTION_SUFFIXES | MARKER_SUFFIXES))}"
    )


def _renamed(motion, name: str):
    from dataclasses import replace

    return replace(motion, name=name)


def load_source(source: str | Path) -> dict:
    """Clips of a dataset name, a motion file, or a folder of files.

    Returns
    -------
    dict
        Clip name -> :class:`~synergy_core.motion.Motion` (or
        :class:`~synergy_core.markers.Markers` for C3D files).
    """
    from synergy_core.datasets import load_dataset, registry

    if str(source) in registry():
        return load_dataset(str(source))
    path = Path(source)
    if path.is_dir():
        files = sorted(
            p for p in path.rglob("*") if p.suffix.lower() in MOTION_SUFFIXES | MARKER_SUFFIXES
        )
        if not files:
            raise DataFormatError(
                f"{path}: folder holds no motion files "
                f"({', '.join(sorted(MOTION_SUFFIXES | MARKER_SUFFIXES))})"
            )
        return {str(p.relative_to(path).with_suffix("")): _read_any(p) for p in files}
    if path.is_file():
        return {path.stem: _read_any(path)}
    raise DataFormatError(
        f"{source}: neither a dataset name ({', '.join(sorted(registry()))}) nor an existing "
        "file or folder"
    )


def _read_any(path: Path):
    if path.suffix.lower() == ".c3d":
        from synergy_core.io.c3d import read_c3d

        return read_c3d(path)
    return read_motion(path)
