"""The structured coupling (closed form all-to-all, sparse graphs) equals the dense product."""

import numpy as np
import pytest
from scipy import sparse

from synergy_core.dynamics.coupling import (
    TOPOLOGIES,
    CouplingGraph,
    adjacency,
    laplacian,
    laplacian_spectrum,
    sparse_adjacency,
)


def dense_force(a, k, states, alpha=0.0, mask=None, lead=None):
    """The coupling term written out with the dense Laplacian (2.27)."""
    out = -k * (laplacian(a) @ states)
    if alpha > 0:
        mask = np.ones(len(a), bool) if mask is None else mask
        out = out + alpha * mask[:, None] * (lead[..., None, :] - states)
    return out


@pytest.mark.parametrize("topology", sorted(TOPOLOGIES))
@pytest.mark.parametrize("n", [3, 4, 7])
def test_structured_force_equals_dense_product(topology, n):
    rng = np.random.default_rng(n)
    states = rng.normal(size=(5, n, 2))  # a leading axis of independent simulations
    lead = rng.normal(size=(5, 2))
    mask = rng.uniform(size=n) < 0.5
    graph = CouplingGraph.from_topology(topology, n, -0.7, alpha=0.4, leader_mask=mask)
    expected = dense_force(adjacency(topology, n), -0.7, states, 0.4, mask, lead)
    assert np.allclose(graph.force(states, lead), expected, rtol=0, atol=1e-12)
    assert np.array_equal(graph.adjacency_, adjacency(topology, n))


@pytest.mark.parametrize("topology", sorted(TOPOLOGIES))
def test_closed_form_spectrum_equals_dense_eigenvalues(topology):
    for n in (3, 5, 8):
        dense = np.linalg.eigvalsh(laplacian(adjacency(topology, n)))
        assert np.allclose(laplacian_spectrum(topology, n), dense, atol=1e-12)
        graph = CouplingGraph.from_topology(topology, n, 1.0)
        assert np.isclose(graph.laplacian_max(), dense[-1], atol=1e-12)


def test_zone_subgraph_of_every_kind_equals_masked_dense_product():
    rng = np.random.default_rng(3)
    n = 9
    weighted = rng.uniform(size=(n, n)) * (rng.uniform(size=(n, n)) < 0.4)
    weighted = weighted + weighted.T
    np.fill_diagonal(weighted, 0.0)
    inside = rng.uniform(size=n) < 0.6
    states = rng.normal(size=(n, 2))
    both = inside[:, None] & inside[None, :]
    for a in (adjacency("all-to-all", n), adjacency("ring", n), weighted):
        for base in (CouplingGraph(a, 0.3), CouplingGraph(sparse.csr_array(a), 0.3)):
            sub = base.induced(inside)
            assert np.allclose(sub.force(states), dense_force(a * both, 0.3, states), atol=1e-12)
            expected = np.linalg.eigvalsh(laplacian(a * both))[-1]
            assert np.isclose(sub.laplacian_max(), expected, atol=1e-9)


def test_sparse_eigensolver_on_a_large_user_graph():
    n = 200
    a = sparse_adjacency("ring", n).tolil()
    a[0, 100] = a[100, 0] = 2.0  # a weighted chord: no closed form
    graph = CouplingGraph(a.tocsr(), 1.0)
    assert graph.topology is None
    expected = np.linalg.eigvalsh(laplacian(a.toarray()))[-1]
    assert np.isclose(graph.laplacian_max(), expected, rtol=1e-8)


def test_large_all_to_all_needs_no_square_array():
    n = 20_000  # a dense Laplacian would take 3.2 GB
    graph = CouplingGraph.from_topology("all-to-all", n, 2.0 / n)
    x = np.random.default_rng(0).normal(size=(n, 2))
    f = graph.force(x)
    assert np.allclose(f, -2.0 / n * (n * x - x.sum(axis=0)))
    assert graph.laplacian_max() == n
