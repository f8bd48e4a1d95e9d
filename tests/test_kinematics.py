"""Angles -> rotations -> angles and forward kinematics on the long BVH takes."""

import numpy as np
import pytest

from synergy_core.body.kinematics import angles_to_rotations, forward_kinematics
from synergy_core.body.motion import Motion
from synergy_core.io.datasets import load_dataset


@pytest.fixture(scope="module")
def takes():
    return load_dataset("walk-take")


@pytest.mark.parametrize("clip", ["test", "test2", "test3"])
def test_round_trip_on_every_take(takes, clip):
    m = takes[clip]
    angles = m.angles()
    assert np.max(np.linalg.norm(np.diff(angles, axis=0), axis=-1)) < np.pi  # no 2*pi flips
    np.testing.assert_allclose(angles_to_rotations(angles), m.rotations, atol=1e-9)
    back = Motion.from_angles(m.skeleton, m.fps, m.root_positions, angles,
                              local_translations=m.local_translations)
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-9)


def test_fk_over_a_leading_axis_of_avatars(takes):
    """Avatar 1 plays the frames backwards, one metre to the side: same positions, moved."""
    m = takes["test"].slice(0, 50)
    rot = np.stack([m.rotations, m.rotations[::-1]])
    root = np.stack([m.root_positions, m.root_positions[::-1] + [1.0, 0.0, 0.0]])
    both = forward_kinematics(m.skeleton, root, rot)
    assert both.shape == (2, 50, m.skeleton.n_joints, 3)
    np.testing.assert_allclose(both[0], m.positions(), atol=1e-12)
    np.testing.assert_allclose(both[1], m.positions()[::-1] + [1.0, 0.0, 0.0], atol=1e-12)
