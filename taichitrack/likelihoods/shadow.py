"""The shadow threshold for a session, chosen from its own frames.

The background model (``likelihoods.background``) takes a pixel that keeps its colour for a
shadow while it keeps more than ``dark_threshold`` (alpha) of the background's brightness,
and for the subject below that. 0.55 suits the soft shadows of a room lit from several
sides. A lamp's deep shadow has alpha about 0.5 at its core: its darkest pixels then join
the silhouette, a pixel or so along the body's edge on the shadow's side and under the
feet, where the extent term reads the depth (docs/method.md, "Deeper shadows").

Such a shadow shows in the frames. In a ring just outside the silhouette, the pixels that
keep their colour (shadow and background) pile up just above the threshold where the
threshold cuts through the shadow's core; a soft shadow's sit well above it.
``choose_dark_threshold`` looks at a few frames spread over the session and lowers the
threshold in steps while they do (the shadow's core then goes to the background), down to
a floor that keeps clear of the subject's own dark pixels (docs/method.md, "The shadow
threshold, chosen per session").
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .background import BackgroundModel

#: the threshold is lowered by STEP at a time, not below FLOOR (the simulator's dark grey
#: shoes on its grey floor have alpha 0.15-0.35; tracking falls apart below 0.3)
STEP = 0.05
FLOOR = 0.4
#: the pile-up: the share of the ring's colour-kept pixels (alpha in [t, TOP)) that lie in
#: [t, t + BAND); lowered while it is above PILE_UP. Measured on the simulated sessions
#: (docs/method.md): 0.01-0.08 with the default scene's shadow, 0.59-0.69 with shadows
#: twice as dark (alpha 0.5 at the core), 0.37 with black ones
BAND = 0.15
TOP = 0.95
PILE_UP = 0.2
#: the ring's width outside the silhouette, pixels per 240 image rows
RING_PX = 4
#: fewer ring pixels than this over all the frames looked at tell nothing (share 0)
MIN_PIXELS = 100
#: frames looked at, evenly spread over the session (first and last included)
FRAMES = 8


@dataclass(frozen=True)
class ShadowCheck:
    """What ``choose_dark_threshold`` found: the threshold chosen, and the pile-up share
    (dimensionless, 0..1) at each threshold it tried, from the model's own down."""

    threshold: float
    tried: tuple[tuple[float, float], ...]

    @property
    def lowered(self) -> bool:
        return len(self.tried) > 1

    @property
    def unresolved(self) -> bool:
        """The pile-up still above PILE_UP at the threshold chosen: a shadow deeper than
        FLOOR lets through (a black one) still joins the silhouette along the subject's
        edge."""
        return self.tried[-1][1] > PILE_UP


def colour_kept_brightness(model: BackgroundModel, frame: np.ndarray,
                           where: np.ndarray) -> np.ndarray:
    """Brightness distortion alpha of the pixels that keep the background's colour.

    The docstring of ``likelihoods.background`` gives the formulas. NaN where a pixel's
    colour distortion CD is above the chroma threshold (its colour changed), where it is
    within diff_threshold spreads of the background (``near``: background whatever its
    alpha), and outside ``where``.

    Args:
        model: the session's background model.
        frame: (H, W, 3) uint8 BGR real (distorted) image, the model's size.
        where: (H, W) bool, the pixels to look at.
    Returns:
        (H, W) float32 alpha, dimensionless (1 = the background's brightness), or NaN.
    """
    st = model.settings
    g = np.float32(model.gain(frame))
    idx = np.flatnonzero(where)
    x = frame.reshape(-1, 3)[idx].astype(np.float32)
    mu = model.mean.reshape(-1, 3)[idx]
    inv_s = 1.0 / model.sigma.reshape(-1, 3)[idx]
    w = mu * inv_s * inv_s
    a0 = (x * w).sum(axis=1) / np.maximum((mu * w).sum(axis=1), np.float32(1e-6))  # alpha g
    cd2 = (((x - a0[:, None] * mu) * inv_s) ** 2).sum(axis=1)
    near = (np.abs(x - g * mu) * inv_s).max(axis=1) < st.diff_threshold * g
    kept = (cd2 <= (st.chroma_threshold * g) ** 2) & ~near
    out = np.full(where.shape, np.nan, np.float32)
    out.reshape(-1)[idx] = np.where(kept, a0 / g, np.float32(np.nan))
    return out


def pile_up(t: float, masks, alphas, kernel: np.ndarray) -> float:
    """The pile-up share at dark threshold t: of the colour-kept pixels in a ring just
    outside each frame's silhouette with alpha in [t, TOP), the share in [t, t + BAND).

    Args:
        t: the dark threshold the silhouettes were made with, dimensionless.
        masks: each frame's silhouette by it (``BackgroundModel.segment``), (H, W) uint8.
        alphas: each frame's ``colour_kept_brightness``, (H, W) float32.
        kernel: the square that widens a silhouette by the ring's width (``ring_kernel``).
    Returns:
        float in [0, 1]; 0 when the rings hold fewer than MIN_PIXELS such pixels.
    """
    near = every = 0
    for mask, alpha in zip(masks, alphas, strict=True):
        ring = (cv2.dilate(mask, kernel) != 0) & (mask == 0)
        a = alpha[ring]
        every += np.count_nonzero((a >= t) & (a < TOP))
        near += np.count_nonzero((a >= t) & (a < t + BAND))
    return float(near / every) if every >= MIN_PIXELS else 0.0


def choose_dark_threshold(model: BackgroundModel, frames) -> ShadowCheck:
    """The dark threshold for these frames: the model's own, lowered by STEP while the
    pile-up share is above PILE_UP, not below FLOOR (a model whose own is at or below
    FLOOR keeps it).

    Args:
        model: the session's background model, with its own dark threshold.
        frames: a few (H, W, 3) uint8 BGR real images of the subject, spread over the
            session.
    """
    frames = [np.ascontiguousarray(f) for f in frames]
    kernel = ring_kernel(model)
    t = model.settings.dark_threshold
    masks = [model.segment(f) for f in frames]
    # a lower threshold only takes pixels out of a silhouette: every ring lies within the
    # model's own silhouettes widened by the ring's width
    alphas = [colour_kept_brightness(model, f, cv2.dilate(m, kernel) != 0)
              for f, m in zip(frames, masks, strict=True)]
    tried = []
    while True:
        share = pile_up(t, masks, alphas, kernel)
        tried.append((t, share))
        lower = round(t - STEP, 6)
        if share <= PILE_UP or lower < FLOOR - 1e-9:
            return ShadowCheck(t, tuple(tried))
        t = lower
        lowered = model.with_dark_threshold(t)
        masks = [lowered.segment(f) for f in frames]


def ring_kernel(model: BackgroundModel) -> np.ndarray:
    """The square that widens a silhouette by the ring's width (RING_PX per 240 rows)."""
    r = max(1, round(RING_PX * model.mean.shape[0] / 240))
    return np.ones((2 * r + 1, 2 * r + 1), np.uint8)


def session_frames(session, n: int, count: int = FRAMES) -> list[np.ndarray]:
    """``count`` video frames among the first n of an open Session, evenly spread (the
    first and the n-th included), decoded: (H, W, 3) uint8 BGR real images."""
    picks = np.unique(np.linspace(0, n - 1, min(count, n)).round().astype(int))
    return [session.video_frame(int(i)) for i in picks]
