"""The compiled navigation pair work equals the array form of eqs. 5.9-5.11 (DESIGN.md 5)."""

import numpy as np
from scipy.spatial import cKDTree

from synergy_core.crowd.navigation import (
    NavigationParams,
    angular_half_width,
    avoid_avatars,
    bearing,
    heading_vector,
    lane_clearance,
    nearest_in_lane,
    neighbour_pairs,
    predict_collisions,
    repeller,
    speed_factor,
)
from synergy_core.crowd.navigator import Navigator

P = NavigationParams()


def crowd(n=400, seed=0):
    """A dense crowd (about 1 avatar per 2.6 m^2) walking in random directions."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-16, 16, (n, 2))
    phi = rng.uniform(-np.pi, np.pi, n)
    vel = rng.uniform(0.3, 1.5, (n, 1)) * heading_vector(rng.uniform(-np.pi, np.pi, n))
    return pos, phi, vel


def ordered_pairs(pos, radius):
    pairs = cKDTree(pos).query_pairs(radius, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    d = pos[j] - pos[i]
    return i, j, d, np.linalg.norm(d, axis=-1)


def avoid_reference(phi, pos):
    """Eq. 5.9 over ordered pairs, as arrays."""
    i, _, d, dist = ordered_pairs(pos, P.avoid_range_m)
    h = repeller(phi[i], bearing(d) + P.pass_bias, dist, P, P.avoid_range_m,
                 angular_half_width(2 * P.body_radius_m, dist))
    return np.bincount(i, weights=h, minlength=len(phi))


def predict_reference(phi, pos, vel):
    """Eq. 5.11 over ordered pairs, as arrays (the repeller at j's predicted position)."""
    i, j, d, _ = ordered_pairs(pos, P.predict_range_m)
    v = vel[j] - vel[i]
    vd, vv = np.einsum("pa,pa->p", v, d), np.einsum("pa,pa->p", v, v)
    k = (vd < 0) & (vv > 1e-12)
    tau = (-vd[k] / vv[k])[:, None]
    miss = np.linalg.norm(d[k] + v[k] * tau, axis=-1)
    ahead = d[k] + vel[j[k]] * tau
    h = repeller(phi[i[k]], bearing(ahead) + P.pass_bias, miss, P, P.predict_range_m)
    return np.bincount(i[k], weights=h, minlength=len(phi))


def test_pair_search_finds_every_pair_once():
    pos, _, _ = crowd()
    pairs = neighbour_pairs(pos, 8.0)
    found = np.sort(np.stack([pairs.a, pairs.b], axis=1), axis=1)
    expected = cKDTree(pos).query_pairs(8.0, output_type="ndarray")
    assert len(found) == len(expected)
    assert set(map(tuple, found.tolist())) == set(map(tuple, np.sort(expected, 1).tolist()))
    far = np.array([[0.0, 0.0], [1e6, -1e6], [1e6 + 3.0, -1e6]])  # a wide, sparse crowd
    assert sorted(map(sorted, zip(*(neighbour_pairs(far, 8.0).a, neighbour_pairs(far, 8.0).b),
                                  strict=True))) == [[1, 2]]


def test_compiled_repellers_equal_the_array_form():
    for seed in range(3):
        pos, phi, vel = crowd(seed=seed)
        pairs = neighbour_pairs(pos, P.predict_range_m)
        h = avoid_avatars(phi, pairs, P)
        assert np.abs(h).max() > 0.1
        assert np.allclose(h, avoid_reference(phi, pos), rtol=0, atol=1e-12)
        h = predict_collisions(phi, vel, pairs, P)
        assert np.abs(h).max() > 0.1
        assert np.allclose(h, predict_reference(phi, pos, vel), rtol=0, atol=1e-12)


def test_compiled_lane_speed_equals_the_array_form():
    pos, phi, _ = crowd(n=900)
    nav = Navigator(phi, np.full((len(pos), 2), np.nan), P)
    pairs = neighbour_pairs(pos, P.predict_range_m)
    nav.speed_scale(pos, pairs)
    i, _, d, dist = ordered_pairs(pos, P.slow_distance_m)
    clear = np.full(len(pos), np.inf)
    np.minimum.at(clear, i, lane_clearance(phi[i], d, 2 * P.body_radius_m))
    assert np.isfinite(clear).sum() > 20 and (nav.speed < 1).any()
    assert np.array_equal(nav.speed, speed_factor(clear, P))


def test_neighbour_list_holds_every_pair_within_the_cut_off_while_the_crowd_moves():
    from synergy_core.crowd.neighbours import NeighbourList

    pos, _, vel = crowd(n=300)
    nl = NeighbourList(P.predict_range_m, skin=0.5, close_radius=2.0)
    dt = 1 / 60
    for _ in range(40):  # 1.5 m/s at most: 0.025 m a step, a search every 10 steps or so
        listed = nl.pairs(pos)
        fresh = neighbour_pairs(pos, P.predict_range_m)
        near = listed.within(P.predict_range_m)
        assert set(zip(*np.sort([near.a, near.b], axis=0).tolist(), strict=True)) == set(
            zip(*np.sort([fresh.a, fresh.b], axis=0).tolist(), strict=True)
        )
        phi = np.full(len(pos), 0.3)
        assert listed.min_distance() == fresh.min_distance()
        close, short = listed.near(2.0).within(2.0), fresh.within(2.0)
        assert len(listed.near(2.0)) < len(listed) and len(close) == len(short)
        assert np.array_equal(
            nearest_in_lane(phi, listed, 2.0, 0.5), nearest_in_lane(phi, fresh, 2.0, 0.5)
        )
        h = predict_collisions(phi, vel, listed, P)
        assert np.allclose(h, predict_collisions(phi, vel, fresh, P), atol=1e-12)
        pos = pos + dt * vel
    assert 2 <= nl.searches <= 8  # searched again only after moving skin / 2
    pos[7] += 0.3  # one avatar jumps more than skin / 2: searched at once
    before = nl.searches
    nl.pairs(pos)
    assert nl.searches == before + 1
    far = np.array([[0.0, 0.0], [8.2, 0.0]])  # within radius + skin only: no pair, no nearest
    assert NeighbourList(8.0, 0.5).pairs(far).min_distance() == np.inf
