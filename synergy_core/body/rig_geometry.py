"""Anatomical roles from a skeleton's geometry, for rigs whose joint names say nothing.

Rules (all from the tree and bone lengths, plus joint positions for directions):

1. Limbs are mirror pairs: two sibling subtrees whose main chains (from the branch
   joint, always following the child with the longest reach) have the same number of
   bones of matching lengths (within 20 % or 2 cm) and reach at least 0.3 m. The two
   largest disjoint pairs are the legs and the arms; the legs are the pair whose branch
   joint is an ancestor of the other's (they branch nearer the root). A root with one
   pair and nothing else is a lower-body rig: legs, no arms.
2. In a leg chain the thigh and shank are the two consecutive bones of largest summed
   length: hip, knee and ankle are the joints at their ends, the toe the next joint;
   the heel is a child of the ankle, off the chain, behind it.
3. In an arm chain, upper arm and forearm are the consecutive bones closest to 0.68 and
   0.58 thigh lengths (human proportions, so a clavicle of similar length is not taken
   for the upper arm): shoulder, elbow and wrist are their joints.
4. The neck is the longest non-arm child of the arms' branch joint; along its chain
   (trailing bones under 5 cm dropped) the head is the tip when the chain has two
   joints, else the joint before the tip (the tip marks the top of the head); a chain
   of one joint (a head body hung at the neck) is the head, and no neck is named.
5. Up is opposite to the legs (hip to ankle, averaged over frames); forward is where
   the toes point from the ankles (without toes: where the knees flex to); left is
   ``up x forward``; the leg and the arm on that side are the left ones.
"""

from __future__ import annotations

import numpy as np

from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import SynergyError

MIN_LIMB_REACH_M = 0.3
PAIR_RELATIVE_TOL = 0.2
PAIR_ABSOLUTE_TOL_M = 0.02
UPPER_ARM_PER_THIGH = 0.68
FOREARM_PER_THIGH = 0.58
SHORT_TIP_M = 0.05


class RigGeometryError(SynergyError, ValueError):
    """The skeleton's geometry does not show two legs and two arms."""


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """Joint positions of the rest pose (all rotations identity), shape (1, J, 3)."""
    pos = np.zeros((skeleton.n_joints, 3))
    pos[0] = skeleton.offsets[0]
    for j in range(1, skeleton.n_joints):
        pos[j] = pos[skeleton.parents[j]] + skeleton.offsets[j]
    return pos[None]


class _Tree:
    def __init__(self, skeleton: Skeleton) -> None:
        self.parents = skeleton.parents
        self.length = np.linalg.norm(skeleton.offsets, axis=1)
        self.length[0] = 0.0
        J = skeleton.n_joints
        self.children: list[list[int]] = [[] for _ in range(J)]
        for j in range(1, J):
            self.children[self.parents[j]].append(j)
        self.reach = np.zeros(J)  # longest path below each joint, metres
        for j in range(J - 1, 0, -1):
            p = self.parents[j]
            self.reach[p] = max(self.reach[p], self.length[j] + self.reach[j])

    def chain(self, j: int) -> list[int]:
        """Main chain from j: always the child with the longest reach."""
        out = [j]
        while self.children[out[-1]]:
            out.append(max(self.children[out[-1]], key=lambda c: self.length[c] + self.reach[c]))
        return out

    def is_ancestor(self, a: int, b: int) -> bool:
        while b > 0:
            b = int(self.parents[b])
            if b == a:
                return True
        return False

    def in_subtree(self, j: int, top: int) -> bool:
        return j == top or self.is_ancestor(top, j)


def _same_chain(tree: _Tree, a: int, b: int) -> bool:
    la, lb = (tree.length[tree.chain(j)] for j in (a, b))
    la, lb = (np.trim_zeros(x, "b") for x in (la, lb))
    if len(la) != len(lb) or len(la) == 0:
        return False
    tol = np.maximum(PAIR_ABSOLUTE_TOL_M, PAIR_RELATIVE_TOL * np.maximum(la, lb))
    return bool(np.all(np.abs(la - lb) <= tol))


def _limb_pairs(tree: _Tree) -> list[tuple[int, int, int]]:
    """Mirror sibling pairs (branch joint, a, b), largest reach first."""
    pairs = []
    for p, kids in enumerate(tree.children):
        for n, a in enumerate(kids):
            for b in kids[n + 1 :]:
                reach = min(tree.length[a] + tree.reach[a], tree.length[b] + tree.reach[b])
                if reach >= MIN_LIMB_REACH_M and _same_chain(tree, a, b):
                    pairs.append((reach, p, a, b))
    pairs.sort(key=lambda t: -t[0])
    return [(p, a, b) for _, p, a, b in pairs]


def _legs_and_arms(tree: _Tree):
    pairs = _limb_pairs(tree)
    if not pairs:
        raise RigGeometryError("no mirror pair of limbs (two sibling chains of equal bones)")
    first = pairs[0]

    def inside(q, r) -> bool:
        return any(tree.in_subtree(x, y) or tree.in_subtree(y, x) for x in q[1:] for y in r[1:])

    second = next((q for q in pairs[1:] if not inside(q, first)), None)
    if second is None and first[0] == 0 and set(tree.children[0]) == set(first[1:]):
        return first, None  # a pelvis and two legs (a gait lab's lower-body model)
    if second is None:
        raise RigGeometryError("only one mirror pair of limbs; expected legs and arms")
    if tree.is_ancestor(second[0], first[0]):
        first, second = second, first
    return first, second


def _leg(tree: _Tree, top: int) -> dict[str, int]:
    c = tree.chain(top)
    if len(c) < 3:
        raise RigGeometryError(f"leg chain from joint {top} has fewer than three joints")
    i = max(range(1, len(c) - 1), key=lambda k: tree.length[c[k]] + tree.length[c[k + 1]])
    out = {"hip": c[i - 1], "knee": c[i], "ankle": c[i + 1]}
    if i + 2 < len(c) and tree.length[c[i + 2]] > 0:
        out["toe"] = c[i + 2]
    return out


def _arm(tree: _Tree, top: int, thigh: float) -> dict[str, int]:
    c = tree.chain(top)
    if len(c) < 3:
        raise RigGeometryError(f"arm chain from joint {top} has fewer than three joints")

    def misfit(k: int) -> float:
        return abs(tree.length[c[k]] - UPPER_ARM_PER_THIGH * thigh) + abs(
            tree.length[c[k + 1]] - FOREARM_PER_THIGH * thigh
        )

    i = min(range(1, len(c) - 1), key=misfit)
    return {"shoulder": c[i - 1], "elbow": c[i], "wrist": c[i + 1]}


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def geometry_roles(skeleton: Skeleton, positions: np.ndarray | None = None) -> dict:
    """Roles inferred from geometry: role -> joint index, plus ``"up"`` and ``"forward"``.

    Parameters
    ----------
    skeleton : Skeleton
    positions : ndarray, shape (F, J, 3), optional
        World joint positions of some frames of a motion (directions are averaged over
        them); default the rest pose.

    Returns
    -------
    dict
        ``{"roles": {role: joint index}, "up": (3,), "forward": (3,)}``; unit vectors in
        the positions' frame.

    Raises
    ------
    RigGeometryError
        When no legs and arms (or, on a root with two limbs only, no legs) are found.
    """
    tree = _Tree(skeleton)
    P = rest_positions(skeleton) if positions is None else np.asarray(positions, float)
    (_, la, lb), arms = _legs_and_arms(tree)
    leg_a, leg_b = _leg(tree, la), _leg(tree, lb)
    thigh = float(np.mean([tree.length[leg_a["knee"]], tree.length[leg_b["knee"]]]))
    down = np.mean([_unit(np.mean(P[:, leg["ankle"]] - P[:, leg["hip"]], axis=0))
                    for leg in (leg_a, leg_b)], axis=0)
    up = _unit(-down)
    lateral = np.mean(P[:, leg_a["hip"]] - P[:, leg_b["hip"]], axis=0)
    lateral = _unit(lateral - (lateral @ up) * up)
    forward_if_a_left = np.cross(lateral, up)
    if "toe" in leg_a and "toe" in leg_b:
        cue = sum(np.mean(P[:, leg["toe"]] - P[:, leg["ankle"]], axis=0) for leg in (leg_a, leg_b))
    else:
        cue = sum(np.mean(P[:, leg["knee"]] - 0.5 * (P[:, leg["hip"]] + P[:, leg["ankle"]]),
                          axis=0) for leg in (leg_a, leg_b))
    a_is_left = float(cue @ forward_if_a_left) >= 0
    left_leg, right_leg = (leg_a, leg_b) if a_is_left else (leg_b, leg_a)
    left_dir = lateral if a_is_left else -lateral
    forward = forward_if_a_left if a_is_left else -forward_if_a_left
    roles: dict[str, int] = {"pelvis": 0}
    for side, leg in (("left", left_leg), ("right", right_leg)):
        for part, j in leg.items():
            roles[f"{side}_{part}"] = j
        ankle = leg["ankle"]
        behind = [k for k in tree.children[ankle] if k != leg.get("toe")
                  and float(np.mean(P[:, k] - P[:, ankle], axis=0) @ forward) < 0]
        if behind:
            roles[f"{side}_heel"] = behind[0]
    if arms is None:
        return {"roles": roles, "up": up, "forward": _unit(forward)}
    arms_at, aa, ab = arms
    arm_a, arm_b = _arm(tree, aa, thigh), _arm(tree, ab, thigh)
    arm_side = np.mean(P[:, arm_a["shoulder"]] - P[:, arm_b["shoulder"]], axis=0) @ left_dir
    for side, arm in zip(("left", "right"), (arm_a, arm_b) if arm_side >= 0 else (arm_b, arm_a),
                         strict=True):
        for part, j in arm.items():
            roles[f"{side}_{part}"] = j
    arm_tops = {aa, ab}
    necks = [k for k in tree.children[arms_at] if k not in arm_tops]
    if necks:
        neck = max(necks, key=lambda k: tree.length[k] + tree.reach[k])
        c = tree.chain(neck)
        while len(c) > 1 and tree.length[c[-1]] < SHORT_TIP_M:
            c.pop()
        roles["head"] = c[-1] if len(c) <= 2 else c[-2]
        if roles["head"] != neck:  # a chain of one joint is the head alone
            roles["neck"] = neck
    return {"roles": roles, "up": up, "forward": _unit(forward)}
