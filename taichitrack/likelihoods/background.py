"""Observed silhouettes: a background model trained on the session's background frames.

Per pixel and channel, the mean and spread of the empty scene. A frame is compared with it
after a global gain correction (flicker), and each pixel is split into a brightness
distortion alpha and a chromaticity distortion CD (Horprasert, Harwood & Davis 1999): soft
shadows darken a pixel (alpha < 1) without changing its colour (small CD), so they stay
background; sensor noise is absorbed by the per-pixel spread.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import TaichitrackError


@dataclass(frozen=True)
class BackgroundSettings:
    min_sigma: float = 2.0         # grey levels: floor of the per-pixel spread
    chroma_threshold: float = 6.0  # CD above this (in spreads) is foreground
    dark_threshold: float = 0.55   # alpha below this is foreground (too dark to be a shadow)
    bright_threshold: float = 1.35  # alpha above this is foreground
    diff_threshold: float = 5.0    # |I - mu| below this many spreads is always background
    min_blob_px: int = 40          # connected components smaller than this are dropped


class BackgroundModel:
    """Per-pixel Gaussian background with gain, shadow and noise handling.

    Attributes:
        mean: (H, W, 3) float32 BGR mean of the background frames, grey levels.
        sigma: (H, W, 3) float32 spread, grey levels (>= settings.min_sigma).
    """

    def __init__(self, mean: np.ndarray, sigma: np.ndarray,
                 settings: BackgroundSettings | None = None):
        self.mean = mean.astype(np.float32)
        self.settings = settings or BackgroundSettings()
        self.sigma = np.maximum(sigma.astype(np.float32), self.settings.min_sigma)
        self._gray_mean = self.mean.mean(axis=2) + 1.0
        w = self.mean / self.sigma**2
        self._w = w  # mu / sigma^2
        self._den = np.maximum((self.mean**2 / self.sigma**2).sum(axis=2), 1e-6)

    @classmethod
    def fit(cls, frames: Iterable[np.ndarray], settings: BackgroundSettings | None = None):
        """Train on background frames, each (H, W, 3) uint8 BGR; needs at least 2."""
        s1 = s2 = None
        n = 0
        for f in frames:
            f = f.astype(np.float64)
            s1 = f if s1 is None else s1 + f
            s2 = f * f if s2 is None else s2 + f * f
            n += 1
        if n < 2:
            raise TaichitrackError("the background model needs at least 2 background frames")
        mean = s1 / n
        var = np.maximum(s2 / n - mean * mean, 0.0) * n / (n - 1)
        return cls(mean, np.sqrt(var), settings)

    def segment(self, frame: np.ndarray) -> np.ndarray:
        """Foreground mask of one frame.

        Args:
            frame: (H, W, 3) uint8 BGR, the real (distorted) image.
        Returns:
            (H, W) uint8, 1 = subject, 0 = background.
        """
        st = self.settings
        img = frame.astype(np.float32)
        gray = img.mean(axis=2) + 1.0
        gain = float(np.median(gray / self._gray_mean))
        gain = min(max(gain, 0.5), 2.0)
        mu = self.mean * gain
        sig = self.sigma * gain
        alpha = (img * self._w).sum(axis=2) / self._den / gain
        resid = (img - alpha[..., None] * mu) / sig
        cd = np.sqrt((resid**2).sum(axis=2))
        diff = np.abs(img - mu) / sig
        near = diff.max(axis=2) < st.diff_threshold
        fg = (cd > st.chroma_threshold) | (alpha < st.dark_threshold) | (
            alpha > st.bright_threshold)
        fg &= ~near
        mask = fg.astype(np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        keep = np.zeros(n, np.uint8)
        keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= st.min_blob_px
        return keep[labels]
