"""Accuracy of a tracking result against the session's ground truth."""

from __future__ import annotations

import numpy as np

from .body.state import JOINTS, state_names

#: State indices compared as joint angles: torso yaw/pitch/roll and the 20 limb angles.
ANGLE_INDEX = np.arange(3, 26)


def evaluate(est_joints: np.ndarray, gt_joints: np.ndarray, est_states: np.ndarray,
             gt_states: np.ndarray) -> dict:
    """Errors of a tracked session.

    Args:
        est_joints, gt_joints: (N, 15, 3) float64 named joints, metres, world frame.
        est_states, gt_states: (N, 38) float64 states (angles in radians).
    Returns:
        dict with mpjpe_mm, root_relative_mpjpe_mm, per_joint_mm {joint: mm},
        angle_error_deg (mean absolute over the 23 angles), per_angle_deg, frames,
        and the 95th percentile of the per-frame MPJPE (p95_frame_mpjpe_mm).
    """
    if est_joints.shape != gt_joints.shape or est_states.shape != gt_states.shape:
        raise ValueError(f"Expected matching shapes, got {est_joints.shape} vs "
                         f"{gt_joints.shape} and {est_states.shape} vs {gt_states.shape}")
    err = np.linalg.norm(est_joints - gt_joints, axis=2) * 1000.0  # (N, 15) mm
    rel_e = est_joints - est_joints[:, :1]
    rel_g = gt_joints - gt_joints[:, :1]
    rel = np.linalg.norm(rel_e - rel_g, axis=2)[:, 1:] * 1000.0
    d = est_states[:, ANGLE_INDEX] - gt_states[:, ANGLE_INDEX]
    d = (d + np.pi) % (2 * np.pi) - np.pi
    ad = np.degrees(np.abs(d))
    names = state_names()
    return {
        "frames": int(err.shape[0]),
        "mpjpe_mm": float(err.mean()),
        "root_relative_mpjpe_mm": float(rel.mean()),
        "p95_frame_mpjpe_mm": float(np.percentile(err.mean(axis=1), 95)),
        "per_joint_mm": {j: float(err[:, k].mean()) for k, j in enumerate(JOINTS)},
        "angle_error_deg": float(ad.mean()),
        "per_angle_deg": {names[i]: float(ad[:, k].mean()) for k, i in enumerate(ANGLE_INDEX)},
    }


def format_report(r: dict) -> str:
    """A human-readable table of an evaluate() result."""
    lines = [f"frames                  {r['frames']}",
             f"MPJPE                   {r['mpjpe_mm']:7.1f} mm",
             f"root-relative MPJPE     {r['root_relative_mpjpe_mm']:7.1f} mm",
             f"95th pct frame MPJPE    {r['p95_frame_mpjpe_mm']:7.1f} mm",
             f"joint-angle error       {r['angle_error_deg']:7.1f} deg", "", "per joint (mm):"]
    for j, v in r["per_joint_mm"].items():
        lines.append(f"  {j:<12s} {v:7.1f}")
    return "\n".join(lines)
