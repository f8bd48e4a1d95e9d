"""Catch trials: attention checks with a required answer, marked in the trial table.

The ``[catch]`` table of a design::

    [catch]
    count = 2                 # per block; or proportion = 0.1 (of the block's trials)
    key = "space"             # the required answer
    text = "Attention check: press SPACE"

A catch trial shows a stimulus of the block (a condition drawn at random) like any
trial; its response prompt is ``text`` and the answer must be ``key``. Catch trials are
inserted at random positions of each main block (never first), seeded like the order.
Their rows have ``trial_type = "catch"``, the required answer in ``catch_answer``, the
key pressed in ``response`` and ``correct`` = 1 when it was the required key: the
analysis' catch rule (``analysis.exclusions``, ``trial_type == "catch"``) removes them
and the participants below its proportion correct.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLUMNS = ("catch_answer",)
DESCRIPTIONS = {
    "catch_answer": ("Catch trials: the required answer (a key); n/a on other trials", None),
}
DEFAULT_TEXT = "Attention check: press {key}"


def check(path: Path, raw: dict, keys: list[str]) -> dict:
    """Validate ``[catch]``; return it with defaults (``{}`` when absent)."""
    from experiments.design import _typed, fail

    spec = raw.get("catch")
    if spec is None:
        return {}
    if ("count" in spec) == ("proportion" in spec):
        fail(path, "catch", "give one of count (catch trials per block) or proportion")
    out = {"count": _typed(path, "catch.count", spec.get("count", 0), int),
           "proportion": _typed(path, "catch.proportion", spec.get("proportion", 0.0), float),
           "key": _typed(path, "catch.key", spec.get("key", "space"), str)}  # fmt: skip
    if not out["key"] or out["key"] == "escape":
        fail(path, "catch.key", f"{out['key']!r}: give a key name (not escape)")
    from experiments.responses import check_key_names

    check_key_names(path, "catch.key", [out["key"]])
    if out["key"] in keys:
        fail(path, "catch.key", f"{out['key']!r} is also a response key; pick another")
    text = spec.get("text", DEFAULT_TEXT.format(key=out["key"].upper()))
    out["text"] = _typed(path, "catch.text", text, str)
    return out


def check_blocks(design) -> None:
    """A ``proportion`` that rounds to no catch trial in a block is refused (naming it)."""
    from experiments.design import fail

    spec = design.catch
    if not spec or spec["count"] or not spec["proportion"]:
        return
    for block in design.blocks:
        n = len(design.block_conditions(block, None)) * block["repeats"]
        if n_catch(spec, n) == 0:
            fail(design.path, "catch.proportion", f"{spec['proportion']:g} of block "
                 f"{block['name']!r}'s {n} trials rounds to no catch trial; use a larger "
                 "proportion or count")  # fmt: skip


def n_catch(spec: dict, n_block: int) -> int:
    """Catch trials in a block of ``n_block`` regular trials."""
    if not spec:
        return 0
    if "count" in spec and spec["count"]:
        return spec["count"]
    return int(round(spec["proportion"] * n_block))


def insert(rng: np.random.Generator, spec: dict, items: list[dict],
           pool: list[dict]) -> list[tuple[dict, bool]]:  # fmt: skip
    """``items`` as ``(condition, is_catch)`` with the block's catch trials inserted.

    Catch conditions are drawn from ``pool``; positions are random, never the first.
    """
    out = [(c, False) for c in items]
    for _ in range(n_catch(spec, len(items))):
        cond = pool[int(rng.integers(len(pool)))]
        out.insert(int(rng.integers(1, len(out) + 1)), (cond, True))
    return out
