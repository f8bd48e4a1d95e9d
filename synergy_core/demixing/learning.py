"""The data sets of ``synergy learn``: gait matrices, held-out cycles, one-shot trials.

deepmimic: one trial per clip, the straight and turning walk cycles and the run
cycle (the clips hold one cycle each, so there is no heldout_cycle split); the one-shot
clips humanoid3d_punch and humanoid3d_kick for the non-periodic source.
walk-take: the labelled cycles of test.bvh averaged per style, every fourth cycle of
each style held out for the heldout_cycle split.
A file or folder of one's own files (any rig and format that
:func:`synergy_core.io.datasets.load_motions` reads): as walk-take, over the gait
cycles of all its clips (one rig).
"""

from __future__ import annotations

from dataclasses import dataclass

from synergy_core.body.skeleton import Skeleton
from synergy_core.demixing.datamatrix import StyleMatrix, holdout_mask

DEEPMIMIC_GAIT = (
    "walker/0walk_forward",
    "walker/turn_left0",
    "walker/turn_left1",
    "walker/turn_right0",
    "walker/turn_right1",
    "humanoid3d_walk",
    "humanoid3d_run",
)
DEEPMIMIC_ONE_SHOT = ("humanoid3d_punch", "humanoid3d_kick")
WALK_TAKE = "test"
DATASETS = ("deepmimic", "walk-take")


@dataclass(frozen=True)
class LearningData:
    """Matrices of one data set.

    Attributes
    ----------
    gait : StyleMatrix
        The fitted gait matrix, one trial per style.
    heldout_cycles : StyleMatrix or None
        Single cycles not in ``gait`` (heldout_cycle split).
    one_shot : StyleMatrix or None
        One-shot trials on the same DOFs.
    skeleton : Skeleton
    provenance : dict
    """

    gait: StyleMatrix
    heldout_cycles: StyleMatrix | None
    one_shot: StyleMatrix | None
    skeleton: Skeleton
    provenance: dict


def style_provenance(table, by: str) -> dict:
    """Gait label and recorded turning rate of each style of a matrix built ``by`` clip or style.

    Parameters
    ----------
    table : pandas.DataFrame
        A cycle table (:attr:`synergy_core.body.gait.CycleSet.table`).
    by : {"clip", "style"}
        How the matrix's styles were formed.

    Returns
    -------
    dict
        ``style_labels`` (style -> label: the clip's most frequent cycle label) and
        ``turn_rate_deg_s`` (style -> mean turning rate of its cycles), JSON-safe.
    """
    groups = table.groupby(by, sort=False)
    labels = groups["style"].agg(lambda s: s.value_counts().index[0])
    turn = groups["turn_rate_deg_s"].mean()
    return {
        "style_labels": {str(k): str(v) for k, v in labels.items()},
        "turn_rate_deg_s": {str(k): float(v) for k, v in turn.items()},
    }


def learning_data(dataset: str, T: int = 100, joint_map: dict | None = None) -> LearningData:
    """Load ``dataset`` and build its matrices.

    Parameters
    ----------
    dataset : str
        ``"deepmimic"``, ``"walk-take"``, or a file or folder of one's own motion files.
    T : int
        Samples per gait cycle.
    joint_map : dict, optional
        Role -> joint name overrides (:func:`synergy_core.body.jointmap.load_joint_map`).
    """
    from synergy_core.body import gait
    from synergy_core.body.jointmap import attach_all
    from synergy_core.io.datasets import load_dataset, load_motions

    if dataset not in DATASETS:
        motions = load_motions(dataset, joint_map)
        cycles = gait.cycle_set(motions, T=T)
        mask = holdout_mask(cycles)
        matrix = StyleMatrix.from_cycle_set(cycles, by="style", mask=~mask)
        held = StyleMatrix.each_cycle(cycles, mask) if mask.any() else None
        one_shot = None
        clips = list(dict.fromkeys(cycles.table["clip"]))
    elif dataset == "deepmimic":
        motions = load_dataset(dataset, clips=list(DEEPMIMIC_GAIT + DEEPMIMIC_ONE_SHOT))
        motions = attach_all(motions, joint_map) if joint_map else motions
        cycles = gait.cycle_set({c: motions[c] for c in DEEPMIMIC_GAIT}, T=T)
        matrix = StyleMatrix.from_cycle_set(cycles, by="clip")
        labels = cycles.dof_labels
        trials = {c: gait.one_shot_trial(motions[c], T, labels) for c in DEEPMIMIC_ONE_SHOT}
        durations = {c: motions[c].duration for c in DEEPMIMIC_ONE_SHOT}
        one_shot = StyleMatrix.from_trials(trials, cycles.dof_labels, durations)
        held = None
        clips = list(DEEPMIMIC_GAIT) + list(DEEPMIMIC_ONE_SHOT)
    else:
        motions = load_dataset(dataset, clips=[WALK_TAKE])
        motions = attach_all(motions, joint_map) if joint_map else motions
        cycles = gait.cycle_set({WALK_TAKE: motions[WALK_TAKE]}, T=T)
        mask = holdout_mask(cycles)
        matrix = StyleMatrix.from_cycle_set(cycles, by="style", mask=~mask)
        held = StyleMatrix.each_cycle(cycles, mask) if mask.any() else None
        one_shot = None
        clips = [WALK_TAKE]
    counts = cycles.table.groupby("style").size().to_dict()
    provenance = {
        "dataset": dataset,
        "clips": clips,
        "T": T,
        "cycles_per_style": {str(k): int(v) for k, v in counts.items()},
        "heldout_cycles": 0 if held is None else len(held.styles),
        **style_provenance(cycles.table, "clip" if dataset == "deepmimic" else "style"),
    }
    return LearningData(matrix, held, one_shot, cycles.skeleton, provenance)
