"""Counterbalancing across participants: block order, key mapping, between-subject groups.

The ``[counterbalance]`` table of a design::

    [counterbalance]
    blocks = "latin"        # none | latin | williams | permutation
    keys = "reverse"        # none | reverse | latin | williams | permutation
    between = "display"     # a design factor whose level is fixed per participant

Orders of ``n`` items (blocks, or the response keys):

- ``latin``: a Latin square, ``n`` orders: the balanced Williams square (each item
  follows each other item once) when ``n`` is even, the cyclic square when ``n`` is odd;
- ``williams``: balanced for carry-over for every ``n`` (``2 n`` orders when ``n`` is
  odd: the Williams square and its mirror);
- ``permutation``: all ``n!`` orders, in lexicographic order;
- ``reverse`` (keys only): the keys as given, and reversed.

Assignment rule (documented in ``docs/design-keys.md``): the participant number ``p`` is
the integer formed by the digits of the participant label (``01``, ``sim001``, ``P7`` ->
1, 1, 7). The cell is ``c = (p - 1) mod (B K G)`` for ``B`` block orders, ``K`` key
mappings and ``G`` groups; block order ``c mod B``, key mapping ``(c // B) mod K``, group
``c // (B K)``. Every run of ``B K G`` consecutive participant numbers meets each
combination once; over ``B`` participants each block is in each position once (a Latin
square).
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from pathlib import Path

BLOCK_METHODS = ("none", "latin", "williams", "permutation")
KEY_METHODS = ("none", "reverse", "latin", "williams", "permutation")
#: Most orders a full permutation may give (8 items: 40320).
MAX_ORDERS = 40320


def williams(n: int) -> list[tuple[int, ...]]:
    """The balanced Williams design of ``n`` items (``n`` rows, ``2 n`` when ``n`` is odd).

    Row ``r`` is ``(f_j + r) mod n`` for the first row ``f = 0, 1, n-1, 2, n-2, ...``; each
    item is followed by every other item equally often across the rows.
    """
    first, lo, hi = [0], 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [tuple((f + r) % n for f in first) for r in range(n)]
    if n % 2:
        rows += [tuple(reversed(row)) for row in rows]
    return rows


def orders(method: str, n: int) -> list[tuple[int, ...]]:
    """Orders of ``n`` items (indices) under a counterbalancing ``method``."""
    if method == "none" or n < 2:
        return [tuple(range(n))]
    if method == "reverse":
        return [tuple(range(n)), tuple(reversed(range(n)))]
    if method == "latin":
        if n % 2 == 0:
            return williams(n)
        return [tuple((i + r) % n for i in range(n)) for r in range(n)]
    if method == "williams":
        return williams(n)
    return list(itertools.permutations(range(n)))


def participant_number(label: str) -> int | None:
    """The participant number of a label: its digits as an integer (None without digits)."""
    digits = re.sub(r"\D", "", str(label))
    return int(digits) if digits else None


@dataclass(frozen=True)
class Assignment:
    """One participant's counterbalancing cell.

    Attributes
    ----------
    number : int
        Participant number (the digits of the label).
    cell, n_cells : int
        0-based cell and the number of cells (block orders x key mappings x groups).
    block_order : list of str
        Block names in this participant's order.
    keys : list of str
        Response keys in answer order (``keys[i]`` gives answer ``i``).
    group : str or None
        The level of the between-subject factor, if any.
    """

    number: int
    cell: int
    n_cells: int
    block_order: list
    keys: list
    group: object = None

    def sidecar(self, spec: dict) -> dict:
        """The assignment and its rule, for the sidecar."""
        return {
            "rule": "cell = (participant number - 1) mod n_cells; block order = cell mod B, "
                    "key mapping = (cell // B) mod K, group = cell // (B K)",
            "blocks": spec["blocks"], "keys": spec["keys"], "between": spec["between"] or None,
            "participant_number": self.number, "cell": self.cell, "n_cells": self.n_cells,
            "block_order": list(self.block_order), "key_mapping": list(self.keys),
            "group": self.group,
        }  # fmt: skip

    def columns(self) -> dict:
        """The trial columns that record the assignment."""
        return {"cb_cell": self.cell, "cb_block_order": "-".join(self.block_order),
                "cb_keys": " ".join(self.keys)}  # fmt: skip


COLUMNS = ("cb_cell", "cb_block_order", "cb_keys")
DESCRIPTIONS = {
    "cb_cell": ("Counterbalancing cell of the participant: (participant number - 1) mod "
                "number of cells (see the sidecar's Counterbalance)", None),
    "cb_block_order": ("The participant's block order (block names joined by '-')", None),
    "cb_keys": ("The participant's response keys in answer order (first key: first answer)",
                None),
}  # fmt: skip


def check(path: Path, raw: dict, blocks: list[dict], keys: list[str], factors: dict) -> dict:
    """Validate ``[counterbalance]``; return it with defaults (``{}`` when absent)."""
    from experiments.design import fail

    spec = raw.get("counterbalance")
    if spec is None:
        return {}
    out = {"blocks": spec.get("blocks", "none"), "keys": spec.get("keys", "none"),
           "between": spec.get("between", "")}  # fmt: skip
    if out["blocks"] not in BLOCK_METHODS:
        fail(path, "counterbalance.blocks", f"{out['blocks']!r}: use {', '.join(BLOCK_METHODS)}")
    if out["keys"] not in KEY_METHODS:
        fail(path, "counterbalance.keys", f"{out['keys']!r}: use {', '.join(KEY_METHODS)}")
    if not isinstance(out["between"], str) or (out["between"] and out["between"] not in factors):
        fail(path, "counterbalance.between", f"{out['between']!r} is not a design factor")
    for name, n in (("blocks", len(blocks)), ("keys", len(keys))):
        if out[name] == "permutation" and n > 8:
            fail(path, f"counterbalance.{name}", f"a full permutation of {n} items has more "
                 f"than {MAX_ORDERS} orders; use latin or williams")  # fmt: skip
    method = raw.get("response", {}).get("method", "keys")
    if out["keys"] != "none" and method != "keys":
        fail(path, "counterbalance.keys", f"a response by {method} has no key mapping to "
             "counterbalance (its scale or stimuli do not follow the keys); use none")
    if out["blocks"] != "none" and len(blocks) < 2:
        fail(path, "counterbalance.blocks", "needs at least 2 [[blocks]] to reorder")
    if out["between"] and any(out["between"] in b.get("levels", {}) for b in blocks):
        fail(path, "counterbalance.between", "a between-subject factor cannot also be "
             "restricted by a block's levels")  # fmt: skip
    return out


def assign(spec: dict, participant: str, blocks: list[dict], keys: list[str],
           factors: dict) -> Assignment | None:  # fmt: skip
    """The participant's cell (None when the design does not counterbalance).

    Raises
    ------
    experiments.design.DesignError
        When the participant label has no digits.
    """
    if not spec:
        return None
    from experiments.design import DesignError

    number = participant_number(participant)
    if number is None:
        raise DesignError(f"--participant {participant!r}: a counterbalanced design needs a "
                          "participant label with a number (e.g. 01)")  # fmt: skip
    block_orders = orders(spec["blocks"], len(blocks))
    key_maps = orders(spec["keys"], len(keys))
    groups = list(factors[spec["between"]]) if spec["between"] else [None]
    n_cells = len(block_orders) * len(key_maps) * len(groups)
    cell = (number - 1) % n_cells
    b = block_orders[cell % len(block_orders)]
    k = key_maps[(cell // len(block_orders)) % len(key_maps)]
    g = groups[cell // (len(block_orders) * len(key_maps))]
    return Assignment(number, cell, n_cells, [blocks[i]["name"] for i in b],
                      [keys[i] for i in k], g)  # fmt: skip
