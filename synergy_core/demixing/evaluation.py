"""Fitting estimators to style matrices and comparing methods on fitted and held-out data.

Splits (the ``split`` column of the comparison table):

- ``fit``: Q and E of the fitted matrix.
- ``heldout_style``: leave one style out; the sources are learned from the other
  styles, the left-out style's weights and delays (and means) are fitted with the
  sources fixed; residuals of all left-out styles pooled.
- ``heldout_cycle``: sources learned from the fitted matrix, single held-out cycles
  fitted with the sources fixed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.base import clone

from synergy_core.demixing.anechoic import AnechoicDemixing
from synergy_core.demixing.base import DemixingBase
from synergy_core.demixing.baselines import ICADemixing, PCADemixing
from synergy_core.demixing.datamatrix import StyleMatrix
from synergy_core.demixing.validation import DemixingInputError

COLUMNS = ["method", "n_sources", "split", "q", "explained_variance"]
METHODS = ("anechoic", "pca", "ica")


def make_estimator(method: str, n_sources: int, random_state: int = 0, **anechoic) -> DemixingBase:
    """An unfitted estimator of ``method`` ("anechoic", "pca" or "ica")."""
    if method == "anechoic":
        return AnechoicDemixing(n_sources, random_state=random_state, **anechoic)
    if method == "pca":
        return PCADemixing(n_sources)
    if method == "ica":
        return ICADemixing(n_sources, random_state=random_state)
    raise DemixingInputError(f"unknown method {method!r}; use one of {METHODS}")


@dataclass(frozen=True)
class Residual:
    """Pooled squared norms of mean-free data and of its residual."""

    data: float
    residual: float

    def __add__(self, other: Residual) -> Residual:
        return Residual(self.data + other.data, self.residual + other.residual)

    @property
    def q(self) -> float:
        return 1.0 - float(np.sqrt(self.residual / self.data))

    @property
    def explained_variance(self) -> float:
        return 1.0 - self.residual / self.data


def fit_matrix(estimator: DemixingBase, matrix: StyleMatrix) -> DemixingBase:
    """Fit ``estimator`` to the moving rows of ``matrix`` (constant rows are left out)."""
    return estimator.fit(matrix.X[matrix.active])


def row_residual(estimator: DemixingBase, matrix: StyleMatrix) -> Residual:
    """Residual of a matrix's moving rows fitted against the estimator's fixed sources."""
    X = matrix.X[matrix.active]
    fit = estimator.fit_rows(X)
    Xc = X - fit.means[:, None]
    return Residual(float(np.sum(Xc**2)), float(np.sum((X - fit.reconstruction) ** 2)))


def full_rows(estimator: DemixingBase, matrix: StyleMatrix) -> tuple[np.ndarray, ...]:
    """Means (S*D,), weights and delays (S*D, n) of every row of ``matrix``.

    Moving rows get the fitted values, constant rows their value as mean and zero
    weights and delays.
    """
    m, n = matrix.X.shape[0], estimator.sources_.shape[0]
    means = matrix.X.mean(axis=1)
    weights, delays = np.zeros((m, n)), np.zeros((m, n))
    weights[matrix.active] = estimator.weights_
    delays[matrix.active] = estimator.delays_
    return means, weights, delays


def compare(
    matrix: StyleMatrix,
    n_range: Iterable[int],
    methods: Iterable[str] = METHODS,
    heldout_cycles: StyleMatrix | None = None,
    heldout_style: bool = True,
    random_state: int = 0,
    progress: Callable[[str], None] | None = None,
    processes: int = 1,
    **anechoic,
) -> pd.DataFrame:
    """Q and explained variance of each method and number of sources on every split.

    Parameters
    ----------
    matrix : StyleMatrix
        The fitted matrix (one trial per style).
    n_range : iterable of int
        Numbers of sources.
    methods : iterable of str
    heldout_cycles : StyleMatrix, optional
        Single cycles left out of ``matrix``; adds the ``heldout_cycle`` split.
    heldout_style : bool
        Whether to run the leave-one-style-out split (needs >= 2 styles).
    random_state : int
    progress : callable, optional
        Called with a short line after each fit.
    processes : int
        Worker processes (each with one BLAS thread); the (method, n) cells are
        independent and every fit has its own ``random_state``, so the table is the
        same for any number of processes.
    **anechoic
        Further hyper-parameters of :class:`AnechoicDemixing`.

    Returns
    -------
    pandas.DataFrame with columns method, n_sources, split, q, explained_variance.
    """
    cells = [(method, n) for method in methods for n in n_range]
    args = (matrix, heldout_cycles, heldout_style, random_state, anechoic)
    results: dict[tuple[str, int], list] = {}
    if processes <= 1:
        for cell in cells:
            results[cell] = _evaluate_cell(*cell, *args)
            _report(progress, results[cell])
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # the anechoic fits with many sources are the slow ones: start them first
        order = sorted(cells, key=lambda c: (c[0] != "anechoic", -c[1]))
        with ProcessPoolExecutor(max_workers=processes, initializer=_one_blas_thread) as pool:
            futures = {pool.submit(_evaluate_cell, *cell, *args): cell for cell in order}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                _report(progress, results[futures[future]])
    rows = [row for cell in cells for row in results[cell]]
    return pd.DataFrame(rows, columns=COLUMNS)


def _report(progress: Callable[[str], None] | None, rows: list) -> None:
    if progress is not None:
        method, n, _, q, _ = rows[0]
        progress(f"{method} n={n}: Q={q:.4f}")


def _one_blas_thread() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


def _evaluate_cell(method, n, matrix, heldout_cycles, heldout_style, random_state, anechoic):
    """Rows (method, n, split, q, explained_variance) of one method and n."""
    est = fit_matrix(make_estimator(method, n, random_state, **anechoic), matrix)
    rows = [(method, n, "fit", est.q_, est.explained_variance_)]
    if heldout_cycles is not None:
        r = row_residual(est, heldout_cycles)
        rows.append((method, n, "heldout_cycle", r.q, r.explained_variance))
    if heldout_style and len(matrix.styles) > 1:
        total = Residual(0.0, 0.0)
        for style in matrix.styles:
            rest = matrix.subset([s for s in matrix.styles if s != style])
            held = fit_matrix(clone(est), rest)
            total = total + row_residual(held, matrix.subset([style]))
        rows.append((method, n, "heldout_style", total.q, total.explained_variance))
    return rows
