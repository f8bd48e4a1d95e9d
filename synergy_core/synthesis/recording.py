"""Record synthesised avatars and export them as BVH and joint-angle CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from synergy_core.atomic import atomic_path
from synergy_core.body.gait import angles_to_motion
from synergy_core.body.motion import Motion
from synergy_core.errors import SynergyError
from synergy_core.io.bvh_writer import write_bvh


class Recording:
    """Frames of selected avatars of an :class:`~synergy_core.synthesis.generator.OnlineGenerator`.

    Call :meth:`capture` after each ``generator.step()``.

    Parameters
    ----------
    generator : OnlineGenerator
    avatars : sequence of int, optional
        Which avatars to keep (default all).
    """

    def __init__(self, generator, avatars=None):
        self.generator = generator
        self.avatars = (
            np.arange(generator.n_avatars) if avatars is None else np.asarray(avatars, np.intp)
        )
        self._times: list[float] = []
        self._angles: list[np.ndarray] = []
        self._roots: list[np.ndarray] = []
        self._headings: list[np.ndarray] = []
        self._scaled: list[np.ndarray] = []
        self._phi: list[np.ndarray] = []

    def capture(self) -> None:
        """Store the generator's current frame (angles, root, heading) of the kept avatars."""
        g = self.generator
        self._times.append(g.time)
        self._angles.append(g.angles[self.avatars].copy())
        self._roots.append(g.root_positions[self.avatars])
        self._headings.append(g.planter.heading[self.avatars].copy())
        k = self.avatars
        self._scaled.append(g.mapping.scaled_state(g.osc[k], g.omega0[k, None]))
        self._phi.append(g.phi[k].copy())

    @property
    def times(self) -> np.ndarray:
        """Frame times, seconds, shape (F,)."""
        return np.asarray(self._times)

    @property
    def angles(self) -> np.ndarray:
        """DOF angles, radians, shape (F, n_kept, D)."""
        return np.asarray(self._angles)

    @property
    def root_positions(self) -> np.ndarray:
        """Root translations, metres, shape (F, n_kept, 3)."""
        return np.asarray(self._roots)

    @property
    def headings(self) -> np.ndarray:
        """Headings, radians, shape (F, n_kept)."""
        return np.asarray(self._headings)

    @property
    def scaled_states(self) -> np.ndarray:
        """Oscillator states in the scaled phase plane, shape (F, n_kept, n_periodic, 2)."""
        return np.asarray(self._scaled)

    @property
    def delay_angles(self) -> np.ndarray:
        """Delay angles phi_ij in use, radians, shape (F, n_kept, D, n_periodic)."""
        return np.asarray(self._phi)

    def table_error(self, every: int = 10) -> float:
        """Largest error of the polar table against the exact SVR evaluator, source units.

        Over every ``every``-th recorded frame of every kept avatar: the states and
        delay angles that occurred.
        """
        z = self.scaled_states[::every].reshape((-1,) + self.scaled_states.shape[2:])
        phi = self.delay_angles[::every].reshape((-1,) + self.delay_angles.shape[2:])
        return self.generator.mapping.table_error(z, phi)

    def motion(self, k: int = 0, name: str = "synthesised") -> Motion:
        """The k-th kept avatar as a :class:`Motion` (root orientation includes the heading)."""
        if not self._times:
            raise SynergyError("nothing recorded yet: call capture() after each step")
        g = self.generator
        return angles_to_motion(
            self.angles[:, k],
            g.skeleton,
            1.0 / g.dt,
            labels=list(g.model.dof_labels),
            root_positions=self.root_positions[:, k],
            headings=self.headings[:, k],
            name=name,
        )


def write_angles_csv(
    path: str | Path, times: np.ndarray, angles: np.ndarray, dof_labels: list[str]
) -> None:
    """Joint angles as CSV, atomically: column ``time_s`` then one column per DOF (radians).

    Parameters
    ----------
    path : path-like
    times : ndarray, shape (F,)
    angles : ndarray, shape (F, D)
    dof_labels : list of str, length D
    """
    angles = np.asarray(angles, dtype=float)
    if angles.shape != (len(times), len(dof_labels)):
        raise SynergyError(
            f"angles must be (F={len(times)}, D={len(dof_labels)}), got {angles.shape}"
        )
    frame = pd.DataFrame(angles, columns=list(dof_labels))
    frame.insert(0, "time_s", np.asarray(times, dtype=float))
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.9g")


def export(recording: Recording, bvh_path: str | Path, csv_path: str | Path, k: int = 0) -> Motion:
    """Write avatar k of a recording as BVH (``synergy_core.io.bvh``) and angle CSV."""
    motion = recording.motion(k, name=Path(bvh_path).stem)
    write_bvh(motion, bvh_path)
    labels = list(recording.generator.model.dof_labels)
    write_angles_csv(csv_path, recording.times, recording.angles[:, k], labels)
    return motion
