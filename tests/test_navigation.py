"""Navigation dynamics (thesis 5.7-5.11): signs, cut-offs, neighbour search, walks."""

import numpy as np
import pytest
from scipy.spatial.distance import pdist, squareform

from synergy_core.crowd.navigation import (
    NavigationParams,
    bearing,
    goal_term,
    heading_vector,
    neighbour_pairs,
    predict_collisions,
    repeller,
    turn_morph,
    wrap_angle,
)
from synergy_core.crowd.navigator import Navigator
from synergy_core.crowd.obstacles import Columns
from synergy_core.errors import ConfigError

P = NavigationParams()


def test_heading_and_bearing_are_inverse():
    phi = np.linspace(-3.0, 3.0, 13)
    assert np.allclose(bearing(heading_vector(phi)), phi)
    # phi = 0 walks along +x, phi = pi/2 along -z (yaw about +y, as gait.heading)
    assert np.allclose(heading_vector([0.0, np.pi / 2]), [[1, 0], [0, -1]], atol=1e-12)


def test_goal_term_turns_towards_the_goal():
    pos = np.zeros((3, 2))
    goals = np.array([[1.0, -1.0], [1.0, 1.0], [np.nan, np.nan]])
    h = goal_term(np.zeros(3), pos, goals)
    assert h[0] > 0 and h[1] < 0 and h[2] == 0  # goal to the left (-z): turn left
    assert np.isclose(h[0], np.sin(np.pi / 4))


def test_repeller_pushes_away_and_is_cut_off():
    phi = np.zeros(5)
    obstacle = np.array([0.3, -0.3, 0.3, np.pi / 2 + 0.01, 0.3])
    dist = np.array([1.0, 1.0, 4.5, 1.0, 1.0])
    h = repeller(phi, obstacle, dist, P, P.avoid_range_m)
    assert h[0] < 0 < h[1]  # obstacle on the left turns right and vice versa
    assert h[2] == 0 and h[3] == 0  # beyond 4 m, or behind the avatar
    expected = -np.sin(0.3) * np.exp(-(0.3**2) / (2 * P.sigma_phi**2)) * np.exp(-1 / (2 * 1.5**2))
    assert np.isclose(h[0], expected)
    assert np.isclose(wrap_angle(2 * np.pi + 0.1), 0.1)


def test_neighbour_pairs_match_brute_force():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-20, 20, size=(300, 2))
    pairs = neighbour_pairs(pts, 8.0)
    d = squareform(pdist(pts))
    np.fill_diagonal(d, np.inf)
    expected = set(zip(*np.nonzero(d <= 8.0), strict=True))
    assert set(zip(pairs.i.tolist(), pairs.j.tolist(), strict=True)) == expected
    assert np.allclose(pairs.dist, d[pairs.i, pairs.j])
    assert np.allclose(pairs.d, pts[pairs.j] - pts[pairs.i])
    near = pairs.within(4.0)
    assert len(near.i) == np.count_nonzero(d <= 4.0) and np.all(near.dist <= 4.0)


def test_predictive_term_only_for_approaching_pairs():
    pos = np.array([[0.0, 0.0], [6.0, -0.5]])
    phi = np.array([0.0, np.pi])
    approach = heading_vector(phi)  # walking towards each other
    pairs = neighbour_pairs(pos, 8.0)
    h = predict_collisions(phi, approach, pairs, P)
    assert h[0] < 0  # the other comes up on the left: turn right, early (6 m away)
    recede = -approach
    assert np.all(predict_collisions(phi, recede, pairs, P) == 0)


def test_turn_morph_is_proportional_and_saturates():
    eta, left = turn_morph(np.array([0.0, 0.5, -1.0, 9.0]), 1.0)
    assert np.allclose(eta, [0.0, 0.5, 1.0, 1.0])
    assert left.tolist() == [False, True, False, True]


def test_bad_params_name_the_key():
    with pytest.raises(ConfigError, match="navigation.sigma_d"):
        NavigationParams(sigma_d=-1.0)
    with pytest.raises(ConfigError, match="slow_distance_m"):
        NavigationParams(stop_distance_m=3.0, slow_distance_m=2.0)


def walk(start, goals, columns=None, seconds=40.0, dt=1 / 60, speed=1.2):
    """Walk avatars with the navigator; return the minimum pair distance,
    minimum column-surface distance and the reached flags."""
    pos = np.array(start, float)
    nav = Navigator(bearing(goals - pos), goals, P, columns)
    vel = np.zeros_like(pos)
    d_min, c_min = np.inf, np.inf
    for _ in range(int(seconds / dt)):
        pairs = neighbour_pairs(pos, P.predict_range_m)
        nav.step(pos, vel, dt, 1.1, pairs)
        vel = nav.velocities(pos, speed, pairs)
        pos = pos + dt * vel
        if len(pos) > 1:
            d_min = min(d_min, pdist(pos).min())
        if columns is not None:
            c_min = min(c_min, columns.surface_distance(pos).min())
    return d_min, c_min, nav.reached(pos)


def test_head_on_groups_pass_without_contact_and_arrive():
    x = np.array([-1.5, 0.0, 1.5])
    a = np.stack([x, np.full(3, -8.0)], 1)
    b = np.stack([x + 0.01, np.full(3, 8.0)], 1)  # exactly head-on lanes
    start = np.concatenate([a, b])
    goals = np.concatenate([b + [0, 2], a - [0, 2]])
    d_min, _, reached = walk(start, goals, seconds=30.0)
    assert reached.all()
    assert d_min > 2 * P.body_radius_m


def test_goal_behind_a_column_is_reached_around_it():
    columns = Columns(np.array([[0.0, 0.0]]), 0.5)
    d_min, c_min, reached = walk([[0.0, -5.0]], np.array([[0.0, 5.0]]), columns, seconds=20.0)
    assert reached.all()
    assert c_min > P.body_radius_m  # the footprint never touches the column
