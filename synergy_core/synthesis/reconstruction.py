"""Reconstruction table: original vs offline model vs online synthesis (thesis 4.3.3).

For one style, the unexplained variance ``100 * ||X - O||_F^2 / ||X - mean(X)||_F^2``
(in percent; X the original mean cycle of that style, T x D) of

* the offline mixture model, ``x_i(t) = m_i + sum_j w_ij s_j(t - tau_ij)`` (4.1),
* the online model: oscillators + learned mapping (4.6), one steady cycle after
  the transient, resampled to T samples and aligned in phase (the online phase is
  arbitrary), for an anechoic and a PCA-driven model.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synergy_core.dynamics.mapping import SynergyMapping
from synergy_core.errors import SynergyError
from synergy_core.synthesis.generator import OnlineGenerator


def unexplained_variance_pct(X: np.ndarray, O: np.ndarray) -> float:
    """``100 ||X - O||^2 / ||X - mean_t X||^2`` for trajectories (T, D)."""
    Xc = X - X.mean(axis=0)
    return float(100.0 * np.sum((X - O) ** 2) / np.sum(Xc**2))


def circular_shift(Y: np.ndarray, shift: float) -> np.ndarray:
    """``Y(t - shift)`` for periodic trajectories (T, D), shift in samples (Fourier)."""
    T = Y.shape[0]
    k = np.arange(T // 2 + 1)[:, None]
    return np.fft.irfft(np.fft.rfft(Y, axis=0) * np.exp(-2j * np.pi * k * shift / T), T, axis=0)


def align_phase(Y: np.ndarray, X: np.ndarray, resolution: float = 0.01) -> np.ndarray:
    """Circularly shift Y (T, D) by the (sub-sample) shift that best matches X."""
    T = Y.shape[0]
    k = np.arange(T // 2 + 1)[:, None]
    FY, FX = np.fft.rfft(Y, axis=0), np.fft.rfft(X, axis=0)
    shifts = np.arange(0.0, T, resolution)
    # cross-correlation at every candidate shift (real-signal Parseval weights)
    weight = np.where((k == 0) | (k == T // 2), 1.0, 2.0)
    cross = (weight * FX.conj() * FY).sum(axis=1)  # (K,)
    score = np.real(np.exp(-2j * np.pi * np.outer(shifts, k[:, 0]) / T) @ cross)
    return circular_shift(Y, shifts[np.argmax(score)])


def online_cycle(
    model,
    style: str,
    dt: float = 1 / 120,
    cycles: int = 6,
    mapping: SynergyMapping | None = None,
    **generator_args,
) -> np.ndarray:
    """One steady online cycle of a style, resampled to the model's T samples, (T, D).

    The generator runs ``cycles`` gait cycles; the last one is resampled by linear
    interpolation at T equidistant times.
    """
    gen = OnlineGenerator(model, 1, style, dt, mapping=mapping, **generator_args)
    period = float(model.period_s[model.style_index(style)])
    n = int(np.ceil(cycles * period / dt))
    angles = np.empty((n, len(model.dof_labels)))
    for f in range(n):
        angles[f] = gen.step()[0][0]
    t = np.arange(1, n + 1) * dt
    tq = t[-1] - period + np.arange(model.T) * (period / model.T)
    return np.stack([np.interp(tq, t, angles[:, i]) for i in range(angles.shape[1])], axis=1)


def reconstruction_table(
    original: np.ndarray,
    style: str,
    anechoic,
    pca=None,
    dt: float = 1 / 120,
    mapping_args: dict | None = None,
) -> pd.DataFrame:
    """The reconstruction table of one style.

    Parameters
    ----------
    original : ndarray, shape (T, D)
        Mean original cycle of the style, DOFs as in the models.
    style : str
    anechoic : SynergyModel
        Anechoic model (offline and online rows).
    pca : SynergyModel, optional
        PCA model (offline and online PCA-driven rows).
    mapping_args : dict, optional
        Parameters of :class:`SynergyMapping`.

    Returns
    -------
    pandas.DataFrame
        Columns ``model``, ``unexplained_variance_pct``, ``n_sources``.
    """
    rows = [("original", 0.0, 0)]
    for kind, model in (("anechoic", anechoic), ("pca", pca)):
        if model is None:
            continue
        if original.shape != (model.T, len(model.dof_labels)):
            raise SynergyError(
                f"original cycle has shape {original.shape}, the {kind} model needs "
                f"({model.T}, {len(model.dof_labels)})"
            )
        offline = model.reconstruct(style)
        mapping = SynergyMapping(**(mapping_args or {})).fit(model.sources, model.periodic)
        online = align_phase(online_cycle(model, style, dt, mapping=mapping), original)
        n = int(model.sources.shape[0])
        label = "oscillators + SVR" if kind == "anechoic" else "PCA-driven oscillators"
        rows.append((f"offline {kind}", unexplained_variance_pct(original, offline), n))
        rows.append((f"online {label}", unexplained_variance_pct(original, online), n))
    return pd.DataFrame(rows, columns=["model", "unexplained_variance_pct", "n_sources"])
