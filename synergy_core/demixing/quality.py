"""Approximation quality of a reconstruction (DESIGN.md 2).

    Q = 1 - ||X - O||_F / ||X||_F        E = 1 - (||X - O||_F / ||X||_F)^2

Both take the data with its row means removed.
"""

from __future__ import annotations

import numpy as np


def relative_error(X: np.ndarray, O: np.ndarray) -> float:
    """``||X - O||_F / ||X||_F`` of the mean-free data ``X`` and approximation ``O``."""
    return float(np.linalg.norm(X - O) / np.linalg.norm(X))


def quality(X: np.ndarray, O: np.ndarray) -> float:
    """Q = 1 - ||X - O||_F / ||X||_F (DESIGN.md 2); 1 is a perfect fit."""
    return 1.0 - relative_error(X, O)


def explained_variance(X: np.ndarray, O: np.ndarray) -> float:
    """E = 1 - (||X - O||_F / ||X||_F)^2, the explained variance (DESIGN.md 2)."""
    return 1.0 - relative_error(X, O) ** 2
