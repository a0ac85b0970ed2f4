"""What the tracker observes at each video frame: the undistorted silhouette and the nine
accelerometer readings resampled at the video times (paper section III-A)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..body.camera import Camera
from ..capture.protocol import AccelCalibration, counts_to_mps2, saturation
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
    n = video_t.size
    if accel_t.size < 2:
        return AccelAtVideo(np.zeros((n, 9, 3)), np.zeros((n, 9, 3), np.int8),
                            np.zeros((n, 9, 3)), np.zeros((n, 9), bool))
    cal = AccelCalibration(offset=offset, counts_per_g=counts_per_g)
    a = counts_to_mps2(counts, cal)
    s = saturation(counts)
    k = np.clip(np.searchsorted(accel_t, video_t, side="right") - 1, 0, accel_t.size - 2)
    t0, t1 = accel_t[k], accel_t[k + 1]
    w = np.clip((video_t - t0) / (t1 - t0), 0.0, 1.0)
    f = a[k] * (1 - w)[:, None, None] + a[k + 1] * w[:, None, None]
    near = np.where(w < 0.5, k, k + 1)
    ok = (video_t >= accel_t[0] - 1e-6) & (video_t <= accel_t[-1] + 1e-6) & (
        t1 - t0 <= MAX_ACCEL_GAP_S)
    return AccelAtVideo(f, s[near], a[near], np.repeat(ok[:, None], 9, axis=1))


class SilhouetteObserver:
    """Turns real camera frames into silhouettes in the ideal (undistorted) image."""

    def __init__(self, camera: Camera, background: BackgroundModel, cell: int = 4):
        self.maps = camera.undistort_maps()
        self.bg = background
        self.cell = cell
        h, w = camera.height, camera.width
        hc, wc = -(-h // cell), -(-w // cell)
        ys = np.minimum(np.arange(hc) * cell + cell // 2, h - 1)
        xs = np.minimum(np.arange(wc) * cell + cell // 2, w - 1)
        self._cy, self._cx = np.meshgrid(ys, xs, indexing="ij")
        #: (Hc, Wc, 2) pixel coordinates (u, v) of the cell centres
        self.cell_centres = np.stack([self._cx, self._cy], axis=-1).astype(np.float64)

    def mask(self, frame: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 BGR real image -> (H, W) uint8 silhouette, ideal image."""
        m = self.bg.segment(frame)
        return cv2.remap(m, self.maps[0], self.maps[1], cv2.INTER_NEAREST)

    def scorer_inputs(self, mask_ideal: np.ndarray):
        """What the silhouette terms compare with: the mask dilated by one pixel (for eq
        16) and the cells of the mask eroded by one pixel (for the coverage term).

        A segmented boundary is uncertain by about a pixel (blur, compression): that band
        is neither penalised when the model covers it nor required to be covered, so
        neither term is biased towards a smaller or a larger (nearer) body."""
        return cv2.dilate(mask_ideal, _CROSS), self.cells(mask_ideal)

    def cells(self, mask_ideal: np.ndarray) -> np.ndarray:
        """(Hc, Wc) uint8: cells whose centre lies inside the silhouette eroded by a pixel.

        A segmented boundary is uncertain by about a pixel; the coverage term should not
        reward a model for growing onto it."""
        inner = cv2.erode(mask_ideal, _CROSS)
        return np.ascontiguousarray(inner[self._cy, self._cx])
