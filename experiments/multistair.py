"""Several interleaved staircases: PsychoPy's ``MultiStairHandler`` over a factor's levels.

``[staircase]`` with ``[[staircase.stairs]]``::

    [staircase]
    factor = "eta"
    n_up = 1
    n_down = 3
    interleave = "random"        # random | sequential | fullRandom (MultiStairHandler)

    [[staircase.stairs]]
    label = "high"
    start = 1.0
    n_trials = 20                # keys not given come from [staircase]

    [[staircase.stairs]]
    label = "low"
    start = 0.0

Each stair is an up-down ``StairHandler`` (``stairType = "simple"``); the handler's random
interleaving is seeded with the session's order seed, so a resumed session replays the
recorded answers and continues exactly as an unbroken one would. The trial column
``staircase_label`` names the stair of each trial.
"""

from __future__ import annotations

from pathlib import Path

INTERLEAVE = ("random", "sequential", "fullRandom")
STAIR_KEYS = ("label", "start", "steps", "n_up", "n_down", "n_trials")
MAX_STAIRS = 16


def check_steps(path: Path, key: str, steps) -> list[float]:
    """``steps`` as a non-empty list of positive numbers (PsychoPy's ``stepSizes``)."""
    from experiments.design import fail

    if isinstance(steps, int | float) and not isinstance(steps, bool):
        steps = [steps]  # one step size, as PsychoPy takes it
    if not isinstance(steps, list) or not steps or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in steps):
        fail(path, key, f"{steps!r}: give a non-empty list of positive step sizes")
    return [float(v) for v in steps]


def check_start(path: Path, key: str, start: float, levels: list) -> None:
    """A start level outside the factor's levels would spend trials at a clamped level."""
    from experiments.design import fail

    if not min(levels) <= start <= max(levels):
        fail(path, key, f"{start:g} is outside the staircase factor's levels "
             f"[{min(levels):g}, {max(levels):g}]")  # fmt: skip


def check_factor_use(path: Path, raw: dict, factor: str) -> None:
    """The staircase sets ``factor`` on each trial: no block or group may fix it."""
    from experiments.design import fail

    between = raw.get("counterbalance", {}).get("between")
    if between == factor:
        fail(path, "counterbalance.between", f"{factor!r} is the staircase factor; the "
             "staircase sets its level on each trial")  # fmt: skip
    for i, block in enumerate(raw.get("blocks", [])):
        if isinstance(block, dict) and factor in (block.get("levels") or {}):
            fail(path, f"blocks.{i}.levels.{factor}", "the staircase sets the staircase "
                 "factor on each trial; a block cannot restrict its levels")  # fmt: skip


def check_stairs(path: Path, s: dict, levels: list) -> None:
    """Validate ``stairs`` and ``interleave`` of ``[staircase]`` (in place; ``levels``: the
    staircase factor's levels)."""
    from experiments.design import _LABEL, _typed, fail

    stairs = s.get("stairs")
    s["interleave"] = s.get("interleave", "random")
    if s["interleave"] not in INTERLEAVE:
        fail(path, "staircase.interleave", f"{s['interleave']!r}: use {', '.join(INTERLEAVE)}")
    if stairs is None:
        s["stairs"] = []
        return
    if not isinstance(stairs, list) or not 2 <= len(stairs) <= MAX_STAIRS:
        fail(path, "staircase.stairs", f"needs 2 to {MAX_STAIRS} [[staircase.stairs]] tables")
    if s["method"] != "updown":
        fail(path, "staircase.method", "interleaved staircases are up-down (method = updown)")
    out = []
    for i, st in enumerate(stairs):
        if not isinstance(st, dict):
            fail(path, f"staircase.stairs.{i}", "must be a table")
        for key in st:
            if key not in STAIR_KEYS:
                fail(path, f"staircase.stairs.{i}.{key}",
                     f"unknown key; keys are {', '.join(STAIR_KEYS)}")  # fmt: skip
        label = _typed(path, f"staircase.stairs.{i}.label", st.get("label", f"s{i + 1}"), str)
        if not _LABEL.fullmatch(label):
            fail(path, f"staircase.stairs.{i}.label", f"{label!r}: letters and digits only")
        entry = {"label": label}
        for key, kind in (("start", float), ("n_up", int), ("n_down", int), ("n_trials", int)):
            entry[key] = _typed(path, f"staircase.stairs.{i}.{key}", st.get(key, s[key]), kind)
        entry["steps"] = check_steps(path, f"staircase.stairs.{i}.steps",
                                     st.get("steps", s["steps"]))  # fmt: skip
        check_start(path, f"staircase.stairs.{i}.start", entry["start"], levels)
        out.append(entry)
    if len({e["label"] for e in out}) != len(out):
        fail(path, "staircase.stairs", "stair labels must be distinct")
    s["stairs"] = out


class MultiStaircase:
    """A thin wrapper of ``psychopy.data.MultiStairHandler`` over a factor's levels.

    Parameters
    ----------
    staircase : dict
        The design's validated ``[staircase]`` (with ``stairs``).
    levels : list of float
        The factor's levels, ascending.
    seed : int
        Seed of the handler's interleaving (the session's order seed).
    n_blocks : int
        Blocks of the session: each stair runs ``n_trials`` per block, continuing across
        blocks.
    """

    def __init__(self, staircase: dict, levels: list[float], seed: int, n_blocks: int = 1):
        from psychopy import data

        self.levels = levels
        conditions = [{"label": st["label"], "startVal": st["start"], "stepSizes": st["steps"],
                       "nUp": st["n_up"], "nDown": st["n_down"],
                       "nTrials": st["n_trials"] * n_blocks,  # n_trials per block
                       "nReversals": 0, "stepType": "lin", "minVal": levels[0],
                       "maxVal": levels[-1]} for st in staircase["stairs"]]  # fmt: skip
        self.handler = data.MultiStairHandler(
            stairType="simple", method=staircase["interleave"], conditions=conditions,
            randomSeed=seed % 2**32,
        )  # fmt: skip
        self.label: str | None = None

    def next(self) -> float:
        """The level nearest to the next intensity of the next stair (``label`` set)."""
        x, condition = next(self.handler)
        self.label = condition["label"]
        return min(self.levels, key=lambda v: abs(v - float(x)))

    def add(self, correct: bool, level: float) -> None:
        self.handler.addResponse(int(correct), intensity=level)
