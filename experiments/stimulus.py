"""What the frame loop shows: the TrialStimulus protocol and the video stimuli.

The loop (``experiments.presentation``) calls, per trial, ``prepare(win)`` before the
fixation, then for every refresh k from the onset flip ``draw(k, k * D)`` (DESIGN.md 7:
content time is refreshes elapsed times the measured interval, so a dropped frame skips
content), ``on_key`` for keys during the stimulus, ``extra_columns()`` after it and
``close()``. Videos (this module) and live walkers (issue 12) implement it.

Videos are decoded ahead (imageio-ffmpeg; PsychoPy's MovieStim is not used) and
uploaded ahead, one ``ImageStim`` texture per video frame, before the fixation: the
frame loop only draws the picture of content time t, video frame floor(t * fps).
(Setting ``ImageStim.image`` per frame instead cost about 4 ms more per new frame on
llvmpipe, a dropped refresh under load.)
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable


@runtime_checkable
class TrialStimulus(Protocol):
    """One trial's stimulus, as the frame loop sees it (CONTRACTS.md)."""

    #: Presentation duration, seconds.
    duration_s: float
    #: Names of the keys ``extra_columns`` returns (extra trial TSV columns).
    columns: tuple[str, ...]

    def prepare(self, win) -> None: ...

    def draw(self, frame: int, content_time_s: float) -> None: ...

    def on_key(self, key: str, key_time_s: float, frame: int) -> None: ...

    def extra_columns(self) -> dict[str, object]: ...

    def close(self) -> None: ...


class VideoStimulus:
    """A pre-rendered video shown time-locked.

    Parameters
    ----------
    path : path-like
        MP4 file (or PNG-sequence folder) of a stimulus manifest.
    height_deg : float
        Height on screen in degrees of visual angle (the window's monitor converts).
    x_deg : float
        Horizontal centre, degrees (negative: left).

    Attributes
    ----------
    shown : list of (frame, video_frame)
        For each drawn refresh, the video frame it showed.
    """

    columns: tuple[str, ...] = ()

    def __init__(self, path: str | Path, height_deg: float, x_deg: float = 0.0):
        self.path = Path(path)
        self.height_deg = height_deg
        self.x_deg = x_deg
        self.shown: list[tuple[int, int]] = []
        self._stims: list = []
        self.fps = float("nan")
        self.duration_s = 0.0

    def prepare(self, win) -> None:
        from PIL import Image
        from psychopy import visual

        from stimuli.video import read_video

        frames, fps = read_video(self.path)
        self.fps = fps
        self.duration_s = frames.shape[0] / fps
        h, w = frames.shape[1:3]
        size = (self.height_deg * w / h, self.height_deg)
        self._stims = [  # uint8 PIL images: exact, no flip needed
            visual.ImageStim(win, image=Image.fromarray(f), units="deg", pos=(self.x_deg, 0.0),
                             size=size, interpolate=True, autoLog=False)
            for f in frames
        ]  # fmt: skip

    def frame_at(self, content_time_s: float) -> int:
        """Video frame of a content time: floor(t * fps), held at the last frame."""
        return min(int(content_time_s * self.fps + 1e-6), len(self._stims) - 1)

    def draw(self, frame: int, content_time_s: float) -> None:
        index = self.frame_at(content_time_s)
        self._stims[index].draw()
        self.shown.append((frame, index))

    def on_key(self, key: str, key_time_s: float, frame: int) -> None:
        """Videos do not react to keys."""

    def extra_columns(self) -> dict[str, object]:
        return {}

    def close(self) -> None:
        self._stims = []


class PairStimulus:
    """Two videos for forced choice: side by side, or one after the other.

    Parameters
    ----------
    left, right : VideoStimulus
        ``left`` is shown first when ``sequential``.
    sequential : bool
    isi_s : float
        Blank between the two when sequential, seconds.
    """

    columns: tuple[str, ...] = ()

    def __init__(self, left: VideoStimulus, right: VideoStimulus, sequential: bool,
                 isi_s: float = 0.5):  # fmt: skip
        self.left, self.right = left, right
        self.sequential = sequential
        self.isi_s = isi_s
        self.duration_s = 0.0

    def prepare(self, win) -> None:
        self.left.prepare(win)
        self.right.prepare(win)
        a, b = self.left.duration_s, self.right.duration_s
        self.duration_s = a + self.isi_s + b if self.sequential else max(a, b)

    def draw(self, frame: int, content_time_s: float) -> None:
        if not self.sequential:
            self.left.draw(frame, content_time_s)
            self.right.draw(frame, content_time_s)
            return
        second = content_time_s - self.left.duration_s - self.isi_s
        if content_time_s < self.left.duration_s:
            self.left.draw(frame, content_time_s)
        elif second >= 0:
            self.right.draw(frame, second)

    def on_key(self, key: str, key_time_s: float, frame: int) -> None:
        """Videos do not react to keys."""

    def extra_columns(self) -> dict[str, object]:
        return {}

    def close(self) -> None:
        self.left.close()
        self.right.close()
