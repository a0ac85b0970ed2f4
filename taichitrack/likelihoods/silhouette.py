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
def _capsule_outside(a, b, ra, rb, round_ends, mask, step):
    """Sample 2-D primitives on a pixel grid and count samples outside the mask.

    Args:
        a, b: (N, 2) projected ends, pixels. ra, rb: (N,) half-widths at a and b, pixels;
            a negative ra marks a primitive behind the camera (all samples outside).
        round_ends: capsule with round caps (limbs, head disc) or flat-ended quad (torso).
        mask: (H, W) uint8, 1 = observed foreground (ideal pinhole image).
        step: sample spacing, pixels.
    Returns:
        (N, 2) float64: samples outside the mask (or the image), samples in all.
    """
    n = a.shape[0]
    H, W = mask.shape
    out = np.zeros((n, 2))
    for i in range(n):
        if ra[i] < 0.0:
            out[i, 0] = 1.0
            out[i, 1] = 1.0
            continue
        dx = b[i, 0] - a[i, 0]
        dy = b[i, 1] - a[i, 1]
        L = np.sqrt(dx * dx + dy * dy)
        if L > 1e-9:
            ux, uy = dx / L, dy / L
        else:
            ux, uy = 1.0, 0.0
        nx, ny = -uy, ux
        s0 = -ra[i] if round_ends else 0.0
        s1 = L + rb[i] if round_ends else L
        cnt = 0.0
        bad = 0.0
        s = s0 + 0.5 * step
        while s < s1:
            if s < 0.0:
                w = np.sqrt(max(ra[i] * ra[i] - s * s, 0.0))
            elif s > L:
                e = s - L
                w = np.sqrt(max(rb[i] * rb[i] - e * e, 0.0))
            else:
                f = s / L if L > 1e-9 else 0.0
                w = ra[i] + (rb[i] - ra[i]) * f
            v = -w + 0.5 * step
            while v < w:
                px = a[i, 0] + s * ux + v * nx
                py = a[i, 1] + s * uy + v * ny
                ix = int(np.floor(px + 0.5))
                iy = int(np.floor(py + 0.5))
                cnt += 1.0
                if ix < 0 or iy < 0 or ix >= W or iy >= H or mask[iy, ix] == 0:
                    bad += 1.0
                v += step
            s += step
        if cnt == 0.0:  # smaller than one sample: test the centre
            ix = int(np.floor(0.5 * (a[i, 0] + b[i, 0]) + 0.5))
            iy = int(np.floor(0.5 * (a[i, 1] + b[i, 1]) + 0.5))
            cnt = 1.0
            if ix < 0 or iy < 0 or ix >= W or iy >= H or mask[iy, ix] == 0:
                bad = 1.0
        out[i, 0] = bad
        out[i, 1] = cnt
    return out


@njit(**JIT)
def _capsule_cover(a, b, ra, rb, round_ends, pts, covered):
    """Mark which observed points fall inside each particle's primitive (OR into covered).

    Args:
        a, b, ra, rb, round_ends: as in ``_capsule_outside``.
        pts: (P, 2) observed foreground sample points, pixels.
        covered: (N, P) uint8, updated in place.
    """
    n = a.shape[0]
    p = pts.shape[0]
    for i in range(n):
        if ra[i] < 0.0:
            continue
        dx = b[i, 0] - a[i, 0]
        dy = b[i, 1] - a[i, 1]
        L2 = dx * dx + dy * dy
        rmax = max(ra[i], rb[i])
        for j in range(p):
            if covered[i, j]:
                continue
            qx = pts[j, 0] - a[i, 0]
            qy = pts[j, 1] - a[i, 1]
            t = (qx * dx + qy * dy) / L2 if L2 > 1e-12 else 0.0
            if not round_ends and (t < 0.0 or t > 1.0):
                continue
            tc = min(max(t, 0.0), 1.0)
            ex = qx - tc * dx
            ey = qy - tc * dy
            d2 = ex * ex + ey * ey
            if d2 > rmax * rmax:
                continue
            w = ra[i] + (rb[i] - ra[i]) * tc
            if d2 <= w * w:
                covered[i, j] = 1
