"""CSV export: one row per video frame, joint angles in degrees, named joints in metres."""

from __future__ import annotations

import csv

import numpy as np

from ..body.state import JOINTS, PARTS, state_names


def csv_header() -> list[str]:
    """Column names: time, frame, 23 angles (deg), pelvis position (m), 15 x 3 joints (m),
    9 confidences."""
    names = state_names()
    cols = ["time_s", "frame"]
    cols += [f"{n}_deg" for n in names[3:26]]
    cols += [f"{j}_{a}" for j in JOINTS for a in "xyz"]
    cols += [f"confidence_{p}" for p in PARTS]
    return cols


def write_csv(fh, times: np.ndarray, states: np.ndarray, joints: np.ndarray,
              confidence: np.ndarray) -> None:
    """Write the tracking result.

    Args:
        fh: text file open for writing.
        times: (N,) float64 video times, s. states: (N, 38). joints: (N, 15, 3) metres,
            world frame. confidence: (N, 9) in [0, 1].
    """
    w = csv.writer(fh, lineterminator="\n")
    w.writerow(csv_header())
    ang = np.degrees(states[:, 3:26])
    for i in range(times.size):
        row = [f"{times[i]:.4f}", str(i)]
        row += [f"{v:.3f}" for v in ang[i]]
        row += [f"{v:.5f}" for v in joints[i].ravel()]
        row += [f"{v:.4f}" for v in confidence[i]]
        w.writerow(row)
