"""Video output: MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg) and PNG sequences.

Every file is written under a temporary name in its own folder and renamed when
complete, so no half-written file ever carries a final name. The encoder runs
single-threaded with bit-exact flags and no metadata, so identical frames give
identical bytes with the same ffmpeg build; decoded frames are identical always.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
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
    """Encode frames as H.264 MP4 (yuv420p), atomically.

    Parameters
    ----------
    frames : iterable of ndarray, each (H, W, 3) uint8
        H and W must be even (4:2:0 chroma subsampling).
    path : path-like
        Output file, ``.mp4``.
    fps : float
        Frame rate, Hz; the file holds exactly as many frames as given, each
        ``1 / fps`` seconds long.
    crf : int
        x264 constant rate factor (0 = lossless luma, 18 = visually lossless).

    Returns
    -------
    VideoInfo
    """
    iio_ffmpeg = require("imageio_ffmpeg", "render", "Writing MP4 video")
    path = Path(path)
    if not fps > 0:
        raise VideoError(f"fps must be positive, got {fps}")
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise VideoError(f"{path}: no frames to write")
    size = _check_frame(first, None, 0)
    if size[0] % 2 or size[1] % 2:
        raise VideoError(f"{path}: H.264 needs even width and height, got {size[1]}x{size[0]}")
    count = 0
    with atomic_path(path) as tmp:
        writer = iio_ffmpeg.write_frames(
            str(tmp),
            (size[1], size[0]),
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            macro_block_size=1,
            ffmpeg_log_level="error",
            output_params=[
                "-crf", str(crf), "-preset", "medium", "-threads", "1",
                "-x264-params", "threads=1:lookahead-threads=1",
                "-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1",
                "-movflags", "+faststart",
            ],
        )  # fmt: skip
        writer.send(None)
        try:
            frame = first
            while frame is not None:
                _check_frame(frame, size, count)
                writer.send(np.ascontiguousarray(frame))
                count += 1
                frame = next(iterator, None)
        finally:
            writer.close()
        os.chmod(tmp, FILE_MODE)
    return VideoInfo(path, count, float(fps), size[1], size[0], sha256_of(path))


def write_png_sequence(frames: Iterable[np.ndarray], folder: str | Path, fps: float) -> VideoInfo:
    """Write frames as ``frame_000000.png`` ... into a new folder, atomically.

    The frames go to a temporary folder beside ``folder`` that is renamed when all
    are written. An existing ``folder`` is replaced. The SHA-256 covers all files.
    """
    import shutil
    import tempfile

    from PIL import Image

    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    size = None
    count = 0
    try:
        for count, frame in enumerate(frames, start=1):
            size = _check_frame(frame, size, count - 1)
            Image.fromarray(frame).save(tmp / f"frame_{count - 1:06d}.png", optimize=False)
        if count == 0:
            raise VideoError(f"{folder}: no frames to write")
        os.chmod(tmp, 0o755)
        if folder.exists():
            shutil.rmtree(folder)
        os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return VideoInfo(folder, count, float(fps), size[1], size[0], sha256_of(folder))


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> VideoInfo:
    """MP4 for a ``.mp4`` path, else a PNG sequence folder."""
    if Path(path).suffix.lower() == ".mp4":
        return write_mp4(frames, path, fps)
    return write_png_sequence(frames, path, fps)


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
