"""Noise masks for point-light walkers: scrambled-walker and random-motion dots.

- ``scrambled`` (Cutting, Moore & Morrison 1988; BioMotion toolbox): every mask dot
  takes the trajectory of one marker of the walker (chosen at random), relative to the
  walker's centre, and moves it to a random place in the mask region; so mask dots move
  exactly like the walker's dots, in phase, but carry no form.
- ``random``: every mask dot starts at a random place in the region and moves in a
  straight line in a random direction at the walker's mean dot speed (relative to its
  centre), wrapping around the region's edges.

The region is a box in world coordinates: the walker's bounding box over the clip,
scaled by ``scale`` about its centre and shifted by ``offset`` (so the walker sits at
``-offset`` from the region's centre: detection in noise at a chosen place). Mask
dots are 3-D world points, projected with the same camera as the walker's markers,
offline (:func:`stimuli.render.render_frames`) or live (the experiments' PsychoPy
``ElementArrayStim`` takes the projected pixels of :meth:`Mask.positions`)::

    mask = Mask("scrambled", n_dots=100, seed=7)
    xyz = mask.positions(markers)                      # (F, n_dots, 3), frames 0..F-1
    xyz_k = mask.positions(markers, frames=np.array([k]))  # one frame of a live loop

The seed is the whole of the randomness (record it with the stimulus).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stimuli.pointlight import PointLightError

KINDS = ("scrambled", "random")


def mask_region(
    markers: np.ndarray, scale: float = 2.0, offset: tuple[float, float, float] = (0, 0, 0)
) -> np.ndarray:
    """Box (2, 3) around every marker of every frame, scaled about its centre, shifted.

    Parameters
    ----------
    markers : ndarray, shape (F, N, M, 3)
    scale : float
        Box size relative to the walkers' bounding box (every axis).
    offset : tuple of float
        Shift of the box, metres (world x, y, z).
    """
    flat = markers.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    centre, half = (lo + hi) / 2.0 + np.asarray(offset, float), (hi - lo) / 2.0 * scale
    return np.stack([centre - half, centre + half])


@dataclass(frozen=True)
class Mask:
    """A noise mask.

    Parameters
    ----------
    kind : {"scrambled", "random"}
    n_dots : int
    seed : int
    scale : float
        Region size relative to the walkers' bounding box (:func:`mask_region`).
    offset : tuple of float
        Region shift, metres.
    """

    kind: str
    n_dots: int
    seed: int = 0
    scale: float = 2.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise PointLightError(f"mask must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.n_dots < 1 or not self.scale > 0:
            raise PointLightError(
                f"a mask needs dots >= 1 and a positive scale, got {self.n_dots}, {self.scale}"
            )

    def draws(self, n_markers: int, n_walkers: int) -> dict[str, np.ndarray]:
        """The mask's random choices: ``marker`` and ``walker`` (n_dots,) followed by each
        scrambled dot, ``place`` (n_dots, 3) in the unit box, ``direction`` (n_dots, 3)."""
        rng = np.random.default_rng(self.seed)
        direction = rng.normal(size=(self.n_dots, 3))
        return {
            "walker": rng.integers(0, n_walkers, self.n_dots),
            "marker": rng.integers(0, n_markers, self.n_dots),
            "place": rng.random((self.n_dots, 3)),
            "direction": direction / np.linalg.norm(direction, axis=1, keepdims=True),
        }

    def positions(
        self, markers: np.ndarray, fps: float = 60.0, frames: np.ndarray | None = None
    ) -> np.ndarray:
        """Mask dot positions.

        Parameters
        ----------
        markers : ndarray, shape (F, N, M, 3)
            The walkers' marker trajectories (the whole clip: the region and the dots'
            motion come from it), metres.
        fps : float
            Frame rate (the random dots' speed is per second).
        frames : ndarray of int, optional
            Frames to return (default all F).

        Returns
        -------
        ndarray, shape (len(frames), n_dots, 3)
            Scrambled: ``p_k + r_{m_k}(t) - mean_t r_{m_k}`` with ``r_m(t)`` the marker's
            position relative to its walker's centre and ``p_k`` uniform in the region.
            Random: ``p_k + v t d_k`` wrapped into the region, ``v`` the mean speed of the
            markers relative to their walker's centre.
        """
        F, N, M, _ = markers.shape
        frames = np.arange(F) if frames is None else np.asarray(frames)
        region = mask_region(markers, self.scale, self.offset)
        d = self.draws(M, N)
        place = region[0] + d["place"] * (region[1] - region[0])
        relative = markers - markers.mean(axis=2, keepdims=True)
        if self.kind == "scrambled":
            track = relative[:, d["walker"], d["marker"]]  # (F, n, 3)
            return place + track[frames] - track.mean(axis=0)
        speed = np.linalg.norm(np.diff(relative, axis=0), axis=-1).mean() * fps if F > 1 else 0.0
        t = frames[:, None, None] / fps
        size = np.maximum(region[1] - region[0], 1e-9)
        return region[0] + np.mod(place - region[0] + speed * t * d["direction"], size)
