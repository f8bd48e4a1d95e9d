"""Child process of the frame-timing tests: a clean trial and a trial with a 50 ms stall.

``python experiments_frame_probe.py DESIGN.toml OUT.json`` opens the design's window
(Xvfb: flips paced to 60 Hz), presents the first video of its manifest twice through the
real frame loop (``Display.present``), once untouched and once with a 50 ms sleep in the
draw of stimulus frame 10, and writes the frame rows and the video frames shown as JSON.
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


class Stalled(VideoStimulus):
    """A video whose draw of one frame takes 50 ms longer (a deliberate stall)."""

    def draw(self, frame: int, content_time_s: float) -> None:
        if frame == STALL_FRAME:
            time.sleep(STALL_S)
        super().draw(frame, content_time_s)


def main(design_path: str, out: str) -> None:
    design = load(design_path)
    stimset = resolve(design)
    video = stimset.root / stimset.rows[0]["path"]
    display = Display(design, design.display["window"], Path(out).with_suffix(".log"))
    result = {"refresh_s": display.D, "vsync": display.refresh.vsync}
    for name, cls in (("warmup", VideoStimulus), ("clean", VideoStimulus), ("stall", Stalled)):
        stim = cls(video, 5.0)
        r = display.present(1, stim, Answer(4, 0.2), None)
        result[name] = {"stats": r.stats, "onset_s": r.onset_s,
                        "frames": [list(f) for f in r.frames if f[6] == "stimulus"],
                        "shown": stim.shown, "fps": stim.fps}  # fmt: skip
    display.close()
    Path(out).write_text(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
