import json

import numpy as np
import pytest

from synergy_core.body.kinematics import angles_to_rotations, forward_kinematics
from synergy_core.body.motion import Motion
from synergy_core.errors import DataFormatError
from synergy_core.io.deepmimic import read_deepmimic


def test_every_clip_loads(deepmimic):
    assert len(deepmimic) == 20
    for name, m in deepmimic.items():
        assert m.n_frames > 10, name
        assert m.fps in (16, 24, 30, 60), (name, m.fps)
        assert np.all(np.isfinite(m.rotations)), name
        assert m.provenance["dataset"] == "deepmimic"
        # rotations are proper: R R^T = I, det = 1
        R = m.rotations
        np.testing.assert_allclose(
            R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9
        )


def test_standing_height_and_feet_on_floor(deepmimic):
    m = deepmimic["walker/0walk_forward"]
    p = m.positions()
    s = m.skeleton
    head = p[:, s.index("head"), 1]
    assert 1.4 < head.mean() < 1.7
    for foot in ("left_heel", "right_heel", "left_toe", "right_toe"):
        assert -0.03 < p[:, s.index(foot), 1].min() < 0.03, foot


def test_angles_round_trip_and_fk_on_every_clip(deepmimic):
    for name, m in deepmimic.items():
        angles = m.angles()
        R = angles_to_rotations(angles)
        np.testing.assert_allclose(R, m.rotations, atol=1e-9, err_msg=name)
        back = Motion.from_angles(m.skeleton, m.fps, m.root_positions, angles)
        np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-9, err_msg=name)


@pytest.mark.parametrize("clip", ["walker/0walk_forward", "walker/turn_right0", "humanoid3d_run"])
def test_angle_tracks_are_continuous(deepmimic, clip):
    """No 2*pi flips: consecutive rotation vectors differ by about the frame's rotation."""
    angles = deepmimic[clip].angles()
    assert np.max(np.linalg.norm(np.diff(angles, axis=0), axis=-1)) < 1.0


def test_fk_vectorised_over_avatars(deepmimic):
    a, b = deepmimic["walker/0walk_forward"], deepmimic["walker/turn_left0"]
    both = forward_kinematics(
        a.skeleton,
        np.stack([a.root_positions, b.root_positions]),
        np.stack([a.rotations, b.rotations]),
    )
    np.testing.assert_allclose(both[0], a.positions(), atol=1e-12)
    np.testing.assert_allclose(both[1], b.positions(), atol=1e-12)


def test_fk_against_direct_chain(deepmimic):
    """Left wrist by explicit composition of the chain root-chest-shoulder-elbow."""
    m = deepmimic["humanoid3d_punch"]
    s = m.skeleton
    chain = ["root", "chest", "left_shoulder", "left_elbow", "left_wrist"]
    f = 17
    R = np.eye(3)
    p = m.root_positions[f].copy()
    for name in chain:
        j = s.index(name)
        p = p + R @ s.offsets[j]
        R = R @ m.rotations[f, j]
    np.testing.assert_allclose(m.positions()[f, s.index("left_wrist")], p, atol=1e-12)


def _write(tmp_path, doc):
    path = tmp_path / "clip.txt"
    path.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return path


def test_bad_files_name_file_and_frame(tmp_path, deepmimic):
    good = [
        [
            1 / 30,
            0,
            0.85,
            0,
            1,
            0,
            0,
            0,
            *([1, 0, 0, 0] * 3),
            0.1,
            *([1, 0, 0, 0] * 2),
            0.2,
            *([1, 0, 0, 0]),
            0.1,
            *([1, 0, 0, 0] * 2),
            0.2,
        ]
    ] * 3
    assert len(good[0]) == 44
    read_deepmimic(_write(tmp_path, {"Frames": good}))
    with pytest.raises(DataFormatError, match=r"clip\.txt: frame 1 has 43 values"):
        read_deepmimic(_write(tmp_path, {"Frames": [good[0], good[0][:-1], good[0]]}))
    with pytest.raises(DataFormatError, match="clip.txt: not a DeepMimic"):
        read_deepmimic(_write(tmp_path, '{"Frames": [[1, 2'))
    with pytest.raises(DataFormatError, match="no 'Frames'"):
        read_deepmimic(_write(tmp_path, {"frames": good}))
    bad = [list(good[0]) for _ in range(3)]
    bad[2][9] = float("nan")
    with pytest.raises(DataFormatError, match="frame 2 value 9 is not finite"):
        read_deepmimic(_write(tmp_path, {"Frames": bad}))
    zero = [list(good[0]) for _ in range(3)]
    zero[1][8:12] = [0, 0, 0, 0]
    with pytest.raises(DataFormatError, match="frame 1: zero quaternion for chest"):
        read_deepmimic(_write(tmp_path, {"Frames": zero}))
