"""``synergy data map``: which joint plays which anatomical role, and how it was decided.

    synergy data map FILE [--json] [--joint-map FILE.toml]

prints, for every rig in FILE (a motion file, a folder or a dataset name), each role
(:data:`synergy_core.body.anatomy.ROLES`) -> joint name and ``method``: ``name`` (the
name rules), ``geometry`` (the skeleton's geometry) or ``override`` (the joint-map
file). ``--json`` prints one object ``{"source", "clips", "roles": {role: {"joint",
"method"}}, "missing", "rigs": [...]}`` (top-level keys: the first rig).
Also home of the ``--joint-map``, ``--repair``, ``--units`` and ``--up`` options every
command that reads motion files shares.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import warnings
from collections.abc import Iterator
from pathlib import Path


def add_joint_map_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--joint-map FILE.toml`` (role = "joint name" under ``[roles]``)."""
    parser.add_argument(
        "--joint-map",
        type=Path,
        metavar="FILE.toml",
        help='joint roles to fix, a TOML table [roles] of role = "joint name"',
    )


def joint_map_of(args: argparse.Namespace) -> dict[str, str] | None:
    """The overrides of ``--joint-map``, read and validated (None without the option)."""
    from synergy_core.body.jointmap import load_joint_map

    path = getattr(args, "joint_map", None)
    return None if path is None else load_joint_map(path)


def add_reading_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--repair`` (interpolate physically impossible frames instead of refusing
    them), ``--units`` and ``--up`` (the files' length unit and up axis instead of the
    detected ones, :mod:`synergy_core.io.given`)."""
    parser.add_argument(
        "--repair",
        action="store_true",
        help="replace physically impossible frames of the motion files read (non-finite, "
        "beyond 10 km, faster than 1000 m/s, angles beyond 1e4 degrees) by interpolation "
        "and report them, instead of refusing the file",
    )
    parser.add_argument("--units", choices=("m", "cm", "mm", "in"), help="length unit of "
                        "the motion files read (default: detected; DeepMimic files are metres)")
    parser.add_argument("--up", choices=("y", "z"), help="up axis of the motion files read "
                        "(default: detected from the legs, or C3D's POINT:Y_SCREEN)")


@contextlib.contextmanager
def reading_given(args: argparse.Namespace) -> Iterator[None]:
    """While a command runs: the ``--units`` and ``--up`` it was given reach every reader."""
    from synergy_core.io.given import reading_given as given

    with given(getattr(args, "units", None), getattr(args, "up", None)):
        yield


@contextlib.contextmanager
def repairs_reported(args: argparse.Namespace) -> Iterator[None]:
    """While a command runs: with ``--repair``, readers repair impossible frames
    (:func:`synergy_core.io.plausible.repairing`) and each repair is reported on standard
    error as ``synergy: repaired: FILE: N impossible frame(s) ...``. Without it, nothing
    changes (a command run from another one with ``--repair`` keeps repairing)."""
    if not getattr(args, "repair", False):
        yield
        return
    from synergy_core.cli.warnlines import warnings_as_lines
    from synergy_core.io.plausible import RepairedDataWarning, repairing

    with repairing(), warnings.catch_warnings(), \
            warnings_as_lines({RepairedDataWarning: "repaired"}):  # fmt: skip
        warnings.simplefilter("always", RepairedDataWarning)
        yield


def register_map(dsub) -> None:
    """Add ``synergy data map`` to the ``data`` subcommands."""
    m = dsub.add_parser("map", help="which joint plays which anatomical role (names/geometry)")
    m.add_argument("source", metavar="FILE", help="motion file, folder or dataset name")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    add_joint_map_option(m)
    add_reading_options(m)
    m.set_defaults(func=_map)


def rig_maps(clips: dict) -> list[dict]:
    """One entry per distinct rig: clips, roles {role: {joint, method}}, missing roles."""
    from synergy_core.body.anatomy import ROLES

    rigs: dict[tuple, dict] = {}
    for name, motion in clips.items():
        sk = motion.skeleton
        key = (sk.names, tuple(sorted((sk.roles or {}).items())))
        if key not in rigs:
            roles = {r: {"joint": j, "method": m} for r, (j, m) in (sk.roles or {}).items()}
            rigs[key] = {"clips": [], "joints": sk.n_joints, "roles": roles,
                         "missing": [r for r in ROLES if r not in roles]}
        rigs[key]["clips"].append(name)
    return list(rigs.values())


def _map(args) -> int:
    from synergy_core.io.datasets import load_motions

    rigs = rig_maps(load_motions(args.source, joint_map_of(args)))
    if args.json:
        print(json.dumps({"source": str(args.source), **rigs[0], "rigs": rigs}))
        return 0
    for rig in rigs:
        clips = ", ".join(rig["clips"][:5]) + (" ..." if len(rig["clips"]) > 5 else "")
        print(f"{args.source}: rig of {rig['joints']} joints ({len(rig['clips'])} clips: {clips})")
        print(f"  {'role':16s} {'joint':32s} method")
        for role, v in rig["roles"].items():
            print(f"  {role:16s} {v['joint']:32s} {v['method']}")
        if rig["missing"]:
            print(f"  not found: {', '.join(rig['missing'])}")
    return 0
