"""A Verlet neighbour list: the crowd's neighbour pairs, searched again only when needed.

The navigation terms (DESIGN.md 5, eqs. 5.9-5.11) need every pair of avatars closer
than the cut-off ``radius``. The list keeps the pairs closer than ``radius + skin`` at
the positions of its last search and searches again only once some avatar has moved
more than ``skin / 2`` since then: until that moment two avatars closer than
``radius`` were closer than ``radius + skin`` at the search, so the list still holds
every pair within the cut-off (it is exact, not an approximation). Pair terms filter by
distance (:mod:`synergy_core.crowd.pair_kernels`). At 1.3 m/s and 60 Hz a 0.5 m skin
means one search about every 10 steps instead of every step.
"""

from __future__ import annotations

import numpy as np

from synergy_core.crowd.navigation import Pairs, neighbour_pairs


class NeighbourList:
    """Pairs of avatars within ``radius`` metres, kept between steps.

    Parameters
    ----------
    radius : float
        Cut-off of the pairs the users need, metres.
    skin : float
        Extra search distance, metres; the list is searched again once an avatar
        has moved ``skin / 2`` since the last search.
    close_radius : float
        Also keeps the shorter list of the pairs within ``close_radius`` (+ skin), for
        the short-range work (nearest distance, the lane ahead; :meth:`Pairs.near`).

    Attributes
    ----------
    searches : int
        Number of cell searches so far.
    """

    def __init__(self, radius: float, skin: float = 0.5, close_radius: float = 2.0) -> None:
        self.radius = float(radius)
        self.skin = float(skin)
        self.close_radius = min(float(close_radius), self.radius)
        self.searches = 0
        self._at: np.ndarray | None = None
        self._a = self._b = self._ca = self._cb = np.zeros(0, np.int64)

    def pairs(self, positions: np.ndarray) -> Pairs:
        """The pairs at ``positions`` (N, 2) metres: every pair closer than ``radius``,
        possibly with some closer than ``radius + skin`` (see :class:`Pairs` ``cut``)."""
        positions = np.ascontiguousarray(positions, dtype=float)
        if self._stale(positions):
            found = neighbour_pairs(positions, self.radius + self.skin)
            self._at, self._a, self._b = positions.copy(), found.a, found.b
            close = found.within(self.close_radius + self.skin)
            self._ca, self._cb = close.a, close.b
            self.searches += 1
        close = Pairs(positions, self._ca, self._cb, cut=self.close_radius)
        return Pairs(positions, self._a, self._b, cut=self.radius, close=(self.close_radius, close))

    def _stale(self, positions: np.ndarray) -> bool:
        """True when the list must be searched again (first use, other avatars, a move
        of more than ``skin / 2``, or positions that are not finite)."""
        if self._at is None or self._at.shape != positions.shape:
            return True
        moved = positions - self._at
        step2 = np.einsum("pa,pa->p", moved, moved)
        return not bool(np.all(step2 <= (0.5 * self.skin) ** 2))
