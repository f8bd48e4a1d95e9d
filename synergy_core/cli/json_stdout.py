"""With ``--json``, standard output carries the JSON document and nothing else.

Libraries print to standard output on their own: PsychoPy's console log
(``2.9637 WARNING Monitor specification not found...``) is written to whatever
``sys.stdout`` is at the time, encoders and other child processes inherit file
descriptor 1. While a command given ``--json`` runs, :func:`json_only_stdout` routes
every complete line written to ``sys.stdout`` that is a JSON object or array to the
real standard output, and every other line to standard error; file descriptor 1
itself points at standard error, so that C code and child processes cannot add to the
document either.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
from collections.abc import Iterator
from typing import TextIO


def is_json_document(line: str) -> bool:
    """Whether ``line`` is one whole JSON object or array."""
    text = line.strip()
    if not text or text[0] not in "{[":
        return False
    try:
        json.loads(text)
    except ValueError:
        return False
    return True


class JsonRouter(io.TextIOBase):
    """A text stream that sends JSON lines to ``document`` and the rest to ``other``.

    Parameters
    ----------
    document : text stream
        Where JSON objects and arrays (one per line) go: the real standard output.
    other : text stream
        Where every other line goes: standard error.
    """

    def __init__(self, document: TextIO, other: TextIO) -> None:
        super().__init__()
        self.document = document
        self.other = other
        self._pending = ""

    @property
    def encoding(self) -> str:  # libraries ask the stream they print to
        return getattr(self.document, "encoding", None) or "utf-8"

    def writable(self) -> bool:
        return True

    def isatty(self) -> bool:
        return False

    def write(self, text: str) -> int:
        self._pending += text
        *lines, self._pending = self._pending.split("\n")
        for line in lines:
            self._route(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.document.flush()
        self.other.flush()

    def finish(self) -> None:
        """Route what is left without a line break, then flush both streams."""
        if self._pending:
            self._route(self._pending)
            self._pending = ""
        self.flush()

    def _route(self, line: str) -> None:
        target = self.document if is_json_document(line) else self.other
        target.write(line)
        target.flush()


@contextlib.contextmanager
def json_only_stdout(enabled: bool) -> Iterator[None]:
    """While the block runs, standard output takes JSON documents only (see the module).

    Parameters
    ----------
    enabled : bool
        Whether the command was given ``--json``; without it nothing changes.
    """
    if not enabled:
        yield
        return
    original = sys.stdout
    original.flush()
    saved_fd = None
    document: TextIO = original
    with contextlib.suppress(AttributeError, OSError, ValueError):
        if original.fileno() == 1:  # the process's own stdout (not a test's capture)
            saved_fd = os.dup(1)
            document = open(saved_fd, "w", encoding=original.encoding or "utf-8",  # noqa: SIM115
                            errors=original.errors or "strict", closefd=False)  # fmt: skip
            sys.stderr.flush()
            os.dup2(2, 1)
    router = JsonRouter(document, sys.stderr)
    sys.stdout = router
    try:
        yield
    finally:
        router.finish()
        sys.stdout = original
        if saved_fd is not None:
            document.close()
            os.dup2(saved_fd, 1)
            os.close(saved_fd)
