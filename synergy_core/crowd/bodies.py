"""Bodies of a crowd that replays recorded gait cycles (the ``replay`` body).

:class:`CycleLibrary` holds the mean gait cycle of each style (DESIGN.md 1) and poses
avatars at their oscillator phase with the style weights of a morph (DESIGN.md 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from synergy_core.body.gait import CycleSet
from synergy_core.body.kinematics import angles_to_rotations, forward_kinematics
from synergy_core.body.rotations import axis_angle_matrix
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import ConfigError


@dataclass(frozen=True)
class CycleLibrary:
    """Mean gait cycle of each style of one rig, sampled at an oscillator phase.

    Parameters
    ----------
    styles : list of str, length S
    cycles : ndarray, shape (S, T, D)
        Mean DOF angles over one gait cycle per style, radians.
    period_s : ndarray, shape (S,)
        Mean gait-cycle period per style, seconds.
    speed_m_s : ndarray, shape (S,)
        Mean walking speed per style, m/s.
    dof_labels : list of str, length D
        ``"joint.x|y|z"`` (see :func:`synergy_core.body.gait.dof_labels`).
    skeleton : Skeleton
    """

    styles: list[str]
    cycles: np.ndarray
    period_s: np.ndarray
    speed_m_s: np.ndarray
    dof_labels: list[str]
    skeleton: Skeleton
    _joint: np.ndarray = field(init=False, repr=False)
    _axis: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        S, _, D = self.cycles.shape
        if len(self.styles) != S or self.period_s.shape != (S,) or self.speed_m_s.shape != (S,):
            raise ConfigError("CycleLibrary: styles, cycles, period_s, speed_m_s disagree on S")
        if len(self.dof_labels) != D:
            raise ConfigError("CycleLibrary: dof_labels must have one label per DOF")
        joint = [self.skeleton.index(lab.rsplit(".", 1)[0]) for lab in self.dof_labels]
        axis = ["xyz".index(lab.rsplit(".", 1)[1]) for lab in self.dof_labels]
        object.__setattr__(self, "_joint", np.asarray(joint, dtype=int))
        object.__setattr__(self, "_axis", np.asarray(axis, dtype=int))

    @classmethod
    def from_cycle_set(cls, cycles: CycleSet) -> CycleLibrary:
        """Average the cycles of each style of a :class:`~synergy_core.body.gait.CycleSet`."""
        styles, means = cycles.style_means()
        table = cycles.table.groupby("style", sort=False)[["period_s", "speed_m_s"]].mean()
        return cls(
            styles=styles,
            cycles=means,
            period_s=table.loc[styles, "period_s"].to_numpy(float),
            speed_m_s=table.loc[styles, "speed_m_s"].to_numpy(float),
            dof_labels=list(cycles.dof_labels),
            skeleton=cycles.skeleton,
        )

    def style_index(self, name: str, where: str = "style") -> int:
        """Index of style ``name``; the error names ``where`` and lists the styles."""
        if name not in self.styles:
            raise ConfigError(f"{where}: unknown style {name!r}; available: {self.styles}")
        return self.styles.index(name)

    def angles(self, phase: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Style-weighted DOF angles at gait phases.

        Parameters
        ----------
        phase : ndarray, shape (N,)
            Gait phase, radians (0 is the first sample of the cycles).
        weights : ndarray, shape (N, S)
            Morph weights over the styles, rows summing to 1.

        Returns
        -------
        ndarray, shape (N, D), radians
        """
        T = self.cycles.shape[1]
        u = (np.asarray(phase) % (2 * np.pi)) / (2 * np.pi) * T
        i0 = np.floor(u).astype(int) % T
        frac = (u - np.floor(u))[None, :, None]
        sample = (1 - frac) * self.cycles[:, i0] + frac * self.cycles[:, (i0 + 1) % T]
        return np.einsum("ns,snd->nd", weights, sample)

    def positions(self, dof: np.ndarray, floor: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """World joint positions of N avatars by forward kinematics.

        Parameters
        ----------
        dof : ndarray, shape (N, D)
            DOF angles, radians (root orientation without heading).
        floor : ndarray, shape (N, 2)
            Root position on the floor ``(x, z)``, metres.
        heading : ndarray, shape (N,)
            Yaw about +y, radians (:mod:`synergy_core.crowd.navigation` convention).

        Returns
        -------
        ndarray, shape (N, J, 3)
            Metres; each avatar is lifted so that its lowest joint is on the floor.
        """
        n = len(dof)
        angles = np.zeros((n, self.skeleton.n_joints, 3))
        angles[:, self._joint, self._axis] = dof
        rot = angles_to_rotations(angles)
        rot[:, self.skeleton.end_site] = np.eye(3)
        rot[:, 0] = axis_angle_matrix("Y", heading) @ rot[:, 0]
        root = np.stack([floor[:, 0], np.zeros(n), floor[:, 1]], axis=-1)
        pos = forward_kinematics(self.skeleton, root - self.skeleton.offsets[0], rot)
        pos[..., 1] -= pos[..., 1].min(axis=-1, keepdims=True)
        return pos
