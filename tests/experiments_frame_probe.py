"""Child process of the frame-timing tests: a clean trial and a trial with a 50 ms stall.

``python experiments_frame_probe.py DESIGN.toml OUT.json`` opens the design's window
(Xvfb: flips paced to 60 Hz) with the photodiode patch on, presents the first video of
its manifest through the real frame loop (``Display.present``): a warm-up trial that
reads the patch's corner pixel during the stimulus and after it, a clean trial, and a
trial with a 50 ms sleep in the draw of stimulus frame 10; writes the frame rows, the
video frames shown and the corner pixels as JSON.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from experiments.design import load
from experiments.observer import Answer
from experiments.presentation import Display
from experiments.stimset import resolve
from experiments.stimulus import VideoStimulus

STALL_FRAME = 10
STALL_S = 0.050


def corner_at_flips(win, corners: list) -> None:
    """Record, at every flip, the bottom-left pixel of the picture about to be shown.

    (Under Xvfb the front buffer reads black; the back buffer just before the flip is
    what the flip shows.)
    """
    flip = win.flip

    def recording_flip(*args, **kwargs):
        image = win.getMovieFrame(buffer="back")
        win.movieFrames = []
        corners.append(list(image.getpixel((3, image.size[1] - 4))))
        return flip(*args, **kwargs)

    win.flip = recording_flip


class Stalled(VideoStimulus):
    """A video whose draw of one frame takes 50 ms longer (a deliberate stall)."""

    def draw(self, frame: int, content_time_s: float) -> None:
        if frame == STALL_FRAME:
            time.sleep(STALL_S)
        super().draw(frame, content_time_s)


def main(design_path: str, out: str) -> None:
    design = load(design_path, {"display.photodiode": True})
    stimset = resolve(design)
    video = stimset.root / stimset.rows[0]["path"]
    display = Display(design, design.display["window"], Path(out).with_suffix(".log"))
    result = {"refresh_s": display.D, "vsync": display.refresh.vsync}
    corners: list = []
    original_flip = display.win.flip
    corner_at_flips(display.win, corners)
    for name, cls in (("warmup", VideoStimulus), ("clean", VideoStimulus), ("stall", Stalled)):
        stim = cls(video, 5.0)
        r = display.present(1, stim, Answer(4, 0.2), None)
        result[name] = {"stats": r.stats, "onset_s": r.onset_s,
                        "frames": [list(f) for f in r.frames if f[6] == "stimulus"],
                        "shown": stim.shown, "fps": stim.fps}  # fmt: skip
        if name == "warmup":  # the photodiode patch: white on stimulus frames only
            result["diode"] = {"phases": [f[6] for f in r.frames], "corners": corners}
            display.win.flip = original_flip
    display.close()
    Path(out).write_text(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
