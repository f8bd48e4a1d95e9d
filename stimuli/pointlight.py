"""Point-light displays: white dots on black, and the standard control conditions.

Conditions as in the BioMotion toolbox (van Boxtel & Lu 2013):

- ``upright``: the markers as recorded;
- ``inverted``: mirrored top to bottom about each walker's mean height (the
  local motion and the walking direction are kept, the figure stands on its head);
- ``spatial``: spatially scrambled; every dot keeps its own trajectory relative to
  the walker's centre, but its mean position is redrawn uniformly within the
  figure's bounding box, so the global form is destroyed and local motion kept;
- ``phase``: phase scrambled; every dot keeps its mean position and trajectory
  shape, but is shifted in time by a random fraction of the gait cycle.

Dots are drawn in image space (projected with the camera, anti-aliased discs of a
fixed pixel radius); they never occlude each other, as on a lab display.
"""

from __future__ import annotations

import numpy as np

from synergy_core.errors import SynergyError

CONDITIONS = ("upright", "inverted", "spatial", "phase")


class PointLightError(SynergyError, ValueError):
    """Bad point-light input (shapes, condition names, too-short clips)."""


def _centre(markers: np.ndarray) -> np.ndarray:
    """Per-frame centre of each walker's dots, shape (F, N, 1, 3)."""
    return markers.mean(axis=2, keepdims=True)


def invert(markers: np.ndarray) -> np.ndarray:
    """Mirror every walker top to bottom about its mean height over the clip.

    Parameters
    ----------
    markers : ndarray, shape (F, N, M, 3)
        Marker positions, metres, y up.

    Returns
    -------
    ndarray, shape (F, N, M, 3)
    """
    return invert_about(markers, markers[..., 1].mean(axis=(0, 2)))


def invert_about(points: np.ndarray, mid: np.ndarray) -> np.ndarray:
    """Points (..., N, P, 3) of N walkers mirrored top to bottom about heights ``mid``
    (N,), metres (the dots of :func:`invert`, or the joints of the body that hides them)."""
    out = points.copy()
    out[..., 1] = 2.0 * mid[:, None] - points[..., 1]
    return out


def spatial_scramble(markers: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Spatially scrambled walkers: each dot's mean position redrawn in the figure's box.

    Parameters
    ----------
    markers : ndarray, shape (F, N, M, 3)
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (F, N, M, 3)
        ``centre(t) + (x_m(t) - centre(t) - o_m) + u_m`` with ``o_m`` the mean offset of
        dot m from the centre and ``u_m`` uniform in the box spanned by all ``o_m``.
    """
    relative = markers - _centre(markers)
    mean_offset = relative.mean(axis=0, keepdims=True)  # (1, N, M, 3)
    lo = mean_offset.min(axis=2, keepdims=True)
    hi = mean_offset.max(axis=2, keepdims=True)
    new_offset = lo + (hi - lo) * rng.random(mean_offset.shape)
    return markers - mean_offset + new_offset


def estimate_period(markers: np.ndarray, fps: float, min_period_s: float = 0.4) -> float:
    """Gait-cycle period in seconds from the autocorrelation of the dots' local motion.

    Parameters
    ----------
    markers : ndarray, shape (F, N, M, 3)
    fps : float
    min_period_s : float
        Shortest period considered (excludes the half-cycle peak of a symmetric gait).

    Returns
    -------
    float
        The shortest lag beyond ``min_period_s`` whose autocorrelation peak reaches 90 %
        of the highest peak (multiples of the period peak about as high).
    """
    F = markers.shape[0]
    relative = markers - _centre(markers)
    x = (relative - relative.mean(axis=0)).reshape(F, -1)
    spec = np.fft.rfft(x, n=2 * F, axis=0)
    ac = np.fft.irfft(np.abs(spec) ** 2, axis=0)[:F].sum(axis=1)
    ac /= np.arange(F, 0, -1)  # unbiased: each lag averaged over its own overlap
    lo = max(1, int(np.ceil(min_period_s * fps)))
    hi = int(0.75 * F)
    if hi <= lo + 1:
        raise PointLightError(
            f"a clip of {F} frames at {fps:g} fps is too short to estimate a gait period"
        )
    seg = ac[lo - 1 : hi + 1]
    peaks = lo + np.flatnonzero((seg[1:-1] >= seg[:-2]) & (seg[1:-1] >= seg[2:]))
    if len(peaks) == 0:
        raise PointLightError("the dots' motion has no periodicity; give the gait period")
    lag = peaks[np.argmax(ac[peaks] >= 0.9 * ac[peaks].max())]
    return lag / fps


def phase_scramble(
    markers: np.ndarray, rng: np.random.Generator, period_frames: float
) -> np.ndarray:
    """Phase-scrambled walkers: each dot's local motion shifted by a random phase.

    Parameters
    ----------
    markers : ndarray, shape (F, N, M, 3)
    rng : numpy.random.Generator
    period_frames : float
        Gait-cycle period in frames; the clip must hold at least one cycle.

    Returns
    -------
    ndarray, shape (F, N, M, 3)
        ``centre(t) + r_m(t + lag_m)`` with ``r_m`` the dot's trajectory relative to the
        walker's centre and ``lag_m`` uniform in one period; a lag that would run past the
        clip's end takes the same phase one period earlier. Linear interpolation.
    """
    F, N, M, _ = markers.shape
    if not 1.0 < period_frames <= F - 1:
        raise PointLightError(
            f"phase scrambling needs at least one gait cycle: period {period_frames:.1f} "
            f"frames, clip {F} frames"
        )
    centre = _centre(markers)
    relative = markers - centre
    lag = rng.random((N, M)) * period_frames
    t = np.arange(F)[:, None, None] + lag[None]  # (F, N, M)
    t = np.where(t > F - 1, t - period_frames, t)
    i0 = np.clip(np.floor(t).astype(int), 0, F - 2)
    frac = (t - i0)[..., None]
    n_idx = np.arange(N)[None, :, None]
    m_idx = np.arange(M)[None, None, :]
    shifted = (1 - frac) * relative[i0, n_idx, m_idx] + frac * relative[i0 + 1, n_idx, m_idx]
    return centre + shifted


def apply_condition(
    markers: np.ndarray,
    condition: str,
    rng: np.random.Generator,
    fps: float,
    period_s: float | None = None,
) -> np.ndarray:
    """Apply one of ``CONDITIONS`` to marker trajectories (F, N, M, 3)."""
    if markers.ndim != 4 or markers.shape[-1] != 3:
        raise PointLightError(f"markers must have shape (F, N, M, 3), got {markers.shape}")
    if condition == "upright":
        return markers
    if condition == "inverted":
        return invert(markers)
    if condition == "spatial":
        return spatial_scramble(markers, rng)
    if condition == "phase":
        period = period_s if period_s is not None else estimate_period(markers, fps)
        return phase_scramble(markers, rng, period * fps)
    raise PointLightError(f"unknown point-light condition {condition!r}; use one of {CONDITIONS}")


def _disc_stamp(radius_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer pixel offsets (K, 2) covering a disc of ``radius_px`` around any sub-pixel centre."""
    r = int(np.ceil(radius_px)) + 1
    g = np.arange(-r, r + 1)
    dx, dy = np.meshgrid(g, g)
    return dx.ravel(), dy.ravel()


def draw_dots(
    pixels: np.ndarray,
    width: int,
    height: int,
    radius_px: float = 3.0,
    colour: tuple[int, int, int] = (255, 255, 255),
    background: tuple[int, int, int] = (0, 0, 0),
) -> np.ndarray:
    """Anti-aliased discs at sub-pixel positions.

    Parameters
    ----------
    pixels : ndarray, shape (M, 2)
        Dot centres in pixels (x right, y down, origin top-left); NaN rows are skipped.
    width, height : int
    radius_px : float
        Disc radius in pixels.
    colour, background : tuple of int
        RGB, 0..255.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
        Coverage of a pixel = clip(radius + 0.5 - distance of its centre, 0, 1).
    """
    if radius_px <= 0:
        raise PointLightError(f"dot radius must be positive, got {radius_px}")
    pts = pixels[np.all(np.isfinite(pixels), axis=1)]
    coverage = np.zeros(height * width)
    if len(pts):
        dx, dy = _disc_stamp(radius_px)
        base = np.floor(pts).astype(int)
        cols = base[:, 0:1] + dx[None, :]
        rows = base[:, 1:2] + dy[None, :]
        dist = np.hypot(cols + 0.5 - pts[:, 0:1], rows + 0.5 - pts[:, 1:2])
        cov = np.clip(radius_px + 0.5 - dist, 0.0, 1.0)
        inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height) & (cov > 0)
        np.maximum.at(coverage, rows[inside] * width + cols[inside], cov[inside])
    coverage = coverage.reshape(height, width, 1)
    bg = np.asarray(background, float)
    img = bg + coverage * (np.asarray(colour, float) - bg)
    return np.round(img).astype(np.uint8)
