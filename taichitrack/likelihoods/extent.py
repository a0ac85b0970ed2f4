"""The silhouette's vertical extent: how far the subject is from the camera.

One camera sees depth only through the silhouette's size, and eq 16 (a fraction of the
predicted pixels, squared) barely changes when a standing body moves 10 cm along the line
of sight: its edges move by about a pixel. Two edges of the silhouette tell depth directly
because the body's size and the floor are known: the top of the head and the soles of the
standing feet. This term compares, per hypothesis, the predicted head top with the observed
silhouette's upper edge over the head's columns, and the predicted lowest sole corner with
the silhouette's lower edge (docs/method.md).

Pixel convention: pixel (u, v) covers [u - 0.5, u + 0.5) x [v - 0.5, v + 0.5); an edge of
the observed mask is therefore half a pixel beyond its first or last foreground pixel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import JIT


class SilhouetteExtent:
    """One frame's observed extent.

    Args:
        mask: (H, W) uint8 observed silhouette, ideal image (nonzero = body).

    Attributes:
        col_top: (W,) float64 upper edge of the silhouette per column, px (H + 0.5 where
            the column is empty).
        bottom: lower edge of the whole silhouette, px (nan when it is empty).
        bottom_clipped: the silhouette reaches the image's lower border (the true lower
            edge may be below it).
    """

    def __init__(self, mask: np.ndarray):
        h, w = mask.shape
        self.height = h
        self.col_top = np.empty(w)
        last = _column_edges(np.ascontiguousarray(mask, np.uint8), self.col_top)
        self.bottom = last + 0.5 if last >= 0 else np.nan
        self.bottom_clipped = last >= h - 1


def extent_loglik(obs: SilhouetteExtent, head: np.ndarray, head_r: np.ndarray,
                  sole_bottom: np.ndarray, sigma_px: float, robust_px: float) -> np.ndarray:
    """(N,) log-likelihood of N hypotheses' vertical extent.

    Args:
        obs: the frame's SilhouetteExtent.
        head, head_r: (N, 2) the predicted head disc's centre (u, v) and (N,) its radius,
            px (ideal image, v down): its top is v - r, compared with the observed upper
            edge highest over the columns within r / 2 of u.
        sole_bottom: (N,) predicted lowest point of the soles, px.
        sigma_px: standard deviation of an edge, px.
        robust_px: scale of the Cauchy loss, px: a hand raised above the head or a foot
            lifted off the floor makes an edge an outlier, which then costs little.

    Edges the image cuts off count only one way (the prediction must not end inside the
    image); an empty head window or an empty silhouette contributes nothing.
    """
    out = np.empty(head_r.shape[0])
    _extent_cost(np.ascontiguousarray(head), np.ascontiguousarray(head_r), sole_bottom,
                 obs.col_top, float(obs.height), obs.bottom, obs.bottom_clipped,
                 robust_px * robust_px, out)
    return out * (-(robust_px * robust_px) / (2.0 * sigma_px * sigma_px))


@njit(**JIT)
def _column_edges(mask, col_top):
    """Upper edge per column into col_top (W,) (first nonzero row - 0.5; H + 0.5 where the
    column is empty) of the (H, W) uint8 mask; returns its last row holding a nonzero
    pixel (-1: none)."""
    h, w = mask.shape
    last = -1
    for x in range(w):
        col_top[x] = h + 0.5
    for y in range(h):
        row_has = False
        for x in range(w):
            if mask[y, x] != 0:
                row_has = True
                if col_top[x] > h:
                    col_top[x] = y - 0.5
        if row_has:
            last = y
    return last


@njit(**JIT)
def _misfits(u, v, r, sole_bottom, col_top, height, bottom, bottom_clipped):
    """One hypothesis's edge misfits, px: the head disc's top (centre u, v, radius r) less
    the observed upper edge highest over the columns within r / 2 of u, and the lowest
    sole point less the observed lower edge. An edge the image cuts off counts one way
    only; an empty head window or an empty silhouette (bottom nan) gives 0."""
    w = col_top.shape[0]
    uc, half = np.rint(u), 0.5 * r
    top = height + 0.5
    k = int(np.ceil(half))
    for j in range(-k, k + 1):
        c = int(uc) + j
        if abs(j) <= half and 0 <= c < w and col_top[c] < top:
            top = col_top[c]
    d_top = 0.0
    if top <= height:
        d_top = v - r - top
        if top <= -0.5 and d_top < 0.0:  # cut off at the top: only too low counts
            d_top = 0.0
    d_bottom = 0.0
    if not np.isnan(bottom):
        d_bottom = sole_bottom - bottom
        if bottom_clipped and d_bottom > 0.0:  # cut off at the bottom: only too high counts
            d_bottom = 0.0
    return d_top, d_bottom


@njit(**JIT)
def _extent_cost(head, head_r, sole_bottom, col_top, height, bottom, bottom_clipped, c2,
                 out):
    """out (N,): log1p(d_top^2 / c2) + log1p(d_bottom^2 / c2) (see extent_loglik)."""
    for i in range(head_r.shape[0]):
        d_top, d_bottom = _misfits(head[i, 0], head[i, 1], head_r[i], sole_bottom[i],
                                   col_top, height, bottom, bottom_clipped)
        out[i] = np.log1p(d_top * d_top / c2) + np.log1p(d_bottom * d_bottom / c2)


@njit(**JIT)
def _edge_misfits(head, head_r, sole_bottom, col_top, height, bottom, bottom_clipped, out):
    """out (N, 2): the misfits (``_misfits``) of N hypotheses, px: head disc centres head
    (N, 2) and radii head_r (N,), lowest sole points sole_bottom (N,)."""
    for i in range(head_r.shape[0]):
        out[i, 0], out[i, 1] = _misfits(head[i, 0], head[i, 1], head_r[i], sole_bottom[i],
                                        col_top, height, bottom, bottom_clipped)
