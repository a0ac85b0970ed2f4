"""Silhouette measurement model (paper eq 16) on the ideal pinhole image.

The observed mask is undistorted once per frame (``Camera.undistort_maps``), so the kernels
project with the pinhole model alone. Each body part's predicted silhouette is a set of 2-D
primitives: a limb cylinder is a capsule between its projected ends, the torso cuboid a
flat-ended quad, the head a disc. The kernels sample each primitive on a pixel grid, which
counts |s_M| and |(s XOR s_M) AND s_M| of eq 16 in pixels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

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
def _capsule_sample(a, b, ra, rb, round_ends, mask, step, claim, cell_shift, stamp, base, out):
    """Sample every particle's 2-D primitives once for both silhouette terms.

    Counts, per particle, the samples outside the observed mask and all samples (eq 16:
    |(s XOR s_M) AND s_M| and |s_M| in units of step^2 pixels), and the coverage of the
    observed silhouette: the claimable cells of a coarse grid whose centre lies inside any
    of the particle's primitives (each cell counted once per particle: the union).

    Args:
        a, b: (P, N, 2) projected ends of P primitives of N particles, pixels.
        ra, rb: (P, N) half-widths at a and b, pixels; a negative ra marks a primitive
            behind the camera (all its samples outside).
        round_ends: (P,) bool, capsule with round caps (limbs, head disc) or flat-ended
            quad (torso).
        mask: (H, W) uint8, 1 = observed foreground (ideal pinhole image).
        step: sample spacing, pixels.
        claim: (Hc, Wc) uint8, 1 = an observed foreground cell this part may explain.
        cell_shift: log2 of the cell size in pixels (cells of 2**cell_shift px).
        stamp: (Hc, Wc) int64 scratch, updated in place; callers pass a ``base`` larger
            than any stamp used before (particle i stamps base + i). Cell (cy, cx) has
            its centre at pixel (cx * c + c // 2, cy * c + c // 2), c = 2**cell_shift.
        out: (N, 3) float64, in place += (outside, samples, claimable cells covered).
    """
    P, n = ra.shape
    H, W = mask.shape
    Hc, Wc = claim.shape
    for i in range(n):
        tag = base + i
        for p in range(P):
            if ra[p, i] < 0.0:
                out[i, 0] += 1.0
                out[i, 1] += 1.0
                continue
            r0 = ra[p, i]
            r1 = rb[p, i]
            ax, ay = a[p, i, 0], a[p, i, 1]
            dx = b[p, i, 0] - ax
            dy = b[p, i, 1] - ay
            L = np.sqrt(dx * dx + dy * dy)
            if L > 1e-9:
                ux, uy = dx / L, dy / L
            else:
                ux, uy = 1.0, 0.0
            nx, ny = -uy, ux
            s0 = -r0 if round_ends[p] else 0.0
            s1 = L + r1 if round_ends[p] else L
            cnt = 0.0
            bad = 0.0
            hit = 0.0
            s = s0 + 0.5 * step
            while s < s1:
                if s < 0.0:
                    w = np.sqrt(max(r0 * r0 - s * s, 0.0))
                elif s > L:
                    e = s - L
                    w = np.sqrt(max(r1 * r1 - e * e, 0.0))
                else:
                    f = s / L if L > 1e-9 else 0.0
                    w = r0 + (r1 - r0) * f
                v = -w + 0.5 * step
                bx = ax + s * ux + 0.5
                by = ay + s * uy + 0.5
                while v < w:  # the hot loop: kept free of calls
                    ix = int(np.floor(bx + v * nx))
                    iy = int(np.floor(by + v * ny))
                    cnt += 1.0
                    if ix < 0 or iy < 0 or ix >= W or iy >= H or mask[iy, ix] == 0:
                        bad += 1.0
                    v += step
                s += step
            if cnt == 0.0:  # smaller than one sample: test the centre
                ix = int(np.floor(ax + 0.5 * dx + 0.5))
                iy = int(np.floor(ay + 0.5 * dy + 0.5))
                cnt = 1.0
                if ix < 0 or iy < 0 or ix >= W or iy >= H or mask[iy, ix] == 0:
                    bad = 1.0
            # coverage: claimable cells whose centre lies inside the primitive
            cs = 1 << cell_shift
            half = cs // 2
            rmax = max(r0, r1)
            x0 = max(int(np.floor((min(ax, ax + dx) - rmax) / cs)), 0)
            x1 = min(int(np.floor((max(ax, ax + dx) + rmax) / cs)), Wc - 1)
            y0 = max(int(np.floor((min(ay, ay + dy) - rmax) / cs)), 0)
            y1 = min(int(np.floor((max(ay, ay + dy) + rmax) / cs)), Hc - 1)
            L2 = dx * dx + dy * dy
            for cy in range(y0, y1 + 1):
                qy = cy * cs + half - ay
                for cx in range(x0, x1 + 1):
                    if claim[cy, cx] == 0 or stamp[cy, cx] == tag:
                        continue
                    qx = cx * cs + half - ax
                    t = (qx * dx + qy * dy) / L2 if L2 > 1e-12 else 0.0
                    if not round_ends[p] and (t < 0.0 or t > 1.0):
                        continue
                    tc = min(max(t, 0.0), 1.0)
                    ex = qx - tc * dx
                    ey = qy - tc * dy
                    wr = r0 + (r1 - r0) * tc
                    if ex * ex + ey * ey <= wr * wr:
                        stamp[cy, cx] = tag
                        hit += 1.0
            out[i, 0] += bad
            out[i, 1] += cnt
            out[i, 2] += hit


class SilhouetteScorer:
    """One frame's silhouette terms for many hypotheses.

    Args:
        mask: (H, W) uint8 observed silhouette, ideal image.
        fg_cells: (Hc, Wc) uint8, 1 = cell whose centre is inside the (eroded) silhouette.
        cell: cell size, pixels, a power of 2. step: sample spacing, pixels.
    """

    def __init__(self, mask: np.ndarray, fg_cells: np.ndarray, cell: int, step: float):
        self.mask = mask
        self.fg = fg_cells
        self.cell = cell
        self.shift = int(np.log2(cell))
        if 1 << self.shift != cell:
            raise ValueError(f"Expected a power-of-2 cell size, got {cell}")
        self.step = step
        self.stamp = np.zeros(fg_cells.shape, np.int64)
        self.base = 1
        self._ones = np.ones(fg_cells.shape, np.uint8)

    def covered(self, prims) -> np.ndarray:
        """(Hc, Wc) bool cells reached by one hypothesis' primitives (each N = 1)."""
        tag = self.base
        self._run(prims, self._ones, tag, np.zeros((1, 3)))
        self.base += 1
        return self.stamp == tag

    def score(self, prims, claim: np.ndarray | None) -> np.ndarray:
        """(N, 3): samples outside, samples, claimable cells covered, over ``prims``."""
        n = prims[0].a.shape[0]
        out = np.zeros((n, 3))
        self._run(prims, np.zeros_like(self.fg) if claim is None else claim, self.base, out)
        self.base += n
        return out

    def _run(self, prims, claim, base, out):
        a = np.stack([p.a for p in prims])
        b = np.stack([p.b for p in prims])
        ra = np.stack([p.ra for p in prims])
        rb = np.stack([p.rb for p in prims])
        rnd = np.array([p.round_ends for p in prims])
        _capsule_sample(a, b, ra, rb, rnd, self.mask, self.step, claim, self.shift,
                        self.stamp, base, out)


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
