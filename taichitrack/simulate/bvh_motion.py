"""Motions from motion-capture BVH files, retargeted to our subject's body model.

:func:`motion_from_bvh` reads any BVH (any channel order per joint, position channels on
any joint, any length unit and up axis), finds the 15 named joints by name, and solves
each frame's 38-D state analytically: the torso from the pelvis -> neck axis and the
hip/shoulder left-right line, each limb from its upper and lower segment directions.
Directions are retargeted, not lengths: the subject keeps its own measurements.
See docs/bvh.md.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body.model import TORSO_LIMITS, BodyModel, rotation_zyx
from ..body.state import JOINTS
from ..errors import InputError
from .motion import Motion, with_reference_lead_in

#: Seconds of reference pose, then of blending into the clip, before the clip starts in
#: the motions of :func:`motion_from_bvh`.
LEAD_HOLD_S, LEAD_BLEND_S = 1.5, 1.0
LEAD_IN_S = LEAD_HOLD_S + LEAD_BLEND_S


class BVHError(InputError, ValueError):
    """A file is not a BVH, is malformed, or lacks the joints a retargeting needs."""


@dataclass(frozen=True)
class BVHClip:
    """A parsed BVH file. Joints include End Sites (named ``<parent>/End Site``).

    Attributes:
        names: (J,) joint names in file order, parents before children.
        parents: (J,) int, parent index, -1 for the root.
        offsets: (J, 3) float64 OFFSETs, file units and axes.
        channels: per joint, its channel names (End Sites: none).
        columns: per joint, its first column in ``values``.
        frame_time: seconds between frames.
        values: (N, C) float64 MOTION values (positions in file units, angles in degrees).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    columns: tuple[int, ...]
    frame_time: float
    values: np.ndarray


_CHANNELS = {f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}


def parse_bvh(text: str, source="<string>") -> BVHClip:
    """Parse BVH text; raise :class:`BVHError` (a ValueError) naming ``source``."""
    tok = text.split()
    if not tok or tok[0] != "HIERARCHY":
        raise BVHError(source, "not a BVH file (it does not start with HIERARCHY)")
    names, parents, offsets, channels, columns = [], [], [], [], []
    stack: list[int] = []
    i, ncol = 1, 0
    try:
        while True:
            t = tok[i]
            i += 1
            if t in ("ROOT", "JOINT", "End"):
                if t == "End":
                    i += 1  # "Site"
                    name = names[stack[-1]] + "/End Site"
                else:
                    name = tok[i]
                    i += 1
                names.append(name)
                parents.append(stack[-1] if stack else -1)
                offsets.append(np.zeros(3))
                channels.append(())
                columns.append(ncol)
                if tok[i] != "{":
                    raise BVHError(source, f"expected '{{' after {t} {name}")
            elif t == "{":
                stack.append(len(names) - 1)
            elif t == "}":
                stack.pop()
                if not stack:
                    break
            elif t == "OFFSET":
                offsets[stack[-1]] = np.array([float(v) for v in tok[i:i + 3]])
                i += 3
            elif t == "CHANNELS":
                n = int(tok[i])
                ch = tuple(tok[i + 1:i + 1 + n])
                if any(c.capitalize() not in _CHANNELS for c in ch):
                    raise BVHError(source, f"unknown channel in {ch}")
                channels[stack[-1]] = tuple(c.capitalize() for c in ch)
                columns[stack[-1]] = ncol
                ncol += n
                i += 1 + n
            else:
                raise BVHError(source, f"unexpected word {t!r} in HIERARCHY")
        if tok[i] != "MOTION" or tok[i + 1] != "Frames:" or tok[i + 3:i + 5] != ["Frame",
                                                                                 "Time:"]:
            raise BVHError(source, "expected MOTION, Frames: and Frame Time: after HIERARCHY")
        n_frames, frame_time = int(tok[i + 2]), float(tok[i + 5])
        values = np.array(tok[i + 6:i + 6 + n_frames * ncol], dtype=np.float64)
    except (IndexError, ValueError) as exc:
        if isinstance(exc, BVHError):
            raise
        raise BVHError(source, f"malformed or truncated BVH ({exc})") from None
    if values.size != n_frames * ncol or n_frames < 1:
        raise BVHError(source, f"expected {n_frames} frames of {ncol} values, "
                               f"got {values.size} values")
    if not (np.isfinite(frame_time) and frame_time > 0) or not np.all(np.isfinite(values)):
        raise BVHError(source, "non-finite values or a non-positive Frame Time")
    return BVHClip(tuple(names), np.array(parents), np.array(offsets), tuple(channels),
                   tuple(columns), frame_time, values.reshape(n_frames, ncol))


def read_bvh(path) -> BVHClip:
    """Read and parse a BVH file (see :func:`parse_bvh`)."""
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as exc:
        raise BVHError(path, f"cannot read it ({exc.strerror})") from None
    return parse_bvh(text, path)


def _axis_rot(axis: int, rad: np.ndarray) -> np.ndarray:
    c, s = np.cos(rad), np.sin(rad)
    R = np.zeros(rad.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def global_positions(clip: BVHClip) -> np.ndarray:
    """(N, J, 3) float64 joint positions of every frame, file units and axes.

    Local transform: translation = OFFSET, or the joint's position channels where it has
    them; rotation = elementary rotations in the listed channel order (intrinsic).
    """
    n = clip.values.shape[0]
    P = np.zeros((n, len(clip.names), 3))
    G = np.zeros((n, len(clip.names), 3, 3))
    for k, par in enumerate(clip.parents):
        chans, col = clip.channels[k], clip.columns[k]
        t = np.tile(clip.offsets[k], (n, 1))
        R = np.broadcast_to(np.eye(3), (n, 3, 3))
        for c, ch in enumerate(chans):
            axis, v = "XYZ".index(ch[0]), clip.values[:, col + c]
            if ch.endswith("position"):
                t[:, axis] = v
            else:
                R = R @ _axis_rot(axis, np.radians(v))
        if par < 0:
            P[:, k], G[:, k] = t, R
        else:
            P[:, k] = P[:, par] + np.einsum("nij,nj->ni", G[:, par], t)
            G[:, k] = G[:, par] @ R
    return P


# -- finding the joints by name ----------------------------------------------------------
_CENTRE = {"pelvis": ("hips", "pelvis", "hip", "root"),
           "neck": ("lowerneck", "neck", "neck1", "neck01", "neckbase"),
           "head": ("head",)}
_LIMB_ROLES = {"shoulder": ("upperarm", "arm", "uparm", "humerus", "shoulder"),
               "elbow": ("forearm", "lowerarm", "elbow", "lowarm", "radius"),
               "wrist": ("hand", "wrist"),
               "hip": ("upleg", "upperleg", "thigh", "hip", "femur"),
               "knee": ("leg", "lowerleg", "knee", "shin", "calf", "lowleg", "tibia", "shank"),
               "ankle": ("foot", "ankle")}
_BASES = {b for v in _LIMB_ROLES.values() for b in v}
_SIDED = (r"^(left|right)(.+)$", r"^(.+?)(left|right)$", r"^(l|r)[_.\- ](.+)$",
          r"^(.+)[_.\- ](l|r)$", r"^(l|r)(.+)$", r"^(.+)(l|r)$")


def _side_and_base(name: str) -> tuple[str, str]:
    """('l' | 'r' | '', base) of a joint name, e.g. 'mixamorig:LeftArm' -> ('l', 'arm')."""
    n = name.split(":")[-1].lower()
    for k, pat in enumerate(_SIDED):
        mt = re.match(pat, n)
        if not mt:
            continue
        a, b = mt.groups()
        side, base = (a, b) if a in ("left", "right", "l", "r") else (b, a)
        base = re.sub(r"[_.\- ]", "", base)
        if k < 2 or base in _BASES:
            return side[0], base
    return "", re.sub(r"[_.\- ]", "", n)


def _is_ancestor(parents: np.ndarray, a: int, b: int) -> bool:
    while b >= 0:
        b = parents[b]
        if b == a:
            return True
    return False


def find_joints(clip: BVHClip, source="<string>") -> dict[str, int]:
    """Index in ``clip.names`` of each named joint of CONVENTIONS.md ('head' optional)."""
    keys = [(i, *_side_and_base(nm)) for i, nm in enumerate(clip.names) if "/" not in nm]
    found: dict[str, int] = {}
    for role, bases in _CENTRE.items():
        for b in bases:
            hit = [i for i, s, base in keys if s == "" and base == b]
            if hit:
                found[role] = hit[0]
                break
    if "pelvis" not in found:
        found["pelvis"] = 0
    for side in "lr":
        for chain in (("shoulder", "elbow", "wrist"), ("hip", "knee", "ankle")):
            prev = found["pelvis"]
            for role in chain:
                cands = [i for b in _LIMB_ROLES[role] for i, s, base in keys
                         if s == side and base == b and _is_ancestor(clip.parents, prev, i)]
                if not cands and role in ("wrist", "ankle") and prev != found["pelvis"]:
                    end = clip.names[prev] + "/End Site"  # e.g. our own exporter's files
                    cands = [i for i, nm in enumerate(clip.names) if nm == end]
                if not cands:
                    break
                found[f"{side}_{role}"] = prev = cands[0]
    need = ["pelvis", "neck"] + [f"{s}_{r}" for s in "lr" for r in _LIMB_ROLES]
    missing = [r for r in need if r not in found]
    if missing:
        raise BVHError(source, f"lacks the joints {missing} (found joints: "
                               f"{[n for n in clip.names if '/' not in n]})")
    return found


# -- units, axes ---------------------------------------------------------------------------
#: Length units a BVH may use, metres per file unit (CMU's is 1/0.45 inch).
UNITS_M = (1.0, 0.3048, 0.1, 0.05644, 0.0254, 0.01, 0.001)


def _unit(P: np.ndarray, j: dict[str, int]) -> float:
    """Metres per file unit: the ankle-knee-hip-pelvis-neck(-head) chain of a human is
    about 1.5 m whatever the pose."""
    chain = ["l_ankle", "l_knee", "l_hip", "pelvis", "neck"] + (["head"] if "head" in j
                                                                 else [])
    pts = P[:, [j[c] for c in chain]]
    length = np.median(np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1))
    target = 1.5 if "head" in j else 1.35
    return min(UNITS_M, key=lambda u: abs(np.log(max(u * length, 1e-12) / target)))


def _to_z_up(P: np.ndarray, j: dict[str, int]) -> np.ndarray:
    """Rotation (3, 3) taking the file's axes to z-up ones (up from the feet to the neck)."""
    up = np.median(P[:, j["neck"]] - 0.5 * (P[:, j["l_ankle"]] + P[:, j["r_ankle"]]), axis=0)
    u = int(np.argmax(np.abs(up)))
    z = np.sign(up[u]) * np.eye(3)[u]
    x = np.eye(3)[(u + 1) % 3]
    return np.stack([x, np.cross(z, x), z])


def _unit_vec(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def torso_frames(J: np.ndarray) -> np.ndarray:
    """(N, 3, 3) torso frames (columns x anterior, y left, z up the spine) from (N, 15, 3)
    joints in JOINTS order: z from pelvis to neck, y from the right to the left hip and
    shoulder (averaged), made orthogonal to z."""
    z = _unit_vec(J[:, 1] - J[:, 0])
    y = _unit_vec(J[:, 9] - J[:, 12]) + _unit_vec(J[:, 3] - J[:, 6])
    y = _unit_vec(y - np.sum(y * z, axis=1, keepdims=True) * z)
    return np.stack([np.cross(y, z), y, z], axis=2)


# -- analytic inverse kinematics -----------------------------------------------------------
def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _into(q, lo, hi):
    """The 2-pi representative of angle q nearest to [lo, hi], and its distance to it."""
    reps = q + 2 * np.pi * np.array([-1.0, 0.0, 1.0])
    dist = np.maximum(lo - reps, 0) + np.maximum(reps - hi, 0)
    k = int(np.argmin(dist + 1e-9 * np.abs(reps - 0.5 * (lo + hi))))
    return reps[k], dist[k]


def limb_ik(limb: int, d: np.ndarray, f: np.ndarray, limits: np.ndarray,
            prev: np.ndarray) -> np.ndarray:
    """The 5 joint angles (radians) of a limb from unit directions in the torso frame.

    ``d``: (3,) proximal -> middle joint, ``f``: (3,) middle -> distal joint, both unit
    vectors in the torso frame; ``limits``: (5, 2) radians; ``prev``: (5,) the previous
    frame's angles (continuity between the two Euler branches, twist of a straight limb).
    The upper rotation is Rx(a q0) Ry(-q1) Rz(c q2), the lower Ry(e q3) Rz(.) (checked
    against BodyModel by the tests); supination / knee rotation are left at 0.
    """
    a, c = (1.0, -1.0) if limb in (0, 2) else (-1.0, 1.0)
    bend = 1.0 if limb < 2 else -1.0  # forearm bends to the upper frame's +x, shank to -x
    phi = np.arctan2(d[1], -d[2])
    theta = np.arctan2(-d[0], np.hypot(d[1], d[2]))
    q3 = np.arccos(np.clip(d @ f, -1.0, 1.0))
    best, best_cost = None, np.inf
    for ph, th in ((phi, theta), (phi + np.pi, np.pi - theta)):
        p = (_axis_rot(0, np.float64(ph)) @ _axis_rot(1, np.float64(th))).T @ f
        w = np.clip((np.hypot(p[0], p[1]) - 0.017) / (0.087 - 0.017), 0.0, 1.0)  # 1-5 deg
        psi_bend = np.arctan2(bend * p[1], bend * p[0])
        q2 = c * prev[2] + w * _wrap(psi_bend - c * prev[2])
        q = np.array([a * ph, -th, c * q2, q3, 0.0])
        cost = 0.0
        for k in range(3):
            q[k], excess = _into(q[k], *limits[k])
            cost += 100.0 * excess + abs(_wrap(q[k] - prev[k]))
        if cost < best_cost:
            best, best_cost = q, cost
    return np.clip(best, limits[:, 0], limits[:, 1])


def retarget(J: np.ndarray, model: BodyModel, frame_time: float, x=0.0, y=0.0,
             yaw=0.0) -> np.ndarray:
    """(N, 38) float64 states (metres, radians, world frame) of ``model``'s subject
    following the clip joints ``J``: (N, 15, 3) float64, JOINTS order, metres, any z-up
    frame, ``frame_time`` seconds apart. Subject parameters: ``model.default_params()``;
    placement and heading as in :func:`motion_from_bvh`."""
    n = J.shape[0]
    R_clip = torso_frames(J)
    n0 = max(1, min(n, int(round(0.2 / frame_time))))
    x0 = R_clip[:n0, :, 0].mean(axis=0)
    Q = rotation_zyx(yaw - np.arctan2(x0[1], x0[0]), 0.0, 0.0)
    R = Q @ R_clip
    ang = np.stack([np.arctan2(R[:, 1, 0], R[:, 0, 0]), -np.arcsin(np.clip(R[:, 2, 0], -1, 1)),
                    np.arctan2(R[:, 2, 1], R[:, 2, 2])], axis=1)
    ang[:, 0] = np.unwrap(ang[:, 0])
    ang[:, 1:] = np.clip(ang[:, 1:], TORSO_LIMITS[:, 0], TORSO_LIMITS[:, 1])
    params = model.default_params()
    states = np.zeros((n, 38))
    states[:, 3:6] = ang
    states[:, 26:38] = params
    pairs = ((3, 4, 5), (6, 7, 8), (9, 10, 11), (12, 13, 14))
    prev = np.zeros((4, 5))
    for i in range(n):
        Rt = rotation_zyx(*ang[i])
        for limb, (p0, p1, p2) in enumerate(pairs):
            d = Rt.T @ Q @ _unit_vec(J[i, p1] - J[i, p0])
            f = Rt.T @ Q @ _unit_vec(J[i, p2] - J[i, p1])
            prev[limb] = limb_ik(limb, d, f, model.limits[limb], prev[limb])
        states[i, 6:26] = prev.ravel()
    # the pelvis: the clip's hip-centre displacement scaled by the leg-length ratio
    leg = np.linalg.norm(J[:, [10, 13]] - J[:, [9, 12]], axis=2) + np.linalg.norm(
        J[:, [11, 14]] - J[:, [10, 13]], axis=2)
    k = (0.5 * (params[8] + params[11]) + model.m.shank_length) / np.median(leg)
    hip_mid = 0.5 * (J[:, 9] + J[:, 12])
    hip_off = np.array([0.0, 0.0, 0.5 * (params[7] + params[10])])
    Rts = np.stack([rotation_zyx(*a) for a in ang])
    pel = k * (hip_mid - hip_mid[0]) @ Q.T - Rts @ hip_off
    pel[:, :2] += np.array([x, y]) - pel[0, :2]
    states[:, 0:3] = pel
    ankles = np.array([model.forward(s).joints[[11, 14], 2].min() for s in states[:n0]])
    states[:, 2] += model.m.ankle_height - ankles.mean()
    return states


def clip_joints(path, unit_m: float | None = None) -> tuple[np.ndarray, float]:
    """The 15 named joints of a BVH clip: ((N, 15, 3) float64 positions in metres, JOINTS
    order, z up, the file's own heading; the frame time in seconds). A clip without a head
    joint gets its neck position as the head.

    ``unit_m``: metres per file unit, detected from the skeleton's size when None (one of
    UNITS_M: m, ft, dm, CMU's 0.05644 m, inch, cm, mm).
    """
    clip = read_bvh(path)
    if clip.values.shape[0] < 2:
        raise BVHError(path, "needs at least 2 frames of motion")
    idx = find_joints(clip, path)
    P = global_positions(clip)
    unit = _unit(P, idx) if unit_m is None else float(unit_m)
    C = _to_z_up(P, idx)
    return unit * P[:, [idx.get(j, idx["neck"]) for j in JOINTS]] @ C.T, clip.frame_time


def motion_from_bvh(path, model: BodyModel, x=0.0, y=0.0, yaw=0.0,
                    unit_m: float | None = None) -> Motion:
    """A motion of ``model``'s subject following the mocap clip in the BVH file ``path``.

    The clip is turned to face +x at its start, then placed with its pelvis at floor
    position (x, y) metres facing ``yaw`` radians (world frame), its lowest ankle on
    ``ankle_height`` over the first 0.2 s; a reference-pose lead-in is prepended
    (:func:`with_reference_lead_in`), so the clip's first frame is at
    ``LEAD_IN_S`` seconds. ``unit_m``: see :func:`clip_joints`.

    Raises:
        BVHError (a ValueError): not a BVH, malformed, or lacking the needed joints.
    """
    J, frame_time = clip_joints(path, unit_m)
    states = retarget(J, model, frame_time, x, y, yaw)
    times = np.arange(states.shape[0]) * frame_time
    motion = Motion.from_samples(times, states, Path(path).stem)
    return with_reference_lead_in(motion, model.reference_state(x, y, yaw),
                                  hold_s=LEAD_HOLD_S, blend_s=LEAD_BLEND_S)
