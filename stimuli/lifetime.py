"""Limited-lifetime point-light dots (Beintema & Lappe 2002).

``n`` dots sit at random places along the limbs (the sticks between point-light
markers); each dot lives exactly ``L`` frames at one place (a fixed fraction along
one limb, which moves with the limb), then is reborn at a new random place. The dots'
ages are staggered, so about ``n / L`` dots are reborn each frame.

Randomness is counter based: the place of life ``i`` of dot ``k`` is a hash of
(seed, k, i), so any frame is computed on its own, in any order, for an offline clip
or frame by frame in a live presentation, and always gives the same dots::

    dots = LimitedLifetime(n_dots=8, lifetime_frames=4, seed=3)
    xyz = dots.positions(markers, labels)            # (F, N, n, 3) for frames 0..F-1
    xyz_k = dots.positions(markers_k[None], labels, frames=np.array([k]))  # live frame k

``markers`` are point-light marker trajectories (F, N, M, 3) with their ``labels``
(:func:`stimuli.render.point_light_markers`); the result goes through the same camera
projection as the markers (:func:`stimuli.camera.project`) and is drawn by
:func:`stimuli.pointlight.draw_dots` or by a PsychoPy ``ElementArrayStim``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stimuli.pointlight import PointLightError

#: The eight limbs (upper and lower arms and legs), as pairs of marker labels.
LIMBS: tuple[tuple[str, str], ...] = tuple(
    (f"{side}_{a}", f"{side}_{b}")
    for side in ("left", "right")
    for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle"))
)
#: The trunk's sides, shoulder and hip lines and the neck (head to shoulder midpoint
#: is not a marker pair, so head to each shoulder).
TRUNK: tuple[tuple[str, str], ...] = (
    ("left_shoulder", "right_shoulder"),
    ("left_hip", "right_hip"),
    ("left_shoulder", "left_hip"),
    ("right_shoulder", "right_hip"),
    ("head", "left_shoulder"),
    ("head", "right_shoulder"),
)

_M1, _M2, _M3 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB), np.uint64(30)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _uniform(seed: int, *keys: np.ndarray) -> np.ndarray:
    """Uniform numbers in [0, 1) from the splitmix64 hash of (seed, keys...), elementwise."""
    x = np.full(np.broadcast_shapes(*(np.shape(k) for k in keys)), np.uint64(seed))
    for key in keys:
        x = (x ^ np.asarray(key).astype(np.uint64)) * _GOLDEN
        x ^= x >> _M3
        x *= _M1
        x ^= x >> np.uint64(27)
        x *= _M2
        x ^= x >> np.uint64(31)
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


@dataclass(frozen=True)
class LimitedLifetime:
    """Limited-lifetime dots on the limbs.

    Parameters
    ----------
    n_dots : int
        Dots per walker.
    lifetime_frames : int
        Frames each dot lives at one place (L).
    seed : int
    segments : tuple of (str, str)
        Limbs the dots lie on, as pairs of marker labels; default the eight limbs.
        A limb is chosen with probability proportional to its length, so the dots are
        spread uniformly along the limbs.
    """

    n_dots: int
    lifetime_frames: int
    seed: int = 0
    segments: tuple[tuple[str, str], ...] = LIMBS

    def __post_init__(self) -> None:
        if self.n_dots < 1 or self.lifetime_frames < 1:
            raise PointLightError(
                f"limited lifetime needs dots >= 1 and lifetime >= 1 frame, got "
                f"{self.n_dots} dots, {self.lifetime_frames} frames"
            )
        if not self.segments:
            raise PointLightError("limited lifetime needs at least one limb segment")

    def lives(self, frames: np.ndarray, n_walkers: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Life number and age of every dot at ``frames``.

        Parameters
        ----------
        frames : ndarray of int, shape (F,)
            Frame indices (any order, any start).
        n_walkers : int

        Returns
        -------
        life, age : ndarray of int, shape (F, n_walkers, n_dots)
            Dot k of walker w at frame f is in its life ``(f + a_wk) // L`` at age
            ``(f + a_wk) % L``; ``a_wk`` is the dot's random age offset in 0..L-1.
        """
        L = self.lifetime_frames
        dot = np.arange(n_walkers * self.n_dots).reshape(1, n_walkers, self.n_dots)
        offset = np.floor(_uniform(self.seed, dot, 0) * L).astype(np.int64)
        t = np.asarray(frames, np.int64).reshape(-1, 1, 1) + offset
        return t // L, t % L

    def places(self, frames: np.ndarray, lengths: np.ndarray, n_walkers: int = 1):
        """Limb and fraction along it of every dot at ``frames``.

        Parameters
        ----------
        frames : ndarray of int, shape (F,)
        lengths : ndarray, shape (S,)
            Typical length of each segment (sets the chance of each limb).
        n_walkers : int

        Returns
        -------
        segment : ndarray of int, shape (F, n_walkers, n_dots)
        fraction : ndarray, shape (F, n_walkers, n_dots)
            Place from the segment's first marker (0) to its second (1).
        life : ndarray of int, shape (F, n_walkers, n_dots)
        """
        life, _ = self.lives(frames, n_walkers)
        dot = np.arange(n_walkers * self.n_dots).reshape(1, n_walkers, self.n_dots)
        cum = np.cumsum(lengths) / np.sum(lengths)
        segment = np.searchsorted(cum, _uniform(self.seed, dot, life, 1), side="right")
        segment = np.minimum(segment, len(lengths) - 1)
        return segment, _uniform(self.seed, dot, life, 2), life

    def positions(
        self, markers: np.ndarray, labels: tuple[str, ...], frames: np.ndarray | None = None
    ) -> np.ndarray:
        """Dot positions on the limbs.

        Parameters
        ----------
        markers : ndarray, shape (F, N, M, 3)
            Marker positions, metres.
        labels : tuple of str, length M
            Marker labels (must include those of ``segments``).
        frames : ndarray of int, shape (F,), optional
            Frame index of each row of ``markers``; default 0..F-1.

        Returns
        -------
        ndarray, shape (F, N, n_dots, 3)
            ``(1 - u) x_a(t) + u x_b(t)`` for the dot's limb (a, b) and fraction u.
        """
        F, N = markers.shape[:2]
        a, b = self.segment_indices(labels)
        frames = np.arange(F) if frames is None else np.asarray(frames)
        lengths = np.linalg.norm(markers[:, :, b] - markers[:, :, a], axis=-1).mean(axis=(0, 1))
        segment, u, _ = self.places(frames, np.maximum(lengths, 1e-6), N)
        f = np.arange(F)[:, None, None]
        n = np.arange(N)[None, :, None]
        start, end = markers[f, n, a[segment]], markers[f, n, b[segment]]
        return start + u[..., None] * (end - start)

    def segment_indices(self, labels: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Marker indices (S,), (S,) of the two ends of each segment."""
        missing = sorted({m for pair in self.segments for m in pair} - set(labels))
        if missing:
            raise PointLightError(
                f"limited-lifetime limbs need the marker(s) {', '.join(missing)}; "
                f"markers are {', '.join(labels)}"
            )
        index = {label: i for i, label in enumerate(labels)}
        a = np.array([index[p] for p, _ in self.segments])
        b = np.array([index[q] for _, q in self.segments])
        return a, b
