"""What the refinement compares a trajectory with: per video frame, the silhouette as a
distance map, sample points and vertical extent; per video frame and sensor, the
accelerometer readings averaged with the triangle weights that make them comparable with
the second difference of the sensor's position."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..likelihoods.extent import SilhouetteExtent


@dataclass
class FrameObs:
    """One video frame's silhouette for the refinement (ideal pinhole image).

    Attributes:
        dist_out: (H, W) float32 distance from each pixel to the nearest silhouette pixel,
            px (0 on the silhouette).
        points: (Q, 2) float64 (u, v) px, the centres of the cells inside the silhouette
            eroded by a pixel (the coverage cells of the particle filter).
        extent: the silhouette's upper and lower edge per column.
    """

    dist_out: np.ndarray
    points: np.ndarray
    extent: SilhouetteExtent

    @classmethod
    def from_mask(cls, mask: np.ndarray, observer) -> FrameObs:
        """mask: (H, W) uint8 silhouette in the ideal image (nonzero = body); observer: the
        session's SilhouetteObserver (its cells and their centres)."""
        outside = (mask == 0).astype(np.uint8)
        dist = cv2.distanceTransform(outside, cv2.DIST_L2, 5)
        cells = observer.cells(mask).astype(bool)
        pts = np.ascontiguousarray(observer.cell_centres[cells], dtype=np.float64)
        return cls(dist, pts, SilhouetteExtent(mask))


def triangle_readings(video_t: np.ndarray, accel_t: np.ndarray, f: np.ndarray,
                      saturated: np.ndarray, valid: np.ndarray, dt: float):
    """The readings around each video time, weighted by the triangle max(0, 1 - |s| / dt).

    The second difference (p(t + dt) - 2 p(t) + p(t - dt)) / dt^2 of a position is exactly
    the triangle-weighted mean of its acceleration over [t - dt, t + dt], so this is what
    the refinement's body-motion term compares it with.

    Args:
        video_t: (T,) float64 video frame times, s, session clock.
        accel_t: (K,) float64 sample times, s, increasing.
        f: (K, 9, 3) float64 specific force, m/s^2, sensor axes.
        saturated: (K, 9, 3) bool, the axis read 0 or 4095 counts.
        valid: (T,) bool, the video frame has readings (no gap; accel_at_video_times).
        dt: video frame period, s.
    Returns:
        fm (T, 9, 3) float64 m/s^2 and ok (T, 9) bool: a sensor is left out of a frame
        whose window holds fewer than two samples or a saturated one.
    """
    n = video_t.size
    fm = np.zeros((n, 9, 3))
    ok = np.zeros((n, 9), bool)
    lo = np.searchsorted(accel_t, video_t - dt, side="right")
    hi = np.searchsorted(accel_t, video_t + dt, side="left")
    for i in range(n):
        k = slice(lo[i], hi[i])
        w = 1.0 - np.abs(accel_t[k] - video_t[i]) / dt
        if w.size < 2 or not valid[i] or w.sum() <= 0:
            continue
        fm[i] = np.einsum("k,ksc->sc", w / w.sum(), f[k])
        ok[i] = ~saturated[k].any(axis=(0, 2))
    return fm, ok
