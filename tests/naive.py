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


def _section(y, a, b, ra, rb, round_ends):
    """[lo, hi] of a primitive on the row at height y, from the quad's half-planes and the
    end discs (lo > hi: empty)."""
    d = b - a
    L = np.hypot(*d)
    n = np.array([-d[1], d[0]]) / L if L > 1e-9 else np.array([0.0, 1.0])
    q = np.array([a + n * ra, b + n * rb, b - n * rb, a - n * ra])
    area2 = sum(q[k, 0] * q[(k + 1) % 4, 1] - q[(k + 1) % 4, 0] * q[k, 1] for k in range(4))
    sections = []
    if abs(area2) > 1e-12:
        lo, hi = -np.inf, np.inf
        sgn = 1.0 if area2 > 0 else -1.0
        for k in range(4):  # inside: sgn * cross(edge, X - corner) >= 0
            e = q[(k + 1) % 4] - q[k]
            c0 = sgn * e[0] * (y - q[k, 1])  # + sgn * (-e[1]) * (x - q[k, 0]) >= 0
            g = -sgn * e[1]
            if g > 0:
                lo = max(lo, q[k, 0] - c0 / g)
            elif g < 0:
                hi = min(hi, q[k, 0] - c0 / g)
            elif c0 < 0:
                lo, hi = np.inf, -np.inf
        if lo <= hi:
            sections.append((lo, hi))
    else:  # zero area (a disc's quad, a = b): the segment from a + n ra to a - n ra
        ys = q[:, 1]
        if ys.min() <= y <= ys.max() and ys.max() > ys.min():
            t = (y - q[0, 1]) / (q[3, 1] - q[0, 1]) if q[3, 1] != q[0, 1] else 0.0
            x = q[0, 0] + t * (q[3, 0] - q[0, 0])
            sections.append((x, x))
    if round_ends:
        for c, r in ((a, ra), (b, rb)):
            if (y - c[1]) ** 2 <= r * r:
                h = np.sqrt(r * r - (y - c[1]) ** 2)
                sections.append((c[0] - h, c[0] + h))
    if not sections:
        return np.inf, -np.inf
    return min(s[0] for s in sections), max(s[1] for s in sections)


def span_score(a, b, ra, rb, round_ends, mask, row_step, claims, claim_of, cover, cell_shift,
               out, censor=False, covered=None):
    """(P, N) primitives: per particle, pixels outside the mask and all pixels on the rows
    y = c // 2 (mod row_step) (c the cell size), and the distinct claimable cells (claims:
    (G, Hc, Wc) uint8) whose centre any primitive covers. censor: a pixel beyond the image
    reads the nearest border pixel. covered: an (Hc, Wc) array set to 1 at those cells, of
    every particle."""
    H, W = mask.shape
    P, n = ra.shape
    c = 1 << cell_shift
    for i in range(n):
        cells = set()
        claim = claims[claim_of[i]]
        for p in range(P):
            if ra[p, i] < 0:
                out[i, :2] += 1
                continue
            args = (a[p, i], b[p, i], ra[p, i], rb[p, i], bool(round_ends[p]))
            r = max(ra[p, i], rb[p, i])
            ys = np.arange(np.floor(min(a[p, i, 1], b[p, i, 1]) - r) - 1,
                           np.ceil(max(a[p, i, 1], b[p, i, 1]) + r) + 2)
            bad = cnt = 0
            for y in ys[ys % row_step == ((1 << cell_shift) // 2) % row_step]:
                lo, hi = _section(y, *args)
                xs = np.arange(np.ceil(lo), np.floor(hi) + 1) if lo <= hi else np.zeros(0)
                if censor:  # beyond the border: the nearest border pixel
                    fg = (mask[int(np.clip(y, 0, H - 1)),
                               np.clip(xs, 0, W - 1).astype(int)] != 0).sum()
                else:
                    inside = (xs >= 0) & (xs < W) & (0 <= y < H)
                    fg = (mask[int(y), xs[inside].astype(int)] != 0).sum() if 0 <= y < H else 0
                cnt += xs.size
                bad += xs.size - fg
            if cnt == 0:
                m = np.floor(0.5 * (a[p, i] + b[p, i]) + 0.5).astype(int)
                if censor:
                    m = np.clip(m, 0, [W - 1, H - 1])
                cnt = 1
                bad = 0 if (0 <= m[0] < W and 0 <= m[1] < H and mask[m[1], m[0]]) else 1
            out[i, 0] += bad
            out[i, 1] += cnt
            if not cover:
                continue
            new = 0
            for cy, cx in zip(*np.nonzero(claim)):
                lo, hi = _section(cy * c + c // 2, *args)
                if lo <= cx * c + c // 2 <= hi and (cy, cx) not in cells:
                    cells.add((cy, cx))
                    new += 1
            out[i, 2] += new
        if covered is not None:
            for y, x in cells:
                covered[y, x] = 1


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


# -- predicted silhouette primitives (likelihoods.shapes) --------------------------------
def capsule(p0, p1, radius, R, t, K):
    """Cylinders between (N, 3) world points -> a, b (N, 2), ra, rb (N,) px."""
    a, za = project(p0, R, t, K)
    b, zb = project(p1, R, t, K)
    ra = K[0, 0] * radius / np.maximum(za, 1e-3)
    rb = K[0, 0] * radius / np.maximum(zb, 1e-3)
    ra[(za < 0.05) | (zb < 0.05)] = -1.0
    return a, b, ra, rb


def torso_shapes(R, o, dims, R_cw, t_cw, K, cam_c):
    """Quad, head disc, neck capsule of N torso hypotheses: list of (a, b, ra, rb)."""
    from taichitrack.likelihoods import shapes as S

    tl = dims[S.TORSO_LENGTH]
    dh, wh = dims[S.DEPTH_HALF], dims[S.WIDTH_HALF]
    axis = R[:, :, 2]
    neck = o + axis * tl
    view = 0.5 * (o + neck) - cam_c
    e = np.cross(axis, view)
    e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-9)
    ext = wh * np.abs((e * R[:, :, 1]).sum(1)) + dh * np.abs((e * R[:, :, 0]).sum(1))
    v = view / np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-9)
    near = 0.5 * (wh * np.abs((v * R[:, :, 1]).sum(1)) + dh * np.abs((v * R[:, :, 0]).sum(1)))
    a, za = project(o - axis * dims[S.HIP_DROP], R_cw, t_cw, K)
    b, zb = project(neck, R_cw, t_cw, K)
    ra = K[0, 0] * ext / np.maximum(za - near, 1e-3)
    rb = K[0, 0] * ext / np.maximum(zb - near, 1e-3)
    ra[(za < 0.05) | (zb < 0.05)] = -1.0
    c, z = project(o + axis * (tl + dims[S.NECK_LENGTH]), R_cw, t_cw, K)
    r = K[0, 0] * dims[S.HEAD_RADIUS] / np.maximum(z, 1e-3)
    head = (c, c.copy(), np.where(z < 0.05, -1.0, r), r)
    neck_c = capsule(neck, o + axis * (tl + dims[S.NECK_LENGTH] - 0.5 * dims[S.HEAD_RADIUS]),
                     dims[S.NECK_RADIUS], R_cw, t_cw, K)
    return [(a, b, ra, rb), head, neck_c]


def limb_shapes(limb, R_lo, o_up, o_lo, end_lo, dims, R_cw, t_cw, K, with_upper=True):
    """Upper capsule (optional), lower capsule, hand or foot of N limb hypotheses."""
    from taichitrack.likelihoods import shapes as S

    up, lo = (1, 2, 5, 6)[limb], (3, 4, 7, 8)[limb]
    out = []
    if with_upper:
        out.append(capsule(o_up, o_lo, dims[S.RADIUS + up - 1], R_cw, t_cw, K))
    out.append(capsule(o_lo, end_lo, dims[S.RADIUS + lo - 1], R_cw, t_cw, K))
    if limb < 2:
        out.append(capsule(end_lo, end_lo - dims[S.HAND_LENGTH] * R_lo[:, :, 2],
                           dims[S.HAND_RADIUS], R_cw, t_cw, K))
    else:
        drop = R_lo[:, :, 2] * (dims[S.ANKLE_HEIGHT] * 0.5)
        toe = dims[S.FOOT_LENGTH] - dims[S.FOOT_RADIUS]  # the capsule reaches foot_length
        out.append(capsule(end_lo - drop - 0.03 * R_lo[:, :, 0],
                           end_lo - drop + toe * R_lo[:, :, 0], dims[S.FOOT_RADIUS], R_cw,
                           t_cw, K))
    return out


def body_shapes(seg_R, seg_o, seg_end, dims, R_cw, t_cw, K, cam_c):
    """The 15 shapes of N bodies from their segment frames."""
    out = torso_shapes(seg_R[:, 0], seg_o[:, 0], dims, R_cw, t_cw, K, cam_c)
    for limb in range(4):
        up, lo = (1, 2, 5, 6)[limb], (3, 4, 7, 8)[limb]
        out += limb_shapes(limb, seg_R[:, lo], seg_o[:, up], seg_o[:, lo], seg_end[:, lo],
                           dims, R_cw, t_cw, K)
    return out


def carry(R_T, o_T, rel_R, rel_o, rel_end):
    """Segments in the torso frame carried by N torso hypotheses."""
    seg_R = np.einsum("nij,sjk->nsik", R_T, rel_R)
    seg_o = o_T[:, None] + np.einsum("nij,sj->nsi", R_T, rel_o)
    seg_end = o_T[:, None] + np.einsum("nij,sj->nsi", R_T, rel_end)
    return seg_R, seg_o, seg_end


def claimable_cells(fg, cells, count, lo, hi, centres, cx, cy, r2):
    others = count - cells[lo:hi].sum(axis=0)
    ok = (fg > 0) & (others == 0)
    if r2 >= 0:
        ok &= ((centres - [cx, cy]) ** 2).sum(axis=2) <= r2
    return ok.astype(np.uint8)


def carry_lower(R_up, o_lo, M, lengths):
    R = np.einsum("lnij,ljk->lnik", R_up, M)
    return R, o_lo - lengths[:, None, None] * R[..., :, 2]


def row_prefix(mask):
    return np.concatenate([np.zeros((mask.shape[0], 1), np.int32),
                           np.cumsum(mask != 0, axis=1, dtype=np.int32)], axis=1)


def _rotz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def segments(model, states):
    """Segment frames of N states, one state and one rotation at a time (the closed form
    of the model's chains: R_base Rz(s q1) M1 Rz(s q2) M2 ...)."""
    from taichitrack.body.model import SIGNS

    n = len(states)
    seg_R, seg_o, seg_end = np.zeros((n, 9, 3, 3)), np.zeros((n, 9, 3)), np.zeros((n, 9, 3))
    for i, x in enumerate(states):
        Rt = torso_rotations(x[None, 3:6])[0]
        seg_R[i, 0], seg_o[i, 0] = Rt, x[:3]
        seg_end[i, 0] = x[:3] + Rt @ [0, 0, model.m.torso_length]
        for limb, (iu, il) in enumerate(((1, 3), (2, 4), (5, 7), (6, 8))):
            q, par = x[6 + 5 * limb:11 + 5 * limb], x[26 + 3 * limb:29 + 3 * limb]
            Ru = Rt @ model.R0
            for k in range(3):
                Ru = Ru @ _rotz(SIGNS[limb, k] * q[k]) @ model.upper_consts[k]
            Rl = Ru @ model.lower_base
            for k in range(2):
                Rl = Rl @ _rotz(SIGNS[limb, 3 + k] * q[3 + k]) @ model.lower_consts[k]
            side = 1.0 if limb in (0, 2) else -1.0
            ou = x[:3] + Rt @ model.R0 @ [-par[1], side * par[0], 0.0]
            eu = ou - par[2] * Ru[:, 2]
            seg_R[i, iu], seg_o[i, iu], seg_end[i, iu] = Ru, ou, eu
            seg_R[i, il], seg_o[i, il] = Rl, eu
            seg_end[i, il] = eu - model.lower_length[limb] * Rl[:, 2]
    return seg_R, seg_o, seg_end


def soles(seg_R, seg_end, sole, R, t, K):
    """(N, 2, 3) per foot (the shanks' ends) its sole corners' lowest row, leftmost and
    rightmost column, px."""
    out = np.empty((seg_end.shape[0], 2, 3))
    for k, s in enumerate((7, 8)):  # the shanks
        corners = seg_end[:, s, None, :] + np.einsum("nij,kj->nki", seg_R[:, s], sole)
        uv, _ = project(corners.reshape(-1, 3), R, t, K)
        uv = uv.reshape(-1, len(sole), 2)
        out[:, k] = np.stack([uv[..., 1].max(1), uv[..., 0].min(1), uv[..., 0].max(1)], 1)
    return out


def column_edges(mask):
    """Upper and lower edge per column: first row - 0.5 (H + 0.5 if empty) and last row
    + 0.5 (-0.5 if empty)."""
    m = mask != 0
    h = m.shape[0]
    top = np.where(m.any(axis=0), m.argmax(axis=0), h + 1) - 0.5
    bottom = np.where(m.any(axis=0), h - 1 - m[::-1].argmax(axis=0), -1) + 0.5
    return top, bottom


def _shape_top(c, a, b, ra, rb):
    """The top (least row) in column c of a shape (ends a, b (2,), half-widths ra, rb)
    taken as 9 discs along its axis; inf where none covers c's centre."""
    t = np.linspace(0.0, 1.0, 9)
    x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
    r = ra + t * (rb - ra)
    inside = np.abs(c - x) < r
    if not inside.any():
        return np.inf
    x, y, r = x[inside], y[inside], r[inside]
    return (y - np.sqrt(r * r - (c - x) ** 2)).min()


def _head_misfit(u, v, r, col_top, height, over=()):
    """The head's top less the highest edge over its window, less the columns whose edge
    a shape of ``over`` ((a, b, ra, rb) each) makes: its top there above 2 px below the
    head's top, the edge no more than 2 px below it."""
    cols = np.arange(col_top.size)
    near = np.abs(cols - np.rint(u)) <= 0.5 * r
    for c in cols[near]:
        for a, b, ra, rb in over:
            top = _shape_top(c, a, b, ra, rb) if ra >= 0 else np.inf
            if top < v - r + 2.0 and col_top[c] <= top + 2.0:
                near[c] = False
    top = col_top[near].min() if near.any() else height + 0.5
    if top > height:
        return 0.0
    d = v - r - top
    return max(d, 0.0) if top <= -0.5 else d


def _foot_misfit(k, soles, col_bottom, height):
    """Foot k's lowest row less the lowest observed lower edge over the columns whose
    pixels [c - 0.5, c + 0.5) meet its span, less those meeting the span, widened by a
    quarter of its width either side, of a foot predicted lower; soles (L, 3)."""
    v, left, right = soles[k]
    c = np.arange(col_bottom.size)
    under = (c + 0.5 > left) & (c - 0.5 <= right)
    for o_v, o_left, o_right in soles:
        m = 0.25 * (o_right - o_left)
        if o_v > v:
            under &= ~((c + 0.5 > o_left - m) & (c - 0.5 <= o_right + m))
    low = col_bottom[under].max() if under.any() else -0.5
    if low < 0:
        return 0.0
    d = v - low
    return min(d, 0.0) if low >= height - 0.5 else d


def shapes_over_head(rng, head, col_top):
    """Test input for the head's misfit: three shapes per hypothesis that may reach over
    its head (ends (3, N, 2), half-widths (3, N), px; head (N, 2) px, col_top (W,) px): two
    at random (a share behind the camera) and one upright over a column of the head's
    window with its top near that column's edge, above the head's top or below it."""
    n, w = len(head), col_top.size
    oa = np.stack([rng.uniform(-5, w + 5, (3, n)), rng.uniform(-10, 40, (3, n))], axis=2)
    ob = oa + rng.uniform(-15, 15, (3, n, 2))
    ora = rng.uniform(1, 6, (3, n))
    orb = ora * rng.uniform(0.5, 1.5, (3, n))
    ora[:2][rng.random((2, n)) < 0.1] = -1.0
    c = np.clip(np.rint(head[:, 0]) + rng.integers(-2, 3, n), 0, w - 1)
    edge = np.minimum(col_top[c.astype(int)], 40.0)
    r = rng.uniform(1.0, 3.0, n)
    oa[2, :, 0] = ob[2, :, 0] = c + rng.uniform(-0.4, 0.4, n)
    oa[2, :, 1] = edge + r + rng.uniform(-3.0, 3.0, n)  # its top within 3 px of the edge
    ob[2, :, 1] = oa[2, :, 1] + 10.0
    ora[2], orb[2] = r, r
    return oa, ob, ora, orb


def extent_cost(head, head_r, oa, ob, ora, orb, soles, col_top, col_bottom, height, c2):
    d = edge_misfits(head, head_r, oa, ob, ora, orb, soles, col_top, col_bottom, height)
    return np.log1p(d * d / c2).sum(axis=1)


def cover_distance(a, b, ra, rb, q):
    """(N, Q) distance from each point q (Q, 2) to the union of each hypothesis's shapes
    (ends a, b (P, N, 2), half-widths ra, rb (P, N); ra < 0 left out), clamped at 0."""
    p_n, n = ra.shape
    out = np.full((n, len(q)), 1e9)
    for i in range(n):
        for k, pt in enumerate(q):
            for p in range(p_n):
                if ra[p, i] < 0:
                    continue
                d = b[p, i] - a[p, i]
                t = np.clip(np.dot(pt - a[p, i], d) / (np.dot(d, d) + 1e-9), 0, 1)
                dist = np.linalg.norm(pt - (a[p, i] + t * d)) - (ra[p, i] + t * (rb[p, i]
                                                                                 - ra[p, i]))
                out[i, k] = min(out[i, k], dist)
    return np.maximum(out, 0.0)


def outside_distance(a, b, ra, rb, dist):
    """(N, P * 35) the distance map (H, W) bilinearly sampled at 7 x 5 points over every
    shape (along the axis from a to b, across from rim to rim), clamped to the image; 0 for
    a shape behind the camera (ra <= 0)."""
    along, across = np.linspace(0.0, 1.0, 7), np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    p_n, n = ra.shape
    h, w = dist.shape
    out = np.zeros((n, p_n * 35))
    for i in range(n):
        for p in range(p_n):
            if ra[p, i] <= 0:
                continue
            d = b[p, i] - a[p, i]
            normal = np.array([-d[1], d[0]]) / (np.linalg.norm(d) + 1e-9)
            for si, s in enumerate(along):
                half = ra[p, i] + s * (rb[p, i] - ra[p, i])
                for ui, u in enumerate(across):
                    x, y = a[p, i] + s * d + u * half * normal
                    x, y = np.clip(x, 0, w - 1.001), np.clip(y, 0, h - 1.001)
                    x0, y0 = int(x), int(y)
                    fx, fy = x - x0, y - y0
                    out[i, (p * 7 + si) * 5 + ui] = (
                        dist[y0, x0] * (1 - fx) * (1 - fy) + dist[y0, x0 + 1] * fx * (1 - fy)
                        + dist[y0 + 1, x0] * (1 - fx) * fy + dist[y0 + 1, x0 + 1] * fx * fy)
    return out


def edge_misfits(head, head_r, oa, ob, ora, orb, soles, col_top, col_bottom, height):
    """(N, 1 + L) head top and per-foot sole misfits against the silhouette's edges, px;
    oa, ob (Q, N, 2), ora, orb (Q, N) the shapes that may reach over the head."""
    out = np.zeros((len(head_r), 1 + soles.shape[1]))
    for i in range(len(head_r)):
        over = [(oa[q, i], ob[q, i], ora[q, i], orb[q, i]) for q in range(len(ora))]
        out[i, 0] = _head_misfit(head[i, 0], head[i, 1], head_r[i], col_top, height, over)
        for k in range(soles.shape[1]):
            out[i, 1 + k] = _foot_misfit(k, soles[i], col_bottom, height)
    return out
