"""What is rendered: joint positions of N avatars over F frames, whatever their source.

Sources: a :class:`~synergy_core.body.motion.Motion` (original motion capture or a
synthesised one), several motions side by side, a crowd run file written by
``synergy simulate`` (``run.npz``), a motion file (BVH, DeepMimic) or a dataset clip
``dataset:clip`` such as ``deepmimic:humanoid3d_walk``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synergy_core.body.motion import Motion
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError


@dataclass(frozen=True)
class Figures:
    """Joint trajectories of a group of avatars sharing one rig.

    Parameters
    ----------
    positions : ndarray, shape (F, N, J, 3)
        World joint positions, metres, y up.
    parents : ndarray of int, shape (J,)
        Parent of each joint, -1 for the root.
    names : tuple of str, length J
        Joint names (used for capsule radii and point-light marker rules).
    fps : float
        Frame rate, Hz.
    roles : dict, optional
        The rig's joint map (``Skeleton.roles``), kept for :meth:`skeleton`.
    """

    positions: np.ndarray
    parents: np.ndarray
    names: tuple[str, ...]
    fps: float
    roles: dict | None = None

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, float)
        if pos.ndim != 4 or pos.shape[-1] != 3:
            raise DataFormatError(f"positions must have shape (F, N, J, 3), got {pos.shape}")
        parents = np.asarray(self.parents, int)
        if parents.shape != (pos.shape[2],) or len(self.names) != pos.shape[2]:
            raise DataFormatError(
                f"{pos.shape[2]} joints in positions but {parents.shape[0]} parents and "
                f"{len(self.names)} names"
            )
        if not np.all(np.isfinite(pos)):
            raise DataFormatError("positions contain NaN or infinite values")
        if not self.fps > 0:
            raise DataFormatError(f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "names", tuple(self.names))

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_avatars(self) -> int:
        return self.positions.shape[1]

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    def skeleton(self) -> Skeleton:
        """A skeleton with this rig's names and parents, offsets from the first frame.

        Offsets are in world axes (the first posture taken as the rest pose); enough for
        name-based rules such as point-light marker sets.
        """
        p0 = self.positions[0, 0]
        offsets = np.zeros_like(p0)
        offsets[1:] = p0[1:] - p0[self.parents[1:]]
        offsets[0] = p0[0]
        return Skeleton(self.names, self.parents, offsets, roles=self.roles)

    @classmethod
    def from_motions(cls, motions: list[Motion], spacing_m: float = 0.0) -> Figures:
        """Avatars from motions of the same rig, trimmed to the shortest.

        ``spacing_m`` > 0 places them side by side along x, centred on the origin.
        """
        if not motions:
            raise DataFormatError("no motions to render")
        rig = motions[0].skeleton
        for m in motions[1:]:
            if m.skeleton.names != rig.names:
                raise DataFormatError(f"motion {m.name!r} has another rig than {motions[0].name!r}")
        F = min(m.n_frames for m in motions)
        pos = np.stack([m.positions()[:F] for m in motions], axis=1)
        shift = (np.arange(len(motions)) - (len(motions) - 1) / 2.0) * spacing_m
        pos[..., 0] += shift[None, :, None]
        return cls(pos, rig.parents, rig.names, motions[0].fps, roles=rig.roles)

    @classmethod
    def from_run(cls, path: str | Path) -> Figures:
        """Read a crowd run file (``run.npz`` of ``synergy simulate``), checked on load
        (:func:`stimuli.runfile.read_run`)."""
        from stimuli.runfile import read_run

        run = read_run(path)
        return cls(run["positions"], run["parents"], tuple(run["joint_names"]), run["fps"])

    def resampled(self, fps: float) -> Figures:
        """The same clip at another frame rate, by linear interpolation of positions.

        The new clip covers the same time span ``[0, (F - 1) / self.fps]``.
        """
        if not fps > 0:
            raise DataFormatError(f"fps must be positive, got {fps}")
        if np.isclose(fps, self.fps, rtol=1e-9, atol=0.0):
            return self
        t_end = (self.n_frames - 1) / self.fps
        t = np.arange(int(np.floor(t_end * fps + 1e-9)) + 1) / fps
        x = t * self.fps
        i0 = np.clip(np.floor(x).astype(int), 0, max(self.n_frames - 2, 0))
        frac = (x - i0)[:, None, None, None]
        i1 = np.minimum(i0 + 1, self.n_frames - 1)
        pos = (1.0 - frac) * self.positions[i0] + frac * self.positions[i1]
        return Figures(pos, self.parents, self.names, fps, roles=self.roles)

    def period_frames(self) -> int:
        """Frames per cycle of a cyclic clip: F, or F - 1 when the last frame repeats the
        first (the rule of :mod:`synergy_core.body.gait`, on root-relative joint positions)."""
        rel = self.positions - self.positions[:, :, :1]
        steps = np.abs(np.diff(rel, axis=0)).max(axis=(2, 3))  # (F - 1, N)
        closing = np.abs(rel[-1] - rel[0]).max(axis=(1, 2))
        repeats = np.all(closing < 0.5 * np.median(steps, axis=0))
        return self.n_frames - 1 if repeats else self.n_frames

    def repeated(self, n_frames: int) -> Figures:
        """Loop a cyclic clip (one gait cycle) to ``n_frames`` frames, or trim it.

        Each repetition continues where the previous one ended: it is turned about the
        vertical by the clip's change of heading per cycle (from the line through the
        hips) and moved by its root displacement per cycle, so a straight or a turning
        cycle becomes continuous straight or circular walking.
        """
        F = self.n_frames
        if n_frames <= F:
            return Figures(self.positions[:n_frames], self.parents, self.names, self.fps,
                           roles=self.roles)
        if F < 3:
            raise DataFormatError(f"a clip of {F} frames cannot be looped")
        from synergy_core.body.anatomy import require_joints

        hips = require_joints(
            self.skeleton(), {"left": ("hip", "left"), "right": ("hip", "right")}, "looping"
        )
        period = self.period_frames()
        scale = period / (F - 1)  # the clip's last frame is (F - 1) / period of a cycle
        root0 = self.positions[0, :, 0]  # (N, 3)
        step = (self.positions[-1, :, 0] - root0) * scale
        step[:, 1] = 0.0
        across = self.positions[:, :, hips["left"]] - self.positions[:, :, hips["right"]]
        yaw = np.arctan2(across[..., 0], across[..., 2])  # (F, N), about +y
        turn = np.angle(np.exp(1j * (yaw[-1] - yaw[0]))) * scale  # (N,) per cycle
        n_cycles = -(-n_frames // period)
        angle = np.arange(n_cycles)[:, None] * turn[None]  # (C, N)
        c, s = np.cos(angle), np.sin(angle)
        R = np.zeros(angle.shape + (3, 3))
        R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
        moves = np.einsum("cnij,nj->cni", R, step)
        origin = root0 + np.concatenate([np.zeros((1,) + step.shape), np.cumsum(moves, 0)[:-1]])
        cycle, k = np.divmod(np.arange(n_frames), period)
        local = self.positions[k] - root0[None, :, None, :]  # (T, N, J, 3)
        pos = np.einsum("tnij,tnkj->tnki", R[cycle], local) + origin[cycle][:, :, None, :]
        return Figures(pos, self.parents, self.names, self.fps, roles=self.roles)


def load_figures(spec: str | Path, joint_map: dict | None = None) -> Figures:
    """Figures from a run file, a motion file or ``dataset:clip``.

    Parameters
    ----------
    spec : str or path
        ``run.npz`` (crowd run), ``*.bvh`` / DeepMimic ``*.txt`` (one motion),
        ``*.bml`` (a Fourier walker of ``--fourier-out``), a body-frame motion ``*.npz``
        (:mod:`synergy_core.io.bodies_npz`), or ``dataset:clip`` (e.g.
        ``deepmimic:humanoid3d_walk``).
        A motion file may also be ``*.amc`` (beside its ``*.asf``) or a Plug-in Gait
        ``*.c3d``.
    joint_map : dict, optional
        Role -> joint name overrides of the motion's joint map
        (:func:`synergy_core.body.jointmap.load_joint_map`).
    """
    text = str(spec)
    path = Path(text)
    if path.suffix.lower() == ".npz":
        from synergy_core.io.bodies_npz import is_body_npz

        if not is_body_npz(path):  # a crowd run; a body-frame motion file is read below
            return Figures.from_run(path)
    if path.suffix.lower() == ".bml":  # a Fourier walker (stimuli.fourier), one period
        from stimuli.fourier import figures_of, read_fourier

        return figures_of(read_fourier(path))
    if path.is_file():
        from synergy_core.io.datasets import load_motions

        return Figures.from_motions(list(load_motions(path, joint_map).values()))
    if ":" in text:
        from synergy_core.io.datasets import load_dataset

        dataset, clip = text.split(":", 1)
        clips = load_dataset(dataset)
        if clip not in clips:
            raise DataFormatError(
                f"{text}: dataset {dataset!r} has no clip {clip!r}; clips: {', '.join(clips)}"
            )
        from synergy_core.body.jointmap import attach_roles

        return Figures.from_motions([attach_roles(clips[clip], joint_map)])
    raise DataFormatError(
        f"{text}: neither a file nor dataset:clip (e.g. deepmimic:humanoid3d_walk)"
    )
