"""What the text formats' numbers look like, and the size limits every reader keeps.

Python's ``float`` and ``int`` read more than the motion formats write: ``float("1_0")``
is 10, ``int`` takes Unicode digits, ``float`` takes ``"infinity"`` and an int of 5000
digits ends in a ``ValueError`` (or an ``OverflowError`` where it becomes a float). The
readers take a number only in the syntax of the formats themselves (a C ``strtod``
decimal: sign, digits, point, exponent) and of bounded length, through :func:`decimal`
and :func:`whole`.

Size limits scale to real files: the longest take of the cached datasets is 5 MB of BVH
(7184 frames), the largest body NPZ 0.9 MB; :data:`MAX_FILE_BYTES` is a hundred times
more than an hour of 240 Hz capture of a full-body rig needs.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from synergy_core.errors import DataFormatError

#: Largest motion file a reader reads (bytes): 2 GiB.
MAX_FILE_BYTES = 2 << 30
#: Longest number token (characters): a double needs 24; a 5000-digit int is corrupt.
MAX_NUMBER_CHARS = 40
#: Deepest nesting of brackets or blocks a reader follows.
MAX_DEPTH = 256
#: Most frames x joints of a motion read: 3.6 GB of rotation matrices; an hour at 120 Hz
#: of a 100-joint rig is 43 million.
MAX_FRAME_JOINTS = 50_000_000

_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_SPECIAL = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_WHOLE = re.compile(r"[0-9]+")


def decimal(token: str, special: bool = False) -> float | None:
    """``token`` as a float if it is a decimal number of at most :data:`MAX_NUMBER_CHARS`
    characters (``nan`` and ``inf`` too where ``special``), else None."""
    if len(token) > MAX_NUMBER_CHARS:
        return None
    if _DECIMAL.fullmatch(token) or (special and _SPECIAL.fullmatch(token)):
        return float(token)
    return None


def whole(token: str, limit: int = 10**12) -> int | None:
    """``token`` as an int if it is ASCII digits only, at most ``limit``; else None."""
    if len(token) > 13 or not _WHOLE.fullmatch(token):
        return None
    value = int(token)
    return value if value <= limit else None


def read_bytes(path: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of ``path``, refused (one line) when unreadable or over ``limit`` bytes.

    Raises
    ------
    DataFormatError
    """
    try:
        size = os.stat(path).st_size
        if size > limit:
            raise DataFormatError(
                f"{path}: {size} bytes is over the limit of {limit} bytes for a motion file"
            )
        return path.read_bytes()
    except OSError as err:
        raise DataFormatError(f"{path}: cannot read file ({err.strerror or err})") from err


def check_motion_size(path: Path, frames: int, joints: int) -> None:
    """Refuse a motion of more than :data:`MAX_FRAME_JOINTS` frames x joints before its
    rotations (72 bytes each) are allocated, saying how much it would need.

    Raises
    ------
    DataFormatError
    """
    if frames * joints > MAX_FRAME_JOINTS:
        raise DataFormatError(
            f"{path}: {frames} frames of {joints} joints would need "
            f"{frames * joints * 72 / 1e9:.1f} GB of rotations; at most {MAX_FRAME_JOINTS} "
            "frames x joints are read"
        )
