"""Coupling graphs between avatars (thesis 2.4, DESIGN.md 6).

Avatars are coupled diffusively through the state ``x_i`` of their first
(lowest-frequency) oscillator, with gain ``k`` over the edges of a graph and a
leader coupled one way with gain ``alpha``:

    x_i' = f(x_i) + k sum_j A_ij (x_j - x_i) + alpha b_i (x_0 - x_i)      (2.13, 2.33)

``A`` is the adjacency matrix of the graph (``A_ij`` the weight of the link that
feeds ``x_j`` into avatar ``i``), ``b_i`` marks the avatars the leader feeds, and
``x_0`` is the leader's state: another avatar or an external periodic drive
(e.g. a beat), :class:`PeriodicDrive`. In matrix form the coupling is
``-k L x + alpha B (x_0 - x)`` with the graph Laplacian ``L = D - A`` (2.27).

No N x N array is formed for a crowd: an all-to-all graph is applied in closed
form, ``(L x)_i = N x_i - sum_j x_j``, every other graph as a sparse matrix, and the
Laplacian eigenvalues of the named graphs come in closed form (DESIGN.md 6); the
dense ``adjacency_`` and ``laplacian_`` are built only when asked for (small groups,
contraction analysis).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from synergy_core.errors import SynergyError

if TYPE_CHECKING:
    from scipy import sparse


def _sparse():
    """``scipy.sparse``, imported on first use (it costs 0.2 s at start-up)."""
    from scipy import sparse

    return sparse


class CouplingError(SynergyError, ValueError):
    """A coupling graph, gain or schedule is invalid."""


#: Named topologies of :func:`adjacency` and the smallest group each needs.
TOPOLOGIES: dict[str, int] = {"all-to-all": 2, "chain": 2, "ring": 3, "star": 2}


def adjacency(topology: str, n: int) -> np.ndarray:
    """Adjacency matrix of a named, undirected, unit-weight coupling graph.

    Parameters
    ----------
    topology : {"all-to-all", "chain", "ring", "star"}
        All-to-all (2.4.1.3), two-way chain and two-way ring (figure 2.12), star
        with avatar 0 at the centre (figure 2.13).
    n : int
        Number of avatars.

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric 0/1 matrix with a zero diagonal.

    Raises
    ------
    CouplingError
        Unknown topology, or ``n`` too small for it.
    """
    n = _check_topology(topology, n)
    a = np.zeros((n, n))
    i = np.arange(n)
    if topology == "all-to-all":
        a[:] = 1.0
        a[i, i] = 0.0
    elif topology == "chain":
        a[i[:-1], i[1:]] = 1.0
        a[i[1:], i[:-1]] = 1.0
    elif topology == "ring":
        a[i, (i + 1) % n] = 1.0
        a[(i + 1) % n, i] = 1.0
    else:  # star
        a[0, 1:] = 1.0
        a[1:, 0] = 1.0
    return a


def _check_topology(topology: str, n) -> int:
    if topology not in TOPOLOGIES:
        raise CouplingError(
            f"unknown coupling topology {topology!r}; choose one of {sorted(TOPOLOGIES)}"
        )
    if int(n) != n or n < TOPOLOGIES[topology]:
        raise CouplingError(
            f"a {topology} graph needs an integer number of avatars n >= "
            f"{TOPOLOGIES[topology]}, got n = {n!r}"
        )
    return int(n)


def sparse_adjacency(topology: str, n: int) -> sparse.csr_array:
    """:func:`adjacency` of a chain, ring or star as a sparse matrix (O(n) memory).

    All-to-all graphs have no sparse form; :class:`CouplingGraph` applies them in
    closed form (:meth:`CouplingGraph.from_topology`).
    """
    n = _check_topology(topology, n)
    i = np.arange(n)
    if topology == "chain":
        rows, cols = i[:-1], i[1:]
    elif topology == "ring":
        rows, cols = i, (i + 1) % n
    elif topology == "star":
        rows, cols = np.zeros(n - 1, int), i[1:]
    else:
        raise CouplingError("an all-to-all graph has no sparse adjacency; use from_topology")
    r, c = np.concatenate([rows, cols]), np.concatenate([cols, rows])
    a = _sparse().csr_array((np.ones(len(r)), (r, c)), shape=(n, n))
    a.sum_duplicates()  # a ring of 2 would double its one edge; rings need n >= 3
    return a


def laplacian_spectrum(topology: str, n: int) -> np.ndarray:
    """Eigenvalues of the Laplacian of a named graph in closed form, ascending (DESIGN.md 6).

    all-to-all: 0 and N (N - 1 times); chain: ``2 (1 - cos(pi q / N))``; ring:
    ``2 (1 - cos(2 pi q / N))``, q = 0..N-1; star: 0, 1 (N - 2 times) and N.

    Returns
    -------
    ndarray, shape (n,)
    """
    n = _check_topology(topology, n)
    q = np.arange(n)
    if topology == "all-to-all":
        lam = np.where(q == 0, 0.0, float(n))
    elif topology == "chain":
        lam = 2.0 * (1.0 - np.cos(np.pi * q / n))
    elif topology == "ring":
        lam = 2.0 * (1.0 - np.cos(2.0 * np.pi * q / n))
    else:
        lam = np.concatenate([[0.0], np.ones(n - 2), [float(n)]])
    return np.sort(lam)


def check_adjacency(a: np.ndarray, name: str = "adjacency") -> np.ndarray:
    """Validate a user adjacency matrix: square, finite, non-negative, zero diagonal.

    Parameters
    ----------
    a : array_like, shape (n, n)
        Link weights; ``a[i, j]`` feeds avatar j's state into avatar i.
    name : str
        What the matrix is called in error messages (e.g. a scenario key).

    Returns
    -------
    ndarray, shape (n, n), float
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
        raise CouplingError(f"{name} must be a square (n, n) matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CouplingError(f"{name} has non-finite entries")
    if np.any(a < 0):
        raise CouplingError(
            f"{name} has negative link weights; the sign of the coupling belongs in the gain k"
        )
    if np.any(np.diag(a) != 0):
        raise CouplingError(f"{name} must have a zero diagonal (no self-links)")
    return a


def laplacian(a: np.ndarray) -> np.ndarray:
    """Graph Laplacian ``L = D - A`` with ``D = diag(sum_j A_ij)`` (2.25, 2.27).

    Parameters
    ----------
    a : array_like, shape (n, n)
        Adjacency matrix (see :func:`check_adjacency`).

    Returns
    -------
    ndarray, shape (n, n)
        Rows sum to zero, so the synchronous state ``x_1 = ... = x_n`` is in its
        null space.
    """
    a = check_adjacency(a)
    return np.diag(a.sum(axis=1)) - a


def _check_schedule(schedule: Sequence[tuple[float, float]] | None) -> np.ndarray | None:
    if schedule is None:
        return None
    s = np.asarray(schedule, dtype=float)
    if s.ndim != 2 or s.shape[1] != 2:
        raise CouplingError(
            f"schedule must be a list of (t_on, t_off) intervals in seconds, got shape {s.shape}"
        )
    if np.any(~np.isfinite(s[:, 0])) or np.any(np.isnan(s[:, 1])):
        raise CouplingError("schedule times must be numbers (t_off may be inf)")
    if np.any(s[:, 1] <= s[:, 0]):
        raise CouplingError(f"schedule interval with t_off <= t_on: {s[s[:, 1] <= s[:, 0]][0]}")
    return s


def _check_sparse(a, name: str = "adjacency") -> sparse.csr_array:
    """:func:`check_adjacency` for a scipy sparse matrix; returns it as CSR."""
    a = _sparse().csr_array(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 1:
        raise CouplingError(f"{name} must be a square (n, n) matrix, got shape {a.shape}")
    a.sum_duplicates()
    if not np.all(np.isfinite(a.data)):
        raise CouplingError(f"{name} has non-finite entries")
    if np.any(a.data < 0):
        raise CouplingError(
            f"{name} has negative link weights; the sign of the coupling belongs in the gain k"
        )
    if np.any(a.diagonal() != 0):
        raise CouplingError(f"{name} must have a zero diagonal (no self-links)")
    return a


class CouplingGraph:
    """Diffusive coupling of N avatars with gain ``k``, plus a one-way leader (2.13, 2.33).

    Parameters
    ----------
    adjacency : array_like or scipy sparse matrix, shape (N, N)
        Link weights (see :func:`adjacency` for the named graphs). A dense
        unit-weight complete graph is recognised and applied in closed form; any
        other graph is stored sparse. For large crowds use :meth:`from_topology`,
        which never forms an N x N array.
    k : float
        Coupling gain between avatars, 1/s. Negative values are allowed (thesis
        example 3, k = -2).
    alpha : float
        Gain of the one-way coupling from the leader, 1/s (0: no leader).
    leader_mask : array_like of bool, shape (N,), optional
        ``b_i``: which avatars the leader feeds. Default: all of them.
    schedule : list of (t_on, t_off), optional
        Time intervals (s, half-open ``[t_on, t_off)``, ``t_off`` may be ``inf``)
        in which the couplings are switched on; outside them the avatars run
        uncoupled. Default: always on.

    Attributes
    ----------
    adjacency_, laplacian_ : ndarray, shape (N, N)
        Dense matrices, built on first access (O(N^2): for small groups).
    leader_mask_ : ndarray of bool, shape (N,)
    topology : str or None
        The named graph (closed-form eigenvalues), or None.
    n : int
    """

    def __init__(
        self,
        adjacency,
        k: float,
        alpha: float = 0.0,
        leader_mask: np.ndarray | None = None,
        schedule: Sequence[tuple[float, float]] | None = None,
    ) -> None:
        self.topology: str | None = None
        self._complete: np.ndarray | None = None  # members of a unit-weight complete graph
        self._sparse: sparse.csr_array | None = None
        if isinstance(adjacency, _Complete):
            self._complete = adjacency.members
            self.topology = adjacency.topology
        elif _sparse().issparse(adjacency):
            self._sparse = _check_sparse(adjacency)
        else:
            dense = check_adjacency(adjacency)
            n = dense.shape[0]
            if n > 1 and np.array_equal(dense, 1.0 - np.eye(n)):
                self._complete = np.ones(n, bool)
                self.topology = "all-to-all"
            else:
                self._sparse = _sparse().csr_array(dense)
        if self._sparse is not None:
            self._degree = np.asarray(self._sparse.sum(axis=1)).ravel()
            self.n = self._sparse.shape[0]
        else:
            self.n = len(self._complete)
        for name, value in (("k", k), ("alpha", alpha)):
            if not np.isfinite(value):
                raise CouplingError(f"coupling gain {name} must be a finite number, got {value!r}")
        if alpha < 0:
            raise CouplingError(f"leader gain alpha must be >= 0, got {alpha!r}")
        self.k = float(k)
        self.alpha = float(alpha)
        if leader_mask is None:
            mask = np.ones(self.n, dtype=bool)
        else:
            mask = np.asarray(leader_mask)
            if mask.shape != (self.n,) or mask.dtype != bool:
                raise CouplingError(
                    f"leader_mask must be a boolean array of shape ({self.n},), got "
                    f"{mask.dtype} of shape {mask.shape}"
                )
        self.leader_mask_ = mask
        self.schedule = _check_schedule(schedule)

    @classmethod
    def from_topology(cls, topology: str, n: int, k: float, **kwargs) -> CouplingGraph:
        """Build the coupling of a named topology (see :func:`adjacency`), O(n) memory."""
        if topology == "all-to-all":
            graph = cls(_Complete(np.ones(_check_topology(topology, n), bool)), k, **kwargs)
        else:
            graph = cls(sparse_adjacency(topology, n), k, **kwargs)
        graph.topology = topology
        return graph

    def induced(
        self, members: np.ndarray, alpha: float = 0.0, leader_mask: np.ndarray | None = None
    ) -> CouplingGraph:
        """The graph with only the links between ``members`` (bool (N,)), same gain k.

        Links to or from the other avatars are switched off; they stay in the graph
        (their rows are zero). ``alpha`` and ``leader_mask`` as in the constructor.
        """
        members = np.asarray(members, bool)
        if self._complete is not None:
            adj = _Complete(self._complete & members, None)
        else:
            keep = _sparse().diags_array(members.astype(float))
            adj = _sparse().csr_array(keep @ self._sparse @ keep)
        return CouplingGraph(adj, self.k, alpha=alpha, leader_mask=leader_mask)

    @property
    def adjacency_(self) -> np.ndarray:
        if self._sparse is not None:
            return self._sparse.toarray()
        m = self._complete.astype(float)
        a = np.outer(m, m)
        np.fill_diagonal(a, 0.0)
        return a

    @property
    def laplacian_(self) -> np.ndarray:
        return laplacian(self.adjacency_)

    def laplacian_max(self) -> float:
        """Largest eigenvalue of the Laplacian (closed form for the named graphs and
        all-to-all groups, else a sparse eigensolver)."""
        if self._complete is not None:
            m = int(self._complete.sum())
            return float(m) if m > 1 else 0.0
        if self.topology is not None:
            return float(laplacian_spectrum(self.topology, self.n)[-1])
        if self.n <= 64:
            return float(np.linalg.eigvalsh(laplacian(self._sparse.toarray()))[-1])
        from scipy.sparse.linalg import eigsh

        lap = _sparse().diags_array(self._degree) - self._sparse
        return float(eigsh(lap, k=1, which="LA", return_eigenvectors=False)[0])

    def active(self, t: float) -> bool:
        """Whether the couplings are switched on at time ``t`` (s)."""
        if self.schedule is None:
            return True
        return bool(np.any((self.schedule[:, 0] <= t) & (t < self.schedule[:, 1])))

    def laplacian_product(self, states: np.ndarray) -> np.ndarray:
        """``L x`` over the avatar axis -2 of states (..., N, D), without forming L."""
        if self._complete is not None:  # L = diag(m) (|m| - m m^T) for the members m
            count = int(np.count_nonzero(self._complete))
            if count == self.n:  # everyone: L x = N x - sum_j x_j
                return count * states - np.sum(states, axis=-2, keepdims=True)
            m = self._complete.astype(float)[:, None]
            total = np.sum(m * states, axis=-2, keepdims=True)
            return m * (count * states - total)
        x = np.moveaxis(states, -2, 0)
        flat = x.reshape(self.n, -1)
        lx = self._degree[:, None] * flat - self._sparse @ flat
        return np.moveaxis(lx.reshape(x.shape), 0, -2)

    def force(
        self, states: np.ndarray, leader_state: np.ndarray | None = None, t: float = 0.0
    ) -> np.ndarray:
        """Coupling term added to each avatar's oscillator derivative.

        ``k sum_j A_ij (x_j - x_i) + alpha b_i (x_0 - x_i)``, i.e.
        ``-k L x + alpha B (x_0 - x)``.

        Parameters
        ----------
        states : ndarray, shape (..., N, 2)
            First-oscillator states of the N avatars; leading axes (e.g.
            independent simulations) are carried along.
        leader_state : ndarray, shape (..., 2), optional
            State ``x_0`` of the leader; needed when ``alpha > 0``.
        t : float
            Time in seconds, for the schedule.

        Returns
        -------
        ndarray, shape (..., N, 2)
            Zero while the schedule has the couplings off.
        """
        states = np.asarray(states, dtype=float)
        if states.ndim < 2 or states.shape[-2] != self.n:
            raise CouplingError(
                f"states must have shape (..., {self.n}, D) for {self.n} avatars, "
                f"got {states.shape}"
            )
        if not self.active(t):
            return np.zeros_like(states)
        out = -self.k * self.laplacian_product(states)
        if self.alpha > 0:
            if leader_state is None:
                raise CouplingError("alpha > 0 needs the leader_state x_0")
            x0 = np.asarray(leader_state, dtype=float)[..., None, :]
            out = out + self.alpha * self.leader_mask_[:, None] * (x0 - states)
        return out


@dataclass(frozen=True)
class _Complete:
    """A unit-weight complete graph over the ``members`` (bool (N,)) of N avatars."""

    members: np.ndarray
    topology: str | None = "all-to-all"


@dataclass(frozen=True)
class PeriodicDrive:
    """An external periodic drive (e.g. a beat) acting as a virtual leader.

    Its state is a point running round the unit-amplitude limit cycle at
    ``omega``: on the Hopf cycle (2.16) ``x_0 = A (cos(omega t + phase),
    sin(omega t + phase))``; for oscillators with state ``(y, y')`` (Van der Pol,
    ``form="velocity"``) ``x_0 = A (cos(.), -omega sin(.))``.

    Parameters
    ----------
    omega : float
        Angular frequency of the beat, rad/s.
    amplitude : float
        A, in units of the oscillator state (1 is the Hopf limit cycle).
    phase : float
        Phase at t = 0, rad.
    form : {"hopf", "velocity"}
        Coordinates of the state (see above).
    """

    omega: float
    amplitude: float = 1.0
    phase: float = 0.0
    form: str = "hopf"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.omega) and np.isfinite(self.amplitude) and self.amplitude > 0):
            raise CouplingError(
                f"PeriodicDrive needs a finite omega and a positive amplitude, got "
                f"omega={self.omega!r}, amplitude={self.amplitude!r}"
            )
        if self.form not in ("hopf", "velocity"):
            raise CouplingError(
                f"PeriodicDrive form must be 'hopf' or 'velocity', got {self.form!r}"
            )

    def state(self, t: float | np.ndarray) -> np.ndarray:
        """Leader state at time(s) ``t`` (s): shape ``(..., 2)`` for ``t`` of shape ``(...)``."""
        theta = self.omega * np.asarray(t, dtype=float) + self.phase
        if self.form == "hopf":
            second = np.sin(theta)
        else:
            second = -self.omega * np.sin(theta)
        return self.amplitude * np.stack((np.cos(theta), second), axis=-1)
