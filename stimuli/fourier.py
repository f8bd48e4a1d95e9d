"""Troje's Fourier representation of periodic walkers (Troje 2002, 2008).

A walker on a treadmill is a periodic function of time; each marker coordinate is
written as its mean plus a few harmonics of the gait frequency ``w = 2 pi / T``:

    p(t) = p0 + sum_k (s_k sin(k w t) + c_k cos(k w t)),   k = 1..K

(Troje 2002, eq. 1, the BML walker's "motion matrix"). ``encode`` fits the harmonics
by least squares to the frames of any periodic clip (recorded or synthesised, one or
several cycles); ``FourierWalker.markers`` plays it back at any time; ``write``/``read``
store it as text in the BML layout:

    # synergy-lab Fourier walker (Troje 2002 layout)
    # period_s = 1.2667
    # harmonics = 4
    # markers = head, left_shoulder, ...
    # axes = x, y (up), z; millimetres
    <row 0: mean posture, 3 M numbers: x y z of marker 1, x y z of marker 2, ...>
    <row 1: sin of harmonic 1>
    <row 2: cos of harmonic 1>
    ... (rows 2k - 1 and 2k: sin and cos of harmonic k)

:func:`figures_of` turns a Fourier walker into renderable :class:`stimuli.figures.Figures`
(the markers joined into a stick figure with a pelvis and a neck), so
``synergy stimuli render walker.bml ...`` plays a stored walker.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.errors import DataFormatError

MM = 1000.0
HEADER = "synergy-lab Fourier walker (Troje 2002 layout)"


@dataclass(frozen=True)
class FourierWalker:
    """Mean posture and harmonics of a periodic walker.

    Parameters
    ----------
    labels : tuple of str, length M
    mean : ndarray, shape (M, 3)
        Mean posture, metres.
    sin, cos : ndarray, shape (K, M, 3)
        Coefficients of ``sin(k w t)`` and ``cos(k w t)``, k = 1..K, metres.
    period_s : float
        Gait-cycle period T, seconds.
    """

    labels: tuple[str, ...]
    mean: np.ndarray
    sin: np.ndarray
    cos: np.ndarray
    period_s: float

    @property
    def n_harmonics(self) -> int:
        return self.sin.shape[0]

    def markers(self, times_s: np.ndarray) -> np.ndarray:
        """Marker positions (T, M, 3), metres, at ``times_s`` (T,) seconds."""
        k = np.arange(1, self.n_harmonics + 1)
        phase = 2.0 * np.pi * np.asarray(times_s, float)[:, None] / self.period_s * k  # (T, K)
        return (
            self.mean
            + np.einsum("tk,kmc->tmc", np.sin(phase), self.sin)
            + np.einsum("tk,kmc->tmc", np.cos(phase), self.cos)
        )

    def truncated(self, n_harmonics: int) -> FourierWalker:
        """The same walker with its first ``n_harmonics`` harmonics only."""
        return FourierWalker(self.labels, self.mean, self.sin[:n_harmonics],
                             self.cos[:n_harmonics], self.period_s)  # fmt: skip

    def write(self, path: str | Path) -> Path:
        """Write the BML text layout (module docstring), atomically."""
        path = Path(path)
        rows = np.concatenate(
            [self.mean[None], np.stack([self.sin, self.cos], axis=1).reshape(-1, *self.mean.shape)]
        ).reshape(1 + 2 * self.n_harmonics, -1)
        header = "\n".join([
            HEADER,
            f"period_s = {self.period_s!r}",
            f"harmonics = {self.n_harmonics}",
            f"markers = {', '.join(self.labels)}",
            "axes = x, y (up), z; millimetres",
        ])  # fmt: skip
        with atomic_path(path) as tmp:
            np.savetxt(tmp, rows * MM, fmt="%.6f", header=header)
        return path


def read_fourier(path: str | Path) -> FourierWalker:
    """Read a Fourier walker written by :meth:`FourierWalker.write`.

    Raises
    ------
    DataFormatError
        Naming the file and what is missing or inconsistent.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise DataFormatError(f"{path}: cannot read the Fourier walker ({err})") from None
    meta = {}
    for line in lines:
        if line.startswith("#") and "=" in line:
            key, value = line[1:].split("=", 1)
            meta[key.strip()] = value.strip()
    for key in ("period_s", "harmonics", "markers"):
        if key not in meta:
            raise DataFormatError(f"{path}: header line '# {key} = ...' missing")
    labels = tuple(s.strip() for s in meta["markers"].split(","))
    try:
        period, K = float(meta["period_s"]), int(meta["harmonics"])
        rows = np.loadtxt(lines, comments="#", ndmin=2) / MM
    except ValueError as err:
        raise DataFormatError(f"{path}: not a Fourier walker ({err})") from None
    if rows.shape != (1 + 2 * K, 3 * len(labels)) or not period > 0:
        raise DataFormatError(
            f"{path}: expected {1 + 2 * K} rows of {3 * len(labels)} numbers and a positive "
            f"period, got {rows.shape[0]} rows of {rows.shape[1]}, period {period}"
        )
    coef = rows.reshape(1 + 2 * K, len(labels), 3)
    return FourierWalker(labels, coef[0], coef[1::2], coef[2::2], period)


def encode(
    markers: np.ndarray,
    fps: float,
    period_s: float,
    n_harmonics: int,
    labels: tuple[str, ...],
) -> FourierWalker:
    """Least-squares Fourier fit of a periodic walker (Troje 2002, eq. 1).

    Parameters
    ----------
    markers : ndarray, shape (F, M, 3)
        Marker positions of one walker in place (no net translation), metres, frames
        0..F-1 covering at least one period.
    fps : float
    period_s : float
        Gait-cycle period, seconds.
    n_harmonics : int
        K; at most ``(period frames - 1) // 2`` (beyond that the fit is not unique).
    labels : tuple of str
    """
    F, M, _ = markers.shape
    period_frames = period_s * fps
    if F < period_frames - 1e-9:
        raise DataFormatError(
            f"a Fourier walker needs at least one period: {F} frames, period "
            f"{period_frames:.1f} frames"
        )
    if not 0 <= n_harmonics <= (int(np.floor(period_frames + 1e-9)) - 1) // 2:
        raise DataFormatError(
            f"{n_harmonics} harmonics cannot be fitted to a period of {period_frames:.1f} "
            f"frames (at most {(int(np.floor(period_frames + 1e-9)) - 1) // 2})"
        )
    t = np.arange(F) / fps
    k = np.arange(1, n_harmonics + 1)
    phase = 2.0 * np.pi * t[:, None] / period_s * k
    basis = np.concatenate([np.ones((F, 1)), np.sin(phase), np.cos(phase)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, markers.reshape(F, -1), rcond=None)
    coef = coef.reshape(-1, M, 3)
    K = n_harmonics
    return FourierWalker(tuple(labels), coef[0], coef[1 : 1 + K], coef[1 + K :], float(period_s))


def harmonic_errors(
    markers: np.ndarray, fps: float, period_s: float, labels: tuple[str, ...], ks
) -> list[dict]:
    """Reconstruction error of the fitted Fourier walker for each harmonic count.

    Returns
    -------
    list of dict
        ``harmonics``, ``max_mm`` (largest marker error over all frames) and ``rms_mm``,
        measured on the frames that were fitted (in-sample).
    """
    rows = []
    t = np.arange(markers.shape[0]) / fps
    for K in ks:
        fit = encode(markers, fps, period_s, K, labels).markers(t)
        err = np.linalg.norm(fit - markers, axis=-1)
        rows.append({"harmonics": int(K), "max_mm": float(err.max() * MM),
                     "rms_mm": float(np.sqrt(np.mean(err**2)) * MM)})  # fmt: skip
    return rows


def figures_of(walker: FourierWalker, fps: float = 60.0):
    """One period of a Fourier walker as renderable figures (one avatar).

    The markers become joints of a stick figure: a ``pelvis`` root between the hips and a
    ``neck`` between the shoulders are added; head, arms and legs hang off them. Needs the
    13 classic markers.
    """
    from stimuli.figures import Figures

    need = ("head", *(f"{s}_{p}" for p in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
                      for s in ("left", "right")))  # fmt: skip
    missing = [m for m in need if m not in walker.labels]
    if missing:
        raise DataFormatError(f"Fourier walker lacks the marker(s) {', '.join(missing)}")
    n = max(3, int(round(walker.period_s * fps)))
    xyz = walker.markers(np.arange(n) / fps)
    at = {label: xyz[:, i] for i, label in enumerate(walker.labels)}
    names = ["pelvis", "neck", "head"]
    pelvis = (at["left_hip"] + at["right_hip"]) / 2
    joints = [pelvis, (at["left_shoulder"] + at["right_shoulder"]) / 2, at["head"]]
    parents = [-1, 0, 1]
    for side in ("left", "right"):
        for chain, root in ((("shoulder", "elbow", "wrist"), 1), (("hip", "knee", "ankle"), 0)):
            for i, part in enumerate(chain):
                parents.append(root if i == 0 else len(names) - 1)
                names.append(f"{side}_{part}")
                joints.append(at[f"{side}_{part}"])
    return Figures(np.stack(joints, axis=1)[:, None], np.array(parents), tuple(names), fps)
