"""``synergy synthesize``: synthesise a sequence online and export it as BVH + CSV.

    synergy synthesize MODEL --sequence morph --seconds 20 --out seq.bvh

writes ``seq.bvh`` (opens in Blender), ``seq.csv`` (time and joint angles) and
``seq.json`` (measured continuity, foot skating, pelvis motion, speed). With
``--reconstruction table.csv`` it also writes the reconstruction table of
straight walking (original vs offline vs online, and a PCA-driven model with
``--pca-model``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.cli.data_map import add_joint_map_option, add_reading_options, joint_map_of
from synergy_core.cli.progress import Progress
from synergy_core.config import fits_in_memory, option
from synergy_core.demixing.model_store import load_model, model_files
from synergy_core.errors import SynergyError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synthesize", help="synthesise walking online from a learned model; write BVH + CSV"
    )
    p.add_argument("model", metavar="MODEL", help="SynergyModel file or folder (synergy learn)")
    p.add_argument("--method", default="anechoic", help="model to take from a folder")
    p.add_argument(
        "--sequence",
        choices=("morph", "walk"),
        default="morph",
        help="morph: straight -> turning -> run -> straight with a one-shot "
        "movement mid-walk; walk: steady walking (default morph)",
    )
    p.add_argument("--seconds", type=option(0.0, 86400.0, lo_open=True),
                   default=20.0, help="duration (default 20)")  # fmt: skip
    p.add_argument("--fps", type=option(1.0, 1000.0),
                   default=120.0, help="synthesis rate in Hz (default 120)")  # fmt: skip
    p.add_argument("--out", required=True, metavar="FILE.bvh", help="BVH output")
    p.add_argument("--csv", metavar="FILE.csv", help="joint-angle CSV (default beside --out)")
    for role in ("straight", "turn", "run", "one-shot"):
        p.add_argument(f"--{role}-style", metavar="NAME", help=f"model style for '{role}'")
    p.add_argument(
        "--one-shot-joints",
        metavar="J1,J2",
        help="joints (with their children) that take the one-shot movement",
    )
    p.add_argument("--coupling", type=option(0.0, 1e4),
                   default=2.0, help="intra-avatar coupling k (1/s)")  # fmt: skip
    p.add_argument(
        "--reconstruction",
        metavar="TABLE.csv",
        help="also write the reconstruction table of straight walking",
    )
    p.add_argument(
        "--pca-model",
        metavar="MODEL",
        help="PCA model for the table (default: the pca model in the MODEL folder)",
    )
    p.add_argument("--dataset", default=None, metavar="NAME_OR_PATH",
                   help="dataset (or file or folder of one's own files) of the original cycles "
                   "(default: the one the model was learned from)")
    add_joint_map_option(p)
    add_reading_options(p)
    p.set_defaults(func=_run)


#: Bytes of one small NumPy array and its list slot in a recording (object overhead).
_ARRAY_BYTES = 120
#: Peak memory over the recordings kept: the stacked copies, joint positions, the BVH
#: and CSV text (measured: a 300 s walk at 120 Hz peaked 573 MB above a 10 s one, 3.2
#: times the recordings' estimate).
_PEAK_FACTOR = 3.5


def check_memory(model, seconds: float, fps: float) -> None:
    """Refuse up front a synthesis whose recordings would not fit in memory.

    The run at dt and the one at dt / 2 (:func:`~synergy_core.synthesis.sequences.continuity`)
    keep every step: time, D angles, root, heading, 3 numbers per source (scaled state
    and phase), six small arrays; the exported motion adds a rotation matrix and a
    position per joint and frame; the peak is :data:`_PEAK_FACTOR` times that.
    """
    steps = seconds * fps
    per_step = 8 * (5 + len(model.dof_labels) + 3 * len(model.sources)) + 6 * _ARRAY_BYTES
    per_frame = 8 * 12 * model.skeleton.n_joints
    fits_in_memory(_PEAK_FACTOR * (3 * steps * per_step + steps * per_frame),
                   f"--seconds {seconds:g} at --fps {fps:g} ({steps:.3g} steps)")  # fmt: skip


def _styles(args) -> dict[str, str]:
    out = {}
    for role in ("straight", "turn", "run", "one-shot"):
        value = getattr(args, f"{role.replace('-', '_')}_style")
        if value:
            out[role] = value
    return out


def _run(args) -> int:
    from synergy_core.dynamics.mapping import SynergyMapping
    from synergy_core.synthesis.propagation import motion_foot_skate, pelvis_vertical
    from synergy_core.synthesis.recording import export
    from synergy_core.synthesis.sequences import (
        continuity,
        morph_sequence,
        pick_style,
        walk_sequence,
    )

    if not args.fps > 0 or not args.seconds > 0:
        raise SynergyError("--fps and --seconds must be positive")
    model = load_model(args.model, args.method)
    check_memory(model, args.seconds, args.fps)
    styles = _styles(args)
    for name in styles.values():
        if name not in model.styles:
            raise SynergyError(f"style {name!r} is not in the model ({', '.join(model.styles)})")
    if args.sequence == "morph":
        seq = morph_sequence(model, args.seconds, styles)
    else:
        seq = walk_sequence(model, args.seconds, styles.get("straight"))
    joints = args.one_shot_joints.split(",") if args.one_shot_joints else None
    mapping = SynergyMapping().fit(model.sources, model.periodic)
    gen_args = {"k": args.coupling, "one_shot_joints": joints}
    steps = Progress("synthesis steps (at dt and at dt / 2)")
    cont, rec = continuity(model, seq, 1.0 / args.fps, mapping, steps, **gen_args)
    out = Path(args.out)
    csv = Path(args.csv) if args.csv else out.with_suffix(".csv")
    motion = export(rec, out, csv)
    skate = motion_foot_skate(motion)
    root = rec.root_positions[:, 0]
    distance = float(np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1).sum())
    report = {
        "model": str(args.model),
        "sequence": args.sequence,
        "schedule": {"times_s": list(seq.schedule.times), "styles": list(seq.schedule.styles)},
        "triggers": [list(t) for t in seq.triggers],
        "seconds": args.seconds,
        "fps": args.fps,
        "frames": int(motion.n_frames),
        "bvh": str(out),
        "csv": str(csv),
        "continuity": {
            "max_angle_step_rad": cont.max_angle_step_rad,
            "max_angle_step_half_dt_rad": cont.max_angle_step_half_rad,
            "angle_ratio": cont.angle_ratio,
            "max_root_step_m": cont.max_root_step_m,
            "max_root_step_half_dt_m": cont.max_root_step_half_m,
            "root_ratio": cont.root_ratio,
            "continuous": bool(cont.angle_ratio > 1.8 and cont.root_ratio > 1.8),
        },
        "foot_skate_m_s": {"mean": skate.mean_m_s, "p95": skate.p95_m_s},
        "mapping_table_max_error": rec.table_error(),
        "source_range": float(np.ptp(model.sources[model.periodic])),
        "pelvis_vertical_ptp_m": pelvis_vertical(motion),
        "path_length_m": distance,
    }
    if args.reconstruction:
        straight = styles.get("straight") or pick_style(model, "straight")
        table = _reconstruction(args, model, straight)
        with atomic_path(args.reconstruction) as tmp:
            table.to_csv(tmp, index=False)
        report["reconstruction"] = table.to_dict(orient="records")
        print(table.to_string(index=False))
    with atomic_path(out.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps(report, indent=2))
    c = report["continuity"]
    print(
        f"wrote {out} ({motion.n_frames} frames at {args.fps:g} Hz), {csv}, "
        f"{out.with_suffix('.json')}"
    )
    print(
        f"continuity: largest angle step {c['max_angle_step_rad']:.4f} rad "
        f"(ratio dt/(dt/2) {c['angle_ratio']:.3f}), largest root step "
        f"{c['max_root_step_m']:.4f} m (ratio {c['root_ratio']:.3f}); "
        f"{'continuous' if c['continuous'] else 'JUMPS'}"
    )
    print(
        "polar table vs exact SVR evaluator over the states that occurred: largest error "
        f"{report['mapping_table_max_error']:.2e} (periodic sources span "
        f"{report['source_range']:.3f})"
    )
    print(
        f"foot skate: mean {skate.mean_m_s:.4f} m/s, p95 {skate.p95_m_s:.4f} m/s; "
        f"pelvis vertical {report['pelvis_vertical_ptp_m']:.3f} m; path {distance:.1f} m"
    )
    return 0


def _reconstruction(args, model, style: str):
    """The reconstruction table of the straight walk (thesis 4.3.3): in-sample, on the
    clip left out of a re-fit of the sources (a dataset of one trial per clip) and on
    the held-out cycles of a long take, offline and online."""
    from synergy_core.body import gait
    from synergy_core.demixing.datamatrix import StyleMatrix
    from synergy_core.demixing.learning import learning_data
    from synergy_core.io.datasets import load_motions
    from synergy_core.synthesis.reconstruction import (
        heldout_clip_model,
        heldout_cycle_models,
        reconstruction_table,
    )

    if args.pca_model:
        pca = load_model(args.pca_model, "pca")
    elif Path(args.model).is_dir() and model_files(Path(args.model)).get("pca"):
        pca = load_model(args.model, "pca")
    else:
        pca = None
    # the gait matrix that synergy learn fits (one mean cycle per style); for a model
    # whose styles are gait labels of its own clips, their mean cycle per label
    # the original cycles come from the data the model was learned from, unless named
    args.dataset = args.dataset or model.provenance.get("dataset", "deepmimic")
    data = learning_data(args.dataset, T=model.T, joint_map=joint_map_of(args))
    matrix, heldout_clip = data.gait, None
    if style in matrix.styles and style in data.provenance["clips"] and len(matrix.styles) > 1:
        heldout_clip = heldout_clip_model(model, data, style)
    if style not in matrix.styles:
        wanted = set(model.provenance.get("clips", []))
        clips = {k: m for k, m in load_motions(args.dataset, joint_map_of(args)).items()
                 if k in wanted}
        matrix = StyleMatrix.from_cycle_set(gait.cycle_set(clips, T=model.T), by="style")
    if style not in matrix.styles:
        raise SynergyError(
            f"no style {style!r} in the {args.dataset} gait cycles "
            f"(styles: {', '.join(matrix.styles)})"
        )
    index = {lab: i for i, lab in enumerate(matrix.dof_labels)}
    missing = [lab for lab in model.dof_labels if lab not in index]
    if missing:
        raise SynergyError(f"the {args.dataset} cycles lack the model's DOFs {missing}")
    cols = [index[lab] for lab in model.dof_labels]
    original = matrix.trials[matrix.style_index(style)][:, cols]
    held = data.heldout_cycles
    cycles = [] if held is None else heldout_cycle_models(model, held, style)
    return reconstruction_table(
        original, style, model, pca, heldout_clip=heldout_clip, heldout_cycles=cycles
    )
