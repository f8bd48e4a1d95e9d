"""Acclaim ASF/AMC motion capture (the CMU database's format): skeleton + motion.

An ASF file describes the skeleton: ``:units`` (``length`` multiplier, ``angle`` deg or
rad), the ``:root`` (``order`` of its six AMC values, ``axis`` order, rest ``position``
and ``orientation``), one ``begin ... end`` block per bone under ``:bonedata`` (``name``,
unit ``direction`` and ``length`` in the rest pose, ``axis ax ay az ORDER`` giving the
bone's local frame C, ``dof`` such as ``rx ry rz``) and the ``:hierarchy`` (parent then
children, one line each). An AMC file lists, per frame, the frame number and one line
per bone: its name and the values of its ``dof`` in the order the ASF lists them, in
degrees unless the file says ``:RADIANS``.

Conventions (as in the CMU reference viewer): Euler angles are applied in the order
listed, the first innermost (``XYZ`` or ``rx ry rz``: ``R = Rz @ Ry @ Rx``). A bone's
world rotation is ``R_parent @ C @ M @ C^-1`` with M the AMC rotation, so the local
rotation of its joint in the rest frame is ``C M C^-1``. Joints sit at the start of each
bone (where its rotation acts); a bone with no children ends in an end site
``<bone>_end``. Lengths: the CMU files say ``length 0.45``: file units are inches times
0.45, so metres are ``value / 0.45 * 0.0254``; ``units="auto"`` uses that rule when it
gives a human-sized skeleton and otherwise the BVH rule (longest root-to-leaf chain
about 1 m, :func:`synergy_core.io.bvh.detect_units`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synergy_core.body.motion import Motion
from synergy_core.body.rotations import euler_to_matrix
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError
from synergy_core.io.given import given_units
from synergy_core.io.plausible import MAX_ANGLE_DEG, MAX_EXTENT_M, check_angles, check_positions
from synergy_core.io.syntax import MAX_DEPTH, check_motion_size, decimal, read_bytes, whole

INCH_M = 0.0254
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": INCH_M, "inch": INCH_M}
_HUMAN_CHAIN_M = (0.4, 2.5)  # longest root-to-leaf chain of a human rig, metres
#: Most bones an ASF file may have (the CMU skeleton has 30).
MAX_BONES = 10_000
#: Accepted ``:units length`` multipliers and bone lengths, in file units.
LENGTH_RANGE = (1e-6, 1e6)
_ROOT_CHANNELS = ("TX", "TY", "TZ", "RX", "RY", "RZ")
_DOFS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
# keys of each section (ASF 1.10); others are refused, not ignored
_KEYS = {
    ":units": ("mass", "length", "angle"),
    ":root": ("order", "axis", "position", "orientation"),
    ":bonedata": ("begin", "end", "id", "name", "direction", "length", "axis", "dof", "limits",
                  "bodymass", "cofmass"),
}


@dataclass
class _Bone:
    name: str
    line: int
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis_order: str = "XYZ"
    dof: tuple[str, ...] = ()
    parent: str | None = None


@dataclass
class AsfSkeleton:
    """What an ASF file says: bones in file order, the root and the units."""

    bones: dict[str, _Bone]
    root_order: tuple[str, ...]
    root_axis: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    length_unit: float
    degrees: bool
    children: dict[str, list[str]]


def _read_text(path: Path) -> list[str]:
    return read_bytes(path).decode("utf-8", errors="replace").splitlines()


def _floats(path: Path, line: int, words: list[str], n: int, what: str,
            special: bool = False) -> np.ndarray:  # fmt: skip
    """The first ``n`` words as decimal numbers (finite unless ``special``: AMC values,
    whose ``nan`` the plausibility check refuses or repairs)."""
    values = [decimal(w, special) for w in words[:n]]
    if len(values) != n or None in values:
        shown = " ".join(words)[:80]
        raise DataFormatError(f"{path}:{line}: {what}: expected {n} numbers, got {shown!r}")
    out = np.array(values, dtype=float)
    if not special and not np.all(np.isfinite(out)):
        raise DataFormatError(f"{path}:{line}: {what}: expected {n} finite numbers, got {words}")
    return out


def _in_range(path: Path, line: int, value: float, what: str,
              bounds: tuple[float, float] = LENGTH_RANGE) -> float:  # fmt: skip
    if not bounds[0] <= value <= bounds[1]:
        raise DataFormatError(
            f"{path}:{line}: {what} is {value:g}; accepted: {bounds[0]:g} to {bounds[1]:g}"
        )
    return value


def _angles(path: Path, line: int, words: list[str], what: str) -> np.ndarray:
    values = _floats(path, line, words, 3, what)
    if np.abs(values).max() > MAX_ANGLE_DEG:
        raise DataFormatError(f"{path}:{line}: {what}: angles beyond {MAX_ANGLE_DEG:g}: {words}")
    return values


def _order(path: Path, line: int, text: str) -> str:
    order = text.upper()
    if len(order) != 3 or set(order) != set("XYZ"):
        raise DataFormatError(f"{path}:{line}: axis order {text!r} is not a permutation of XYZ")
    return order


def read_asf(path: str | Path) -> AsfSkeleton:
    """Parse an ASF skeleton file.

    Raises
    ------
    DataFormatError
        Naming the file and line of anything malformed.
    """
    path = Path(path)
    lines = _read_text(path)
    section = ""
    bones: dict[str, _Bone] = {}
    bone: _Bone | None = None
    root = {"order": ("TX", "TY", "TZ", "RX", "RY", "RZ"), "axis": "XYZ",
            "position": np.zeros(3), "orientation": np.zeros(3)}
    length_unit, degrees = 1.0, True
    hierarchy: list[tuple[int, list[str]]] = []
    for n, raw in enumerate(lines, start=1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        words = text.split()
        key = words[0].lower()
        if key.startswith(":"):
            section = key
            continue
        known = _KEYS.get(section)
        if known is not None and key not in known and not key.startswith("("):
            raise DataFormatError(f"{path}:{n}: unknown key {words[0][:40]!r} in {section} "
                                  f"(known: {', '.join(known)})")  # fmt: skip
        if section == ":units":
            if key == "length":
                length_unit = _in_range(path, n, float(_floats(path, n, words[1:], 1,
                                        "units length")[0]), "units length")  # fmt: skip
            elif key == "angle":
                if words[1:2] and words[1].lower().startswith("rad"):
                    degrees = False
                elif not (words[1:2] and words[1].lower().startswith("deg")):
                    raise DataFormatError(f"{path}:{n}: units angle must be deg or rad")
        elif section == ":root":
            if key == "order":
                root["order"] = tuple(w.upper() for w in words[1:])
                bad = [w for w in root["order"] if w not in _ROOT_CHANNELS]
                if bad or len(set(root["order"])) != len(root["order"]):
                    shown = " ".join(words[1:])[:80]
                    raise DataFormatError(f"{path}:{n}: root order {shown!r}: expected "
                                          f"distinct {', '.join(_ROOT_CHANNELS)}")  # fmt: skip
            elif key == "axis":
                root["axis"] = _order(path, n, words[1] if len(words) > 1 else "")
            elif key == "position":
                root[key] = _floats(path, n, words[1:], 3, "root position")
            elif key == "orientation":
                root[key] = _angles(path, n, words[1:], "root orientation")
        elif section == ":bonedata":
            if key == "begin":
                bone = _Bone(name="", line=n)
            elif key == "end":
                if bone is None or not bone.name:
                    raise DataFormatError(f"{path}:{n}: bone block without a name")
                if bone.name in bones or bone.name == "root":
                    raise DataFormatError(f"{path}:{bone.line}: bone {bone.name!r} repeated")
                if bone.length > 0 and not np.linalg.norm(bone.direction) > 0:
                    raise DataFormatError(f"{path}:{bone.line}: bone {bone.name!r} has no "
                                          "direction (0 0 0)")  # fmt: skip
                bones[bone.name] = bone
                if len(bones) > MAX_BONES:
                    raise DataFormatError(f"{path}:{n}: more than {MAX_BONES} bones")
                bone = None
            elif bone is None:
                if key.startswith("("):  # a limits line after a block: ignored
                    continue
                raise DataFormatError(f"{path}:{n}: {words[0]!r} outside a begin/end block")
            elif key == "name":
                bone.name = words[1] if len(words) > 1 else ""
            elif key == "direction":
                bone.direction = _floats(path, n, words[1:], 3, "direction")
            elif key == "length":
                bone.length = _in_range(path, n, float(_floats(path, n, words[1:], 1,
                                        "length")[0]), "bone length")  # fmt: skip
            elif key == "axis":
                bone.axis = _angles(path, n, words[1:], "axis")
                bone.axis_order = _order(path, n, words[4] if len(words) > 4 else "XYZ")
            elif key == "dof":
                bone.dof = tuple(w.lower() for w in words[1:])
                bad = [d for d in bone.dof if d not in ("rx", "ry", "rz", "tx", "ty", "tz", "l")]
                if bad:
                    raise DataFormatError(f"{path}:{n}: unknown dof {', '.join(bad)[:80]}")
                if len(set(bone.dof)) != len(bone.dof):
                    raise DataFormatError(f"{path}:{n}: repeated dof in {' '.join(words[1:])!r}")
        elif section == ":hierarchy" and key not in ("begin", "end"):
            hierarchy.append((n, words))
    if not bones:
        raise DataFormatError(f"{path}: no :bonedata (is this an ASF file?)")
    children: dict[str, list[str]] = {"root": []}
    for n, words in hierarchy:
        parent = words[0]
        if parent != "root" and parent not in bones:
            raise DataFormatError(f"{path}:{n}: hierarchy names unknown bone {parent!r}")
        for child in words[1:]:
            if child not in bones:
                raise DataFormatError(f"{path}:{n}: hierarchy names unknown bone {child[:40]!r}")
            if child == parent:
                raise DataFormatError(f"{path}:{n}: bone {child!r} is its own parent")
            if bones[child].parent is not None:
                raise DataFormatError(f"{path}:{n}: bone {child!r} has two parents")
            bones[child].parent = parent
            children.setdefault(parent, []).append(child)
    orphans = [b for b in bones.values() if b.parent is None]
    if orphans:
        raise DataFormatError(
            f"{path}: bone(s) {', '.join(b.name for b in orphans)} missing from :hierarchy"
        )
    _check_tree(path, bones, children)
    return AsfSkeleton(bones, tuple(root["order"]), root["axis"], root["position"],
                       root["orientation"], length_unit, degrees, children)


def _check_tree(path: Path, bones: dict[str, _Bone], children: dict[str, list[str]]) -> None:
    """Every bone hangs from the root (no cycle) at most :data:`MAX_DEPTH` bones deep."""
    reached, level, depth = {"root"}, ["root"], 0
    while level:
        level = [c for b in level for c in children.get(b, []) if c not in reached]
        reached.update(level)
        depth += 1
        if level and depth > MAX_DEPTH:
            raise DataFormatError(f"{path}: :hierarchy is deeper than {MAX_DEPTH} bones")
    cut = [b for b in bones if b not in reached]
    if cut:
        raise DataFormatError(
            f"{path}: bone(s) {', '.join(cut[:10])} do not hang from the root: the :hierarchy "
            "has a cycle"
        )


def _euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Rotation of Euler angles (..., 3) applied in ``order``, first innermost."""
    return euler_to_matrix(angles[..., ::-1], order[::-1])


def _scale(asf: AsfSkeleton, units: str, path: Path) -> float:
    """Metres per file length unit."""
    if units != "auto":
        if units not in UNIT_SCALES:
            raise DataFormatError(
                f"{path}: unknown units {units!r}; use auto, {', '.join(UNIT_SCALES)}"
            )
        return UNIT_SCALES[units] / asf.length_unit
    chain = _longest_chain(asf)
    cmu = INCH_M / asf.length_unit
    if _HUMAN_CHAIN_M[0] <= chain * cmu <= _HUMAN_CHAIN_M[1]:
        return cmu
    for unit in ("m", "cm", "mm"):
        if _HUMAN_CHAIN_M[0] <= chain * UNIT_SCALES[unit] <= _HUMAN_CHAIN_M[1]:
            return UNIT_SCALES[unit]
    return cmu


def _longest_chain(asf: AsfSkeleton) -> float:
    def depth(name: str) -> float:
        own = 0.0 if name == "root" else asf.bones[name].length
        return own + max((depth(c) for c in asf.children.get(name, [])), default=0.0)

    return depth("root")


def asf_skeleton(asf: AsfSkeleton, scale: float) -> tuple[Skeleton, list[str]]:
    """The joint skeleton of an ASF file: one joint per bone start, end sites at leaf ends.

    Returns the skeleton and, per joint, the bone whose rotation it carries ("" for
    end sites).
    """
    names: list[str] = ["root"]
    parents: list[int] = [-1]
    offsets: list[np.ndarray] = [asf.root_position * scale]
    end: list[bool] = [False]
    bone_of: list[str] = ["root"]

    def visit(bone: str, parent_joint: int, parent_offset: np.ndarray) -> None:
        j = len(names)
        names.append(bone)
        parents.append(parent_joint)
        offsets.append(parent_offset)
        end.append(False)
        bone_of.append(bone)
        b = asf.bones[bone]
        tip = b.direction / max(np.linalg.norm(b.direction), 1e-12) * b.length * scale
        kids = asf.children.get(bone, [])
        for child in kids:
            visit(child, j, tip)
        if not kids:
            names.append(f"{bone}_end")
            parents.append(j)
            offsets.append(tip)
            end.append(True)
            bone_of.append("")

    for child in asf.children.get("root", []):
        visit(child, 0, np.zeros(3))
    skel = Skeleton(names=tuple(names), parents=np.array(parents), offsets=np.array(offsets),
                    end_site=np.array(end))
    return skel, bone_of


def read_amc(path: str | Path, asf: AsfSkeleton) -> tuple[np.ndarray, dict, bool]:
    """Parse an AMC file against its skeleton.

    Returns
    -------
    frame_numbers : ndarray of int, shape (F,)
    values : dict
        Bone name (and "root") -> array (F, n_dof) in file units and the file's angles.
    degrees : bool
        ``:DEGREES`` (default: the ASF's angle unit) or ``:RADIANS``.
    """
    path = Path(path)
    lines = _read_text(path)
    degrees = asf.degrees
    width = {"root": len(asf.root_order), **{b: len(v.dof) for b, v in asf.bones.items()}}
    frames: list[int] = []
    rows: dict[str, list[list[float]]] = {b: [] for b in width}
    current: dict[str, list[float]] = {}
    first_line = 0

    def close() -> None:
        missing = [b for b in width if width[b] and b not in current]
        if missing:
            raise DataFormatError(
                f"{path}:{first_line}: frame {frames[-1]} lacks bone(s) {', '.join(missing)}"
            )
        for b in width:
            rows[b].append(current.get(b, []))

    for n, raw in enumerate(lines, start=1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        if text.startswith(":"):
            key = text.upper()
            if key.startswith(":RAD"):
                degrees = False
            elif key.startswith(":DEG"):
                degrees = True
            continue
        words = text.split()
        if len(words) == 1 and words[0][:1].isdigit():
            number = whole(words[0])
            if number is None:
                raise DataFormatError(f"{path}:{n}: bad frame number {words[0][:40]!r}")
            if frames and number <= frames[-1]:
                raise DataFormatError(f"{path}:{n}: frame number {number} after {frames[-1]}: "
                                      "frame numbers must increase")  # fmt: skip
            if frames:
                close()
            frames.append(number)
            current = {}
            first_line = n
            continue
        if not frames:
            raise DataFormatError(f"{path}:{n}: values before the first frame number")
        name = words[0]
        if name not in width:
            raise DataFormatError(f"{path}:{n}: frame {frames[-1]}: unknown bone {name[:40]!r}")
        if name in current:
            raise DataFormatError(f"{path}:{n}: frame {frames[-1]}: bone {name!r} given twice")
        current[name] = list(_floats(path, n, words[1:], width[name], f"bone {name}", True))
        if len(words) - 1 != width[name]:
            raise DataFormatError(
                f"{path}:{n}: bone {name!r} has {len(words) - 1} values; its dof lists "
                f"{width[name]}"
            )
    if len(frames) < 2:
        raise DataFormatError(f"{path}: fewer than two frames")
    close()
    values = {b: np.array(r, dtype=float).reshape(len(frames), width[b]) for b, r in rows.items()}
    return np.array(frames), values, degrees


def read_asf_amc(asf_path: str | Path, amc_path: str | Path, fps: float = 120.0,
                 units: str = "auto", name: str | None = None, repair: bool = False) -> Motion:
    """Read an ASF skeleton and an AMC motion as a :class:`Motion`.

    Parameters
    ----------
    asf_path, amc_path : path-like
    fps : float
        AMC files do not store their rate; the CMU database records at 120 Hz.
    units : {"auto", "m", "cm", "mm", "inch"}
        What one file length unit (before the ASF's ``length`` multiplier) is.
    name : str, optional
        Clip name (default: the AMC file's stem).
    repair : bool
        Interpolate impossible frames (a root kilometres away or jumping, an absurd or
        non-finite angle) and warn, instead of refusing the file (also inside
        :func:`synergy_core.io.plausible.repairing`, the commands' ``--repair``).

    Returns
    -------
    Motion
        Metres, y up (the Acclaim convention). ``provenance``: ``source``, ``skeleton``
        (the ASF), ``format`` ("asf/amc"), ``units`` (metres per file unit),
        ``angles`` ("deg" or "rad").

    Raises
    ------
    DataFormatError
        Naming the file and line of anything malformed, or the frame of impossible data.
    """
    asf_path, amc_path = Path(asf_path), Path(amc_path)
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0.1 <= fps <= 1e4:
        raise DataFormatError(f"{amc_path}: fps {fps!r}: expected a rate of 0.1 to 10000 Hz")
    asf = read_asf(asf_path)
    scale = _scale(asf, given_units(units), asf_path)
    skel, bone_of = asf_skeleton(asf, scale)
    far = np.abs(skel.offsets).max()
    if not far <= MAX_EXTENT_M:
        raise DataFormatError(f"{asf_path}: a bone or the root position reaches {far:g} m; "
                              f"accepted: up to {MAX_EXTENT_M:g} m")  # fmt: skip
    _, values, degrees = read_amc(amc_path, asf)
    values = _plausible(str(amc_path), asf, values, degrees, float(fps), scale, repair)
    to_rad = np.pi / 180.0 if degrees else 1.0
    F = len(next(iter(values.values())))
    check_motion_size(amc_path, F, skel.n_joints)
    rot = np.broadcast_to(np.eye(3), (F, skel.n_joints, 3, 3)).copy()
    # root: translation and rotation channels in the order of ``root_order``
    root_vals = values["root"]
    root_pos = np.zeros((F, 3))
    rot_axes, rot_cols = "", []
    for k, channel in enumerate(asf.root_order):
        if channel.startswith("T"):
            root_pos[:, "XYZ".index(channel[1])] = root_vals[:, k] * scale
        elif channel.startswith("R"):
            rot_axes += channel[1]
            rot_cols.append(k)
    C = _euler(asf.root_orientation * (np.pi / 180.0 if asf.degrees else 1.0), asf.root_axis)
    if rot_axes:
        M = _euler(root_vals[:, rot_cols] * to_rad, rot_axes)
        rot[:, 0] = C @ M @ C.T
    for j, bone in enumerate(bone_of):
        if j == 0 or not bone:
            continue
        b = asf.bones[bone]
        axes = "".join(d[1].upper() for d in b.dof if d.startswith("r"))
        if not axes:
            continue
        cols = [k for k, d in enumerate(b.dof) if d.startswith("r")]
        Cb = _euler(b.axis * (np.pi / 180.0 if asf.degrees else 1.0), b.axis_order)
        M = _euler(values[bone][:, cols] * to_rad, axes)
        rot[:, j] = Cb @ M @ Cb.T
    root_pos -= skel.offsets[0]
    return Motion(
        skeleton=skel, fps=float(fps), root_positions=root_pos, rotations=rot,
        name=name or amc_path.stem,
        provenance={"source": str(amc_path), "skeleton": str(asf_path), "format": "asf/amc",
                    "units_m": scale, "angles": "deg" if degrees else "rad"},
    )


def _plausible(source: str, asf: AsfSkeleton, values: dict[str, np.ndarray], degrees: bool,
               fps: float, scale: float, repair: bool) -> dict[str, np.ndarray]:  # fmt: skip
    """``values`` with impossible frames refused or (with ``--repair``) interpolated: every
    rotation channel in degrees within the bound, the root translation in metres."""
    to_deg = 1.0 if degrees else 180.0 / np.pi
    dofs = {"root": tuple(c.lower() for c in asf.root_order),
            **{b: v.dof for b, v in asf.bones.items()}}
    values = dict(values)
    for bone, dof in dofs.items():
        rot = [k for k, d in enumerate(dof) if d.startswith("r")]
        move = [k for k, d in enumerate(dof) if not d.startswith("r")]
        v = values[bone].copy()
        if rot:
            v[:, rot] = check_angles(f"{source} ({bone})", v[:, rot] * to_deg, fps,
                                      repair=repair) / to_deg
        if move:  # translation channels, as points (up to 3 coordinates) in metres
            pts = np.zeros((len(v), 3))
            pts[:, : len(move)] = v[:, move] * scale
            fixed = check_positions(f"{source} ({bone})", pts, fps, f"{bone}'s translation",
                                    repair=repair)
            v[:, move] = fixed[:, : len(move)] / scale
        values[bone] = v
    return values


def find_asf(amc_path: str | Path) -> Path:
    """The ASF skeleton of an AMC motion: ``NAME.asf`` beside ``NAME.amc``, else the CMU
    naming ``35.asf`` for ``35_01.amc``, else the only ASF file in the folder.

    Raises
    ------
    DataFormatError
        When none (or several candidates) is found.
    """
    amc_path = Path(amc_path)
    folder = amc_path.parent
    for stem in (amc_path.stem, amc_path.stem.rsplit("_", 1)[0]):
        for candidate in (folder / f"{stem}.asf", folder / f"{stem}.ASF"):
            if candidate.is_file():
                return candidate
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".asf")
    if len(found) == 1:
        return found[0]
    raise DataFormatError(
        f"{amc_path}: no ASF skeleton for this AMC motion (looked for {amc_path.stem}.asf"
        + (f"; {len(found)} ASF files in the folder" if found else "") + ")"
    )
