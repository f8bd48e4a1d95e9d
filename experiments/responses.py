"""Response kinds: N-point key scales, sliders, n-alternative choice by keys or mouse.

``[experiment] response`` and ``[response]``:

- ``rating``: an N-point scale, ``N = len(keys)`` from 2 to 11 (default ``"1"`` ..
  ``"7"``); answers 1..N. ``method = "keys"``, ``"slider"`` (PsychoPy ``Slider``, ticks
  1..N, one tick per answer) or ``"vas"`` (a visual-analogue slider: continuous from 1 to
  N, answers rounded to 0.01);
- ``2afc``: target against a foil, ``keys`` (2) or ``method = "mouse"`` (a click on a
  stimulus; side by side only); answers ``left`` / ``right``;
- ``nafc``: the target among ``alternatives - 1`` foils (``alternatives`` from 2 to 8)
  side by side, ``keys`` (one per position, default ``"1"`` .. ``"n"``) or ``method =
  "mouse"``; answers the position ``1`` .. ``n`` from the left;
- ``yesno`` and ``staircase`` (2 keys) as before.
"""

from __future__ import annotations

from pathlib import Path

METHODS = {
    "rating": ("keys", "slider", "vas"),
    "2afc": ("keys", "mouse"),
    "nafc": ("keys", "mouse"),
    "yesno": ("keys",),
    "staircase": ("keys",),
}
#: Points of a key scale.
MIN_POINTS, MAX_POINTS = 2, 11
MAX_ALTERNATIVES = 8
COLUMNS = ("rt_prompt_s",)
DESCRIPTIONS = {
    "rt_prompt_s": ("Reaction time from the response prompt's first flip (response_onset_s); "
                    "n/a when responses came during the stimulus", "s"),
    "staircase_label": ("Interleaved staircases: the label of the staircase of the trial", None),
}  # fmt: skip


def default_keys(kind: str, n: int) -> list[str]:
    """Default keys of a response kind (``n``: nafc alternatives)."""
    if kind == "rating":
        return [str(i) for i in range(1, 8)]
    if kind == "nafc":
        return [str(i) for i in range(1, n + 1)]
    return ["y", "n"] if kind == "yesno" else ["left", "right"]


def key_names() -> frozenset[str]:
    """The key names PsychoPy's ``Keyboard`` reports (on Linux, Windows or macOS)."""
    from psychopy.hardware import keyboard

    tables = (keyboard.keyNamesLinux, keyboard.keyNamesWin, keyboard.keyNamesMac)
    return frozenset(v for t in tables for v in t.values())


def check_key_names(path: Path, key: str, names: list[str]) -> None:
    """Refuse a key name the keyboard never reports (it could never be pressed)."""
    from experiments.design import fail

    known = key_names()
    for name in names:
        if name not in known:
            fail(path, key, f"{name!r} is no PsychoPy key name (e.g. space, return, left, "
                 "a, 1, num_1; lower case)")  # fmt: skip


def check_keys(path: Path, r: dict, kind: str) -> None:
    """Validate and fill ``keys``, ``method`` and ``alternatives`` of ``[response]`` (in place)."""
    from experiments.design import _typed, fail

    n = _typed(path, "response.alternatives", r.get("alternatives", 2), int)
    if "alternatives" in r and kind != "nafc":
        fail(path, "response.alternatives", "only an nafc design has alternatives")
    if not 2 <= n <= MAX_ALTERNATIVES:
        fail(path, "response.alternatives", f"{n}: from 2 to {MAX_ALTERNATIVES}")
    r["alternatives"] = n if kind == "nafc" else 2
    keys = r.get("keys", default_keys(kind, n))
    if not isinstance(keys, list) or not all(isinstance(k, str) and k for k in keys):
        fail(path, "response.keys", "must be a list of key names")
    if len(set(keys)) != len(keys) or "escape" in keys:
        fail(path, "response.keys", "keys must be distinct and not escape")
    if kind == "rating":
        if not MIN_POINTS <= len(keys) <= MAX_POINTS:
            fail(path, "response.keys", f"a rating scale needs {MIN_POINTS} to {MAX_POINTS} "
                 f"keys (one per point), got {len(keys)}")  # fmt: skip
    else:
        want = n if kind == "nafc" else 2
        if len(keys) != want:
            fail(path, "response.keys", f"a {kind} response needs {want} keys, got {len(keys)}")
    check_key_names(path, "response.keys", keys)
    r["keys"] = keys
    method = r.get("method", "keys")
    if method not in METHODS[kind]:
        fail(path, "response.method", f"{method!r}: a {kind} design takes "
             f"{', '.join(METHODS[kind])}")  # fmt: skip
    if method == "mouse" and r.get("layout", "side-by-side") != "side-by-side":
        fail(path, "response.method", "a mouse click chooses among stimuli side by side only")
    if kind == "nafc" and r.get("layout", "side-by-side") != "side-by-side":
        fail(path, "response.layout", "nafc shows its alternatives side by side")
    r["method"] = method


def points(opts: dict) -> int:
    """Points of a rating scale."""
    return len(opts["keys"])


def positions(kind: str, n: int) -> tuple[str, ...]:
    """Answer values of a choice: left/right (2afc, staircase), "1".."n" (nafc)."""
    if kind == "nafc":
        return tuple(str(i) for i in range(1, n + 1))
    return ("left", "right")


def key_value(kind: str, opts: dict, index: int):
    """The answer of the ``index``-th response key (the participant's mapping)."""
    if kind == "rating":
        return index + 1
    if kind == "yesno":
        return ("yes", "no")[index]
    return positions(kind, opts["alternatives"])[index]


def answer_key(kind: str, opts: dict, value) -> str:
    """The key that gives the answer ``value`` (inverse of :func:`key_value`)."""
    keys = opts["keys"]
    if kind == "rating":
        return keys[int(round(float(value))) - 1]
    if kind == "yesno":
        return keys[0 if value == "yes" else 1]
    return keys[positions(kind, opts["alternatives"]).index(value)]


def prompt(kind: str, opts: dict) -> str:
    """The default response prompt, naming each key's answer."""
    keys = opts["keys"]
    if opts["method"] == "mouse":
        return "Click on your choice"
    if kind == "rating":
        lo, hi = (list(opts["labels"]) + ["", ""])[:2]
        if opts["method"] in ("slider", "vas"):
            return "Click on the scale"
        return f"{keys[0]} = {lo or 1} ... {keys[-1]} = {hi or len(keys)}"
    if kind == "yesno":
        return f"{keys[0]} = yes, {keys[1]} = no"
    names = positions(kind, opts["alternatives"])
    return ", ".join(f"{k} = {v}" for k, v in zip(keys, names, strict=True))
