"""Input checks shared by every demixing estimator."""

from __future__ import annotations

import numpy as np

from synergy_core.errors import SynergyError


class DemixingInputError(SynergyError, ValueError):
    """A data matrix or a hyper-parameter cannot be used for demixing."""


def check_signals(X, n_sources: int | None = None, name: str = "X") -> np.ndarray:
    """Validate a data matrix of signals.

    Parameters
    ----------
    X : array_like, shape (m, T)
        One signal per row (a (style, degree of freedom) pair), T samples per row.
    n_sources : int, optional
        Number of sources to be estimated; checked against the matrix size.
    name : str
        Name of the matrix in error messages.

    Returns
    -------
    ndarray of float, shape (m, T)

    Raises
    ------
    DemixingInputError
        On a matrix that is not 2-D, has NaN or infinite entries, a constant row,
        fewer samples than sources, or on ``n_sources < 1``.
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise DemixingInputError(
            f"{name} must be a 2-D matrix (m signals, T samples), got shape {X.shape}"
        )
    m, T = X.shape
    if m == 0 or T < 2:
        raise DemixingInputError(f"{name} has shape {X.shape}: need at least 1 row and 2 samples")
    bad = ~np.isfinite(X)
    if bad.any():
        rows = np.unique(np.nonzero(bad)[0])
        raise DemixingInputError(
            f"{name} has NaN or infinite values in {bad.sum()} entries (rows {rows[:10].tolist()})"
        )
    flat = np.ptp(X, axis=1) <= 1e-12 * max(1.0, float(np.abs(X).max()))
    if flat.any():
        raise DemixingInputError(
            f"{name} has {flat.sum()} constant rows (rows {np.flatnonzero(flat)[:10].tolist()}); "
            "drop degrees of freedom that do not move before demixing"
        )
    if n_sources is not None:
        check_n_sources(n_sources)
        if T < 2 * n_sources + 1:
            raise DemixingInputError(
                f"{name} has {T} samples per row, too few for {n_sources} sources "
                f"(need at least {2 * n_sources + 1})"
            )
    return X


def check_n_sources(n_sources) -> int:
    """Check that ``n_sources`` is an integer >= 1 and return it."""
    if isinstance(n_sources, bool) or not isinstance(n_sources, int | np.integer):
        raise DemixingInputError(f"n_sources must be an integer >= 1, got {n_sources!r}")
    if n_sources < 1:
        raise DemixingInputError(f"n_sources must be >= 1, got {n_sources}")
    return int(n_sources)
