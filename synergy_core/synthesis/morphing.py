"""Style morphing and speed control (thesis 5.4-5.6, 5.12; DESIGN.md 3).

Means ``m``, weights ``w`` and ambiguity-corrected delays ``tau~`` of two styles are
interpolated linearly with a morph weight ``eta in [0, 1]`` that may change every
frame (5.4); the gait frequency follows by interpolating ``omega0`` (5.5), i.e. the
reciprocal of the cycle period. Everything is vectorised over avatars.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.errors import SynergyError


class MorphError(SynergyError, ValueError):
    """A morph weight, style name or schedule that cannot be used."""


@dataclass
class StyleParameters:
    """Mixture-model parameters of N avatars (4.1).

    Attributes
    ----------
    means : ndarray, shape (N, D)
        Mean joint angles, radians.
    weights : ndarray, shape (N, D, n)
    delays : ndarray, shape (N, D, n)
        Delays in samples of T.
    frequency : ndarray, shape (N,)
        Gait-cycle frequency, 1 / period, Hz.
    """

    means: np.ndarray
    weights: np.ndarray
    delays: np.ndarray
    frequency: np.ndarray


def blend_styles(
    model, style_a: np.ndarray, style_b: np.ndarray, eta: np.ndarray
) -> StyleParameters:
    """Interpolate two styles of a SynergyModel per avatar (5.4, 5.5).

    ``p(eta) = (1 - eta) p_a + eta p_b`` for ``m``, ``w``, ``tau~`` and the gait
    frequency ``1 / period_s``.

    Parameters
    ----------
    model : SynergyModel
    style_a, style_b : ndarray of int, shape (N,)
        Style indices.
    eta : ndarray, shape (N,)
        Morph weights in [0, 1].
    """
    eta = np.asarray(eta, dtype=float)
    if np.any((eta < 0) | (eta > 1)) or not np.all(np.isfinite(eta)):
        raise MorphError(
            f"morph weight eta must lie in [0, 1], got values in [{eta.min()}, {eta.max()}]"
        )
    a = np.asarray(style_a, dtype=np.intp)
    b = np.asarray(style_b, dtype=np.intp)
    e1 = eta[:, None]
    e2 = eta[:, None, None]
    freq = 1.0 / np.asarray(model.period_s, dtype=float)
    return StyleParameters(
        means=(1 - e1) * model.means[a] + e1 * model.means[b],
        weights=(1 - e2) * model.weights[a] + e2 * model.weights[b],
        delays=(1 - e2) * model.delays[a] + e2 * model.delays[b],
        frequency=(1 - eta) * freq[a] + eta * freq[b],
    )


def smoothstep(x: np.ndarray | float) -> np.ndarray:
    """``3 x^2 - 2 x^3`` on [0, 1] (clipped): a morph ramp with zero slope at both ends."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def distance_eta(distance: np.ndarray, gamma: float) -> np.ndarray:
    """Sigmoid morph weight for distance control, ``1 / (1 + exp(-gamma d))`` (5.6).

    Parameters
    ----------
    distance : ndarray
        Signed distance, metres.
    gamma : float
        Steepness, 1/m.
    """
    return 0.5 * (1.0 + np.tanh(0.5 * gamma * np.asarray(distance, dtype=float)))


def turning_eta(turn_rate: np.ndarray, max_turn_rate: float) -> np.ndarray:
    """Morph weight of the curved-walking style, ``|dphi/dt| / max rate`` clipped to 1 (5.12)."""
    if not max_turn_rate > 0:
        raise MorphError(f"max_turn_rate must be positive, got {max_turn_rate}")
    return np.clip(np.abs(np.asarray(turn_rate, dtype=float)) / max_turn_rate, 0.0, 1.0)


@dataclass(frozen=True)
class StyleSchedule:
    """A style time line: hold or morph between key styles.

    Between key k and k + 1 the avatar morphs from ``styles[k]`` to ``styles[k+1]``
    with ``eta = smoothstep((t - times[k]) / (times[k+1] - times[k]))``; equal
    neighbouring styles hold.

    Attributes
    ----------
    times : tuple of float
        Increasing key times, seconds, starting at 0.
    styles : tuple of str
        Style at each key.
    """

    times: tuple[float, ...]
    styles: tuple[str, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        if len(t) != len(self.styles) or len(t) < 1:
            raise MorphError("a style schedule needs one style per key time (at least one key)")
        if t[0] != 0 or np.any(np.diff(t) <= 0):
            raise MorphError(f"key times must start at 0 and increase, got {list(self.times)}")

    def at(self, t: float) -> tuple[str, str, float]:
        """``(style_a, style_b, eta)`` at time ``t`` seconds."""
        times = self.times
        k = int(np.searchsorted(times, t, side="right")) - 1
        if k >= len(times) - 1:
            return self.styles[-1], self.styles[-1], 0.0
        k = max(k, 0)
        x = (t - times[k]) / (times[k + 1] - times[k])
        return self.styles[k], self.styles[k + 1], float(smoothstep(x))
