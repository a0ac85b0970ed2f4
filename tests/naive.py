"""Plain NumPy twins of every Numba kernel: the oracles of tests/test_kernels.py."""

from __future__ import annotations

import numpy as np

G = 9.80665


def torso_rotations(euler):
    out = []
    for y, p, r in euler:
        Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
        Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
        Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
        out.append(Rz @ Ry @ Rx)
    return np.array(out)


def chain_rotations(R_base, consts, signs, q):
    out = []
    for qi in q:
        A = R_base.copy()
        for j in range(len(signs)):
            th = signs[j] * qi[j]
            Rz = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
            A = A @ Rz @ consts[j]
        out.append(A)
    return np.array(out)


def limb_origins(o_base, R_base, side, params):
    l = np.stack([-params[:, 1], side * params[:, 0], np.zeros(len(params))], axis=1)
    return o_base + l @ R_base.T


def segment_ends(o, R, L):
    return o - L[:, None] * R[:, :, 2]


def accel_loglik(seg_R, seg_o, mount_p, mount_R, p1, p2, inv_dt2, f_meas, sat, sat_value,
                 inv_2var, dynamics):
    p = seg_o + np.einsum("nij,j->ni", seg_R, mount_p)
    Rs = seg_R @ mount_R
    a = (p - 2 * p1 + p2) * inv_dt2 if dynamics else np.zeros_like(p)
    a = a - np.array([0, 0, -G])
    f = np.einsum("nji,nj->ni", Rs, a)
    d = f - f_meas
    hi = sat > 0
    lo = sat < 0
    d[:, hi] = np.minimum(f[:, hi] - sat_value[hi], 0)
    d[:, lo] = np.maximum(f[:, lo] - sat_value[lo], 0)
    return -(d**2).sum(axis=1) * inv_2var


def project(points, R, t, K):
    pc = points @ R.T + t
    z = pc[:, 2]
    d = np.maximum(z, 1e-3)
    u = K[0, 0] * pc[:, 0] / d + K[0, 1] * pc[:, 1] / d + K[0, 2]
    v = K[1, 1] * pc[:, 1] / d + K[1, 2]
    return np.stack([u, v], axis=1), z


def _samples(a, b, ra, rb, round_ends, step):
    d = b - a
    L = np.hypot(*d)
    u = d / L if L > 1e-9 else np.array([1.0, 0.0])
    nrm = np.array([-u[1], u[0]])
    s0, s1 = (-ra, L + rb) if round_ends else (0.0, L)
    pts = []
    for s in np.arange(s0 + 0.5 * step, s1, step):
        if s < 0:
            w = np.sqrt(max(ra * ra - s * s, 0))
        elif s > L:
            w = np.sqrt(max(rb * rb - (s - L) ** 2, 0))
        else:
            w = ra + (rb - ra) * (s / L if L > 1e-9 else 0)
        for v in np.arange(-w + 0.5 * step, w, step):
            pts.append(a + s * u + v * nrm)
    return np.array(pts).reshape(-1, 2)


def capsule_sample(a, b, ra, rb, round_ends, mask, step, claim, cell_shift, stamp, base, out):
    """(P, N) primitives: per particle, outside/total samples and distinct claimable cells
    reached by any of its primitives."""
    H, W = mask.shape
    P, n = ra.shape
    for i in range(n):
        cells = set()
        for p in range(P):
            if ra[p, i] < 0:
                out[i, :2] += 1
                continue
            pts = _samples(a[p, i], b[p, i], ra[p, i], rb[p, i], round_ends[p], step)
            if len(pts) == 0:
                pts = (0.5 * (a[p, i] + b[p, i]))[None]
            ix = np.floor(pts[:, 0] + 0.5).astype(int)
            iy = np.floor(pts[:, 1] + 0.5).astype(int)
            inside = (ix >= 0) & (iy >= 0) & (ix < W) & (iy < H)
            fg = np.zeros(len(pts), bool)
            fg[inside] = mask[iy[inside], ix[inside]] > 0
            c = 1 << cell_shift
            ys, xs = np.nonzero(claim)
            centres = np.stack([xs * c + c // 2, ys * c + c // 2], 1).astype(float)
            inside_c = capsule_cover(a[p, i][None], b[p, i][None], ra[p, i][None],
                                     rb[p, i][None], round_ends[p], centres)[0]
            new = {(y, x) for y, x, k in zip(ys, xs, inside_c) if k and (y, x) not in cells}
            cells |= new
            out[i] += ((~fg).sum(), len(pts), len(new))
        for y, x in cells:
            stamp[y, x] = base + i


def capsule_cover(a, b, ra, rb, round_ends, pts):
    """(N, P) uint8: which points lie inside each primitive."""
    cov = np.zeros((len(a), len(pts)), np.uint8)
    for i in range(len(a)):
        d = b[i] - a[i]
        L2 = d @ d
        q = pts - a[i]
        t = q @ d / L2 if L2 > 1e-12 else np.zeros(len(pts))
        tc = np.clip(t, 0, 1)
        e = q - tc[:, None] * d
        w = ra[i] + (rb[i] - ra[i]) * tc
        ok = (e**2).sum(axis=1) <= w * w
        if not round_ends:
            ok &= (t >= 0) & (t <= 1)
        cov[i] = ok
    return cov


def systematic_resample(logw, u0):
    w = np.exp(logw - logw.max())
    c = np.cumsum(w)
    u = (u0 + np.arange(len(w))) / len(w) * c[-1]
    return np.minimum(np.searchsorted(c, u, side="left"), len(w) - 1)


def reflect_into(x, lo, hi):
    x = x.copy()
    for j in range(x.shape[1]):
        if not (np.isfinite(lo[j]) and np.isfinite(hi[j])):
            continue
        span = hi[j] - lo[j]
        out = (x[:, j] < lo[j]) | (x[:, j] > hi[j])
        r = np.mod(x[out, j] - lo[j], 2 * span)
        x[out, j] = lo[j] + np.where(r <= span, r, 2 * span - r)
    return x
