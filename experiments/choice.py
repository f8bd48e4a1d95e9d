"""n-alternative choice: stimuli side by side, chosen by key or by a mouse click on one.

``RowStimulus`` shows ``n`` videos in a row (``VideoStimulus`` each, centres ``1.5 h``
degrees apart for a stimulus height ``h``); during a mouse response their last frames
stay on screen and a click inside one of them (PsychoPy's ``Mouse.isPressedIn`` on its
image) chooses it. Positions are numbered from the left: ``1`` .. ``n`` (nafc), or
``left`` / ``right`` (2afc).
"""

from __future__ import annotations

from experiments.stimulus import VideoStimulus

#: Centre-to-centre spacing of the alternatives, in stimulus heights.
SPACING = 1.5


def x_positions(n: int, height_deg: float) -> list[float]:
    """Horizontal centres (degrees) of ``n`` alternatives side by side."""
    return [(i - (n - 1) / 2.0) * SPACING * height_deg for i in range(n)]


def centres_deg(design) -> list[float]:
    """Horizontal centres (degrees) of a choice design's stimuli, as the session places them."""
    kind, opts = design.response, design.response_opts
    h = design.display["stimulus_height_deg"]
    if kind == "nafc" or opts.get("method") == "mouse":
        return x_positions(opts["alternatives"], h)
    if opts.get("layout", "side-by-side") == "sequential":
        return [0.0]
    return [-0.75 * h, 0.75 * h]  # experiments.session: the PairStimulus side by side


def check_fit(design) -> None:
    """Every alternative's centre lies inside the window (else it cannot be seen or clicked).

    The window is ``display.width_cm`` wide at ``distance_cm``; degrees are converted as
    PsychoPy's ``deg2cm`` does (``correctFlat = False``: 0.017455 cm per degree per cm).
    """
    from experiments.design import fail

    if design.response not in ("2afc", "nafc", "staircase") or "live" in design.stimuli:
        return
    d = design.display
    half = d["width_cm"] / 2.0 / (d["distance_cm"] * 0.017455)
    far = max(abs(x) for x in centres_deg(design))
    if far > half:
        fail(design.path, "display.stimulus_height_deg",
             f"{d['stimulus_height_deg']:g} puts the outer alternatives' centres at "
             f"+-{far:.1f} deg, outside the window (+-{half:.1f} deg at width_cm "
             f"{d['width_cm']:g}, distance_cm {d['distance_cm']:g}); use a smaller height")


class RowStimulus:
    """``n`` videos side by side, played together (``videos`` from the left)."""

    columns: tuple[str, ...] = ()

    def __init__(self, videos: list[VideoStimulus]):
        self.videos = videos
        self.duration_s = 0.0

    def prepare(self, win) -> None:
        for v in self.videos:
            v.prepare(win)
        self.duration_s = max(v.duration_s for v in self.videos)

    def draw(self, frame: int, content_time_s: float) -> None:
        for v in self.videos:
            v.draw(frame, content_time_s)

    def draw_last(self) -> None:
        """Each video's last frame (the choice screen of a mouse response)."""
        for v in self.videos:
            v._stims[-1].draw()

    def clicked(self, mouse) -> int | None:
        """0-based index of the video the mouse is pressed in, if any."""
        for i, v in enumerate(self.videos):
            if v._stims and mouse.isPressedIn(v._stims[-1], buttons=[0]):
                return i
        return None

    def centre_px(self, win, index: int) -> tuple[float, float]:
        """Centre of a video in window pixels (origin at the window centre)."""
        from psychopy.tools.monitorunittools import deg2pix

        return float(deg2pix(self.videos[index].x_deg, win.monitor)), 0.0

    def on_key(self, key: str, key_time_s: float, frame: int) -> None:
        """Videos do not react to keys."""

    def extra_columns(self) -> dict[str, object]:
        return {}

    def close(self) -> None:
        for v in self.videos:
            v.close()


def row_stimulus(root, ordered: list[dict], height_deg: float) -> RowStimulus:
    """The RowStimulus of manifest rows ``ordered`` from the left."""
    xs = x_positions(len(ordered), height_deg)
    return RowStimulus([VideoStimulus(root / r["path"], height_deg, x)
                        for r, x in zip(ordered, xs, strict=True)])  # fmt: skip
