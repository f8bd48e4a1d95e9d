"""Warnings as one line each on standard error (``synergy: LABEL: ...``)."""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Iterator

from synergy_core.errors import SynergyWarning


def one_line(text: str) -> str:
    """``text`` on one line (newlines and runs of spaces become one space)."""
    return " ".join(str(text).split())


@contextlib.contextmanager
def warnings_as_lines(kinds: dict | None = None) -> Iterator[None]:
    """While a command runs, each warning of ``kinds`` (category -> label; by default
    :class:`~synergy_core.errors.SynergyWarning`: a file of a folder left out, ...) is one
    ``synergy: LABEL: ...`` line on standard error; other warnings show as usual."""
    kinds = {SynergyWarning: "warning"} if kinds is None else kinds
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None) -> None:
            label = next((v for k, v in kinds.items() if issubclass(category, k)), None)
            if label is None:
                shown(message, category, filename, lineno, file, line)
            else:
                print(f"synergy: {label}: {one_line(str(message))}", file=sys.stderr,
                      flush=True)  # fmt: skip

        warnings.showwarning = show
        yield
