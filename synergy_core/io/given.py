"""The length unit and up axis a user gives for the motion files a command reads.

Readers detect both (BVH, ASF/AMC and body-frame NPZ units from the rest skeleton,
C3D units from ``POINT:UNITS``, the up axis from the legs or C3D's ``POINT:Y_SCREEN``).
A command's ``--units`` and ``--up`` override the detection for every file it reads:
inside :func:`reading_given`, a reader asked for ``"auto"`` takes the given value, the way
``--repair`` reaches every reader (:func:`synergy_core.io.plausible.repairing`).
DeepMimic files are metres and y up by definition and take neither.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar

_GIVEN: ContextVar[tuple[tuple[str, str], ...]] = ContextVar("synergy_given_reading",
                                                             default=())


@contextlib.contextmanager
def reading_given(units: str | None = None, up: str | None = None) -> Iterator[None]:
    """Within the block, readers take ``units`` (``"m"``, ``"cm"``, ``"mm"`` or ``"in"``)
    and ``up`` (``"y"`` or ``"z"``) instead of detecting them; None keeps the detection."""
    given = {k: v for k, v in (("units", units), ("up", up)) if v is not None}
    token = _GIVEN.set(tuple({**dict(_GIVEN.get()), **given}.items()))
    try:
        yield
    finally:
        _GIVEN.reset(token)


def given_units(units: str = "auto") -> str:
    """``units`` as a reader was asked, or the given unit where it was asked ``"auto"``."""
    return dict(_GIVEN.get()).get("units", units) if units == "auto" else units


def given_up(up: str = "auto") -> str:
    """``up`` as a reader was asked, or the given axis where it was asked ``"auto"``."""
    return dict(_GIVEN.get()).get("up", up) if up == "auto" else up
