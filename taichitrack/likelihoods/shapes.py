"""The predicted silhouette's 2-D primitives (Numba): body segments in the world frame ->
projected capsules and quads in the ideal pinhole image, written straight into the arrays
that :func:`~taichitrack.likelihoods.silhouette._span_score` scores.

Private kernels; each has a NumPy twin in tests/naive.py. Shapes of N hypotheses occupy P
slots: ends a, b (P, N, 2) px, half-widths ra, rb (P, N) px (ra < 0: behind the camera),
round_ends (P,) bool. Segment frames are (N, 3, 3) segment -> world, points (N, 3) metres
in the world frame. The camera is R_cw (3, 3), t_cw (3,) world -> camera and K (3, 3) px.

``dims`` (float64) holds the subject's shape, metres, indexed by the constants below.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..body.model import LOWER_PART, UPPER_PART
from ..jit import JIT

# -- indices into ``dims`` ---------------------------------------------------------------
TORSO_LENGTH, NECK_LENGTH, HEAD_RADIUS, NECK_RADIUS, HIP_DROP = 0, 1, 2, 3, 4
DEPTH_HALF, WIDTH_HALF, HAND_LENGTH, HAND_RADIUS, FOOT_LENGTH = 5, 6, 7, 8, 9
FOOT_RADIUS, ANKLE_HEIGHT = 10, 11
RADIUS = 12  # 12..19: the limb segments' radii, PARTS[1:] order
N_DIMS = 20

#: slots of the whole body: torso quad, head, neck, then per limb upper, lower, extra
BODY_SLOTS = 15
ROUND_BODY = np.array([False] + [True] * 14)


@njit(**JIT)
def _pixel(x, y, z, R_cw, t_cw, K):
    """World point (m) -> u, v (px, ideal image) and camera depth z (m)."""
    cx = R_cw[0, 0] * x + R_cw[0, 1] * y + R_cw[0, 2] * z + t_cw[0]
    cy = R_cw[1, 0] * x + R_cw[1, 1] * y + R_cw[1, 2] * z + t_cw[1]
    cz = R_cw[2, 0] * x + R_cw[2, 1] * y + R_cw[2, 2] * z + t_cw[2]
    d = 1e-3 if 1e-3 > cz else cz  # max(cz, 1e-3), written out (taichitrack.jit)
    return K[0, 0] * cx / d + K[0, 1] * cy / d + K[0, 2], K[1, 1] * cy / d + K[1, 2], cz


@njit(**JIT)
def _capsule_into(x0, y0, z0, x1, y1, z1, radius, R_cw, t_cw, K, a, b, ra, rb, p, i):
    """Slot (p, i): the cylinder of ``radius`` m between world points (x0, y0, z0) and
    (x1, y1, z1) as a capsule (fx * radius / depth px wide); behind the camera (an end
    within 5 cm of its plane) ra = -1."""
    u, v, za = _pixel(x0, y0, z0, R_cw, t_cw, K)
    a[p, i, 0], a[p, i, 1] = u, v
    ra[p, i] = K[0, 0] * radius / (1e-3 if 1e-3 > za else za)
    u, v, zb = _pixel(x1, y1, z1, R_cw, t_cw, K)
    b[p, i, 0], b[p, i, 1] = u, v
    rb[p, i] = K[0, 0] * radius / (1e-3 if 1e-3 > zb else zb)
    if za < 0.05 or zb < 0.05:
        ra[p, i] = -1.0


@njit(**JIT)
def _torso_into(R, o, dims, R_cw, t_cw, K, cam_c, a, b, ra, rb, p0):
    """Slots p0..p0+2 of N torso hypotheses (R (N, 3, 3), pelvis o (N, 3)): the torso
    cuboid as a flat-ended quad from below the pelvis (hip_drop) to the neck, its
    half-width the cuboid's extent across the axis as seen from the camera, at the depth of
    the cuboid's near half; the head as a disc; the neck as a capsule."""
    n = o.shape[0]
    tl, nl, hr = dims[TORSO_LENGTH], dims[NECK_LENGTH], dims[HEAD_RADIUS]
    dh, wh = dims[DEPTH_HALF], dims[WIDTH_HALF]
    fx = K[0, 0]
    for i in range(n):
        zx, zy, zz = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]  # the torso's axis
        ox, oy, oz = o[i, 0], o[i, 1], o[i, 2]
        # view ray to the torso's centre and the across-axis direction e = axis x view
        vx = ox + 0.5 * tl * zx - cam_c[0]
        vy = oy + 0.5 * tl * zy - cam_c[1]
        vz = oz + 0.5 * tl * zz - cam_c[2]
        ex, ey, ez = zy * vz - zz * vy, zz * vx - zx * vz, zx * vy - zy * vx
        en = np.sqrt(ex * ex + ey * ey + ez * ez)
        en = 1e-9 if 1e-9 > en else en  # max(en, 1e-9), written out
        ext = (wh * abs(ex * R[i, 0, 1] + ey * R[i, 1, 1] + ez * R[i, 2, 1])
               + dh * abs(ex * R[i, 0, 0] + ey * R[i, 1, 0] + ez * R[i, 2, 0])) / en
        vn = np.sqrt(vx * vx + vy * vy + vz * vz)
        vn = 1e-9 if 1e-9 > vn else vn
        near = 0.5 * (wh * abs(vx * R[i, 0, 1] + vy * R[i, 1, 1] + vz * R[i, 2, 1])
                      + dh * abs(vx * R[i, 0, 0] + vy * R[i, 1, 0] + vz * R[i, 2, 0])) / vn
        hd = dims[HIP_DROP]
        u, v, za = _pixel(ox - hd * zx, oy - hd * zy, oz - hd * zz, R_cw, t_cw, K)
        a[p0, i, 0], a[p0, i, 1] = u, v
        d = za - near
        ra[p0, i] = fx * ext / (1e-3 if 1e-3 > d else d)
        u, v, zb = _pixel(ox + tl * zx, oy + tl * zy, oz + tl * zz, R_cw, t_cw, K)
        b[p0, i, 0], b[p0, i, 1] = u, v
        d = zb - near
        rb[p0, i] = fx * ext / (1e-3 if 1e-3 > d else d)
        if za < 0.05 or zb < 0.05:
            ra[p0, i] = -1.0
        # head: a disc at the head centre
        h = tl + nl
        u, v, z = _pixel(ox + h * zx, oy + h * zy, oz + h * zz, R_cw, t_cw, K)
        r = fx * hr / (1e-3 if 1e-3 > z else z)
        a[p0 + 1, i, 0], a[p0 + 1, i, 1] = u, v
        b[p0 + 1, i, 0], b[p0 + 1, i, 1] = u, v
        ra[p0 + 1, i] = -1.0 if z < 0.05 else r
        rb[p0 + 1, i] = r
        # neck: from the torso's top to the head's lower half
        h = tl + nl - 0.5 * hr
        _capsule_into(ox + tl * zx, oy + tl * zy, oz + tl * zz, ox + h * zx, oy + h * zy,
                      oz + h * zz, dims[NECK_RADIUS], R_cw, t_cw, K, a, b, ra, rb, p0 + 2, i)


@njit(**JIT)
def _limb_into(limb, R_lo, o_up, o_lo, end_lo, dims, R_cw, t_cw, K, a, b, ra, rb, p0,
               with_upper, i0):
    """Slots of N hypotheses of limb ``limb`` (0, 1 arms, 2, 3 legs): from p0, its upper
    segment (shoulder/hip o_up (N, 3) to elbow/knee o_lo (N, 3)) when ``with_upper``, its
    lower segment (o_lo to wrist/ankle end_lo (N, 3)) and the hand (along the forearm's
    -z, from the wrist) or the foot (along the shank's x, below the ankle), both capsules;
    R_lo (N, 3, 3) the lower segment's frames. Hypothesis i goes to slot column i0 + i."""
    n = o_lo.shape[0]
    r_up = dims[RADIUS + UPPER_PART[limb] - 1]
    r_lo = dims[RADIUS + LOWER_PART[limb] - 1]
    for j in range(n):
        i = i0 + j
        p = p0
        ex, ey, ez = end_lo[j, 0], end_lo[j, 1], end_lo[j, 2]
        if with_upper:
            _capsule_into(o_up[j, 0], o_up[j, 1], o_up[j, 2], o_lo[j, 0], o_lo[j, 1],
                          o_lo[j, 2], r_up, R_cw, t_cw, K, a, b, ra, rb, p, i)
            p += 1
        _capsule_into(o_lo[j, 0], o_lo[j, 1], o_lo[j, 2], ex, ey, ez, r_lo, R_cw, t_cw, K,
                      a, b, ra, rb, p, i)
        if limb < 2:  # the hand, from the wrist along -z
            hl = dims[HAND_LENGTH]
            _capsule_into(ex, ey, ez, ex - hl * R_lo[j, 0, 2], ey - hl * R_lo[j, 1, 2],
                          ez - hl * R_lo[j, 2, 2], dims[HAND_RADIUS], R_cw, t_cw, K, a, b,
                          ra, rb, p + 1, i)
        else:  # the foot, below the ankle from the heel along x
            dz = 0.5 * dims[ANKLE_HEIGHT]
            fl = dims[FOOT_LENGTH] - dims[FOOT_RADIUS]
            cx = ex - dz * R_lo[j, 0, 2]
            cy = ey - dz * R_lo[j, 1, 2]
            cz = ez - dz * R_lo[j, 2, 2]
            _capsule_into(cx - 0.03 * R_lo[j, 0, 0], cy - 0.03 * R_lo[j, 1, 0],
                          cz - 0.03 * R_lo[j, 2, 0], cx + fl * R_lo[j, 0, 0],
                          cy + fl * R_lo[j, 1, 0], cz + fl * R_lo[j, 2, 0],
                          dims[FOOT_RADIUS], R_cw, t_cw, K, a, b, ra, rb, p + 1, i)


def _body_into(seg_R, seg_o, seg_end, dims, R_cw, t_cw, K, cam_c, a, b, ra, rb):
    """All 15 slots (BODY_SLOTS, in the order of filter.geometry.shape_index) of N whole
    bodies given their segment frames seg_R (N, 9, 3, 3), origins and ends (N, 9, 3).

    Kernel calls from Python, not a kernel of its own (which would compile all of
    ``_torso_into`` and ``_limb_into`` again: 1.2 s of a cold start), on each segment's
    frames as contiguous arrays: the kernels compile for one memory layout, the one the
    torso's and the limbs' own stages pass (strided access is slower, and a batch of one
    would be contiguous where others are not: two compiles). Frames stored segment by
    segment (``_carry``'s) are passed as they are; others are copied, segment by segment."""
    c = np.ascontiguousarray
    _torso_into(c(seg_R[:, 0]), c(seg_o[:, 0]), dims, R_cw, t_cw, K, cam_c, a, b, ra, rb, 0)
    for limb in range(4):
        iu, il = UPPER_PART[limb], LOWER_PART[limb]
        _limb_into(limb, c(seg_R[:, il]), c(seg_o[:, iu]), c(seg_o[:, il]), c(seg_end[:, il]),
                   dims, R_cw, t_cw, K, a, b, ra, rb, 3 + 3 * limb, True, 0)


@njit(**JIT)
def _carry(R_T, o_T, rel_R, rel_o, rel_end, seg_R, seg_o, seg_end):
    """Segments carried rigidly by N torso hypotheses: for every s of the 9,
    seg_R[s] = R_T rel_R[s], seg_o[s] = o_T + R_T rel_o[s], seg_end likewise (with
    rel_R[0] = I and rel_o[0] = 0, segment 0 is the torso hypothesis itself).

    Args:
        R_T: (N, 3, 3) torso frames; o_T: (N, 3) pelvis positions (world m).
        rel_R: (9, 3, 3), rel_o, rel_end: (9, 3) segments in the torso frame (metres).
        seg_R, seg_o, seg_end: (9, N, 3, 3), (9, N, 3), (9, N, 3) outputs, segment by
            segment (each segment's N hypotheses contiguous, as the shape kernels read them).
    """
    n = o_T.shape[0]
    for s in range(9):
        for i in range(n):
            for r in range(3):
                for c in range(3):
                    seg_R[s, i, r, c] = (R_T[i, r, 0] * rel_R[s, 0, c]
                                         + R_T[i, r, 1] * rel_R[s, 1, c]
                                         + R_T[i, r, 2] * rel_R[s, 2, c])
                seg_o[s, i, r] = o_T[i, r] + (R_T[i, r, 0] * rel_o[s, 0]
                                              + R_T[i, r, 1] * rel_o[s, 1]
                                              + R_T[i, r, 2] * rel_o[s, 2])
                seg_end[s, i, r] = o_T[i, r] + (R_T[i, r, 0] * rel_end[s, 0]
                                                + R_T[i, r, 1] * rel_end[s, 1]
                                                + R_T[i, r, 2] * rel_end[s, 2])


@njit(**JIT)
def _capsules_into(p0, p1, radius, R_cw, t_cw, K, a, b, ra, rb, p):
    """Slot p of N hypotheses: cylinders of ``radius`` m between p0 and p1 (N, 3)."""
    for i in range(p0.shape[0]):
        _capsule_into(p0[i, 0], p0[i, 1], p0[i, 2], p1[i, 0], p1[i, 1], p1[i, 2], radius,
                      R_cw, t_cw, K, a, b, ra, rb, p, i)


@njit(**JIT)
def _soles(R_shank, ankle, sole, R_cw, t_cw, K, out):
    """out (N, L, 3): where each of L feet's soles of N hypotheses lies in the image (px,
    ideal image): the lowest row, the leftmost and the rightmost column of its corners.

    Args:
        R_shank: (N, L, 3, 3) the shanks' frames; ankle: (N, L, 3) the ankles (world m).
        sole: (4, 3) the sole's corners in the shank's frame relative to the ankle, m.
    """
    for i in range(ankle.shape[0]):
        for s in range(ankle.shape[1]):
            R, e = R_shank[i, s], ankle[i, s]
            lowest, left, right = -np.inf, np.inf, -np.inf
            for k in range(sole.shape[0]):
                x = e[0] + R[0, 0] * sole[k, 0] + R[0, 1] * sole[k, 1] + R[0, 2] * sole[k, 2]
                y = e[1] + R[1, 0] * sole[k, 0] + R[1, 1] * sole[k, 1] + R[1, 2] * sole[k, 2]
                z = e[2] + R[2, 0] * sole[k, 0] + R[2, 1] * sole[k, 1] + R[2, 2] * sole[k, 2]
                u, v, _ = _pixel(x, y, z, R_cw, t_cw, K)
                if v > lowest:
                    lowest = v
                if u < left:
                    left = u
                if u > right:
                    right = u
            out[i, s, 0], out[i, s, 1], out[i, s, 2] = lowest, left, right
