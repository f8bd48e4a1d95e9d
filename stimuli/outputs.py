"""Checked outputs: never replace what the command did not create, never list a broken file.

Every video is written under a temporary name beside its final name, checked, and only
then renamed (:func:`publish`):

- MP4: the encoder (the ffmpeg that imageio-ffmpeg bundles) is run directly so that its
  exit status is seen; the file must be non-empty and decode, at the requested size and
  frame rate, to exactly the frames sent, the first and last of them matching the
  frames given (mean absolute difference below :data:`MAX_MEAN_ERROR` grey levels;
  H.264 at crf 18 is lossy).
- PNG sequences: every frame file is written, then the first and last are read back and
  compared exactly (PNG is lossless).

Frame rates are exact or refused (:func:`exact_rate`): a rate is stored in the MP4 as a
rational number, so only rates that are small rationals (30, 29.97 = 2997/100,
24000/1001) within :data:`FPS_RANGE` are accepted. Operating-system errors (full disk,
read-only folder, file-size limit, a folder where a file is wanted) become one
:class:`OutputError` line naming the path and the cause.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import signal
import subprocess
import tempfile
from collections.abc import Iterable, Iterator
from fractions import Fraction
from pathlib import Path

import numpy as np

from synergy_core.errors import OutputError, require

#: Accepted output frame rates, Hz (ffmpeg's MP4 muxer mislabels rates far outside).
FPS_RANGE = (1.0, 480.0)
#: Largest mean absolute difference, grey levels, of a decoded frame from the frame given.
MAX_MEAN_ERROR = 12.0
#: Names of the files of a PNG sequence.
FRAME_NAME = re.compile(r"frame_\d{6}\.png")


#: Operating-system errors looked for in the encoder's messages.
_OS_CAUSES = tuple(
    os.strerror(e) for e in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EACCES,
                             errno.EIO)
)  # fmt: skip


def os_error(err: OSError, path: str | Path) -> OutputError:
    """One-line :class:`OutputError` for an operating-system error on ``path``."""
    cause = err.strerror or str(err)
    if err.errno == errno.EFBIG:
        cause += " (file-size limit)"
    return OutputError(f"{path}: {cause}")


def exact_rate(fps: float, what: str = "fps") -> Fraction:
    """The frame rate as the exact fraction stored in the file, or a clear refusal.

    Parameters
    ----------
    fps : float
        Frame rate, Hz.
    what : str
        Name of the option or key, for the message.

    Raises
    ------
    OutputError
        For a non-finite rate, a rate outside :data:`FPS_RANGE`, or one that no fraction
        with a denominator up to 1001 gives to nine significant digits.
    """
    lo, hi = FPS_RANGE
    if not np.isfinite(fps) or not lo <= fps <= hi:
        raise OutputError(f"{what} {fps!r}: a video frame rate must be {lo:g} to {hi:g} Hz")
    rate = Fraction(fps).limit_denominator(1001)
    if abs(float(rate) - fps) > 1e-9 * fps:
        raise OutputError(
            f"{what} {fps!r}: a video cannot store exactly this frame rate; use a whole "
            "number or a ratio such as 30000/1001 = 29.97002997..."
        )
    return rate


def claim(path: str | Path, force: bool = False, folder: bool = False) -> Path:
    """Check that writing ``path`` replaces nothing the command did not create.

    Parameters
    ----------
    path : path-like
        The output: a file, or a folder of PNG frames (``folder=True``).
    force : bool
        Allow replacing an existing file, or a folder that holds only PNG frames.
    folder : bool
        The output is a folder. An existing empty folder is used; a folder holding any
        file other than ``frame_NNNNNN.png`` is never replaced, even with ``force``.

    Returns
    -------
    Path
        The output path, made absolute (``--out .`` names the working directory).

    Raises
    ------
    OutputError
    """
    p = Path(path).absolute()
    if not p.exists():
        return p
    if folder != p.is_dir():
        kind = "a folder" if p.is_dir() else "a file"
        want = "a folder of PNG frames" if folder else "a file"
        raise OutputError(f"{p}: is {kind}; the output here is {want}")
    if folder:
        names = [c.name for c in p.iterdir()]
        foreign = [n for n in names if not FRAME_NAME.fullmatch(n)]
        if foreign:
            shown = ", ".join(sorted(foreign)[:3]) + (" ..." if len(foreign) > 3 else "")
            raise OutputError(
                f"{p}: folder exists and holds files this command did not write ({shown}); "
                "choose a new or empty folder"
            )
        if names and not force:
            raise OutputError(f"{p}: holds a PNG sequence; pass --force to replace it")
    elif not force:
        raise OutputError(f"{p}: exists; pass --force to replace it")
    return p


def temporary_beside(path: Path, folder: bool = False) -> Path:
    """Create a hidden temporary file (or folder) ``.NAME.XXXX`` beside ``path``."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if folder:
            return Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}."))
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    except OSError as err:
        raise os_error(err, path.parent) from None
    os.close(fd)
    return Path(tmp)


def discard(tmp: Path) -> None:
    """Remove a temporary file or folder, if it is still there."""
    with contextlib.suppress(FileNotFoundError):
        shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()


def publish(tmp: Path, path: Path, mode: int) -> None:
    """Rename a checked temporary to its final name.

    A folder replaces an existing one only if that holds nothing but PNG frames
    (:func:`claim` with ``force``); the old frames are removed after the rename.
    """
    try:
        os.chmod(tmp, mode)
        if tmp.is_dir() and path.is_dir() and any(path.iterdir()):
            claim(path, force=True, folder=True)
            old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.old."))
            os.replace(path, old / "frames")
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
    except OSError as err:
        if isinstance(err, OutputError):
            raise
        raise os_error(err, path) from None


# -- MP4 ------------------------------------------------------------------------------


def encode_mp4(
    frames: Iterator[np.ndarray],
    tmp: Path,
    size: tuple[int, int],
    rate: Fraction,
    crf: int,
    label: Path | None = None,
) -> int:
    """Pipe RGB frames into ffmpeg (H.264, yuv420p) writing ``tmp``; return the count.

    Parameters
    ----------
    frames : iterator of ndarray, each (H, W, 3) uint8
    tmp : Path
        The temporary output file (overwritten).
    size : (H, W)
    rate : Fraction
        Frame rate, Hz, from :func:`exact_rate`.
    crf : int
        x264 constant rate factor.
    label : Path, optional
        The final name, used in messages (default ``tmp``).

    Raises
    ------
    OutputError
        When ffmpeg stops early or exits with a non-zero status; the message holds
        its last line of error output (e.g. "No space left on device").
    """
    ffmpeg = require("imageio_ffmpeg", "render", "Writing MP4 video").get_ffmpeg_exe()
    h, w = size
    cmd = [ffmpeg, "-y", "-v", "error", "-f", "rawvideo", "-vcodec", "rawvideo",
           "-s", f"{w}x{h}", "-pix_fmt", "rgb24", "-r", str(rate), "-i", "-", "-an",
           "-vcodec", "libx264", "-pix_fmt", "yuv420p",
           "-crf", str(crf), "-preset", "medium", "-threads", "1",
           "-x264-params", "threads=1:lookahead-threads=1",
           "-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1",
           "-movflags", "+faststart", str(tmp)]  # fmt: skip
    count = 0
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log)
        try:
            try:
                for frame in frames:
                    proc.stdin.write(np.ascontiguousarray(frame).tobytes())
                    count += 1
                proc.stdin.close()
            except BrokenPipeError:
                pass  # ffmpeg stopped; its status and message say why
            status = proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        if status != 0:
            log.seek(0)
            lines = log.read().decode(errors="replace").strip().splitlines()
            why = lines[-1] if lines else "no message"
            for cause in _OS_CAUSES:  # the operating system's reason, where ffmpeg gave one
                if any(cause in line for line in lines):
                    why = f"{cause} ({why})"
                    break
            if status == -signal.SIGXFSZ:
                why = "killed by SIGXFSZ (file-size limit)"
            elif status < 0:
                why = f"killed by {signal.Signals(-status).name}; {why}"
            raise OutputError(f"{label or tmp}: ffmpeg failed (exit status {status}): {why}")
    return count


def verify_mp4(
    tmp: Path,
    count: int,
    rate: Fraction,
    first: np.ndarray,
    last: np.ndarray,
    label: Path | None = None,
) -> None:
    """Decode ``tmp`` and check size, frame rate, frame count, first and last frame.

    ``label`` (default ``tmp``) is the name the messages use.

    Raises
    ------
    OutputError
    """
    iio_ffmpeg = require("imageio_ffmpeg", "render", "Checking MP4 video")
    name = label or tmp
    if tmp.stat().st_size == 0:
        raise OutputError(f"{name}: the encoder wrote an empty file")
    h, w = first.shape[:2]
    try:
        reader = iio_ffmpeg.read_frames(str(tmp), pix_fmt="rgb24")
        meta = next(reader)
        decoded_first = decoded_last = None
        n = 0
        for buf in reader:
            decoded_last = np.frombuffer(buf, np.uint8).reshape(h, w, 3)
            decoded_first = decoded_last if n == 0 else decoded_first
            n += 1
    except (OSError, RuntimeError, ValueError) as err:
        raise OutputError(f"{name}: the written video does not decode ({err})") from None
    if tuple(meta["size"]) != (w, h):
        raise OutputError(f"{name}: decodes at {meta['size']}, not {w}x{h}")
    if abs(float(meta["fps"]) - float(rate)) > 0.006:  # ffmpeg prints two decimals
        raise OutputError(f"{name}: stored at {meta['fps']} fps, not the {float(rate):g} asked")
    if n != count:
        raise OutputError(f"{name}: decodes to {n} frames, {count} were written")
    for which, want, got in (("first", first, decoded_first), ("last", last, decoded_last)):
        error = np.abs(got.astype(np.int16) - want.astype(np.int16)).mean()
        if error > MAX_MEAN_ERROR:
            raise OutputError(f"{name}: {which} frame decodes {error:.1f} grey levels off")


class FrameEnds:
    """Wrap a frame iterator, remembering its first and last frame and the count."""

    def __init__(self, frames: Iterable[np.ndarray]) -> None:
        self._frames = iter(frames)
        self.first: np.ndarray | None = None
        self.last: np.ndarray | None = None
        self.count = 0

    def __iter__(self) -> Iterator[np.ndarray]:
        for frame in self._frames:
            if self.first is None:
                self.first = frame
            self.last = frame
            self.count += 1
            yield frame


# -- PNG sequences ----------------------------------------------------------------------


def verify_png_sequence(
    folder: Path, count: int, first: np.ndarray, last: np.ndarray, label: Path | None = None
) -> None:
    """Check that ``folder`` holds ``count`` frames and the first and last read back exactly.

    ``label`` (default ``folder``) is the name the messages use.

    Raises
    ------
    OutputError
    """
    from PIL import Image

    files = sorted(folder.glob("frame_*.png"))
    if len(files) != count:
        raise OutputError(f"{label or folder}: {len(files)} frame files, {count} were written")
    for f, want in ((files[0], first), (files[-1], last)):
        try:
            got = np.asarray(Image.open(f).convert("RGB"))
        except OSError as err:
            raise OutputError(
                f"{label or folder}: {f.name} does not read back ({err})"
            ) from None
        if got.shape != want.shape or not np.array_equal(got, want):
            raise OutputError(f"{label or folder}: {f.name} reads back different")
