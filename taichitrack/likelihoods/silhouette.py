"""Silhouette measurement model (paper eq 16) on the ideal pinhole image.

The observed mask is undistorted once per frame (``Camera.undistort_maps``), so the kernels
project with the pinhole model alone. Each body part's predicted silhouette is a set of 2-D
primitives: a limb cylinder is a capsule between its projected ends, the torso cuboid a
flat-ended quad, the head a disc. The kernel walks each primitive's image rows and counts
|s_M| and |(s XOR s_M) AND s_M| of eq 16 in pixels, exactly along each row, from row
prefix sums of the observed mask (two look-ups per row instead of a test per pixel).
"""

from __future__ import annotations

import numpy as np
from numba import get_num_threads, njit, prange

from ..jit import JIT


@njit(**JIT)
def _project(points, R_cw, t_cw, K):
    """Pinhole projection. points: (N, 3) world m; R_cw (3, 3), t_cw (3,) world -> camera;
    K (3, 3) pixels. Returns uv (N, 2) pixels and depth (N,) m (camera z)."""
    n = points.shape[0]
    uv = np.empty((n, 2))
    z = np.empty(n)
    for i in range(n):
        x = R_cw[0, 0] * points[i, 0] + R_cw[0, 1] * points[i, 1] + R_cw[0, 2] * points[i, 2]
        y = R_cw[1, 0] * points[i, 0] + R_cw[1, 1] * points[i, 1] + R_cw[1, 2] * points[i, 2]
        d = R_cw[2, 0] * points[i, 0] + R_cw[2, 1] * points[i, 1] + R_cw[2, 2] * points[i, 2]
        x += t_cw[0]
        y += t_cw[1]
        d += t_cw[2]
        z[i] = d
        if d < 1e-3:
            d = 1e-3
        uv[i, 0] = K[0, 0] * x / d + K[0, 1] * y / d + K[0, 2]
        uv[i, 1] = K[1, 1] * y / d + K[1, 2]
    return uv, z


@njit(**JIT)
def _edges(qx, qy, ylo, yhi, x0, y0, sl):
    """Scan-line form of a quad's edges (corners qx, qy (4,) px): each edge e spans rows
    ylo[e]..yhi[e] and crosses row y at x0[e] + (y - y0[e]) * sl[e]; horizontal edges get
    an empty range (their end points belong to the neighbouring edges)."""
    for e in range(4):
        xa, ya = qx[e], qy[e]
        xb, yb = qx[(e + 1) % 4], qy[(e + 1) % 4]
        x0[e], y0[e] = xa, ya
        if ya == yb:
            ylo[e], yhi[e], sl[e] = 1.0, -1.0, 0.0
        else:
            ylo[e], yhi[e] = min(ya, yb), max(ya, yb)
            sl[e] = (xb - xa) / (yb - ya)


@njit(**JIT)
def _span(y, ylo, yhi, x0, y0, sl, rnd, ax, ay, r0, bx, by, r1):
    """Row section [lo, hi] of one primitive on the horizontal line at height y (px): the
    hull of the sections of its quad (edges from ``_edges``) and, with round ends, of its
    end discs. lo > hi when the line misses it."""
    lo = np.inf
    hi = -np.inf
    for e in range(4):
        if ylo[e] <= y <= yhi[e]:
            x = x0[e] + (y - y0[e]) * sl[e]
            lo = min(lo, x)
            hi = max(hi, x)
    if rnd:
        d = y - ay
        h2 = r0 * r0 - d * d
        if h2 >= 0.0:
            h = np.sqrt(h2)
            lo = min(lo, ax - h)
            hi = max(hi, ax + h)
        d = y - by
        h2 = r1 * r1 - d * d
        if h2 >= 0.0:
            h = np.sqrt(h2)
            lo = min(lo, bx - h)
            hi = max(hi, bx + h)
    return lo, hi


@njit(**JIT)
def _span_score(a, b, ra, rb, round_ends, prefix, row_step, claim, cover, cell_shift, stamp,
                base, out):
    """Score every particle's 2-D primitives by row spans, for both silhouette terms.

    A primitive is the quad with corners a +- n ra, b +- n rb (n the unit normal of b - a)
    and, with round ends, the discs of radius ra at a and rb at b; on each image row it
    covers the hull of its pieces' sections. Counts, per particle, the pixels it covers
    outside the observed mask and all pixels it covers (eq 16: |(s XOR s_M) AND s_M| and
    |s_M|) on the rows y = 0 mod row_step, and the coverage of the observed silhouette: the
    claimable cells of a coarse grid whose centre lies inside any of its primitives (each
    cell counted once per particle: the union). Pixel (ix, iy) has its centre at (ix, iy).

    Args:
        a, b: (P, N, 2) projected ends of P primitives of N particles, pixels.
        ra, rb: (P, N) half-widths at a and b, pixels; a negative ra marks a primitive
            behind the camera (it counts as one pixel, outside).
        round_ends: (P,) bool, round caps (limbs, head disc) or flat ends (torso).
        prefix: (H, W + 1) int32 row prefix sums of the observed mask (ideal image):
            prefix[y, x] = foreground pixels of row y left of column x.
        row_step: int, rows counted (1 = every row).
        claim: (Hc, Wc) uint8, 1 = an observed foreground cell this part may explain.
        cover: bool, count the coverage (False: claim and stamp are not touched).
        cell_shift: log2 of the cell size in pixels (cells of c = 2**cell_shift px, cell
            (cy, cx) centred on pixel (cx * c + c // 2, cy * c + c // 2)).
        stamp: (Hc, Wc) int64 scratch, updated in place; callers pass a ``base`` larger
            than any stamp used before (particle i stamps base + i).
        out: (N, 3) float64, in place += (outside, covered, claimable cells covered).
    """
    P, n = ra.shape
    H = prefix.shape[0]
    W = prefix.shape[1] - 1
    Hc, Wc = claim.shape
    cs = 1 << cell_shift
    half = cs // 2
    qx = np.empty(4)
    qy = np.empty(4)
    ylo, yhi, ex, ey, sl = np.empty(4), np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    for i in range(n):
        tag = base + i
        for p in range(P):
            r0 = ra[p, i]
            if r0 < 0.0:
                out[i, 0] += 1.0
                out[i, 1] += 1.0
                continue
            r1 = rb[p, i]
            rnd = round_ends[p]
            ax, ay = a[p, i, 0], a[p, i, 1]
            bx, by = b[p, i, 0], b[p, i, 1]
            dx, dy = bx - ax, by - ay
            L = np.sqrt(dx * dx + dy * dy)
            if L > 1e-9:
                nx, ny = -dy / L, dx / L
            else:
                nx, ny = 0.0, 1.0
            qx[0], qy[0] = ax + nx * r0, ay + ny * r0
            qx[1], qy[1] = bx + nx * r1, by + ny * r1
            qx[2], qy[2] = bx - nx * r1, by - ny * r1
            qx[3], qy[3] = ax - nx * r0, ay - ny * r0
            _edges(qx, qy, ylo, yhi, ex, ey, sl)
            ymin = min(qy[0], qy[1], qy[2], qy[3])
            ymax = max(qy[0], qy[1], qy[2], qy[3])
            if rnd:
                ymin = min(ymin, ay - r0, by - r1)
                ymax = max(ymax, ay + r0, by + r1)
            cnt = 0.0
            bad = 0.0
            y = int(np.ceil(ymin))
            y += (row_step - y % row_step) % row_step
            ylast = int(np.floor(ymax))
            while y <= ylast:
                lo, hi = _span(float(y), ylo, yhi, ex, ey, sl, rnd, ax, ay, r0, bx, by, r1)
                x0 = int(np.ceil(lo))
                x1 = int(np.floor(hi))
                if x1 >= x0:
                    k = x1 - x0 + 1
                    cnt += k
                    if y < 0 or y >= H:
                        bad += k
                    else:
                        c0 = max(x0, 0)
                        c1 = min(x1, W - 1)
                        inside = prefix[y, c1 + 1] - prefix[y, c0] if c1 >= c0 else 0
                        bad += k - inside
                y += row_step
            if cnt == 0.0:  # smaller than one pixel row: test the pixel at its centre
                ix = int(np.floor(ax + 0.5 * dx + 0.5))
                iy = int(np.floor(ay + 0.5 * dy + 0.5))
                cnt = 1.0
                if ix < 0 or iy < 0 or ix >= W or iy >= H:
                    bad = 1.0
                elif prefix[iy, ix + 1] == prefix[iy, ix]:
                    bad = 1.0
            out[i, 0] += bad
            out[i, 1] += cnt
            if not cover:
                continue
            hit = 0.0
            cy0 = max(int(np.ceil((ymin - half) / cs)), 0)
            cy1 = min(int(np.floor((ymax - half) / cs)), Hc - 1)
            for cy in range(cy0, cy1 + 1):
                lo, hi = _span(float(cy * cs + half), ylo, yhi, ex, ey, sl, rnd, ax, ay, r0,
                           bx, by, r1)
                if hi < lo:
                    continue
                cx0 = max(int(np.ceil((lo - half) / cs)), 0)
                cx1 = min(int(np.floor((hi - half) / cs)), Wc - 1)
                for cx in range(cx0, cx1 + 1):
                    if claim[cy, cx] != 0 and stamp[cy, cx] != tag:
                        stamp[cy, cx] = tag
                        hit += 1.0
            out[i, 2] += hit


@njit(parallel=True, **JIT)
def _span_score_threads(a, b, ra, rb, round_ends, prefix, row_step, claim, cover, cell_shift,
                        stamps, base, out):
    """``_span_score`` over T contiguous slices of the particles, one per thread, each with
    its own stamp array: stamps (T, Hc, Wc) int64. Every particle's result is that of the
    serial kernel, whatever T and the scheduling."""
    n = ra.shape[1]
    T = stamps.shape[0]
    for c in prange(T):
        i0 = n * c // T
        i1 = n * (c + 1) // T
        _span_score(a[:, i0:i1], b[:, i0:i1], ra[:, i0:i1], rb[:, i0:i1], round_ends, prefix,
                    row_step, claim, cover, cell_shift, stamps[c], base + i0, out[i0:i1])


class SilhouetteScorer:
    """One frame's silhouette terms for many hypotheses.

    Args:
        mask: (H, W) uint8 observed silhouette, ideal image.
        fg_cells: (Hc, Wc) uint8, 1 = cell whose centre is inside the (eroded) silhouette.
        cell: cell size, pixels, a power of 2. row_step: rows counted by eq 16 (every
            row_step-th image row).
    """

    def __init__(self, mask: np.ndarray, fg_cells: np.ndarray, cell: int, row_step: int):
        self.mask = mask
        self.prefix = _row_prefix(mask)
        self.fg = fg_cells
        self.cell = cell
        self.shift = int(np.log2(cell))
        if 1 << self.shift != cell:
            raise ValueError(f"Expected a power-of-2 cell size, got {cell}")
        if int(row_step) != row_step or row_step < 1:
            raise ValueError(f"Expected a whole number of rows >= 1, got {row_step}")
        self.row_step = int(row_step)
        self.stamps = np.zeros((get_num_threads(),) + fg_cells.shape, np.int64)
        self.stamp = self.stamps[0]
        self.base = 1
        self._ones = np.ones(fg_cells.shape, np.uint8)

    def covered(self, prims) -> np.ndarray:
        """(Hc, Wc) bool cells reached by one hypothesis' primitives (each N = 1)."""
        tag = self.base
        self._run(prims, self._ones, True, tag, np.zeros((1, 3)))
        self.base += 1
        return self.stamp == tag

    def score(self, prims, claim: np.ndarray | None) -> np.ndarray:
        """(N, 3): pixels outside, pixels, claimable cells covered, over ``prims``."""
        n = prims[0].a.shape[0]
        out = np.zeros((n, 3))
        self._run(prims, self._ones if claim is None else claim, claim is not None,
                  self.base, out)
        self.base += n
        return out

    def _run(self, prims, claim, cover, base, out):
        a = np.stack([p.a for p in prims])
        b = np.stack([p.b for p in prims])
        ra = np.stack([p.ra for p in prims])
        rb = np.stack([p.rb for p in prims])
        rnd = np.array([p.round_ends for p in prims])
        args = (a, b, ra, rb, rnd, self.prefix, self.row_step, claim, cover, self.shift)
        if a.shape[1] >= _THREADED_FROM and self.stamps.shape[0] > 1:
            _span_score_threads(*args, self.stamps, base, out)
        else:
            _span_score(*args, self.stamp, base, out)


#: hypotheses per call from which the scoring is split across threads (below, the threads'
#: start-up costs more than they save)
_THREADED_FROM = 64


def _row_prefix(mask: np.ndarray) -> np.ndarray:
    """(H, W) uint8 mask -> (H, W + 1) int32 prefix sums along each row."""
    out = np.zeros((mask.shape[0], mask.shape[1] + 1), np.int32)
    np.cumsum(mask != 0, axis=1, out=out[:, 1:])
    return out


@njit(**JIT)
def _project_capsule(p0, p1, radius, R_cw, t_cw, K):
    """A cylinder of ``radius`` m between world points p0 and p1 (N, 3) as the 2-D
    primitive of ``_capsule_sample``: ends a, b (N, 2) px and half-widths ra, rb (N,) px
    (fx * radius / depth); ra = -1 where an end is within 5 cm of the camera plane."""
    n = p0.shape[0]
    a = np.empty((n, 2))
    b = np.empty((n, 2))
    ra = np.empty(n)
    rb = np.empty(n)
    for i in range(n):
        za = 0.0
        zb = 0.0
        for e in range(2):
            P = p0 if e == 0 else p1
            x = R_cw[0, 0] * P[i, 0] + R_cw[0, 1] * P[i, 1] + R_cw[0, 2] * P[i, 2] + t_cw[0]
            y = R_cw[1, 0] * P[i, 0] + R_cw[1, 1] * P[i, 1] + R_cw[1, 2] * P[i, 2] + t_cw[1]
            z = R_cw[2, 0] * P[i, 0] + R_cw[2, 1] * P[i, 1] + R_cw[2, 2] * P[i, 2] + t_cw[2]
            d = max(z, 1e-3)
            u = K[0, 0] * x / d + K[0, 1] * y / d + K[0, 2]
            v = K[1, 1] * y / d + K[1, 2]
            r = K[0, 0] * radius / d
            if e == 0:
                a[i, 0], a[i, 1], ra[i], za = u, v, r, z
            else:
                b[i, 0], b[i, 1], rb[i], zb = u, v, r, z
        if za < 0.05 or zb < 0.05:
            ra[i] = -1.0
    return a, b, ra, rb
