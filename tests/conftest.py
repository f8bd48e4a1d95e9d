"""Shared fixtures: the real datasets, fetched once per test session (and cached on disk)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def deepmimic():
    from synergy_core.io.datasets import load_dataset

    return load_dataset("deepmimic")


@pytest.fixture(scope="session")
def walk_take():
    from synergy_core.io.datasets import load_dataset

    return load_dataset("walk-take", clips=["test"])["test"]




@pytest.fixture(scope="session")
def gait_clips(deepmimic):
    from synergy_core.demixing.learning import DEEPMIMIC_GAIT

    return {k: deepmimic[k] for k in DEEPMIMIC_GAIT}
