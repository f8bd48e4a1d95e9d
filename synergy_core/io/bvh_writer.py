"""Writing BVH files (the conventions of :mod:`synergy_core.io.bvh`, read back exactly).

Joint rotations become intrinsic Euler angles in degrees in each joint's channel order
(``ZXY`` by default), the root's position channels hold its translation; lengths are
scaled to ``units``. The file is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.body.motion import Motion
from synergy_core.body.rotations import matrix_to_euler
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError
from synergy_core.io.bvh import DEFAULT_JOINT_CHANNELS, DEFAULT_ROOT_CHANNELS, UNIT_SCALES


def write_bvh(motion: Motion, path: str | Path, units: str = "m") -> None:
    """Write a motion as a BVH file, atomically.

    The channel layout of ``motion.skeleton.channels`` is kept (a motion read with
    :func:`read_bvh` is written with the layout it was read with). Joints without
    channels (motions built elsewhere) get ``Zrotation Xrotation Yrotation``, the
    root also ``Xposition Yposition Zposition``; position channels are added where
    a joint's translation differs from its rest offset. Numbers are written with
    the shortest exact representation (Python ``repr``), so reading the file back
    reproduces rotations and positions to machine precision. Euler tracks are
    unwrapped over time (no 360-degree jumps) for animation packages.

    Parameters
    ----------
    motion : Motion
    path : path-like
    units : {"m", "cm", "mm", "in"}
        Length unit of the written file (MotionBuilder and many rigs use cm).

    Raises
    ------
    DataFormatError
        When the motion holds NaN or infinite values, a rotation cannot be expressed
        in a joint's rotation channels (fewer than three, or repeated axes), or an end
        site has children.
    """
    path = Path(path)
    if units not in UNIT_SCALES:
        raise DataFormatError(f"{path}: unknown units {units!r}; use m, cm, mm or in")
    scale = 1.0 / UNIT_SCALES[units]
    sk = motion.skeleton
    for what, values in (("rotations", motion.rotations), ("root_positions", motion.root_positions),
                         ("local_translations", motion.local_translations)):
        if values is not None and not np.all(np.isfinite(values)):
            frame = int(np.argwhere(~np.isfinite(values))[0, 0])
            raise DataFormatError(f"{path}: motion {what} are not finite at frame {frame}")
    layout = _channel_layout(motion)
    columns = [_channel_values(motion, j, chans, scale, path) for j, chans in enumerate(layout)]
    lines = ["HIERARCHY"]
    file_order = _write_hierarchy(lines, sk, layout, scale, path)
    data = np.concatenate([columns[j] for j in file_order], axis=1)
    lines += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {1.0 / motion.fps!r}"]
    lines += [" ".join(map(repr, row)) for row in data.tolist()]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8", newline="\n")


def _channel_layout(motion: Motion) -> list[tuple[str, ...]]:
    """The channels written for each joint."""
    sk = motion.skeleton
    eye = np.eye(3)
    layout = []
    local = motion.local_translations
    for j in range(sk.n_joints):
        chans = sk.channels[j]
        if sk.end_site[j]:
            layout.append(())
            continue
        if not chans:
            chans = DEFAULT_ROOT_CHANNELS if j == 0 else DEFAULT_JOINT_CHANNELS
        rotating = not np.allclose(motion.rotations[:, j], eye, rtol=0, atol=1e-12)
        if rotating and not any(c.endswith("rotation") for c in chans):
            chans = chans + DEFAULT_JOINT_CHANNELS
        if j == 0:
            moving = np.any(motion.root_positions != 0)
        else:
            moving = local is not None and np.any(local[:, j] != sk.offsets[j])
        if moving and not any(c.endswith("position") for c in chans):
            chans = ("Xposition", "Yposition", "Zposition") + chans
        layout.append(chans)
    return layout


def _channel_values(motion: Motion, j: int, chans: tuple[str, ...], scale: float, path: Path):
    """Values of joint ``j``'s channels, shape (F, len(chans))."""
    if not chans:
        return np.zeros((motion.n_frames, 0))
    if j == 0:
        translation = motion.root_positions + motion.skeleton.offsets[0]
    elif motion.local_translations is not None:
        translation = motion.local_translations[:, j]
    else:
        translation = np.broadcast_to(motion.skeleton.offsets[j], (motion.n_frames, 3))
    order = "".join(c[0] for c in chans if c.endswith("rotation"))
    name = motion.skeleton.names[j]
    euler = _to_euler(motion.rotations[:, j], order, name, path) if order else None
    out, k = [], 0
    for c in chans:
        if c.endswith("position"):
            out.append(translation[:, "XYZ".index(c[0])] * scale)
        else:
            out.append(euler[:, k])
            k += 1
    return np.stack(out, axis=1)


def _to_euler(R: np.ndarray, order: str, joint: str, path: Path) -> np.ndarray:
    """Euler angles in degrees, continuous over frames, shape (F, len(order))."""
    if len(set(order)) != len(order):
        raise DataFormatError(
            f"{path}: joint {joint!r}: cannot write repeated rotation axes {order!r}"
        )
    full = order + "".join(a for a in "XYZ" if a not in order)
    angles = matrix_to_euler(R, full)
    extra = angles[:, len(order) :]
    if extra.size and np.abs(extra).max() > 1e-9:
        frame = int(np.argmax(np.abs(extra).max(axis=1)))
        raise DataFormatError(
            f"{path}: joint {joint!r}, frame {frame}: rotation has components outside its "
            f"rotation channels {order!r}"
        )
    return np.unwrap(np.rad2deg(angles[:, : len(order)]), period=360.0, axis=0)


def _write_hierarchy(lines: list[str], sk: Skeleton, layout, scale: float, path: Path):
    """Append the HIERARCHY lines; return the joints in the order written.

    The file order is depth-first, children in index order; it equals the index
    order for skeletons read from BVH, not necessarily for others (the frame
    values must follow the file order).
    """
    written: list[int] = []
    children = [[] for _ in range(sk.n_joints)]
    for j in range(1, sk.n_joints):
        children[sk.parents[j]].append(j)
    stack: list[tuple[int, int, bool]] = [(0, 0, False)]
    while stack:
        j, depth, closing = stack.pop()
        pad = "\t" * depth
        if closing:
            lines.append(pad + "}")
            continue
        if sk.end_site[j]:
            if children[j]:
                raise DataFormatError(f"{path}: end site {sk.names[j]!r} has children")
            lines.append(pad + "End Site")
        else:
            if not sk.names[j] or any(ch.isspace() for ch in sk.names[j]):
                raise DataFormatError(f"{path}: joint name {sk.names[j]!r} cannot be used in BVH")
            lines.append(pad + ("ROOT " if j == 0 else "JOINT ") + sk.names[j])
        written.append(j)
        lines.append(pad + "{")
        lines.append(pad + "\tOFFSET " + " ".join(repr(float(v) * scale) for v in sk.offsets[j]))
        if not sk.end_site[j]:
            lines.append(pad + f"\tCHANNELS {len(layout[j])}" + "".join(" " + c for c in layout[j]))
        stack.append((j, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(children[j]))
    return written

