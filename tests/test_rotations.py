import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synergy_core.body import rotations as rot


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_rotvec_matrix_agrees_with_scipy(rng):
    v = rng.normal(size=(500, 3)) * 2
    np.testing.assert_allclose(
        rot.rotvec_to_matrix(v), Rotation.from_rotvec(v).as_matrix(), atol=1e-12
    )


def test_rotvec_round_trip_including_zero_and_pi(rng):
    v = np.concatenate(
        [rng.normal(size=(200, 3)), [[0, 0, 0], [1e-10, 0, 0], [0, np.pi - 1e-9, 0]]]
    )
    R = rot.rotvec_to_matrix(v)
    np.testing.assert_allclose(rot.rotvec_to_matrix(rot.matrix_to_rotvec(R)), R, atol=1e-12)


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "ZYX", "YXZ", "YZX", "XZY"])
def test_euler_is_intrinsic_and_invertible(order, rng):
    a = rng.uniform(-1.5, 1.5, size=(300, 3))
    M = rot.euler_to_matrix(a, order)
    np.testing.assert_allclose(M, Rotation.from_euler(order, a).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_euler(M, order), a, atol=1e-10)


def test_quaternion_scalar_first(rng):
    q = rng.normal(size=(100, 4))
    expect = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(rot.quat_to_matrix(q), expect, atol=1e-12)
    back = rot.matrix_to_quat(expect)
    np.testing.assert_allclose(rot.quat_to_matrix(back), expect, atol=1e-12)


def test_unwrap_removes_2pi_flips():
    # a rotation about z sweeping through pi: matrix_to_rotvec flips sign at pi
    theta = np.linspace(0, 3 * np.pi, 200)
    v = np.zeros((200, 3))
    v[:, 2] = theta
    wrapped = rot.matrix_to_rotvec(rot.rotvec_to_matrix(v))
    assert np.max(np.abs(np.diff(wrapped[:, 2]))) > np.pi  # the flip is there
    unwrapped = rot.unwrap_rotvec(wrapped)
    np.testing.assert_allclose(unwrapped[:, 2], theta, atol=1e-9)
    np.testing.assert_allclose(rot.rotvec_to_matrix(unwrapped), rot.rotvec_to_matrix(v), atol=1e-12)
