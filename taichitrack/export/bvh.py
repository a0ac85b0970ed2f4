"""Tracked postures as a BVH (BioVision Hierarchy) file for Blender and other tools.

The file draws the body model's skeleton: a ROOT ``Hips`` at the pelvis (L5 pivot) with
six channels, ``Neck`` and ``Head`` rigid with the torso, and two-bone chains for the four
limbs (``LeftArm`` -> ``LeftForeArm`` -> End Site at the wrist, ``LeftUpLeg`` ->
``LeftLeg`` -> End Site at the ankle, and the same on the right). See docs/bvh.md.

Axes and units: BVH coordinates are centimetres with Y up and the subject facing +X,
(x_b, y_b, z_b) = 100 * (x, z, -y) for a world point (x, y, z) in metres (z up). Blender's
default import (Y up, -Z forward) maps (x_b, y_b, z_b) to (x_b, -z_b, y_b), so with its
scale set to 0.01 the figure lands on our world coordinates, in metres.

The OFFSETs draw the reference pose (CONVENTIONS.md), the rest pose every rotation is
relative to: with all rotation channels zero the figure stands in the reference pose.
Each joint's rotation is the rotation of its anatomical segment frame relative to its
parent's, written as intrinsic Euler angles in degrees in the order of its CHANNELS line,
``Zrotation Xrotation Yrotation`` (R = Rz Rx Ry).
"""

from __future__ import annotations

from typing import TextIO

import numpy as np

from ..atomic import atomic_text
from ..body.model import LOWER_PART, UPPER_PART, BodyModel
from ..body.state import STATE_DIM

#: World (x, y, z) metres -> BVH axes (x_b, y_b, z_b): x_b = x, y_b = z, z_b = -y.
M_WORLD_TO_BVH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: BVH length unit per metre (the file is in centimetres).
UNITS_PER_M = 100.0
#: Rotation channel order of every joint: intrinsic, R = Rz(z) Rx(x) Ry(y).
ROTATION_ORDER = "ZXY"

#: (joint, parent) in file order; the limbs follow LIMBS order (left arm, right arm, ...).
_HIERARCHY = (("Hips", None), ("Neck", "Hips"), ("Head", "Neck"),
              ("LeftArm", "Hips"), ("LeftForeArm", "LeftArm"),
              ("RightArm", "Hips"), ("RightForeArm", "RightArm"),
              ("LeftUpLeg", "Hips"), ("LeftLeg", "LeftUpLeg"),
              ("RightUpLeg", "Hips"), ("RightLeg", "RightUpLeg"))
_LIMB_JOINTS = (("LeftArm", "LeftForeArm"), ("RightArm", "RightForeArm"),
                ("LeftUpLeg", "LeftLeg"), ("RightUpLeg", "RightLeg"))
_END_SITES = ("Head", "LeftForeArm", "RightForeArm", "LeftLeg", "RightLeg")

#: BVH joint -> the named joint (CONVENTIONS.md) at that joint's position.
BVH_TO_JOINT = {"Hips": "pelvis", "Neck": "neck", "Head": "head",
                "LeftArm": "l_shoulder", "LeftForeArm": "l_elbow",
                "RightArm": "r_shoulder", "RightForeArm": "r_elbow",
                "LeftUpLeg": "l_hip", "LeftLeg": "l_knee",
                "RightUpLeg": "r_hip", "RightLeg": "r_knee"}
#: BVH joint whose End Site is a named joint (in Blender: that bone's tail). The End Site
#: of ``Head`` is the top of the head (head_radius above the head centre), no named joint.
END_SITE_TO_JOINT = {"LeftForeArm": "l_wrist", "RightForeArm": "r_wrist",
                     "LeftLeg": "l_ankle", "RightLeg": "r_ankle"}


def bvh_joint_names() -> tuple[str, ...]:
    """Names of the BVH joints in file (and MOTION column) order, End Sites excluded."""
    return tuple(name for name, _ in _HIERARCHY)


def named_joint_sources() -> dict[str, tuple[str, bool]]:
    """Named joint -> (BVH joint, is_end_site) for the 15 joints of CONVENTIONS.md."""
    out = {j: (b, False) for b, j in BVH_TO_JOINT.items()}
    out.update({j: (b, True) for b, j in END_SITE_TO_JOINT.items()})
    return out


def euler_zxy(R: np.ndarray) -> np.ndarray:
    """Intrinsic Z-X-Y Euler angles (z, x, y) in radians of rotations R = Rz Rx Ry.

    ``R``: (..., 3, 3) float64 rotation matrices. Returns (..., 3) float64. At the gimbal
    (x = +-90 deg) the y angle is set to 0 and z carries the whole rotation about the
    vertical; the result reproduces R to rounding either way.
    """
    R = np.asarray(R, dtype=np.float64)
    cx = np.hypot(R[..., 2, 0], R[..., 2, 2])
    x = np.arctan2(R[..., 2, 1], cx)
    regular = cx > 1e-9
    z = np.where(regular, np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
                 np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    y = np.where(regular, np.arctan2(-R[..., 2, 0], R[..., 2, 2]), 0.0)
    return np.stack([z, x, y], axis=-1)


def _subject_params(states: np.ndarray) -> np.ndarray:
    params = states[:, 26:STATE_DIM]
    if not np.allclose(params, params[0], rtol=0.0, atol=1e-9):
        worst = int(np.argmax(np.ptp(params, axis=0)))
        raise ValueError(f"BVH export needs constant subject parameters (state indices "
                         f"26-37), but index {26 + worst} varies over the frames; a BVH "
                         f"skeleton has one set of bone lengths")
    return params[0]


def rest_offsets(model: BodyModel, params: np.ndarray) -> dict[str, np.ndarray]:
    """OFFSET of every joint (and ``<joint>/End Site``), metres, world axes (z up).

    ``params``: (12,) float64 subject parameters (state indices 26-37). The root's offset is
    the pelvis position in the reference pose, standing with the lower ankle on
    ``ankle_height``; every other offset is relative to its parent in the reference pose.
    """
    m = model.m
    p = np.asarray(params, dtype=np.float64)
    leg_reach = [p[3 * k + 2] - p[3 * k + 1] for k in (2, 3)]
    off = {"Hips": np.array([0.0, 0.0, m.ankle_height + m.shank_length + max(leg_reach)]),
           "Neck": np.array([0.0, 0.0, m.torso_length]),
           "Head": np.array([0.0, 0.0, m.neck_length]),
           "Head/End Site": np.array([0.0, 0.0, m.head_radius])}
    for limb, (upper, lower) in enumerate(_LIMB_JOINTS):
        par = p[3 * limb:3 * limb + 3]
        off[upper] = model.R0 @ model.l0(limb, par)
        off[lower] = np.array([0.0, 0.0, -par[2]])
        off[lower + "/End Site"] = np.array([0.0, 0.0, -model.lower_length[limb]])
    return off


def local_rotations(model: BodyModel, state: np.ndarray) -> dict[str, np.ndarray]:
    """Each BVH joint's (3, 3) rotation relative to its parent, world axes, for one (38,)
    state (metres, radians). ``Hips``: the torso's orientation in the world."""
    pose = model.forward(state)
    Rt = pose.seg_R[0]
    rot = {"Hips": Rt, "Neck": np.eye(3), "Head": np.eye(3)}
    for limb, (upper, lower) in enumerate(_LIMB_JOINTS):
        Ru, Rl = pose.seg_R[UPPER_PART[limb]], pose.seg_R[LOWER_PART[limb]]
        rot[upper] = Rt.T @ Ru
        rot[lower] = Ru.T @ Rl
    return rot


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6f}" for x in v)


def _hierarchy_lines(offsets: dict[str, np.ndarray]) -> list[str]:
    M = M_WORLD_TO_BVH * UNITS_PER_M
    children: dict[str | None, list[str]] = {}
    for name, parent in _HIERARCHY:
        children.setdefault(parent, []).append(name)
    lines = ["HIERARCHY"]

    def emit(name: str, depth: int) -> None:
        ind = "\t" * depth
        lines.append(f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET {_fmt(M @ offsets[name])}")
        if depth == 0:
            lines.append(f"{ind}\tCHANNELS 6 Xposition Yposition Zposition "
                         "Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{ind}\tCHANNELS 3 Zrotation Xrotation Yrotation")
        for child in children.get(name, []):
            emit(child, depth + 1)
        if name in _END_SITES:
            lines.extend([f"{ind}\tEnd Site", f"{ind}\t{{",
                          f"{ind}\t\tOFFSET {_fmt(M @ offsets[name + '/End Site'])}",
                          f"{ind}\t}}"])
        lines.append(f"{ind}}}")

    emit("Hips", 0)
    return lines


def motion_channels(model: BodyModel, states: np.ndarray) -> np.ndarray:
    """(N, 36) float64 MOTION values for (N, 38) states: the root position in centimetres
    (BVH axes), then per joint in file order the Z, X, Y Euler angles in degrees, each
    channel unwrapped over the frames (no 360-degree jumps)."""
    states = np.atleast_2d(np.asarray(states, dtype=np.float64))
    names = bvh_joint_names()
    M = M_WORLD_TO_BVH
    n = states.shape[0]
    Rb = np.zeros((n, len(names), 3, 3))
    for i, st in enumerate(states):
        rot = local_rotations(model, st)
        for j, name in enumerate(names):
            Rb[i, j] = M @ rot[name] @ M.T
    angles = np.unwrap(euler_zxy(Rb), axis=0)
    pos = states[:, 0:3] @ M.T * UNITS_PER_M
    return np.concatenate([pos, np.degrees(angles).reshape(n, -1)], axis=1)


def write_bvh(fh: TextIO, model: BodyModel, states: np.ndarray, frame_time_s: float) -> None:
    """Write ``states`` as a BVH file to the text stream ``fh``.

    Args:
        fh: text stream open for writing.
        model: the subject's body model (measurements give the lengths the state lacks).
        states: (N, 38) float64 posture states, N >= 1 (metres, radians, world frame),
            with constant subject parameters (indices 26-37).
        frame_time_s: the real period between two states, seconds (the video's), written
            as ``Frame Time`` exactly.

    Raises:
        ValueError: wrong shape, non-finite values, a non-positive frame time, or subject
            parameters that vary over the frames.
    """
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != STATE_DIM or states.shape[0] < 1:
        raise ValueError(f"Expected states of shape (N, {STATE_DIM}) with N >= 1, "
                         f"got {states.shape}")
    if not np.all(np.isfinite(states)):
        raise ValueError("Expected finite states, got NaN or infinity")
    frame_time_s = float(frame_time_s)
    if not np.isfinite(frame_time_s) or frame_time_s <= 0:
        raise ValueError(f"Expected a positive frame time in seconds, got {frame_time_s!r}")
    params = _subject_params(states)
    lines = _hierarchy_lines(rest_offsets(model, params))
    values = motion_channels(model, states)
    lines += ["MOTION", f"Frames: {states.shape[0]}", f"Frame Time: {frame_time_s!r}"]
    lines += [_fmt(row) for row in values]
    fh.write("\n".join(lines) + "\n")


def save_bvh(path, model: BodyModel, states: np.ndarray, frame_time_s: float) -> None:
    """:func:`write_bvh` to the file ``path`` atomically (``"-"``: standard output)."""
    with atomic_text(path) as fh:
        write_bvh(fh, model, states, frame_time_s)
