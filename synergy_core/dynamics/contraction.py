"""Partial-contraction bounds for synchronising coupled oscillators (thesis 2.3-2.4, DESIGN.md 6).

For N identical oscillators ``x_i' = f(x_i)`` coupled through a graph with
Laplacian ``L`` and gain ``k`` (and a one-way leader with gain ``alpha``), global
exponential synchronisation is guaranteed when (2.15, 2.28, 2.34)

    mu = lambda_min(V (k L + alpha B)_s V^T) > sup_{x,t} lambda_max(J_s(x)),

where ``J_s`` is the symmetric part of the oscillator's Jacobian, ``B = diag(b)``
marks the avatars the leader feeds and ``V`` projects onto the complement of the
synchronous subspace. The minimum convergence rate is then ``mu - sup lambda_max``.

* No leader: ``mu = k lambda2(L)``; all-to-all ``lambda2 = N``, chain
  ``2(1 - cos(pi/N))``, ring ``2(1 - cos(2 pi/N))``, star 1.
* A leader feeding every group member: the subspace ``x_1 = ... = x_N`` stays
  invariant, ``mu = k lambda2 + alpha`` (all-to-all: ``kN + alpha > 1``, 2.35).
  That the synchronised group also locks onto the leader's trajectory is
  guaranteed by the stricter ``lambda_min(kL + alpha B) > sup lambda_max`` (2.34),
  reported as ``leader_lock``.
* A leader feeding only some avatars: no invariant group subspace; the condition
  is the full ``lambda_min(kL + alpha B) > sup lambda_max`` (2.34).

For the Hopf oscillator (2.16) ``sup lambda_max(J_s) = 1`` (eigenvalues
``1 - r^2`` and ``1 - 3 r^2``). For other oscillators it is computed numerically
over a region of the state plane, optionally in a metric ``Theta`` (thesis 2.3.3:
``Theta J Theta^-1``), which for a diagonal ``Theta`` shared by all avatars leaves
the diffusive coupling unchanged.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from synergy_core.dynamics.coupling import CouplingGraph, adjacency
from synergy_core.dynamics.primitives import limit_cycle, van_der_pol
from synergy_core.errors import SynergyError


class ContractionError(SynergyError, ValueError):
    """Bad input to a contraction analysis (unknown oscillator, empty region, ...)."""


class ContractionWarning(UserWarning):
    """A scenario's couplings do not satisfy the sufficient synchronisation bound."""


#: ``sup lambda_max(J_s)`` of the Hopf oscillator 2.16 over the whole plane (at r = 0).
HOPF_SUP_LAMBDA_MAX = 1.0

#: Relative tolerance of the comparison ``mu > sup lambda_max``: the thesis states its
#: bounds as ``k >= 1/lambda2`` (e.g. k = 1.0 for a chain of three fulfils it), so a
#: gain exactly at the bound, up to rounding, counts as holding (with rate 0).
_TOL = 1e-9

#: Default Van der Pol parameters for the analysis (4.2): zeta (1/s), a, omega0 (rad/s).
VDP_DEFAULTS = {"zeta": 1.0, "a": 1.0, "omega0": 2.0 * np.pi}


def _complement_basis(n: int) -> np.ndarray:
    """Orthonormal rows V, shape (n - 1, n), spanning the complement of ``(1, ..., 1)``."""
    q, _ = np.linalg.qr(np.column_stack((np.ones(n), np.eye(n)[:, : n - 1])))
    return q[:, 1:].T


def _sym(m: np.ndarray) -> np.ndarray:
    return 0.5 * (m + np.swapaxes(m, -1, -2))


def lambda2(laplacian: np.ndarray) -> float:
    """Algebraic connectivity: ``lambda_min(V L_s V^T)``, the smallest non-zero eigenvalue.

    Parameters
    ----------
    laplacian : array_like, shape (N, N)
        Graph Laplacian (rows summing to zero); a directed graph's is symmetrised.

    Returns
    -------
    float
        For a connected undirected graph the second-smallest eigenvalue of ``L``;
        0 (no synchronisation can be guaranteed) for a disconnected graph.
    """
    lap = np.asarray(laplacian, dtype=float)
    if lap.ndim != 2 or lap.shape[0] != lap.shape[1] or lap.shape[0] < 2:
        raise ContractionError(
            f"laplacian must be a square (N, N) matrix with N >= 2, got shape {lap.shape}"
        )
    v = _complement_basis(lap.shape[0])
    return float(np.linalg.eigvalsh(v @ _sym(lap) @ v.T)[0])


def numerical_jacobian(
    rhs: Callable[..., np.ndarray], *args, eps: float = 1e-6
) -> Callable[[np.ndarray], np.ndarray]:
    """Jacobian of a vectorised right-hand side by central differences.

    Parameters
    ----------
    rhs : callable
        ``rhs(states (..., d), *args) -> (..., d)``, e.g.
        :func:`synergy_core.dynamics.primitives.hopf`.
    *args
        Parameters passed to ``rhs``.
    eps : float
        Step of the differences, in state units.

    Returns
    -------
    callable
        ``jacobian(states (..., d)) -> (..., d, d)`` with ``[..., i, j] = d f_i / d x_j``.
    """

    def jacobian(states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float)
        d = states.shape[-1]
        cols = []
        for j in range(d):
            step = np.zeros(d)
            step[j] = eps
            cols.append((rhs(states + step, *args) - rhs(states - step, *args)) / (2 * eps))
        return np.stack(cols, axis=-1)

    return jacobian


def sup_lambda_max_js(
    jacobian_fn: Callable[[np.ndarray], np.ndarray],
    region: Sequence[tuple[float, float]],
    n_grid: int = 101,
    metric: np.ndarray | None = None,
) -> float:
    """Numerical ``sup lambda_max(J_s)`` over a grid covering a box of the state space.

    Parameters
    ----------
    jacobian_fn : callable
        ``jacobian_fn(states (..., d)) -> (..., d, d)`` (see :func:`numerical_jacobian`).
    region : sequence of d (low, high) pairs
        The box of states of interest (e.g. around the limit cycle), state units.
    n_grid : int
        Grid points per axis (the grid includes both ends).
    metric : ndarray, shape (d, d), optional
        Constant invertible transform ``Theta``; the eigenvalues are those of
        ``(Theta J Theta^-1)_s``. Default: identity (Euclidean metric).

    Returns
    -------
    float
        Largest eigenvalue of the symmetric part over the grid, 1/s.
    """
    box = np.asarray(region, dtype=float)
    bad = box.ndim != 2 or box.shape[-1] != 2
    if bad or np.any(~np.isfinite(box)) or np.any(box[:, 1] < box[:, 0]):
        raise ContractionError(
            f"region must be a sequence of finite (low, high) pairs, low <= high; got {region!r}"
        )
    if int(n_grid) < 2:
        raise ContractionError(f"n_grid must be at least 2, got {n_grid}")
    axes = [np.linspace(lo, hi, int(n_grid)) for lo, hi in box]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
    jac = jacobian_fn(grid)
    if metric is not None:
        theta = np.asarray(metric, dtype=float)
        jac = theta @ jac @ np.linalg.inv(theta)
    return float(np.linalg.eigvalsh(_sym(jac))[:, -1].max())


def oscillator_sup_lambda_max(oscillator: str = "hopf", params: dict | None = None) -> float:
    """``sup lambda_max(J_s)`` of one of the dynamic primitives.

    Parameters
    ----------
    oscillator : {"hopf", "vdp"}
        ``"hopf"``: the analytic value 1 (2.4.1). ``"vdp"``: Van der Pol (4.2),
        computed numerically over the bounding box of its limit cycle enlarged by
        20 %, in the metric ``Theta = diag(1, 1/omega0)`` that gives ``y`` and
        ``y'`` the same units (in the Euclidean metric the bound grows like
        ``omega0^2 / 2``).
    params : dict, optional
        Van der Pol ``zeta``, ``a``, ``omega0`` (defaults :data:`VDP_DEFAULTS`).

    Returns
    -------
    float, 1/s
    """
    if oscillator == "hopf":
        return HOPF_SUP_LAMBDA_MAX
    if oscillator != "vdp":
        raise ContractionError(f"unknown oscillator {oscillator!r}; choose 'hopf' or 'vdp'")
    p = {**VDP_DEFAULTS, **(params or {})}
    unknown = set(p) - set(VDP_DEFAULTS)
    if unknown:
        raise ContractionError(f"unknown Van der Pol parameter(s) {sorted(unknown)}")
    cycle = limit_cycle(p["zeta"], p["a"], p["omega0"], 256)
    half = 0.6 * (cycle.max(axis=0) - cycle.min(axis=0))
    centre = 0.5 * (cycle.max(axis=0) + cycle.min(axis=0))
    region = list(zip(centre - half, centre + half, strict=True))
    jac = numerical_jacobian(van_der_pol, p["zeta"], p["a"], p["omega0"])
    return sup_lambda_max_js(jac, region, metric=np.diag([1.0, 1.0 / p["omega0"]]))


@dataclass(frozen=True)
class ContractionReport:
    """Outcome of :func:`analyse`.

    Attributes
    ----------
    topology : str
        Graph name, or ``"custom"`` for a user adjacency matrix.
    n : int
        Number of coupled avatars (the leader not counted).
    k, alpha : float
        Gains, 1/s.
    oscillator : str
    lambda2 : float
        Algebraic connectivity of the graph.
    coupling_eigenvalue : float
        ``mu``, the left side of the condition (see the module text), 1/s.
    sup_lambda_max : float
        Right side, 1/s.
    bound : float
        The gain k at which the condition starts to hold (``inf`` if never).
    margin : float
        ``k - bound``: positive when the bound holds.
    guaranteed_rate : float
        ``max(mu - sup_lambda_max, 0)`` when the bound holds, else 0 (nothing is
        guaranteed), 1/s.
    holds : bool
        ``mu >= sup_lambda_max`` (up to rounding, see ``_TOL``).
    leader_lock : bool or None
        With a leader: whether convergence onto the leader's own trajectory is
        guaranteed too (2.34); None without a leader.
    """

    topology: str
    n: int
    k: float
    alpha: float
    oscillator: str
    lambda2: float
    coupling_eigenvalue: float
    sup_lambda_max: float
    bound: float
    margin: float
    guaranteed_rate: float
    holds: bool
    leader_lock: bool | None

    def as_dict(self) -> dict:
        """Plain dict for JSON: non-finite numbers (an unreachable ``bound = inf``) become None."""
        return {
            key: None if isinstance(value, float) and not np.isfinite(value) else value
            for key, value in asdict(self).items()
        }

    def warn_if_violated(self, where: str = "") -> None:
        """Issue a :class:`ContractionWarning` when the bound does not hold.

        Parameters
        ----------
        where : str
            Context for the message, e.g. a scenario file and key.
        """
        if not self.holds:
            prefix = f"{where}: " if where else ""
            warnings.warn(
                f"{prefix}{self.topology} coupling of {self.n} {self.oscillator} oscillators with "
                f"k = {self.k:g}, alpha = {self.alpha:g} violates the contraction bound "
                f"(mu = {self.coupling_eigenvalue:.4g} <= sup lambda_max = "
                f"{self.sup_lambda_max:.4g}; k needed > {self.bound:.4g}); synchronisation "
                "is not guaranteed",
                ContractionWarning,
                stacklevel=2,
            )


#: Eigenvalue problems an analysis solves at most as measured (lambda2, mu, the bound's
#: bracket and Brent iterations: 9 to 34 on the named graphs, 34 for rings of 600 to
#: 1500); the progress estimate's total, so that the time left is rarely under-estimated.
USUAL_SOLVES = 34


def _counter(progress: Callable[[int, int], None] | None) -> Callable[[], None]:
    """Count eigenvalue problems solved, calling ``progress(done, estimated total)``."""
    done = 0

    def solved() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, max(USUAL_SOLVES, done + 1))

    return solved


def _mu(k: float, lap_s: np.ndarray, alpha: float, b: np.ndarray, v: np.ndarray | None) -> float:
    m = k * lap_s + alpha * np.diag(b)
    if v is not None:
        m = v @ m @ v.T
    return float(np.linalg.eigvalsh(m)[0])


def _threshold(mu: Callable[[float], float], target: float) -> float:
    """Smallest k with ``mu(k) > target`` for a non-decreasing ``mu`` (inf if none)."""
    hi, lo = 1.0, -1.0
    while mu(hi) <= target:
        hi *= 2.0
        if hi > 1e9:
            return float("inf")
    while mu(lo) > target:
        lo *= 2.0
        if lo < -1e9:
            return float("-inf")
    from scipy.optimize import brentq  # SciPy's optimiser loads when a bound is solved for

    return float(brentq(lambda k: mu(k) - target, lo, hi, xtol=1e-12, rtol=1e-12))


def analyse_graph(
    graph: CouplingGraph,
    oscillator: str = "hopf",
    params: dict | None = None,
    topology: str = "custom",
    progress: Callable[[int, int], None] | None = None,
) -> ContractionReport:
    """Contraction analysis of a :class:`~synergy_core.dynamics.coupling.CouplingGraph`.

    Parameters
    ----------
    graph : CouplingGraph
        Its adjacency, k, alpha and leader mask are used (not its schedule: the
        bound is that of the switched-on couplings).
    oscillator, params
        See :func:`oscillator_sup_lambda_max`.
    topology : str
        Name used in the report.
    progress : callable, optional
        ``progress(done, total)`` after each dense eigenvalue problem (O(N^3) each);
        ``total`` is an estimate (:data:`USUAL_SOLVES`, or one more than done).

    Returns
    -------
    ContractionReport
    """
    if graph.n < 2:
        raise ContractionError("a contraction analysis needs at least 2 coupled avatars")
    sup = oscillator_sup_lambda_max(oscillator, params)
    lap_s = _sym(graph.laplacian_)
    v = _complement_basis(graph.n)
    b = graph.leader_mask_.astype(float) if graph.alpha > 0 else np.zeros(graph.n)
    uniform = bool(np.all(b == b[0]))
    proj = v if uniform else None

    solved = _counter(progress)

    def mu_of_k(k: float) -> float:
        value = _mu(k, lap_s, graph.alpha, b, proj)
        solved()
        return value

    lam2 = lambda2(graph.laplacian_)
    solved()
    mu = mu_of_k(graph.k)
    bound = _threshold(mu_of_k, sup)
    holds = bool(mu > sup - _TOL * max(1.0, abs(sup)))
    leader_lock = None
    if graph.alpha > 0:
        leader_lock = bool(_mu(graph.k, lap_s, graph.alpha, b, None) > sup - _TOL * max(1.0, sup))
        solved()
    return ContractionReport(
        topology=topology,
        n=graph.n,
        k=graph.k,
        alpha=graph.alpha,
        oscillator=oscillator,
        lambda2=lam2,
        coupling_eigenvalue=mu,
        sup_lambda_max=sup,
        bound=bound,
        margin=graph.k - bound,
        guaranteed_rate=max(mu - sup, 0.0) if holds else 0.0,
        holds=holds,
        leader_lock=leader_lock,
    )


def analyse(
    topology: str | np.ndarray,
    n: int | None = None,
    k: float = 1.0,
    alpha: float = 0.0,
    oscillator: str = "hopf",
    params: dict | None = None,
    leader_mask: np.ndarray | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ContractionReport:
    """Contraction analysis of N avatars on a named graph or a user adjacency matrix.

    Parameters
    ----------
    topology : str or ndarray, shape (N, N)
        ``"all-to-all"``, ``"chain"``, ``"ring"``, ``"star"``, or an adjacency matrix.
    n : int
        Number of coupled avatars (the leader not counted); ignored for a matrix.
    k : float
        Coupling gain within the group, 1/s.
    alpha : float
        Gain from the leader, 1/s (0: no leader).
    oscillator : {"hopf", "vdp"}
    params : dict, optional
        Oscillator parameters (Van der Pol).
    leader_mask : ndarray of bool, shape (N,), optional
        Avatars fed by the leader (default: all).
    progress : callable, optional
        See :func:`analyse_graph`.

    Returns
    -------
    ContractionReport

    Examples
    --------
    Three all-to-all Hopf avatars (thesis example 1) need k > 1/3:

    >>> analyse("all-to-all", 3, k=0.334).holds
    True
    """
    if isinstance(topology, str):
        if n is None:
            raise ContractionError(f"analyse({topology!r}) needs the number of avatars n")
        a, name = adjacency(topology, n), topology
    else:
        a, name = np.asarray(topology, dtype=float), "custom"
    graph = CouplingGraph(a, k, alpha=alpha, leader_mask=leader_mask)
    return analyse_graph(graph, oscillator, params, topology=name, progress=progress)
