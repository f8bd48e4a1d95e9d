"""The files of a stimulus manifest, checked before a session uses them.

A manifest row names a file relative to the manifest's folder. Before ``synergy
experiment check`` reports a set as usable and before ``synergy experiment run`` shows
its first trial, every file the design uses is checked by :func:`check_row`:

- its path, resolved (symlinks included), stays inside the set's folder;
- it exists and has the manifest's SHA-256;
- it decodes as a video of the listed frame count and rate (and of the size of the
  set's render settings, or of ``width`` / ``height`` columns when the manifest has
  them). Decoding is bounded: ffmpeg stops one frame after the listed count, on the
  first decoding error or at a time limit, and whatever it prints is reduced to its
  last line.

A decoded file is remembered by path and SHA-256 for the rest of the process, so the
per-trial checks of a session only hash the file again.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

from synergy_core import SynergyError


class StimulusError(SynergyError, RuntimeError):
    """A stimulus file is missing, outside its set, not a video or differs from its
    manifest."""


#: (path, SHA-256) of the files that decoded as listed in this process.
_DECODED: set[tuple[str, str]] = set()
#: Largest difference between a listed and a decoded frame rate (ffmpeg prints two decimals).
FPS_TOLERANCE = 0.006
#: Time limit of decoding one video: this many seconds plus so many per listed frame.
DECODE_TIMEOUT_S = 60.0
DECODE_S_PER_FRAME = 0.05


def inside(root: Path, name: str, where: str) -> Path:
    """``root / name`` if it stays inside ``root`` once resolved (symlinks included).

    Raises
    ------
    StimulusError
        Naming ``where`` (the manifest and its row) and the path.
    """
    if not name or "\0" in name:
        raise StimulusError(f"{where}: path {name!r} is empty or holds a NUL byte")
    base = root.resolve()
    target = (root / name).resolve()
    if os.path.isabs(name) or not target.is_relative_to(base):
        raise StimulusError(f"{where}: path {name!r} leads outside the set's folder {base}; "
                            "manifest paths are relative to the manifest and stay inside it")
    return root / name


def _number(row: dict, key: str, where: str, integer: bool) -> float | None:
    text = row.get(key)
    if text in (None, ""):
        return None
    try:
        value = float(text)
    except ValueError:
        raise StimulusError(f"{where}: {key} {text!r} is not a number") from None
    if not value > 0 or value == float("inf") or (integer and value != int(value)):
        raise StimulusError(f"{where}: {key} {text!r} must be a positive "
                            f"{'whole number' if integer else 'number'}")  # fmt: skip
    return value


def _ffmpeg_line(err: BaseException) -> str:
    """The last informative line of an imageio-ffmpeg error (never the whole dump)."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    useful = [ln for ln in lines if not ln.startswith(("ffmpeg version", "built with",
                                                       "configuration:", "lib"))]  # fmt: skip
    text = (useful or lines or [type(err).__name__])[-1]
    return text[:200]


def _decode_mp4(path: Path, frames: float | None) -> tuple[int, float, tuple]:
    """Frame count (at most ``frames + 1``), rate and size of a video file, decoded by ffmpeg.

    One ffmpeg run decodes the first video stream into nothing (no pixels piped),
    stopping on the first decoding error or one frame after the listed count, under a
    time limit; size and rate are read from its description of the input stream.
    """
    from synergy_core.errors import require

    iio_ffmpeg = require("imageio_ffmpeg", "render", "Checking stimulus videos")
    limit = ["-frames:v", str(int(frames) + 1)] if frames is not None else []
    cmd = [iio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-hide_banner", "-xerror", "-i", str(path),
           "-map", "0:v:0", *limit, "-vf", "null", "-f", "null", "-progress", "pipe:1", "-"]
    timeout = DECODE_TIMEOUT_S + DECODE_S_PER_FRAME * (frames or 0)
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, errors="replace",
                              timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        raise StimulusError(f"{path}: did not decode within {timeout:.0f} s") from None
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    header = done.stderr.split("Stream mapping:", 1)[0]
    stream = re.search(r"Stream #0:\d+.*?: Video: (.*)", header)
    size = stream and re.search(r"(?:^|, )(\d{1,6})x(\d{1,6})\b", stream.group(1))
    rate = stream and re.search(r", ([\d.]+) (?:fps|tbr)\b", stream.group(1))
    counts = [ln.split("=", 1)[1] for ln in done.stdout.splitlines() if ln.startswith("frame=")]
    if not (size and rate and counts and counts[-1].strip().isdigit()):
        raise RuntimeError("ffmpeg describes no video stream with a size, a rate and frames")
    return int(counts[-1]), float(rate.group(1)), (int(size.group(1)), int(size.group(2)))


def _decode_png(path: Path) -> tuple[int, float | None, tuple]:
    from PIL import Image, UnidentifiedImageError

    files = sorted(path.glob("frame_*.png"))
    if not files:
        raise StimulusError(f"{path}: a folder without frame_*.png files is no video")
    try:
        with Image.open(files[0]) as im:
            im.load()
            got = im.size
    except (OSError, UnidentifiedImageError) as err:
        raise StimulusError(f"{files[0]}: does not decode as an image ({err})") from None
    return len(files), None, got


def check_video(path: Path, row: dict, where: str, size: tuple | None = None) -> None:
    """Check that ``path`` decodes as the video a manifest row lists.

    Parameters
    ----------
    path : Path
        The file (MP4) or folder (PNG sequence).
    row : dict
        Its manifest row (``frames``, ``fps``; ``width`` and ``height`` if listed).
    where : str
        The manifest and row, for messages.
    size : (width, height), optional
        The set's frame size, where the manifest has no ``width`` / ``height``.

    Raises
    ------
    StimulusError
    """
    frames = _number(row, "frames", where, True)
    fps = _number(row, "fps", where, False)
    w, h = _number(row, "width", where, True), _number(row, "height", where, True)
    if w is not None and h is not None:
        size = (int(w), int(h))
    if path.is_dir():
        n, rate, got = _decode_png(path)
    else:
        try:
            n, rate, got = _decode_mp4(path, frames)
        except StimulusError:
            raise
        except (OSError, RuntimeError, ValueError) as err:
            raise StimulusError(
                f"{where}: {path} does not decode as a video (ffmpeg: {_ffmpeg_line(err)})"
            ) from None
    if size is not None and got != size:
        raise StimulusError(f"{where}: {path} decodes at {got[0]}x{got[1]}, the set lists "
                            f"{size[0]}x{size[1]}")  # fmt: skip
    if n == 0:
        raise StimulusError(f"{where}: {path} decodes to no frame")
    if frames is not None and n != int(frames):
        more = "at least " if n > frames else ""
        raise StimulusError(f"{where}: {path} decodes to {more}{n} frames, the manifest "
                            f"lists {int(frames)}")  # fmt: skip
    if fps is not None and rate is not None and abs(rate - fps) > FPS_TOLERANCE:
        raise StimulusError(f"{where}: {path} is stored at {rate:g} fps, the manifest lists "
                            f"{fps:g}")  # fmt: skip


def check_row(root: Path, manifest: Path | None, row: dict, index: int | None = None,
              size: tuple | None = None) -> None:  # fmt: skip
    """Check one manifest row's file: inside the set, present, checksum, decodes as listed.

    Raises
    ------
    StimulusError
        One line naming the manifest (and row) and the problem.
    """
    from stimuli.video import sha256_of

    where = f"{manifest or root}" + (f" row {index}" if index is not None else "")
    path = inside(root, str(row.get("path") or ""), where)
    if not path.exists():
        raise StimulusError(f"{where}: stimulus file {path} is missing")
    digest = sha256_of(path)
    listed = str(row.get("sha256") or "")
    if digest != listed:
        raise StimulusError(
            f"{path}: SHA-256 {digest[:12]}... differs from the manifest's "
            f"{listed[:12]}... (file changed or corrupt)"
        )
    key = (str(path.resolve()), digest)
    if key not in _DECODED:
        check_video(path, row, where, size)
        _DECODED.add(key)
