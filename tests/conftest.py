"""Shared fixtures: the real datasets, fetched once per test session (and cached on disk)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def deepmimic():
    from synergy_core.datasets import load_dataset

    return load_dataset("deepmimic")


@pytest.fixture(scope="session")
def walk_take():
    from synergy_core.datasets import load_dataset

    return load_dataset("walk-take", clips=["test"])["test"]


GAIT_CLIPS = [
    "walker/0walk_forward",
    "walker/turn_left0",
    "walker/turn_left1",
    "walker/turn_right0",
    "walker/turn_right1",
    "humanoid3d_walk",
    "humanoid3d_run",
]


@pytest.fixture(scope="session")
def gait_clips(deepmimic):
    return {k: deepmimic[k] for k in GAIT_CLIPS}
