"""Vicon Plug-in Gait markers -> joint centres, as a :class:`Motion` for gait and point lights.

The Plug-in Gait (Conventional Gait Model) marker set puts markers on bony landmarks:
pelvis ``LASI RASI LPSI RPSI`` (or ``SACR``), thigh and shank wands ``LTHI LTIB``,
lateral knee and ankle ``LKNE LANK``, foot ``LHEE LTOE``; upper body ``C7 CLAV``,
head ``LFHD RFHD LBHD RBHD``, ``LSHO LELB LWRA LWRB`` (right side ``R...``). Joint
centres (DESIGN.md 1, the model's published geometry):

- hips: Davis et al. (1991) regression in the pelvis frame (origin mid-ASIS, x forward,
  y left, z up), with ``C = 0.115 L - 15.3`` mm, ``X_dis = 0.1288 L - 48.56`` mm,
  ``theta = 0.5`` rad, ``beta = 0.314`` rad, ``L`` the leg length and ``aa`` half the
  inter-ASIS distance::

      x = C cos(theta) sin(beta) - (X_dis + r) cos(beta)
      y = +/- (aa - C sin(theta))          (+ left, - right)
      z = -C cos(theta) cos(beta) - (X_dis + r) sin(beta)

- knees and ankles: the chord function: the joint centre J lies in the plane of the
  proximal joint centre H, the wand W and the lateral marker K, at ``|J - K| = d``
  (half the joint width plus the marker radius r) with the angle H-J-K a right angle,
  on the side away from the wand;
- wrists: mid-point of the wrist bar markers; elbows: the lateral marker moved
  medially by half the elbow width plus r; shoulders: the acromion marker moved down
  the thorax by a shoulder offset plus r; head: the mean of the four head markers.

Subject measurements not stored in the file are estimated from the markers: leg length
ASIS-knee-ankle, inter-ASIS distance, widths of knee, ankle and elbow as fixed fractions
of leg length (:data:`WIDTH_PER_LEG_LENGTH`); markers of 14 mm (r = 7 mm).

The resulting motion has the joints of Vicon's Plug-in Gait skeleton (``Pelvis``,
``LFemur`` at the hip centre, ``LTibia`` at the knee, ``LFoot`` at the ankle, ``LToes``,
``LHeel``, ``Thorax``, ``Head``, ``LHumerus`` at the shoulder, ``LRadius`` at the
elbow, ``LHand`` at the wrist), which the name rules map. Joint positions are exact
(per-frame bone vectors in ``local_translations``); each rotation turns the joint's
rest bone (legs and arms down, toes forward, trunk up) onto its bone in that frame,
with the pelvis frame from the pelvis markers, so knee flexion is the angle between
thigh and shank.
"""

from __future__ import annotations

import numpy as np

from synergy_core.body.markers import Markers
from synergy_core.body.motion import Motion
from synergy_core.body.skeleton import Skeleton
from synergy_core.errors import DataFormatError

MARKER_RADIUS_M = 0.007
SHOULDER_OFFSET_M = 0.045
WIDTH_PER_LEG_LENGTH = {"knee": 0.11, "ankle": 0.075, "elbow": 0.08}
LOWER_BODY = tuple(
    f"{s}{m}" for s in "LR" for m in ("ASI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")
)
UPPER_BODY = ("C7", "CLAV", "LFHD", "RFHD", "LBHD", "RBHD") + tuple(
    f"{s}{m}" for s in "LR" for m in ("SHO", "ELB", "WRA", "WRB")
)
# joint, parent, rest direction (y up, facing +z, left +x) of its bone from the parent
_JOINTS: list[tuple[str, str | None, tuple[float, float, float]]] = [
    ("Pelvis", None, (0.0, 0.0, 0.0)),
    ("LFemur", "Pelvis", (1.0, -1.0, 0.0)),
    ("LTibia", "LFemur", (0.0, -1.0, 0.0)),
    ("LFoot", "LTibia", (0.0, -1.0, 0.0)),
    ("LToes", "LFoot", (0.0, -0.3, 1.0)),
    ("LHeel", "LFoot", (0.0, -0.5, -1.0)),
    ("RFemur", "Pelvis", (-1.0, -1.0, 0.0)),
    ("RTibia", "RFemur", (0.0, -1.0, 0.0)),
    ("RFoot", "RTibia", (0.0, -1.0, 0.0)),
    ("RToes", "RFoot", (0.0, -0.3, 1.0)),
    ("RHeel", "RFoot", (0.0, -0.5, -1.0)),
    ("Thorax", "Pelvis", (0.0, 1.0, 0.0)),
    ("Head", "Thorax", (0.0, 1.0, 0.0)),
    ("LHumerus", "Thorax", (1.0, -0.2, 0.0)),
    ("LRadius", "LHumerus", (0.0, -1.0, 0.0)),
    ("LHand", "LRadius", (0.0, -1.0, 0.0)),
    ("RHumerus", "Thorax", (-1.0, -0.2, 0.0)),
    ("RRadius", "RHumerus", (0.0, -1.0, 0.0)),
    ("RHand", "RRadius", (0.0, -1.0, 0.0)),
]
_MAIN_CHILD = {"Thorax": "Head", "LFoot": "LToes", "RFoot": "RToes"}
_END = {"LToes", "LHeel", "RToes", "RHeel", "Head", "LHand", "RHand"}


def is_plug_in_gait(labels) -> bool:
    """Whether the labels hold the Plug-in Gait lower-body set (with LPSI/RPSI or SACR)."""
    have = {str(label).split(":")[-1].upper() for label in labels}
    return set(LOWER_BODY) <= have and ({"LPSI", "RPSI"} <= have or "SACR" in have)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def chord(h: np.ndarray, w: np.ndarray, k: np.ndarray, d: np.ndarray | float) -> np.ndarray:
    """Joint centre by the chord function, shapes (F, 3) -> (F, 3).

    ``J = K + (d^2 / |H - K|) u - d sqrt(1 - d^2 / |H - K|^2) v`` with u the unit vector
    from K to H and v the unit component of ``W - K`` orthogonal to u.
    """
    hk = h - k
    dist = np.linalg.norm(hk, axis=-1, keepdims=True)
    u = hk / dist
    wk = w - k
    v = _unit(wk - np.sum(wk * u, axis=-1, keepdims=True) * u)
    d = np.asarray(d, float)
    c = np.clip(d / dist, 0.0, 1.0)
    return k + d * c * u - d * np.sqrt(1.0 - c**2) * v


def _marker(markers: Markers, label: str) -> np.ndarray:
    for n, have in enumerate(markers.labels):
        if have.split(":")[-1].upper() == label:
            return markers.positions[:, n]
    raise DataFormatError(f"{markers.name}: no Plug-in Gait marker {label}")


def joint_centres(markers: Markers, leg_length_m: float | None = None) -> dict[str, np.ndarray]:
    """Joint centres (F, 3), metres, by joint name of the Plug-in Gait skeleton.

    ``leg_length_m``: the subject's measured leg length (default: estimated from the
    markers, ASIS to knee to ankle).
    """
    m = {label: _marker(markers, label) for label in LOWER_BODY}
    labels = {label.split(":")[-1].upper() for label in markers.labels}
    origin = 0.5 * (m["LASI"] + m["RASI"])
    left, up, fwd = np.moveaxis(_pelvis_frame(markers), -1, 0)
    r = MARKER_RADIUS_M
    inter_asis = float(np.nanmedian(np.linalg.norm(m["LASI"] - m["RASI"], axis=-1)))
    leg = leg_length_m or float(np.nanmedian(np.mean([
        np.linalg.norm(m[f"{s}ASI"] - m[f"{s}KNE"], axis=-1)
        + np.linalg.norm(m[f"{s}KNE"] - m[f"{s}ANK"], axis=-1) for s in "LR"], axis=0)))
    L = leg * 1000.0
    C = (0.115 * L - 15.3) / 1000.0
    x_dis = (0.1288 * L - 48.56) / 1000.0
    theta, beta = 0.5, 0.314
    x = C * np.cos(theta) * np.sin(beta) - (x_dis + r) * np.cos(beta)
    y = inter_asis / 2.0 - C * np.sin(theta)
    z = -C * np.cos(theta) * np.cos(beta) - (x_dis + r) * np.sin(beta)
    out: dict[str, np.ndarray] = {"Pelvis": origin}
    for s, sign in (("L", 1.0), ("R", -1.0)):
        hip = origin + x * fwd + sign * y * left + z * up
        knee = chord(hip, m[f"{s}THI"], m[f"{s}KNE"], WIDTH_PER_LEG_LENGTH["knee"] * leg / 2 + r)
        ankle = chord(knee, m[f"{s}TIB"], m[f"{s}ANK"],
                      WIDTH_PER_LEG_LENGTH["ankle"] * leg / 2 + r)
        out |= {f"{s}Femur": hip, f"{s}Tibia": knee, f"{s}Foot": ankle,
                f"{s}Toes": m[f"{s}TOE"], f"{s}Heel": m[f"{s}HEE"]}
    if not set(UPPER_BODY) <= labels:
        return out
    u = {label: _marker(markers, label) for label in UPPER_BODY}
    thorax = 0.5 * (u["C7"] + u["CLAV"])
    out["Thorax"] = thorax
    out["Head"] = 0.25 * (u["LFHD"] + u["RFHD"] + u["LBHD"] + u["RBHD"])
    trunk_up = _unit(thorax - origin)
    for s in "LR":
        shoulder = u[f"{s}SHO"] - (SHOULDER_OFFSET_M + r) * trunk_up
        wrist = 0.5 * (u[f"{s}WRA"] + u[f"{s}WRB"])
        elbow_marker = u[f"{s}ELB"]
        arm = _unit(shoulder - wrist)
        medial = thorax - elbow_marker
        medial = _unit(medial - np.sum(medial * arm, axis=-1, keepdims=True) * arm)
        elbow = elbow_marker + (WIDTH_PER_LEG_LENGTH["elbow"] * leg / 2 + r) * medial
        out |= {f"{s}Humerus": shoulder, f"{s}Radius": elbow, f"{s}Hand": wrist}
    return out


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations taking unit vectors a (3,) onto b (F, 3), shape (F, 3, 3)."""
    v = np.cross(a, b)
    c = b @ a
    vx = np.zeros(b.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx = vx - np.swapaxes(vx, -1, -2)
    k = (1.0 / np.maximum(1.0 + c, 1e-9))[..., None, None]
    return np.eye(3) + vx + vx @ vx * k


def markers_to_motion(markers: Markers, leg_length_m: float | None = None) -> Motion:
    """A :class:`Motion` on the Plug-in Gait skeleton from Plug-in Gait markers.

    Frames in which a needed marker is missing (NaN) are filled by linear interpolation
    over time (gaps at the ends take the nearest value).

    Raises
    ------
    DataFormatError
        When the lower-body marker set is incomplete or a marker has no valid frame.
    """
    if not is_plug_in_gait(markers.labels):
        have = {label.split(":")[-1].upper() for label in markers.labels}
        missing = ", ".join(sorted(set(LOWER_BODY) - have)) or "LPSI/RPSI or SACR"
        raise DataFormatError(f"{markers.name}: not a Plug-in Gait marker set; missing {missing}")
    filled = _fill_gaps(markers)
    centres = joint_centres(filled, leg_length_m)
    joints = [j for j in _JOINTS if j[0] in centres]
    names = tuple(j[0] for j in joints)
    parents = np.array([-1 if p is None else names.index(p) for _, p, _ in joints])
    X = np.stack([centres[n] for n in names], axis=1)  # (F, J, 3)
    F, J = X.shape[:2]
    lengths = np.linalg.norm(X[:, 1:] - X[:, parents[1:]], axis=-1)
    rest_dir = np.array([_unit(np.array(d)) if k else np.zeros(3)
                         for k, (_, _, d) in enumerate(joints)])
    offsets = np.zeros((J, 3))
    offsets[1:] = rest_dir[1:] * np.median(lengths, axis=0)[:, None]
    world = np.empty((F, J, 3, 3))
    local = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    local[:, 0] = world[:, 0] = _pelvis_frame(filled)
    trans = np.zeros((F, J, 3))
    for j in range(1, J):
        p = parents[j]
        trans[:, j] = np.einsum("fba,fb->fa", world[:, p], X[:, j] - X[:, p])
        kids = [c for c in range(J) if parents[c] == j]
        if not kids:
            world[:, j] = world[:, p]
            continue
        main = names.index(_MAIN_CHILD[names[j]]) if names[j] in _MAIN_CHILD else kids[0]
        bone = np.einsum("fba,fb->fa", world[:, p], X[:, main] - X[:, j])
        local[:, j] = _align(rest_dir[main], _unit(bone))
        world[:, j] = world[:, p] @ local[:, j]
    skel = Skeleton(names=names, parents=parents, offsets=offsets,
                    end_site=np.array([n in _END for n in names]))
    return Motion(skeleton=skel, fps=markers.fps, root_positions=X[:, 0].copy(),
                  rotations=local, local_translations=trans, name=markers.name,
                  provenance={**markers.provenance, "joint_centres": "plug-in gait"})


def _pelvis_frame(markers: Markers) -> np.ndarray:
    """World rotation of the pelvis (columns left, up, forward), shape (F, 3, 3)."""
    lasi, rasi = _marker(markers, "LASI"), _marker(markers, "RASI")
    labels = {label.split(":")[-1].upper() for label in markers.labels}
    if {"LPSI", "RPSI"} <= labels:
        sacrum = 0.5 * (_marker(markers, "LPSI") + _marker(markers, "RPSI"))
    else:
        sacrum = _marker(markers, "SACR")
    left = _unit(lasi - rasi)
    fwd = 0.5 * (lasi + rasi) - sacrum
    fwd = _unit(fwd - np.sum(fwd * left, axis=-1, keepdims=True) * left)
    up = np.cross(fwd, left)
    return np.stack([left, up, fwd], axis=-1)


def _fill_gaps(markers: Markers) -> Markers:
    from dataclasses import replace

    pos = markers.positions.copy()
    t = np.arange(markers.n_frames)
    for n in range(markers.n_markers):
        bad = np.isnan(pos[:, n]).any(axis=1)
        if bad.all():
            raise DataFormatError(f"{markers.name}: marker {markers.labels[n]} has no valid frame")
        if bad.any():
            for a in range(3):
                pos[bad, n, a] = np.interp(t[bad], t[~bad], pos[~bad, n, a])
    return replace(markers, positions=pos)
