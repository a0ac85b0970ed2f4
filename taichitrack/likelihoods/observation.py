"""What the tracker observes at each video frame: the undistorted silhouette and the nine
accelerometer readings resampled at the video times (paper section III-A)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..body.camera import Camera
from ..capture.protocol import counts_to_mps2, saturation
from .background import BackgroundModel

#: A gap between accelerometer samples longer than this leaves the video frames inside it
#: without accelerometer readings (lost frames are never invented), seconds.
MAX_ACCEL_GAP_S = 0.25
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


@dataclass
class AccelAtVideo:
    """Accelerometer readings at the video times.

    Attributes:
        f: (N, 9, 3) float64 specific force, m/s^2, sensor axes, linearly interpolated.
        sat: (N, 9, 3) int8, +1 / -1 where the nearer sample is saturated high / low.
        sat_value: (N, 9, 3) float64 the saturated reading, m/s^2.
        valid: (N, 9) bool, False inside gaps and outside the recorded span.
    """

    f: np.ndarray
    sat: np.ndarray
    sat_value: np.ndarray
    valid: np.ndarray


def accel_at_video_times(video_t: np.ndarray, accel_t: np.ndarray, counts: np.ndarray,
                         offset: np.ndarray, counts_per_g: np.ndarray) -> AccelAtVideo:
    """Resample the 30 Hz accelerometer frames at the video times.

    Args:
        video_t: (N,) float64 video frame times, s, session clock.
        accel_t: (K,) float64 accelerometer sample times, s, session clock, increasing.
        counts: (K, 9, 3) uint16 raw counts.
        offset, counts_per_g: (9, 3) float64 calibration (SENSOR_PROTOCOL.md).
    """
    from ..capture.protocol import AccelCalibration

    n = video_t.size
    f = np.zeros((n, 9, 3))
    sat = np.zeros((n, 9, 3), np.int8)
    satv = np.zeros((n, 9, 3))
    valid = np.zeros((n, 9), bool)
    if accel_t.size < 2:
        return AccelAtVideo(f, sat, satv, valid)
    cal = AccelCalibration(offset=offset, counts_per_g=counts_per_g)
    a = counts_to_mps2(counts, cal)
    s = saturation(counts)
    k = np.clip(np.searchsorted(accel_t, video_t, side="right") - 1, 0, accel_t.size - 2)
    t0, t1 = accel_t[k], accel_t[k + 1]
    w = np.clip((video_t - t0) / (t1 - t0), 0.0, 1.0)
    f = a[k] * (1 - w)[:, None, None] + a[k + 1] * w[:, None, None]
    near = np.where(w < 0.5, k, k + 1)
    sat = s[near]
    satv = a[near]
    ok = (video_t >= accel_t[0] - 1e-6) & (video_t <= accel_t[-1] + 1e-6) & (
        t1 - t0 <= MAX_ACCEL_GAP_S)
    valid[:] = ok[:, None]
    return AccelAtVideo(f, sat, satv, valid)


class SilhouetteObserver:
    """Turns real camera frames into silhouettes in the ideal (undistorted) image."""

    def __init__(self, camera: Camera, background: BackgroundModel, point_step: int = 3):
        self.maps = camera.undistort_maps()
        self.bg = background
        self.point_step = point_step
        h, w = camera.height, camera.width
        ys, xs = np.mgrid[point_step // 2:h:point_step, point_step // 2:w:point_step]
        self._grid = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
        self._grid_idx = (ys.ravel(), xs.ravel())

    def mask(self, frame: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 BGR real image -> (H, W) uint8 silhouette, ideal image."""
        m = self.bg.segment(frame)
        return cv2.remap(m, self.maps[0], self.maps[1], cv2.INTER_NEAREST)

    def points(self, mask_ideal: np.ndarray) -> np.ndarray:
        """Interior foreground pixels on a lattice of ``point_step``: (P, 2) float64 pixels.

        The mask is eroded by one pixel first: a segmented boundary is uncertain by about a
        pixel, and the coverage term should not reward a model for growing onto it."""
        inner = cv2.erode(mask_ideal, _CROSS)
        sel = inner[self._grid_idx] > 0
        return np.ascontiguousarray(self._grid[sel])
