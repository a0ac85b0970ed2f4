"""The silhouette's vertical extent: how far the subject is from the camera.

One camera sees depth only through the silhouette's size, and eq 16 (a fraction of the
predicted pixels, squared) barely changes when a standing body moves 10 cm along the line
of sight: its edges move by about a pixel. Two edges of the silhouette tell depth directly
because the body's size and the floor are known: the top of the head and the soles of the
standing feet. This term compares, per hypothesis, the predicted head top with the observed
silhouette's upper edge over the head's columns (less those whose edge the hypothesis's own
hand or arm makes: it reaches over the head there, and the edge is not below its top), and
each foot's lowest sole corner with the silhouette's lower edge under that foot's columns
(docs/method.md). The feet one by one,
not the lowest of them: a subject who stands turned has one foot nearer than the other,
and the floor's perspective puts the nearer lower in the image, so both edges together tell
how the feet stand, and with them the body's heading.

Pixel convention: pixel (u, v) covers [u - 0.5, u + 0.5) x [v - 0.5, v + 0.5); an edge of
the observed mask is therefore half a pixel beyond its first or last foreground pixel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import INLINE, JIT


class SilhouetteExtent:
    """One frame's observed extent.

    Args:
        mask: (H, W) uint8 observed silhouette, ideal image (nonzero = body).

    Attributes:
        col_top: (W,) float64 upper edge of the silhouette per column, px (H + 0.5 where
            the column is empty).
        col_bottom: (W,) float64 lower edge of the silhouette per column, px (-0.5 where
            the column is empty).
        height: H, px.
    """

    def __init__(self, mask: np.ndarray):
        h, w = mask.shape
        self.height = h
        self.col_top = np.empty(w)
        self.col_bottom = np.empty(w)
        _column_edges(np.ascontiguousarray(mask, np.uint8), self.col_top, self.col_bottom)


def extent_loglik(obs: SilhouetteExtent, head: np.ndarray, head_r: np.ndarray,
                  soles: np.ndarray, sigma_px: float, robust_px: float,
                  over: tuple | None = None) -> np.ndarray:
    """(N,) log-likelihood of N hypotheses' vertical extent.

    Args:
        obs: the frame's SilhouetteExtent.
        head, head_r: (N, 2) the predicted head disc's centre (u, v) and (N,) its radius,
            px (ideal image, v down): its top is v - r, compared with the observed upper
            edge highest over the columns within r / 2 of u, less those the hypothesis's
            own shapes of ``over`` explain (``_explained``).
        soles: (N, L, 3) the predicted feet's soles (PartGeometry.soles), px: each
            foot's lowest row, compared with the observed lower edge lowest over the
            columns between its leftmost and rightmost column, less those of any foot
            predicted lower (``_foot_misfit``).
        sigma_px: standard deviation of an edge, px.
        robust_px: scale of the Cauchy loss, px: a hand raised above the head that the
            hypothesis does not put there, a foot lifted off the floor or the other foot
            in the same columns makes an edge an outlier, which then costs little.
        over: the hypotheses' shapes that may reach over the head (the arms and hands,
            ``geometry.arms_over``): ends a, b (Q, N, 2) and half-widths ra, rb (Q, N),
            px (ra < 0: behind the camera). None: none.

    Edges the image cuts off count only one way (the prediction must not end inside the
    image); a window without silhouette (head or foot) contributes nothing.
    """
    n = head_r.shape[0]
    c = np.ascontiguousarray
    d = np.empty((n, 1 + soles.shape[1]))
    _edge_misfits(c(head), c(head_r), *_over_arrays(over, n), c(soles), obs.col_top,
                  obs.col_bottom, float(obs.height), d)
    c2 = robust_px * robust_px
    return np.log1p(d * d / c2).sum(axis=1) * (-c2 / (2.0 * sigma_px * sigma_px))


def _over_arrays(over: tuple | None, n: int) -> tuple:
    """``over`` (a, b, ra, rb) as C-contiguous float64 arrays, or none (Q = 0) for None."""
    if over is None:
        return np.empty((0, n, 2)), np.empty((0, n, 2)), np.empty((0, n)), np.empty((0, n))
    return tuple(np.ascontiguousarray(v, np.float64) for v in over)


#: share of a foot's width in the image by which its columns widen on either side where they
#: are left out of a higher foot's (``_foot_misfit``)
_FOOT_MARGIN = 0.25
#: a column of the head's window is left out where a shape of the hypothesis reaches above
#: _OVER_MARGIN px below the head's predicted top, the observed upper edge there at most
#: _OVER_GUARD px below the shape's top (the shape makes that edge); each shape is taken
#: as _OVER_SAMPLES discs along its axis (``_explained``)
_OVER_MARGIN = 2.0
_OVER_GUARD = 2.0
_OVER_SAMPLES = 9


@njit(**JIT)
def _column_edges(mask, col_top, col_bottom):
    """Upper and lower edge per column into col_top and col_bottom (W,) of the (H, W) uint8
    mask: its first nonzero row - 0.5 and its last + 0.5 (H + 0.5 and -0.5 where the
    column is empty)."""
    h, w = mask.shape
    for x in range(w):
        col_top[x] = h + 0.5
        col_bottom[x] = -0.5
    for y in range(h):
        for x in range(w):
            if mask[y, x] != 0:
                if col_top[x] > h:
                    col_top[x] = y - 0.5
                col_bottom[x] = y + 0.5


@njit(**INLINE)
def _explained(c, level, edge, oa, ob, ora, orb, i):
    """Whether one of hypothesis i's shapes oa, ob (Q, N, 2), ora, orb (Q, N) (px; ra < 0:
    behind the camera), taken as _OVER_SAMPLES discs along its axis, has its top in column
    c (its centre) above row ``level``, the observed upper edge ``edge`` there no more than
    _OVER_GUARD px below it: that edge is the shape's (or something's above it), not the
    head's. Where the edge is lower, nothing the hypothesis puts there was seen, and the
    column is the head's."""
    for q in range(ora.shape[0]):
        ra, rb = ora[q, i], orb[q, i]
        if ra < 0.0:
            continue
        ax, ay, bx, by = oa[q, i, 0], oa[q, i, 1], ob[q, i, 0], ob[q, i, 1]
        # min and max, int() written out (taichitrack.jit)
        ta, tb = ay - ra, by - rb
        if (tb if tb < ta else ta) >= level:  # nowhere as high
            continue
        top = np.inf
        for k in range(_OVER_SAMPLES):
            t = k / (_OVER_SAMPLES - 1)
            r = ra + t * (rb - ra)
            dx = c - (ax + t * (bx - ax))
            if abs(dx) < r:
                v = ay + t * (by - ay) - np.sqrt(r * r - dx * dx)
                top = v if v < top else top
        if top < level and edge - top <= _OVER_GUARD:
            return True
    return False


@njit(**INLINE)
def _head_misfit(u, v, r, col_top, height, oa, ob, ora, orb, i):
    """The head disc's top (centre u, v, radius r, px) less the observed upper edge highest
    over the columns within r / 2 of u, leaving out those whose edge one of hypothesis i's
    shapes oa, ob, ora, orb makes (``_explained``: its hand or arm over the head); 0 for an
    empty window, and where the image cuts the edge off only a disc too low counts."""
    w = col_top.shape[0]
    uc, half = np.rint(u), 0.5 * r
    top = height + 0.5
    level = v - r + _OVER_MARGIN
    k = np.int64(np.ceil(half))
    for j in range(-k, k + 1):
        c = np.int64(uc) + j
        if abs(j) <= half and 0 <= c < w and col_top[c] < top:
            if not _explained(float(c), level, col_top[c], oa, ob, ora, orb, i):
                top = col_top[c]
    if top > height:
        return 0.0
    d = v - r - top
    if top <= -0.5 and d < 0.0:  # cut off at the top: only too low counts
        return 0.0
    return d


@njit(**INLINE)
def _foot_misfit(sole, others, col_bottom, height):
    """A sole's lowest row less the observed lower edge lowest over the columns of pixels
    its span reaches, leaving out those within the span of a foot predicted lower (in
    them the lowest silhouette pixels are that foot's: it stands nearer, or this foot is
    lifted), widened by _FOOT_MARGIN of its width on either side (a shoe is larger than
    the model's sole). sole (3,) and others (L, 3): rows of ``PartGeometry.soles``
    (others may include sole itself). 0 where no column is left or none has
    silhouette; where the image cuts the edge off, only a sole too high counts."""
    w = col_bottom.shape[0]
    v, left, right = sole[0], sole[1], sole[2]
    if not (left <= right) or right < -0.5 or left >= w - 0.5:  # NaN too
        return 0.0
    c0 = 0 if left < 0.0 else np.int64(np.floor(left + 0.5))
    c1 = w - 1 if right > w - 1 else np.int64(np.floor(right + 0.5))
    low = -0.5
    for c in range(c0, c1 + 1):
        mine = True
        for o in range(others.shape[0]):
            m = _FOOT_MARGIN * (others[o, 2] - others[o, 1])
            if others[o, 0] > v and others[o, 1] - m - 0.5 < c <= others[o, 2] + m + 0.5:
                mine = False
        if mine and col_bottom[c] > low:
            low = col_bottom[c]
    if low < 0.0:
        return 0.0
    d = v - low
    if low >= height - 0.5 and d > 0.0:  # cut off at the bottom: only too high counts
        return 0.0
    return d


@njit(**JIT)
def _edge_misfits(head, head_r, oa, ob, ora, orb, soles, col_top, col_bottom, height, out):
    """out (N, 1 + L): the misfits of N hypotheses, px: the head's (``_head_misfit``; disc
    centres head (N, 2), radii head_r (N,), the shapes that may reach over it oa, ob
    (Q, N, 2), ora, orb (Q, N)), then each foot's (``_foot_misfit``; soles (N, L, 3))."""
    for i in range(head_r.shape[0]):
        out[i, 0] = _head_misfit(head[i, 0], head[i, 1], head_r[i], col_top, height, oa, ob,
                                 ora, orb, i)
        for s in range(soles.shape[1]):
            out[i, 1 + s] = _foot_misfit(soles[i, s], soles[i], col_bottom, height)
