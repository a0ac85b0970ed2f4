"""Observed silhouettes: a background model trained on the session's background frames.

Per pixel and channel, the mean and spread of the empty scene. A frame is compared with it
after a global gain correction (flicker), and each pixel is split into a brightness
distortion alpha and a chromaticity distortion CD (Horprasert, Harwood & Davis 1999): soft
shadows darken a pixel (alpha < 1) without changing its colour (small CD), so they stay
background; sensor noise is absorbed by the per-pixel spread.

Per frame (``BackgroundModel.segment``), with mu, sigma the per-pixel mean and spread, I the
frame and g the global gain:

    g      = median over pixels of (mean_c I + 1) / (mean_c mu + 1), clamped to [0.5, 2]
    alpha  = sum_c(I mu / sigma^2) / sum_c(mu^2 / sigma^2) / g
    CD     = sqrt(sum_c ((I - alpha g mu) / (g sigma))^2)
    near   = max_c |I - g mu| / (g sigma) < diff_threshold
    fg     = (CD > chroma_threshold or alpha < dark_threshold or alpha > bright_threshold)
             and not near

then a 3x3 opening and closing, and connected components under ``min_blob_px`` dropped.
The spread is the measured one and ``relative_sigma`` times the mean in quadrature, at
least ``min_sigma``; the background frames are brought to one brightness before the mean
and the spread are taken (``fit``): the lighting's flicker while they were recorded would
otherwise count as every pixel's noise.
The per-pixel part runs in one Numba kernel (``_segment_pixels``) on constants precomputed
in ``__init__``; the gain's median is taken over a fixed subsample (every 7th pixel) from a
histogram (``_gain``, within 0.05 % of the exact median); the morphology and the blob filter
are OpenCV's. About 0.6 ms per 320x240 frame on one core (the NumPy version took ~13 ms).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from ..errors import TaichitrackError
from ..jit import JIT

#: The gain is the median over every GAIN_STRIDE-th pixel (row-major order). 7 is coprime
#: with usual image widths, so the samples fall on all columns, in a diagonal pattern.
GAIN_STRIDE = 7
#: Images smaller than this many pixels use every pixel for the gain.
_GAIN_MIN_PIXELS = GAIN_STRIDE * 1024
_GAIN_RANGE = (0.5, 2.0)
#: The range of a background frame's gain against the first one (``fit``) where it is
#: outside _GAIN_RANGE: a camera whose exposure is still settling as the empty scene's
#: recording starts
_FIT_GAIN_RANGE = (0.25, 4.0)

#: Gain histogram bins over _GAIN_RANGE: resolution 1.5 / 3072 ~ 0.05 %.
_GAIN_BINS = 3072

_K3 = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class BackgroundSettings:
    min_sigma: float = 2.0         # grey levels: floor of the per-pixel spread (> 0)
    #: a spread relative to the pixel's mean (>= 0), added to the measured one in
    #: quadrature: the share of a lighting change that one global gain does not explain
    #: (a real room's flicker and auto-exposure are not quite uniform). The background
    #: frames' own flicker no longer widens the spread (``fit``). 2.2 % is what the
    #: simulated room's default flicker (3 %) added before: the default scene's masks,
    #: and what was calibrated on them, stay as they were (docs/method.md, "Background
    #: frames under flicker")
    relative_sigma: float = 0.022
    chroma_threshold: float = 6.0  # CD above this (in spreads) is foreground
    dark_threshold: float = 0.55   # alpha below this is foreground (too dark to be a shadow)
    bright_threshold: float = 1.35  # alpha above this is foreground
    diff_threshold: float = 5.0    # |I - mu| below this many spreads is always background
    min_blob_px: int = 40          # connected components smaller than this are dropped


def _gain_reference(mean: np.ndarray) -> tuple[np.ndarray, int]:
    """``_gain``'s reference of a background mean (H, W, 3) float64 BGR, grey levels:
    1 / (mean_c mu + 1) at the sampled pixels, (ceil(H W / stride),) float64, C-contiguous,
    and the stride (every pixel for images under _GAIN_MIN_PIXELS)."""
    H, W, _ = mean.shape
    stride = GAIN_STRIDE if H * W >= _GAIN_MIN_PIXELS else 1
    gray = (mean.mean(axis=2) + 1.0).ravel()[::stride]
    return np.ascontiguousarray(1.0 / gray), stride


def _gain_of(frame: np.ndarray, inv_gray_mean: np.ndarray, stride: int, bounds) -> float:
    """``_gain`` of a frame, its histogram over bounds (lo, hi) in _GAIN_BINS bins."""
    return float(_gain(frame, inv_gray_mean, stride, bounds[0], bounds[1],
                       np.empty(_GAIN_BINS, np.int64)))


@njit(**JIT)
def _gain(frame, inv_gray_mean, stride, lo, hi, hist):
    """Global gain (flicker): median of r = (mean_c I + 1) / (mean_c mu + 1) over every
    ``stride``-th pixel, from a histogram.

    Args:
        frame: (H, W, 3) uint8 BGR image, C-contiguous.
        inv_gray_mean: (ceil(H W / stride),) float64, 1 / (mean_c mu + 1) at the sampled
            pixels (row-major index 0, stride, 2 stride...), 1 / grey level.
        stride: sampling step over the row-major pixel index.
        lo, hi: histogram range of r, dimensionless; the result is clamped to it.
        hist: (nbins,) int64 scratch, the histogram's bins over [lo, hi) (arrays the caller
            makes: taichitrack.jit).
    Returns:
        float64 gain in [lo, hi], dimensionless: the sample median, linearly interpolated
        inside its bin, so within (hi - lo) / nbins of the exact one (np.median).
    """
    fr = frame.reshape(frame.size)
    n = inv_gray_mean.shape[0]
    nbins = hist.shape[0]
    for b in range(nbins):
        hist[b] = 0
    below = 0
    above = 0
    scale = nbins / (hi - lo)
    for k in range(n):
        p = 3 * k * stride
        s = np.int64(fr[p]) + np.int64(fr[p + 1]) + np.int64(fr[p + 2])
        r = (s / 3.0 + 1.0) * inv_gray_mean[k]
        if r < lo:
            below += 1
        elif r >= hi:
            above += 1
        else:
            b = np.int64((r - lo) * scale)  # int(), written out (taichitrack.jit)
            if b >= nbins:  # rounding just below hi
                b = nbins - 1
            hist[b] += 1
    half = 0.5 * n
    if below >= half:
        return lo
    if n - above <= half:
        return hi
    cum = below
    for b in range(nbins):
        c = hist[b]
        if cum + c >= half:
            return lo + (b + (half - cum) / c) / scale
        cum += c
    return hi


@njit(**JIT)
def _segment_pixels(frame, planes, gain, chroma_threshold, dark_threshold,
                    bright_threshold, diff_threshold, out):
    """Per-pixel foreground decision (before morphology), see the module docstring.

    Args:
        frame: (H, W, 3) uint8 BGR image, C-contiguous.
        planes: (7, H W) float32 per-pixel constants, row-major pixel order: mean mu of
            B, G, R (grey levels, rows 0..2), 1 / sigma of B, G, R (1 / grey level, rows
            3..5), 1 / max(sum_c mu^2 / sigma^2, 1e-6) (dimensionless, row 6).
        gain: global gain g > 0, dimensionless.
        chroma_threshold: CD threshold, spreads. dark_threshold, bright_threshold: alpha
            bounds, dimensionless. diff_threshold: |I - g mu| / (g sigma) bound, spreads.
        out: (H, W) uint8, C-contiguous, written: 1 = foreground, 0 = background.

    The gain is folded into the thresholds: with a0 = sum_c(I mu / sigma^2) / den
    (= alpha g), foreground is
    (sum_c((I - a0 mu) / sigma)^2 > (chroma g)^2 or a0 < dark g or a0 > bright g)
    and max_c |I - g mu| / sigma >= diff g.
    Branch-free float32 (a data-dependent branch costs up to 10x on noisy frames);
    it differs from the float64 formula only for values within ~1e-6 (relative) of a
    threshold.
    """
    H, W, _ = frame.shape
    n = H * W
    fr = frame.reshape(n * 3)
    mu0 = planes[0]
    mu1 = planes[1]
    mu2 = planes[2]
    is0 = planes[3]
    is1 = planes[4]
    is2 = planes[5]
    iden = planes[6]
    flat = out.reshape(n)
    g = np.float32(gain)
    near_t = np.float32(diff_threshold * gain)
    dark_t = np.float32(dark_threshold * gain)
    bright_t = np.float32(bright_threshold * gain)
    chroma_t2 = np.float32((chroma_threshold * gain) ** 2)
    for p in range(n):
        b0 = np.float32(fr[3 * p])
        b1 = np.float32(fr[3 * p + 1])
        b2 = np.float32(fr[3 * p + 2])
        m0 = mu0[p]
        m1 = mu1[p]
        m2 = mu2[p]
        s0 = is0[p]
        s1 = is1[p]
        s2 = is2[p]
        d = abs(b0 - g * m0) * s0  # the max of three, written out (taichitrack.jit)
        d1 = abs(b1 - g * m1) * s1
        d = d1 if d1 > d else d
        d2 = abs(b2 - g * m2) * s2
        d = d2 if d2 > d else d
        a0 = (b0 * m0 * s0 * s0 + b1 * m1 * s1 * s1 + b2 * m2 * s2 * s2) * iden[p]
        r0 = (b0 - a0 * m0) * s0
        r1 = (b1 - a0 * m1) * s1
        r2 = (b2 - a0 * m2) * s2
        fg = (r0 * r0 + r1 * r1 + r2 * r2 > chroma_t2) | (a0 < dark_t) | (a0 > bright_t)
        flat[p] = fg & (d >= near_t)


class BackgroundModel:
    """Per-pixel Gaussian background with gain, shadow and noise handling.

    Attributes:
        mean: (H, W, 3) float32 BGR mean of the background frames, grey levels.
        sigma: (H, W, 3) float32 spread, grey levels (>= settings.min_sigma).
        settings: the BackgroundSettings in use.
    """

    def __init__(self, mean: np.ndarray, sigma: np.ndarray,
                 settings: BackgroundSettings | None = None):
        """mean, sigma: (H, W, 3) BGR, grey levels, any float dtype (stored as float32)."""
        self.settings = settings or BackgroundSettings()
        if not self.settings.min_sigma > 0:
            raise TaichitrackError(
                f"BackgroundSettings.min_sigma must be > 0, got {self.settings.min_sigma}")
        if not self.settings.relative_sigma >= 0:
            raise TaichitrackError("BackgroundSettings.relative_sigma must be >= 0, got "
                                   f"{self.settings.relative_sigma}")
        mean = np.asarray(mean)
        sigma = np.asarray(sigma)
        if mean.ndim != 3 or mean.shape[2] != 3 or sigma.shape != mean.shape:
            raise TaichitrackError(
                f"background mean and sigma must both be (H, W, 3), got {mean.shape} and "
                f"{sigma.shape}")
        self.mean = mean.astype(np.float32)
        rel = np.float32(self.settings.relative_sigma) * self.mean
        self.sigma = np.maximum(np.sqrt(sigma.astype(np.float32) ** 2 + rel * rel),
                                np.float32(self.settings.min_sigma))
        H, W, _ = self.mean.shape
        mu = self.mean.astype(np.float64)
        inv_sig = 1.0 / self.sigma.astype(np.float64)
        den = np.maximum(((mu * inv_sig) ** 2).sum(axis=2), 1e-6)
        planes = np.empty((7, H * W), np.float32)  # layout: see _segment_pixels
        planes[0:3] = mu.reshape(H * W, 3).T
        planes[3:6] = inv_sig.reshape(H * W, 3).T
        planes[6] = (1.0 / den).ravel()
        self._planes = planes
        self._inv_gray_mean, self._stride = _gain_reference(mu)
        # After the 3x3 opening (outside the image counts as set when eroding) each component
        # holds a 3x3 square centred in the image, and squares of two components are not
        # 8-adjacent: at most (H + 3)(W + 3) / 16 components; the closing only merges. So
        # 16-bit labels (about twice as fast) suffice up to about 1280x720.
        self._ltype = cv2.CV_16U if (H + 3) * (W + 3) // 16 < 65535 else cv2.CV_32S

    @classmethod
    def fit(cls, frames: Iterable[np.ndarray], settings: BackgroundSettings | None = None):
        """Train on background frames, each (H, W, 3) uint8 BGR; needs at least 2.

        Each frame is first brought to a common brightness: its global gain against the
        first frame (``_gain``, as ``segment`` takes it, within 1/4 to 4) is divided out,
        and the mean and spread are then scaled to the frames' average gain (whatever the
        scale, each tracked frame's gain is measured against it). Flicker or an exposure
        drift while the empty scene was recorded would otherwise widen every pixel's
        spread by the lighting's (14 grey levels against 2 of noise at 12 % flicker), and
        a subject within that many spreads of the background would be lost."""
        s1 = s2 = ref = None
        gains = []
        for f in frames:
            if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
                raise TaichitrackError(f"background frames must be (H, W, 3) uint8 BGR, got "
                                       f"{f.shape} {f.dtype}")
            if s1 is not None and f.shape != s1.shape:
                raise TaichitrackError(f"background frames differ in shape: {f.shape} after "
                                       f"{s1.shape}")
            f = np.ascontiguousarray(f)
            x = f.astype(np.float64)
            if ref is None:
                ref = _gain_reference(x)
            g = _gain_of(f, *ref, _GAIN_RANGE)
            if not _GAIN_RANGE[0] < g < _GAIN_RANGE[1]:  # clamped: exposure still settling
                g = _gain_of(f, *ref, _FIT_GAIN_RANGE)
            x /= g
            s1 = x if s1 is None else s1 + x
            s2 = x * x if s2 is None else s2 + x * x
            gains.append(g)
        n = len(gains)
        if n < 2:
            raise TaichitrackError("the background model needs at least 2 background frames")
        g = float(np.mean(gains))
        mean = s1 / n
        var = np.maximum(s2 / n - mean * mean, 0.0) * n / (n - 1)
        return cls(g * mean, g * np.sqrt(var), settings)

    def with_dark_threshold(self, t: float) -> BackgroundModel:
        """The same model with dark_threshold t (the per-pixel statistics shared)."""
        other = copy.copy(self)
        other.settings = dataclasses.replace(self.settings, dark_threshold=float(t))
        return other

    def gain(self, frame: np.ndarray) -> float:
        """Global gain of a frame against the background, dimensionless, in [0.5, 2].

        Args:
            frame: (H, W, 3) uint8 BGR, the model's image size.
        """
        return self._gain(self._check(frame))

    def _gain(self, frame: np.ndarray) -> float:
        return _gain_of(frame, self._inv_gray_mean, self._stride, _GAIN_RANGE)

    def raw_mask(self, frame: np.ndarray, gain: float | None = None) -> np.ndarray:
        """Per-pixel decision before morphology: (H, W) uint8 0/1.

        Args:
            frame: (H, W, 3) uint8 BGR, the model's image size.
            gain: global gain, dimensionless; None: estimated (``gain``).
        """
        frame = self._check(frame)
        g = self._gain(frame) if gain is None else float(gain)
        st = self.settings
        out = np.empty(frame.shape[:2], np.uint8)
        _segment_pixels(frame, self._planes, g, float(st.chroma_threshold),
                        float(st.dark_threshold), float(st.bright_threshold),
                        float(st.diff_threshold), out)
        return out

    def segment(self, frame: np.ndarray) -> np.ndarray:
        """Foreground mask of one frame.

        Args:
            frame: (H, W, 3) uint8 BGR, the real (distorted) image.
        Returns:
            (H, W) uint8, 1 = subject, 0 = background.
        """
        mask = self.raw_mask(frame)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _K3)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _K3)
        return self._drop_small_blobs(mask)

    def _drop_small_blobs(self, mask: np.ndarray) -> np.ndarray:
        """(H, W) uint8 0/1 -> the same without 8-connected components < min_blob_px."""
        n, labels = cv2.connectedComponents(mask, connectivity=8, ltype=self._ltype)
        if n <= 2:  # one blob at most: its area is the mask's (cheaper than the stats)
            area = np.array([cv2.countNonZero(mask)] if n == 2 else [], np.int64)
        else:
            area = np.bincount(labels.ravel(), minlength=n)[1:]
        small = area < self.settings.min_blob_px
        if not small.any():
            return mask
        keep = np.zeros(n, np.uint8)
        keep[1:] = ~small
        return np.take(keep, labels)

    def _check(self, frame: np.ndarray) -> np.ndarray:
        if frame.shape != self.mean.shape or frame.dtype != np.uint8:
            raise TaichitrackError(
                f"frame must be {self.mean.shape} uint8 BGR like the background, got "
                f"{frame.shape} {frame.dtype}")
        return np.ascontiguousarray(frame)
