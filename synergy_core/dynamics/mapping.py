"""Mapping from primitive states to source signals (thesis 4.3.3, DESIGN.md 3).

Periodic sources: each Van der Pol state ``y = (y, y')`` is scaled by ``Sigma`` so
that the limit cycle is (nearly) the unit circle, rotated by ``phi_ij = -2 pi tau_ij /
T`` for the delay of source j in degree of freedom i, and mapped to a scalar by a
support vector regression ``f_j`` with a Gaussian kernel (4.6, 4.7):

    s_j(t - tau_ij) ~= f_j(H_ij y_j(t)),   H_ij = R(phi_ij) Sigma

The one-shot source is mapped from the logistic point attractor (4.3). Its state
is used through the logit ``l = log(y / (1 - y))``, which grows linearly in time
(4.4), so a delay is a shift of ``l`` (the conformal map the thesis mentions).

Three evaluators of the same mapping:

* :class:`SourceRegressor` fits one scikit-learn ``SVR`` per source and evaluates all
  of them for any number of inputs from the support vectors, equal to
  ``SVR.predict`` to rounding;
* :meth:`SynergyMapping.periodic_exact` and :meth:`SynergyMapping.one_shot_exact`
  evaluate ``f_j(H_ij y_j)`` for every avatar, DOF and source at once;
* :meth:`SynergyMapping.periodic_table` and :meth:`SynergyMapping.one_shot_table`
  interpolate tables of the exact mapping (polar coordinates ``(r, theta)`` of the
  scaled phase plane, where the rotation ``R(phi)`` is a shift of ``theta``); their
  largest error against the exact evaluator is measured by
  :meth:`SynergyMapping.table_error`.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.svm import SVR
from sklearn.utils.validation import check_is_fitted

from synergy_core.dynamics.primitives import limit_cycle, limit_cycle_period
from synergy_core.errors import SynergyError

TWO_PI = 2.0 * np.pi


class MappingError(SynergyError, ValueError):
    """Sources or states that the mapping cannot take."""


def phase_plane_scaling(cycle: np.ndarray) -> np.ndarray:
    """The diagonal matrix Sigma of 4.7 for a sampled limit cycle.

    Parameters
    ----------
    cycle : ndarray, shape (T, 2)
        ``(y, y')`` over one period.

    Returns
    -------
    ndarray, shape (2, 2)
        ``diag(1 / max|y|, -1 / max|y'|)``. The sign on ``y'`` makes the scaled
        cycle run counter-clockwise (angle increasing with time), so that the
        rotation by ``phi = -2 pi tau / T`` is a delay by ``tau``.
    """
    cycle = np.asarray(cycle, dtype=float)
    return np.diag([1.0 / np.abs(cycle[:, 0]).max(), -1.0 / np.abs(cycle[:, 1]).max()])


def delay_angles(delays: np.ndarray, T: int) -> np.ndarray:
    """Rotation angles ``phi_ij = -2 pi tau_ij / T`` (4.7), radians, same shape as delays."""
    return -TWO_PI * np.asarray(delays, dtype=float) / T


def delay_transform(delays: np.ndarray, T: int, sigma: np.ndarray) -> np.ndarray:
    """The matrices ``H_ij = R(phi_ij) Sigma`` of 4.7, shape ``delays.shape + (2, 2)``."""
    phi = delay_angles(delays, T)
    c, s = np.cos(phi), np.sin(phi)
    rot = np.stack((np.stack((c, -s), -1), np.stack((s, c), -1)), -2)
    return rot @ sigma


class SourceRegressor(BaseEstimator, RegressorMixin):
    """One Gaussian-kernel SVR per source, evaluated in closed form.

    ``f_j(z) = sum_s alpha_js exp(-gamma |z - v_js|^2) + b_j`` with the support
    vectors ``v``, dual coefficients ``alpha`` and intercepts ``b`` of the fitted
    ``sklearn.svm.SVR`` (targets are divided by their standard deviation for the fit
    and the coefficients scaled back).

    Parameters
    ----------
    C : float
        SVR regularisation (on the standardised targets).
    epsilon : float
        Width of the insensitive tube, in standard deviations of the target.
    gamma : float
        Kernel parameter, 1 / (input unit)^2.
    """

    def __init__(self, C: float = 100.0, epsilon: float = 1e-3, gamma: float = 10.0):
        self.C = C
        self.epsilon = epsilon
        self.gamma = gamma

    def fit(self, X: np.ndarray, y: np.ndarray) -> SourceRegressor:
        """Fit on shared inputs.

        Parameters
        ----------
        X : ndarray, shape (T, d)
            Inputs (scaled phase-plane points, or logits).
        y : ndarray, shape (T, n)
            Target value of each of n sources at each input.
        """
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if X.ndim != 2 or y.shape[0] != X.shape[0]:
            raise MappingError(f"X must be (T, d) and y (T, n); got {X.shape} and {y.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise MappingError("inputs or sources contain NaN or infinity")
        self.scale_ = np.maximum(y.std(axis=0), np.finfo(float).tiny)
        self.estimators_ = []
        self.support_vectors_, self.dual_coef_ = [], []
        self.intercept_ = np.empty(y.shape[1])
        for j in range(y.shape[1]):
            svr = SVR(kernel="rbf", C=self.C, epsilon=self.epsilon, gamma=self.gamma)
            svr.fit(X, y[:, j] / self.scale_[j])
            self.estimators_.append(svr)
            self.support_vectors_.append(svr.support_vectors_.copy())
            self.dual_coef_.append(svr.dual_coef_[0] * self.scale_[j])
            self.intercept_[j] = svr.intercept_[0] * self.scale_[j]
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Evaluate every source on its own inputs.

        Parameters
        ----------
        X : ndarray, shape (..., n, d)
            Input of source j in ``X[..., j, :]``.

        Returns
        -------
        ndarray, shape (..., n)
        """
        check_is_fitted(self, "intercept_")
        X = np.asarray(X, dtype=float)
        n = len(self.intercept_)
        if X.ndim < 2 or X.shape[-2:] != (n, self.n_features_in_):
            raise MappingError(
                f"inputs must have shape (..., {n}, {self.n_features_in_}), got {X.shape}"
            )
        out = np.empty(X.shape[:-1])
        for j in range(n):  # a few sources; each evaluation is vectorised over all inputs
            d2 = ((X[..., j, None, :] - self.support_vectors_[j]) ** 2).sum(-1)
            out[..., j] = np.exp(-self.gamma * d2) @ self.dual_coef_[j] + self.intercept_[j]
        return out


class SynergyMapping(BaseEstimator):
    """Learned mapping from dynamic-primitive states to the sources of a model.

    Parameters
    ----------
    zeta_ratio : float
        ``zeta / omega0`` of the Van der Pol oscillators (dimensionless). With this
        ratio fixed the limit cycle in ``(y, y' / omega0)`` has one shape at every
        speed, so one mapping serves all gait frequencies (5.5). Smaller values make
        the scaled cycle rounder and its angular speed more uniform, so the rotation
        ``R(phi)`` is a better delay (measured on DeepMimic straight walking, online
        unexplained variance 1.16 / 1.25 / 1.68 / 2.50 % at 0.03 / 0.1 / 0.2 / 0.3),
        but the amplitude returns to the cycle more slowly (rate ~ zeta a / 2).
    a : float
        Amplitude parameter of 4.2.
    C, epsilon, gamma : float
        SVR parameters of the periodic sources (inputs on the unit circle).
    gamma_one_shot : float
        Kernel parameter of the one-shot source (inputs: logit scaled to [-1, 1]).
    one_shot_margin : float
        The one-shot trial runs from ``y = margin`` to ``y = 1 - margin``.
    n_theta, n_r : int
        Table size in angle (a power of two) and radius.
    r_range : tuple of float
        Radii covered by the table; states outside are clipped to it.
    n_one_shot_table : int
        Table size of the one-shot source (over the logit range).
    """

    def __init__(
        self,
        zeta_ratio: float = 0.1,
        a: float = 1.0,
        C: float = 100.0,
        epsilon: float = 1e-3,
        gamma: float = 10.0,
        gamma_one_shot: float = 100.0,
        one_shot_margin: float = 0.01,
        n_theta: int = 1024,
        n_r: int = 41,
        r_range: tuple[float, float] = (0.6, 1.4),
        n_one_shot_table: int = 2048,
    ):
        self.zeta_ratio = zeta_ratio
        self.a = a
        self.C = C
        self.epsilon = epsilon
        self.gamma = gamma
        self.gamma_one_shot = gamma_one_shot
        self.one_shot_margin = one_shot_margin
        self.n_theta = n_theta
        self.n_r = n_r
        self.r_range = r_range
        self.n_one_shot_table = n_one_shot_table

    # -- learning -------------------------------------------------------------------
    def fit(self, sources: np.ndarray, periodic: np.ndarray | None = None) -> SynergyMapping:
        """Learn ``f_j`` for every source from equidistant samples (thesis 4.3.3).

        Parameters
        ----------
        sources : ndarray, shape (n, T)
            Source signals over one cycle (periodic) or one trial (one-shot).
        periodic : ndarray of bool, shape (n,), optional
            Which sources are periodic (default: all).
        """
        sources = np.asarray(sources, dtype=float)
        if sources.ndim != 2 or sources.shape[1] < 8:
            raise MappingError(f"sources must be (n, T) with T >= 8, got shape {sources.shape}")
        n, T = sources.shape
        periodic = np.ones(n, bool) if periodic is None else np.asarray(periodic, bool)
        if periodic.shape != (n,):
            raise MappingError(
                f"periodic must have one flag per source ({n}), got shape {periodic.shape}"
            )
        if self.n_theta < 8 or self.n_theta & (self.n_theta - 1):
            raise MappingError(f"n_theta must be a power of two >= 8, got {self.n_theta}")
        if not 0 < self.one_shot_margin < 0.5:
            raise MappingError(f"one_shot_margin must be in (0, 0.5), got {self.one_shot_margin}")
        self.T_ = T
        self.periodic_ = periodic
        self.periodic_index_ = np.flatnonzero(periodic)
        self.one_shot_index_ = np.flatnonzero(~periodic)
        # Van der Pol at omega0 = 1; other speeds scale y' by omega0 (see zeta_ratio).
        self.cycle_period_ = limit_cycle_period(self.zeta_ratio, self.a, 1.0)
        cycle = limit_cycle(self.zeta_ratio, self.a, 1.0, T)
        self.sigma_ = phase_plane_scaling(cycle)
        self.periodic_regressor_ = None
        if len(self.periodic_index_):
            z = cycle @ self.sigma_.T
            self.periodic_regressor_ = SourceRegressor(self.C, self.epsilon, self.gamma).fit(
                z, sources[self.periodic_index_].T
            )
            self._build_polar_table()
        self.one_shot_regressor_ = None
        self.logit_max_ = float(np.log((1.0 - self.one_shot_margin) / self.one_shot_margin))
        if len(self.one_shot_index_):
            ell = np.linspace(-1.0, 1.0, T)[:, None]  # logit / logit_max, linear in time
            self.one_shot_regressor_ = SourceRegressor(
                self.C, self.epsilon, self.gamma_one_shot
            ).fit(ell, sources[self.one_shot_index_].T)
            grid = np.linspace(-1.0, 1.0, self.n_one_shot_table)
            n_o = len(self.one_shot_index_)
            self.one_shot_table_ = self.one_shot_regressor_.predict(
                np.broadcast_to(grid[:, None, None], (len(grid), n_o, 1))
            ).T.copy()
        return self

    def _build_polar_table(self) -> None:
        r = np.linspace(*self.r_range, self.n_r)
        theta = np.arange(self.n_theta) * (TWO_PI / self.n_theta)
        z = np.stack(
            (r[:, None] * np.cos(theta), r[:, None] * np.sin(theta)), axis=-1
        )  # (n_r, n_theta, 2)
        n_p = len(self.periodic_index_)
        zz = np.broadcast_to(z[:, :, None, :], (self.n_r, self.n_theta, n_p, 2))
        self.polar_table_ = np.ascontiguousarray(
            np.moveaxis(self.periodic_regressor_.predict(zz), -1, 0)
        )  # (n_p, n_r, n_theta): f_j at radius r_h, polar angle 2 pi g / n_theta
        # lookup copy over two turns starting at angle -pi, plus one closing column
        start = self.n_theta // 2
        idx = (start + np.arange(2 * self.n_theta + 1)) % self.n_theta
        self._row_stride = 2 * self.n_theta + 1
        self._flat_table = np.ascontiguousarray(self.polar_table_[:, :, idx]).reshape(-1)

    # -- phase plane ----------------------------------------------------------------
    def scaled_state(self, state: np.ndarray, omega0: np.ndarray | float) -> np.ndarray:
        """``Sigma y`` for oscillators at eigenfrequency omega0.

        Parameters
        ----------
        state : ndarray, shape (..., 2)
            ``(y, y')``.
        omega0 : float or ndarray broadcasting against ``state[..., 0]``
            rad/s.

        Returns
        -------
        ndarray, shape (..., 2)
            Points of the scaled phase plane; the limit cycle is close to the unit circle.
        """
        if not hasattr(self, "sigma_"):  # cheap check: this runs every synthesis step
            raise MappingError("this SynergyMapping is not fitted yet; call fit() first")
        return np.stack(
            (state[..., 0] * self.sigma_[0, 0], state[..., 1] * (self.sigma_[1, 1] / omega0)),
            axis=-1,
        )

    # -- periodic sources -----------------------------------------------------------
    def periodic_exact(self, z: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``f_j(R(phi_ij) z_j)`` by the support vectors (4.6).

        Parameters
        ----------
        z : ndarray, shape (N, n_p, 2)
            Scaled state of each avatar's periodic oscillators.
        phi : ndarray, shape (N, D, n_p)
            Delay angles ``-2 pi tau_ij / T``.

        Returns
        -------
        ndarray, shape (N, D, n_p)
        """
        c, s = np.cos(phi), np.sin(phi)
        x, y = z[:, None, :, 0], z[:, None, :, 1]
        rotated = np.stack((c * x - s * y, s * x + c * y), axis=-1)
        return self.periodic_regressor_.predict(rotated)

    def table_phases(self, phi: np.ndarray) -> np.ndarray:
        """Delay angles (radians, any value) as table cells in ``[0, n_theta)``.

        Prepared once per style change for :meth:`periodic_table_cells`.
        """
        turns = np.asarray(phi, dtype=float) / TWO_PI
        return (turns - np.floor(turns)) * self.n_theta

    def periodic_table(self, z: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Same as :meth:`periodic_exact` by bilinear interpolation in ``(r, theta)``.

        The rotation by ``phi`` is a shift of the polar angle; radii outside
        ``r_range`` are clipped to it. ``phi`` may be any angle.
        """
        return self.periodic_table_cells(z, self.table_phases(phi))

    def periodic_table_cells(self, z: np.ndarray, phi_cells: np.ndarray) -> np.ndarray:
        """:meth:`periodic_table` with delay angles from :meth:`table_phases`.

        Parameters
        ----------
        z : ndarray, shape (N, n_p, 2)
        phi_cells : ndarray, shape (N, D, n_p)

        Returns
        -------
        ndarray, shape (N, D, n_p)
        """
        n_p = self.polar_table_.shape[0]
        n_t = self.n_theta
        stride = self._row_stride
        r0, r1 = self.r_range
        v = (np.hypot(z[..., 0], z[..., 1]) - r0) * ((self.n_r - 1) / (r1 - r0))
        v = np.clip(v, 0.0, self.n_r - 1 - 1e-9)  # (N, n_p)
        h = np.floor(v)
        fv = (v - h)[:, None, :]
        # flat position of (source j, radius h, polar angle + pi) in the two-turn table;
        # polar angle + pi + phi lies in [0, 2 turns), so no wrapping is needed
        base = (np.arange(n_p) * self.n_r + h) * stride
        base += (np.arctan2(z[..., 1], z[..., 0]) + np.pi) * (n_t / TWO_PI)
        u = base[:, None, :] + phi_cells
        cell = np.floor(u)
        fu = u - cell
        lo = cell.astype(np.intp)
        flat = self._flat_table
        f_lo = flat[lo]
        f_lo += (flat[lo + 1] - f_lo) * fu
        lo += stride
        f_hi = flat[lo]
        f_hi += (flat[lo + 1] - f_hi) * fu
        f_lo += (f_hi - f_lo) * fv
        return f_lo

    # -- one-shot source ------------------------------------------------------------
    def logit(self, y: np.ndarray) -> np.ndarray:
        """Point-attractor state to the one-shot input: ``logit(y) / logit_max`` in [-1, 1]."""
        y = np.clip(np.asarray(y, dtype=float), 1e-300, 1.0 - 1e-16)
        ell = np.log(y) - np.log1p(-y)
        return np.clip(ell, -self.logit_max_, self.logit_max_) / self.logit_max_

    def one_shot_shift(self, delays: np.ndarray) -> np.ndarray:
        """Delays of the one-shot source (samples of T) as shifts of the scaled logit.

        Over the trial the scaled logit runs linearly from -1 to 1 in ``T - 1`` samples.
        """
        return np.asarray(delays, dtype=float) * (2.0 / (self.T_ - 1))

    def one_shot_exact(self, ell: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """``f_j(l - shift_ij)`` by the support vectors, input clipped to [-1, 1].

        Parameters
        ----------
        ell : ndarray, shape (N, n_o)
            Scaled logit of each avatar's point attractors (:meth:`logit`).
        shift : ndarray, shape (N, D, n_o)
            From :meth:`one_shot_shift`.

        Returns
        -------
        ndarray, shape (N, D, n_o)
        """
        x = np.clip(ell[:, None, :] - shift, -1.0, 1.0)
        return self.one_shot_regressor_.predict(x[..., None])

    def one_shot_table(self, ell: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """Same as :meth:`one_shot_exact` by linear interpolation in the table."""
        n_o, n = self.one_shot_table_.shape
        u = (np.clip(ell[:, None, :] - shift, -1.0, 1.0) + 1.0) * ((n - 1) / 2.0)
        g = np.minimum(u.astype(np.intp), n - 2)
        fu = u - g
        flat = self.one_shot_table_.reshape(-1)
        base = g + np.arange(n_o) * n
        return flat[base] * (1.0 - fu) + flat[base + 1] * fu

    # -- accuracy of the tables -------------------------------------------------------
    def table_error(self, z: np.ndarray, phi: np.ndarray) -> float:
        """Largest ``|table - exact|`` of the periodic mapping over the given states.

        Parameters
        ----------
        z : ndarray, shape (N, n_p, 2)
            States that occur (e.g. every avatar over a simulation), scaled.
        phi : ndarray, shape (N, D, n_p)

        Returns
        -------
        float
            In source units.
        """
        return float(np.abs(self.periodic_table(z, phi) - self.periodic_exact(z, phi)).max())
