"""BVH (Biovision hierarchy) motion files: the reader (writer: :mod:`synergy_core.io.bvh_writer`).

A BVH file has a ``HIERARCHY`` (a tree of ``ROOT``/``JOINT``/``End Site`` blocks
with an ``OFFSET`` and a list of ``CHANNELS`` each) and a ``MOTION`` block (one
line of numbers per frame, the channels of all joints in file order).

Conventions (bvhio's too: world joint positions agree with bvhio 1.5.4 to 1e-6 m
on ``test.bvh`` and ``test3.bvh``, checked at three frames each):

- Rotation channels are intrinsic Euler angles in degrees, in the order listed:
  ``Zrotation Yrotation Xrotation`` means ``R = Rz(a) @ Ry(b) @ Rx(c)``. Any order,
  including fewer than three or repeated axes, is read.
- Position channels *replace* the joint's ``OFFSET`` component for that frame, on
  the root and on any other joint. For the root, ``Motion.root_positions`` is the
  channel value minus the root ``OFFSET`` (the root offset is added back in forward
  kinematics); position channels on other joints become
  ``Motion.local_translations``.
- Units: every length is multiplied by one scale. ``units="auto"`` decides from the
  longest root-to-leaf chain of the rest skeleton, about 1 m in a human: under 10
  units is metres, under 1000 centimetres, otherwise millimetres.

Why a parser of our own rather than ``bvhio`` (1.5.4, the well-kept general
reader, which reads every file here): bvhio builds Python objects per joint and
keyframe and converts every channel through ``glm``. On ``test.bvh`` of the
``walk-take`` dataset (7184 frames, 22 joints), measured side by side in one
process with ``synergy bench bvh`` (median of 7 runs, a shared 2-core machine),
``bvhio.readAsBvh`` took 0.70 s and the first version of :func:`read_bvh` 0.15 s
(4.7x; 2.3x in a run under heavier load; it now takes 0.016 s, 4.7-5.6x a plain
line-by-line Python parse, see the README's benchmarks); ``bvhio.readAsHierarchy``,
which also builds the transform tree, took 16 s. And bvhio's object graph would
still have to be converted to arrays. Here the header is parsed token by token (about
a hundred lines) and the ``MOTION`` block in one go by a compiled exact parser over the file's bytes
(:mod:`synergy_core.io.bvh_frames`); what it cannot read exactly goes to numpy's C
text reader (``np.loadtxt``), with values per line counted by vectorised byte
arithmetic, so that a short or long frame line is reported with its line and frame
number. The Euler angles of all joints are turned into matrices by one compiled
loop over the frames (sines and cosines vectorised). Every defect raises
:class:`DataFormatError` naming the file and the line (or frame).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synergy_core.body.motion import Motion
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError
from synergy_core.io.given import given_units
from synergy_core.io.plausible import MAX_ANGLE_DEG, check_angles, check_positions, repair_asked
from synergy_core.io.syntax import MAX_DEPTH, check_motion_size, decimal, read_bytes, whole

CHANNEL_NAMES = tuple(f"{a}{kind}" for kind in ("position", "rotation") for a in "XYZ")
_CANONICAL = {c.lower(): c for c in CHANNEL_NAMES}
UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
DEFAULT_JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
DEFAULT_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition") + DEFAULT_JOINT_CHANNELS
# no bone is longer than 1e9 units (1000 km in mm); larger offsets are corrupt
_MAX_HEADER_NUMBER = 1e9
# a 6-decimal frame time (0.033333) gives 30.0003 fps; snap to the integer rate
_FPS_SNAP = 1e-4
#: Most joints (with end sites) of a rig: a Mixamo rig with fingers has 65, a face rig
#: a few hundred.
MAX_JOINTS = 10_000
_BLOCK = re.compile(rb"\b(?:JOINT|End)\b")
#: Accepted frame times, seconds (10 kHz to 0.1 Hz).
FRAME_TIME_RANGE = (1e-4, 10.0)


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    end_site: bool = False
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] = field(default_factory=tuple)


# -- reading ---------------------------------------------------------------------------


def read_bvh(path: str | Path, units: str = "auto", repair: bool = False) -> Motion:
    """Read a BVH file.

    Parameters
    ----------
    path : path-like
    units : {"auto", "m", "cm", "mm", "in"}
        Length unit of the file; ``"auto"`` detects it from the rest skeleton (or takes
        the command's ``--units``, :mod:`synergy_core.io.given`).
    repair : bool
        Interpolate physically impossible root frames and warn, instead of refusing
        the file (:func:`synergy_core.io.plausible.check_positions`).

    Returns
    -------
    Motion
        Lengths in metres, rotations as matrices (F, J, 3, 3). End sites are joints
        named ``<parent>_end`` flagged in ``skeleton.end_site``. The channel layout
        is kept in ``skeleton.channels`` so that :func:`write_bvh` writes it back.
        ``provenance`` holds ``source``, ``format`` ("bvh"), ``units``,
        ``frame_time_s`` (as written in the file).

    Raises
    ------
    DataFormatError
        For an unreadable, empty, truncated or malformed file, or physically impossible
        data (a non-finite or absurd channel, a root jumping kilometres); the message
        names the file and the line or frame.
    """
    path = Path(path)
    units = given_units(units)
    if units != "auto" and units not in UNIT_SCALES:
        raise DataFormatError(f"{path}: unknown units {units!r}; use auto, m, cm, mm or in")
    raw = read_bytes(path)
    if not raw or raw.isspace():
        raise DataFormatError(f"{path}: empty file")
    match = re.search(rb"^[ \t]*MOTION\b", raw, re.MULTILINE)
    if match is None:
        n_lines = raw.count(b"\n") + 1
        raise DataFormatError(f"{path}: truncated: no MOTION section (file ends at line {n_lines})")
    blocks = len(_BLOCK.findall(raw, 0, match.start())) + 1
    if blocks > MAX_JOINTS:
        raise DataFormatError(f"{path}: {blocks} joints and end sites; at most {MAX_JOINTS} "
                              "are read (no human rig has as many)")  # fmt: skip
    header = _decode(path, raw[: match.start()])
    motion_line = header.count("\n") + 1
    joints = _parse_hierarchy(path, header)
    frames, frame_time, data_line, body = _parse_motion_header(path, raw, match.end(), motion_line)
    n_channels = sum(len(j.channels) for j in joints)
    values = _parse_frames(path, body, frames, n_channels, data_line, repair_asked(repair))
    check_motion_size(path, frames, len(joints))  # (the frames are there: no longer declared)
    return _build_motion(path, joints, values, frame_time, units, repair)


def _decode(path: Path, header: bytes) -> str:
    try:
        return header.decode("utf-8")
    except UnicodeDecodeError as err:
        line = 1 + header.count(b"\n", 0, err.start)
        raise DataFormatError(f"{path}, line {line}: not utf-8 text ({err.reason})") from None


def _tokens(text: str) -> list[tuple[str, int]]:
    """Whitespace-separated tokens with their 1-based line numbers."""
    return [(tok, n) for n, line in enumerate(text.split("\n"), 1) for tok in line.split()]


def _parse_hierarchy(path: Path, header: str) -> list[_Joint]:
    """Joints in file (depth-first) order from the text before ``MOTION``."""
    toks = _tokens(header)
    end_line = header.count("\n") + 1
    pos = 0

    def take(what: str) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(toks):
            raise DataFormatError(f"{path}, line {end_line}: truncated hierarchy: expected {what}")
        pos += 1
        return toks[pos - 1]

    def number(what: str) -> tuple[float, int]:
        tok, line = take(what)
        value = decimal(tok)
        if value is None:
            raise DataFormatError(f"{path}, line {line}: expected {what}, found {tok[:40]!r}")
        if not abs(value) <= _MAX_HEADER_NUMBER:
            raise DataFormatError(f"{path}, line {line}: {what} is out of range ({tok!r})")
        return value, line

    tok, line = take("HIERARCHY")
    if tok != "HIERARCHY":
        raise DataFormatError(f"{path}, line {line}: expected HIERARCHY, found {tok!r}")
    tok, line = take("ROOT")
    if tok != "ROOT":
        raise DataFormatError(f"{path}, line {line}: expected ROOT, found {tok!r}")
    joints = [_Joint(name=take("root name")[0], parent=-1, line=line)]
    taken = {joints[0].name}  # joint names so far (a set: 100,000 joints stay linear)
    stack = [0]  # open blocks, innermost last
    tok, line = take("'{'")
    if tok != "{":
        raise DataFormatError(f"{path}, line {line}: expected '{{' after ROOT, found {tok!r}")
    while stack:
        tok, line = take("'}' closing the hierarchy")
        joint = joints[stack[-1]]
        if tok == "OFFSET":
            if joint.offset is not None:
                raise DataFormatError(f"{path}, line {line}: second OFFSET in {joint.name!r}")
            joint.offset = tuple(number("an OFFSET value")[0] for _ in range(3))
        elif tok == "CHANNELS":
            if joint.end_site:
                raise DataFormatError(f"{path}, line {line}: End Site cannot have CHANNELS")
            if joint.channels:
                raise DataFormatError(f"{path}, line {line}: second CHANNELS in {joint.name!r}")
            count, _ = number("the number of channels")
            if count != int(count) or not 0 <= count <= 64:
                raise DataFormatError(f"{path}, line {line}: bad channel count {count:g}")
            names = []
            for _ in range(int(count)):
                name, cline = take("a channel name")
                if name.lower() not in _CANONICAL:
                    raise DataFormatError(
                        f"{path}, line {cline}: unknown channel name {name!r} in {joint.name!r}; "
                        f"known: {', '.join(CHANNEL_NAMES)}"
                    )
                names.append(_CANONICAL[name.lower()])
            positions = [c for c in names if c.endswith("position")]
            if len(set(positions)) != len(positions):
                raise DataFormatError(f"{path}, line {line}: repeated position channel")
            joint.channels = tuple(names)
        elif tok in ("JOINT", "End"):
            if joint.end_site:
                raise DataFormatError(f"{path}, line {line}: End Site cannot have children")
            if tok == "JOINT":
                name = take("joint name")[0]
                if name in taken:
                    raise DataFormatError(f"{path}, line {line}: joint name {name!r} is used twice")
            else:
                site, sline = take("'Site'")
                if site != "Site":
                    raise DataFormatError(f"{path}, line {sline}: expected 'End Site'")
                name = _end_site_name(joint.name, taken)
            brace, bline = take("'{'")
            if brace != "{":
                raise DataFormatError(f"{path}, line {bline}: expected '{{', found {brace!r}")
            joints.append(_Joint(name=name, parent=stack[-1], line=line, end_site=tok == "End"))
            taken.add(name)
            stack.append(len(joints) - 1)
            if len(stack) > MAX_DEPTH:
                raise DataFormatError(f"{path}, line {line}: joints nested deeper than "
                                      f"{MAX_DEPTH} levels")  # fmt: skip
        elif tok == "}":
            if joint.offset is None:
                raise DataFormatError(f"{path}, line {joint.line}: {joint.name!r} has no OFFSET")
            stack.pop()
        else:
            raise DataFormatError(
                f"{path}, line {line}: unexpected {tok!r} in {joint.name!r} "
                "(expected OFFSET, CHANNELS, JOINT, End Site or '}')"
            )
    if pos < len(toks):
        tok, line = toks[pos]
        what = repr(tok)
        if tok == "ROOT":
            what = "a second ROOT (only one skeleton per file is supported)"
        raise DataFormatError(f"{path}, line {line}: unexpected {what} after the hierarchy")
    return joints


def _end_site_name(parent: str, taken: set[str]) -> str:
    name, k = f"{parent}_end", 2
    while name in taken:
        name, k = f"{parent}_end{k}", k + 1
    return name


def _parse_motion_header(path: Path, raw: bytes, start: int, motion_line: int):
    """``Frames:`` and ``Frame Time:`` lines after ``raw[start]``; returns the frame data
    that follows as a view of ``raw`` (the long take's 10 MB are not copied)."""
    lines, pos = [], start
    while len(lines) < 3:
        end = raw.find(b"\n", pos)
        if end < 0:  # the file ends within these lines: no frame data
            lines.append(raw[pos:])
            break
        lines.append(raw[pos:end])
        pos = end + 1
    else:
        lines.append(memoryview(raw)[pos:])
    # lines[0] is the remainder of the MOTION line itself
    if lines[0].strip():
        raise DataFormatError(f"{path}, line {motion_line}: unexpected text after MOTION")
    patterns = [
        (rb"Frames\s*:\s*(\S+)", "Frames: N"),
        (rb"Frame\s+Time\s*:\s*(\S+)", "Frame Time: T"),
    ]
    found = []
    for k, (pat, what) in enumerate(patterns, 1):
        line = motion_line + k
        m = re.fullmatch(pat, lines[k].strip()) if k < len(lines) else None
        if m is None:
            raise DataFormatError(f"{path}, line {line}: expected '{what}'")
        found.append((m.group(1).decode("ascii", "replace"), line))
    (frames_tok, frames_line), (time_tok, time_line) = found
    n_frames = whole(frames_tok)
    if not n_frames:
        raise DataFormatError(f"{path}, line {frames_line}: bad frame count {frames_tok[:40]!r}")
    frame_time = decimal(time_tok)
    if frame_time is None or not 0 < frame_time < np.inf:
        raise DataFormatError(f"{path}, line {time_line}: bad frame time {time_tok[:40]!r}")
    if not FRAME_TIME_RANGE[0] <= frame_time <= FRAME_TIME_RANGE[1]:
        raise DataFormatError(
            f"{path}, line {time_line}: frame time {time_tok} s is outside "
            f"{FRAME_TIME_RANGE[0]:g} to {FRAME_TIME_RANGE[1]:g} s (10 kHz to 0.1 Hz)"
        )
    body = lines[3] if len(lines) > 3 else b""
    return n_frames, frame_time, motion_line + 3, body


def _parse_frames(path: Path, body: bytes | memoryview, frames: int, n_channels: int,
                  first_line: int, repair: bool = False):  # fmt: skip
    """The frame lines as an array (frames, n_channels), checked line by line.

    Non-finite values are refused, or, with ``repair``, left to the angle and position
    checks of :func:`_build_motion`, which repair them."""
    buf = np.frombuffer(body, dtype=np.uint8)
    # no space from the declared count before the data is there: a frame is a line, a
    # value at least one byte and its separator
    lines = np.count_nonzero(buf == ord("\n")) + 1
    if n_channels == 0 and frames > lines:
        raise DataFormatError(f"{path}, line {first_line}: truncated: 'Frames:' declares "
                              f"{frames} frames, the file has {lines} lines after it")  # fmt: skip
    if n_channels and frames <= lines and frames * n_channels <= buf.size:
        from synergy_core.io.bvh_frames import parse_frames  # numba: loaded when reading

        values, ok = parse_frames(buf, frames, n_channels)
        if ok:  # exact (strtod's doubles), every line complete, all finite
            return values
    body = bytes(body)  # the checked reader below splits lines
    # Values per line, vectorised: a value starts where a separator byte (space or any
    # control byte; stray control bytes then fail to parse below) is followed by
    # another byte; the newline positions split the value starts into lines.
    space = buf <= 32
    starts = np.flatnonzero(space[:-1] & ~space[1:]) + 1
    if buf.size and not space[0]:
        starts = np.concatenate([[0], starts])
    bounds = np.searchsorted(starts, np.flatnonzero(buf == ord("\n")))
    per_line = np.diff(bounds, prepend=0, append=starts.size)
    frame_lines = np.flatnonzero(per_line)  # blank lines are skipped
    if n_channels == 0:
        if frame_lines.size:
            line = first_line + int(frame_lines[0])
            raise DataFormatError(
                f"{path}, line {line}: values given but the hierarchy has no channels"
            )
        return np.zeros((frames, 0))
    wrong = np.flatnonzero(per_line[frame_lines] != n_channels)
    if wrong.size and wrong[0] < frames:  # (extra lines are reported as such below)
        k = int(wrong[0])
        line = first_line + int(frame_lines[k])
        raise DataFormatError(
            f"{path}, line {line} (frame {k}): expected {n_channels} values, "
            f"found {per_line[frame_lines[k]]}"
        )
    if frame_lines.size != frames:
        last = first_line + (int(frame_lines[-1]) if frame_lines.size else -1)
        state = "truncated" if frame_lines.size < frames else "too many frame lines"
        raise DataFormatError(
            f"{path}, line {last}: {state}: 'Frames:' declares {frames} frames, "
            f"the file has {frame_lines.size} frame lines"
        )
    try:
        # numpy's C text reader: faster than np.fromstring, and it checks every row
        values = np.loadtxt(io.BytesIO(body), dtype=float, comments=None, ndmin=2)
        ok = values.shape == (frames, n_channels)
    except ValueError:
        ok = False
    if not ok:
        _raise_first_bad_value(path, body, frame_lines, first_line)
    bad = ~np.isfinite(values)
    if bad.any() and not repair:
        f, c = np.argwhere(bad)[0]
        line = first_line + int(frame_lines[f])
        raise DataFormatError(f"{path}, line {line} (frame {f}): value {c + 1} is not finite "
                              "(--repair interpolates it)")  # fmt: skip
    return values


def _raise_first_bad_value(path: Path, body: bytes, frame_lines: np.ndarray, first_line: int):
    """Slow path, only on error: find the line and the value that do not parse."""
    lines = body.split(b"\n")
    for frame, k in enumerate(frame_lines):
        if _parses(lines[k]):
            continue
        bad = next((tok for tok in lines[k].split() if not _parses(tok)), lines[k].strip())
        shown = bad.decode("ascii", "replace")[:40]
        raise DataFormatError(
            f"{path}, line {first_line + int(k)} (frame {frame}): not a number: {shown!r}"
        )
    raise DataFormatError(f"{path}, line {first_line}: frame data could not be read as numbers")


def _parses(text: bytes) -> bool:
    """Whether the fast path's reader reads ``text`` as numbers."""
    try:
        np.loadtxt(io.BytesIO(text), dtype=float, comments=None)
    except ValueError:
        return False
    return True


def _rig_length(offsets: np.ndarray, parents: np.ndarray) -> float:
    """Longest root-to-leaf chain of bone lengths, in file units."""
    depth = np.zeros(len(parents))
    lengths = np.linalg.norm(offsets, axis=1)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + lengths[j]
    return float(depth.max())


def detect_units(offsets: np.ndarray, parents: np.ndarray) -> str:
    """Guess the length unit of a human rig from its longest chain of bones.

    A human's longest chain (pelvis to toe or to head) is about 0.7 to 1 m:
    under 10 units means metres, under 1000 centimetres, otherwise millimetres.
    """
    length = _rig_length(offsets, parents)
    if length < 10:
        return "m"
    return "cm" if length < 1000 else "mm"


def _build_motion(path: Path, joints: list[_Joint], values: np.ndarray, frame_time: float, units,
                  repair: bool = False):  # fmt: skip
    parents = np.array([j.parent for j in joints])
    offsets = np.array([j.offset for j in joints], dtype=float)
    if units == "auto":
        units = detect_units(offsets, parents)
    scale = UNIT_SCALES[units]
    offsets = offsets * scale
    F, J = values.shape[0], len(joints)
    rotations = np.empty((F, J, 3, 3))  # every joint's rotation is written below
    root = np.broadcast_to(offsets[0], (F, 3)).copy()
    translations = None  # (F, J, 3), only for rigs with position channels below the root
    # rotation channels in file order: their columns and axes, joint q's from starts[q]
    columns: list[int] = []
    axes: list[int] = []
    starts, turned = [0], []
    column = 0
    for j, joint in enumerate(joints):
        for c, name in enumerate(joint.channels, column):
            if name.endswith("rotation"):
                columns.append(c)
                axes.append("XYZ".index(name[0]))
            elif j == 0:
                root[:, "XYZ".index(name[0])] = values[:, c] * scale
            else:
                if translations is None:
                    translations = np.broadcast_to(offsets, (F, J, 3)).copy()
                translations[:, j, "XYZ".index(name[0])] = values[:, c] * scale
        column += len(joint.channels)
        if len(columns) > starts[-1]:
            turned.append(j)
            starts.append(len(columns))
    for j in np.setdiff1d(np.arange(J), turned):  # joints without rotation
        rotations[:, j] = np.eye(3)
    if turned:
        from synergy_core.io.bvh_frames import euler_rotations  # numba: loaded when reading

        cols = np.array(columns)
        bad = euler_rotations(values, cols, np.array(axes), np.array(starts), np.array(turned),
                              MAX_ANGLE_DEG, rotations)  # fmt: skip
        if bad >= 0:  # an angle beyond the bound: the check (same bound) names it, or repairs
            values = values.copy()
            values[:, cols] = check_angles(str(path), values[:, cols], 1.0 / frame_time, cols,
                                           repair)  # fmt: skip
            euler_rotations(values, cols, np.array(axes), np.array(starts), np.array(turned),
                            MAX_ANGLE_DEG, rotations)  # fmt: skip
    root_positions = check_positions(str(path), root - offsets[0],
                                     1.0 / frame_time, "the root", repair=repair)  # fmt: skip
    local = translations
    if local is not None and not np.isfinite(local).all():  # non-finite kept for repair
        local = check_positions(str(path), local, 1.0 / frame_time, "a joint's position",
                                repair=repair)  # fmt: skip
    skeleton = Skeleton(
        names=tuple(j.name for j in joints),
        parents=parents,
        offsets=offsets,
        end_site=np.array([j.end_site for j in joints]),
        channels=tuple(j.channels for j in joints),
    )
    fps = 1.0 / frame_time
    if abs(round(fps) * frame_time - 1.0) < _FPS_SNAP:
        fps = float(round(fps))
    return Motion(
        skeleton=skeleton,
        fps=fps,
        root_positions=root_positions,
        rotations=rotations,
        local_translations=local,
        name=path.stem,
        provenance={
            "source": str(path),
            "format": "bvh",
            "units": units,
            "frame_time_s": frame_time,
        },
    )
