"""``synergy data``: list, fetch and inspect datasets; map joints; detect gait cycles."""

from __future__ import annotations

import argparse
import json

from synergy_core.atomic import atomic_path
from synergy_core.cli.data_map import (
    add_joint_map_option,
    add_reading_options,
    joint_map_of,
    register_map,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="motion-capture datasets: list, fetch, info, cycles")
    dsub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)

    dsub.add_parser("list", help="the datasets that can be fetched").set_defaults(func=_list)

    f = dsub.add_parser("fetch", help="download, verify and cache a dataset")
    f.add_argument("name")
    f.set_defaults(func=_fetch)

    i = dsub.add_parser("info", help="clips, frames, rates, durations, joints")
    i.add_argument("source", metavar="NAME_OR_PATH", help="dataset name, file or folder")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    add_reading_options(i)
    i.set_defaults(func=_info)

    c = dsub.add_parser("cycles", help="detect and label gait cycles, write a CSV table")
    c.add_argument("source", metavar="NAME_OR_PATH", help="dataset name, file or folder")
    c.add_argument("--out", required=True, metavar="FILE.csv")
    add_joint_map_option(c)
    add_reading_options(c)
    c.set_defaults(func=_cycles)

    register_map(dsub)


def _list(args) -> int:
    from synergy_core.io.datasets import registry

    for name, s in registry().items():
        print(f"{name:10s} {s.requirement:18s} {s.description}")
    return 0


def _fetch(args) -> int:
    from synergy_core.io.datasets import fetch, spec

    paths = fetch(args.name)
    print(f"{args.name}: {len(paths)} files verified in {next(iter(paths.values())).parent}")
    print(f"licence: {spec(args.name).licence}")
    return 0


def _clip_info(name: str, clip) -> dict:
    from synergy_core.body.motion import Motion

    if isinstance(clip, Motion):
        return {
            "name": name,
            "frames": clip.n_frames,
            "fps": clip.fps,
            "duration_s": clip.duration,
            "joints": clip.skeleton.n_joints,
            "joint_names": list(clip.skeleton.names),
        }
    return {
        "name": name,
        "frames": clip.n_frames,
        "fps": clip.fps,
        "duration_s": clip.n_frames / clip.fps,
        "joints": 0,
        "markers": list(clip.labels),
    }


def _info(args) -> int:
    from synergy_core.io.datasets import load_source, registry

    clips = load_source(args.source)
    out = {"source": str(args.source), "clips": [_clip_info(n, c) for n, c in clips.items()]}
    if str(args.source) in registry():
        out["licence"] = registry()[str(args.source)].licence
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.source}: {len(out['clips'])} clips")
    for c in out["clips"]:
        what = f"{c['joints']} joints" if c["joints"] else f"{len(c['markers'])} markers"
        print(
            f"  {c['name']:28s} {c['frames']:6d} frames {c['fps']:6.2f} fps "
            f"{c['duration_s']:8.2f} s  {what}"
        )
    if "licence" in out:
        print(f"licence: {out['licence']}")
    return 0


def _cycles(args) -> int:
    from synergy_core.body.gait import CYCLE_COLUMNS, cycle_table
    from synergy_core.io.datasets import load_motions

    table = cycle_table(load_motions(args.source, joint_map_of(args)))
    with atomic_path(args.out) as tmp:
        table[CYCLE_COLUMNS].to_csv(tmp, index=False)
    summary = table.groupby("style").agg(
        cycles=("clip", "size"), period_s=("period_s", "mean"), speed_m_s=("speed_m_s", "mean")
    )
    print(summary.round(3).to_string())
    print(f"{len(table)} cycles in {table['clip'].nunique()} clips written to {args.out}")
    return 0
