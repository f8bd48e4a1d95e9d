"""Video output: MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg) and PNG sequences.

Every file is written under a temporary name in its own folder, checked (encoder exit
status, size, read-back of the first and last frame: :mod:`stimuli.outputs`) and
renamed, so no half-written or broken file ever carries a final name. The encoder runs
single-threaded with bit-exact flags and no metadata, so identical frames give
identical bytes with the same ffmpeg build; decoded frames are identical always.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stimuli.outputs import (
    FrameEnds,
    OutputError,
    discard,
    encode_mp4,
    exact_rate,
    os_error,
    publish,
    temporary_beside,
    verify_mp4,
    verify_png_sequence,
)
from synergy_core.errors import SynergyError, require

#: Permissions of written stimuli (the temporary file is private until renamed).
FILE_MODE = 0o644


class VideoError(SynergyError, ValueError):
    """Frames or a video file are not as expected."""


@dataclass(frozen=True)
class VideoInfo:
    """What was written: path, frame count, frame rate, duration, size and SHA-256."""

    path: Path
    frames: int
    fps: float
    width: int
    height: int
    sha256: str

    @property
    def duration_s(self) -> float:
        return self.frames / self.fps


def sha256_of(path: str | Path) -> str:
    """Hex SHA-256 of a file (of every file, sorted by name, for a folder)."""
    path = Path(path)
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        if path.is_dir():
            h.update(f.relative_to(path).as_posix().encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def _check_frame(frame: np.ndarray, size: tuple[int, int] | None, index: int) -> tuple[int, int]:
    if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise VideoError(f"frame {index}: need (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
    hw = frame.shape[:2]
    if size is not None and hw != size:
        raise VideoError(f"frame {index} is {hw[1]}x{hw[0]}, earlier frames {size[1]}x{size[0]}")
    return hw


def write_mp4(
    frames: Iterable[np.ndarray], path: str | Path, fps: float, crf: int = 18
) -> VideoInfo:
    """Encode frames as H.264 MP4 (yuv420p): temporary name, checked, renamed.

    Parameters
    ----------
    frames : iterable of ndarray, each (H, W, 3) uint8
        H and W must be even (4:2:0 chroma subsampling).
    path : path-like
        Output file, ``.mp4``.
    fps : float
        Frame rate, Hz, stored exactly (:func:`stimuli.outputs.exact_rate`); the file
        holds exactly as many frames as given, each ``1 / fps`` seconds long.
    crf : int
        x264 constant rate factor (0 = lossless luma, 18 = visually lossless).

    Returns
    -------
    VideoInfo

    Raises
    ------
    VideoError
        Bad frames.
    stimuli.outputs.OutputError
        A frame rate that cannot be stored, an encoder failure or a file that does not
        decode to the frames given (:func:`stimuli.outputs.verify_mp4`).
    """
    return _published(write_video_temp(frames, Path(path), fps, crf), Path(path))


def write_png_sequence(frames: Iterable[np.ndarray], folder: str | Path, fps: float) -> VideoInfo:
    """Write frames as ``frame_000000.png`` ... into a folder: temporary folder, checked, renamed.

    An existing folder is replaced only if it holds nothing but PNG frames
    (:func:`stimuli.outputs.claim`). The SHA-256 covers all files.
    """
    return _published(write_video_temp(frames, Path(folder), fps), Path(folder))


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> VideoInfo:
    """MP4 for a ``.mp4`` path, else a PNG sequence folder."""
    return _published(write_video_temp(frames, Path(path), fps), Path(path))


def write_video_temp(
    frames: Iterable[np.ndarray], path: Path, fps: float, crf: int = 18
) -> VideoInfo:
    """Write and check a video under a hidden temporary name beside ``path``.

    The returned info's ``path`` is the temporary (``.NAME.XXXX``); the caller renames
    it with :func:`stimuli.outputs.publish` (a batch does so in its parent process, so
    that a file under a final name is always one the manifest lists). On any error or
    interruption the temporary is removed.
    """
    mp4 = path.suffix.lower() == ".mp4"
    rate = exact_rate(fps) if mp4 else None
    if not (np.isfinite(fps) and fps > 0):
        raise VideoError(f"{path}: fps must be a positive number, got {fps!r}")
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise VideoError(f"{path}: no frames to write")
    size = _check_frame(first, None, 0)
    if mp4 and (size[0] % 2 or size[1] % 2):
        raise VideoError(f"{path}: H.264 needs even width and height, got {size[1]}x{size[0]}")

    def checked():
        yield first
        for i, frame in enumerate(iterator, start=1):
            _check_frame(frame, size, i)
            yield frame

    ends = FrameEnds(checked())
    tmp = temporary_beside(path, folder=not mp4)
    try:
        if mp4:
            count = encode_mp4(iter(ends), tmp, size, rate, crf, label=path)
            verify_mp4(tmp, count, rate, ends.first, ends.last, label=path)
        else:
            count = _encode_png(iter(ends), tmp)
            verify_png_sequence(tmp, count, ends.first, ends.last, label=path)
        digest = sha256_of(tmp)
    except BaseException as err:
        discard(tmp)
        if hasattr(iterator, "close"):
            iterator.close()  # a renderer's frame generator releases its context now
        if isinstance(err, OSError) and not isinstance(err, OutputError):
            raise os_error(err, path) from None
        raise
    return VideoInfo(tmp, count, float(fps), size[1], size[0], digest)


def _encode_png(frames: Iterable[np.ndarray], folder: Path) -> int:
    from PIL import Image

    count = 0
    for count, frame in enumerate(frames, start=1):
        Image.fromarray(frame).save(folder / f"frame_{count - 1:06d}.png", optimize=False)
    return count


def _published(info: VideoInfo, path: Path) -> VideoInfo:
    try:
        publish(info.path, path, 0o755 if info.path.is_dir() else FILE_MODE)
    except BaseException:
        discard(info.path)
        raise
    return dataclasses.replace(info, path=path)


def read_video(path: str | Path) -> tuple[np.ndarray, float]:
    """Decode a video (MP4 or PNG-sequence folder).

    Returns
    -------
    frames : ndarray, shape (F, H, W, 3), uint8
    fps : float
    """
    path = Path(path)
    if path.is_dir():
        from PIL import Image

        files = sorted(path.glob("frame_*.png"))
        if not files:
            raise VideoError(f"{path}: no frame_*.png files")
        return np.stack([np.asarray(Image.open(f).convert("RGB")) for f in files]), float("nan")
    iio_ffmpeg = require("imageio_ffmpeg", "render", "Reading MP4 video")
    if not path.is_file():
        raise VideoError(f"{path}: no such video file")
    reader = iio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(buf, np.uint8).reshape(h, w, 3) for buf in reader]
    return np.stack(frames), float(meta["fps"])
