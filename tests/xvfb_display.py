"""Fixture ``xvfb_display``: one private Xvfb server for the test session.

Use it in a test module with ``from xvfb_display import xvfb_display  # noqa: F401``.
It sets ``DISPLAY`` for the tests and the processes they start; open PsychoPy windows in
child processes only (the server is stopped when the session ends, and Xlib aborts a
process whose server goes away under an open window).
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def xvfb_display():
    """The DISPLAY (":N") of a private Xvfb server, 1920x1080x24 with GLX."""
    from experiments.xvfb import virtual_display

    with virtual_display(persistent=True) as display:
        yield display
