"""Batched forward kinematics for the particle filters (Numba).

Private kernels; each has a NumPy twin in tests/naive.py. Rotations are (3, 3) float64
(frame -> world), positions metres in the world frame, angles radians. The kernels write
into outputs and scratch their callers make (taichitrack.jit).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import F1, F2, F3, INLINE, JIT, eager


@njit(**INLINE)
def _euler_into(yaw, pitch, roll, out):
    """out (3, 3) = Rz(yaw) Ry(pitch) Rx(roll), radians."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    out[0, 0] = cy * cp
    out[0, 1] = cy * sp * sr - sy * cr
    out[0, 2] = cy * sp * cr + sy * sr
    out[1, 0] = sy * cp
    out[1, 1] = sy * sp * sr + cy * cr
    out[1, 2] = sy * sp * cr - cy * sr
    out[2, 0] = -sp
    out[2, 1] = cp * sr
    out[2, 2] = cp * cr


@njit(**JIT)
def _torso_rotations(euler, out):
    """(N, 3) yaw, pitch, roll radians -> out (N, 3, 3) float64, written: Rz(yaw) Ry(pitch)
    Rx(roll)."""
    for i in range(euler.shape[0]):
        _euler_into(euler[i, 0], euler[i, 1], euler[i, 2], out[i])


@eager((F2, F3, F1, F2, F3, F3))
def _chain_rotations(R_base, consts, signs, q, out, work):
    """R_base Rz(s1 q1) M1 Rz(s2 q2) M2 ... Rz(sk qk) Mk for every particle.

    Args:
        R_base: (3, 3) rotation of the chain's base, world.
        consts: (k, 3, 3) constant factors M_1..M_k (CPC R(b) products).
        signs: (k,) sign parameters s_i (eq 6).
        q: (N, k) joint values q'_i, radians.
        out: (N, 3, 3) float64, written: the rotations, world.
        work: (2, 3, 3) float64 scratch.
    """
    n, k = q.shape
    A = work[0]
    B = work[1]
    for i in range(n):
        for r in range(3):
            for cc in range(3):
                A[r, cc] = R_base[r, cc]
        for j in range(k):
            th = signs[j] * q[i, j]
            c, s = np.cos(th), np.sin(th)
            # B = A @ Rz(th)
            for r in range(3):
                B[r, 0] = A[r, 0] * c + A[r, 1] * s
                B[r, 1] = -A[r, 0] * s + A[r, 1] * c
                B[r, 2] = A[r, 2]
            # A = B @ M_j
            for r in range(3):
                for cc in range(3):
                    A[r, cc] = (B[r, 0] * consts[j, 0, cc] + B[r, 1] * consts[j, 1, cc]
                                + B[r, 2] * consts[j, 2, cc])
        for r in range(3):
            for cc in range(3):
                out[i, r, cc] = A[r, cc]


@njit(**INLINE)
def _upper_frames(R_base, o_base, side, consts, signs, x, R, o, end, work):
    """Frames of N upper-segment (upper arm / thigh) hypotheses of one limb, written into
    R, o and end.

    Args:
        R_base: (3, 3) torso rotation times the CPC R_0; o_base: (3,) pelvis, world m.
        side: +1 left, -1 right. consts, signs: as ``_chain_rotations`` (3 joints).
        x: (N, 6) particles: 3 joint angles (rad), |y| offset, z height, length (m).
        R: (N, 3, 3) segment frames, o: (N, 3) shoulder/hip (o_base + R_base (-z, side y,
            0)) and end: (N, 3) elbow/knee (o - length * the segment's z axis), world:
            outputs.
        work: (k, 3, 3) float64 scratch, k >= 2 (the first two used).
    """
    _chain_rotations(R_base, consts, signs, x[:, 0:3], R, work[:2])
    for i in range(x.shape[0]):
        lx = -x[i, 4]
        ly = side * x[i, 3]
        for r in range(3):
            o[i, r] = o_base[r] + R_base[r, 0] * lx + R_base[r, 1] * ly
            end[i, r] = o[i, r] - x[i, 5] * R[i, r, 2]


@njit(**INLINE)
def _lower_frames(R_upper, lower_base, consts, signs, o_lower, length, q, R, o, end, work):
    """Frames of N lower-segment (forearm / shank) hypotheses below one upper segment,
    written into R, o and end.

    Args:
        R_upper: (3, 3) the upper segment's frame; lower_base: (3, 3) the constant
            rotation from it to the base of the lower chain. consts, signs: as
            ``_chain_rotations`` (2 joints). o_lower: (3,) elbow/knee, world m.
        length: the lower segment's length, m. q: (N, 2) joint angles, rad.
        R: (N, 3, 3), o: (N, 3) (all o_lower) and end: (N, 3) wrist/ankle (o - length *
            the segment's z axis), world: outputs.
        work: (3, 3, 3) float64 scratch.
    """
    Rb = work[2]
    _mul3(R_upper, lower_base, Rb)
    _chain_rotations(Rb, consts, signs, q, R, work[:2])
    for i in range(q.shape[0]):
        for r in range(3):
            o[i, r] = o_lower[r]
            end[i, r] = o[i, r] - length * R[i, r, 2]


@njit(**JIT)
def _upper_frames_limbs(R_base, o_base, sides, consts, signs, x, R, o, end, work):
    """``_upper_frames`` of L limbs at once: sides (L,), signs (L, 3), x (L, N, 6) ->
    R (L, N, 3, 3), o (L, N, 3), end (L, N, 3) float64, written; work (3, 3, 3) scratch."""
    for k in range(x.shape[0]):
        _upper_frames(R_base, o_base, sides[k], consts, signs[k], x[k], R[k], o[k], end[k],
                      work)


@njit(**JIT)
def _lower_frames_limbs(R_upper, lower_base, consts, signs, o_lower, lengths, q, R, o, end,
                        work):
    """``_lower_frames`` of L limbs at once: R_upper (L, 3, 3), signs (L, 2), o_lower
    (L, 3), lengths (L,), q (L, N, 2) -> R (L, N, 3, 3), o (L, N, 3), end (L, N, 3)
    float64, written; work (3, 3, 3) scratch."""
    for k in range(q.shape[0]):
        _lower_frames(R_upper[k], lower_base, consts, signs[k], o_lower[k], lengths[k],
                      q[k], R[k], o[k], end[k], work)


@njit(**JIT)
def _carry_lower(R_up, o_lo, M, lengths, R, end):
    """Lower segments carried rigidly by hypotheses of their upper segments.

    Args:
        R_up: (L, N, 3, 3) upper-segment frames; o_lo: (L, N, 3) their distal ends, m.
        M: (L, 3, 3) each limb's lower frame in its upper frame; lengths: (L,) m.
        R: (L, N, 3, 3), end: (L, N, 3) float64, written: R = R_up M and the distal ends
            o_lo - length R[:, :, 2].
    """
    L, n = o_lo.shape[0], o_lo.shape[1]
    for k in range(L):
        for i in range(n):
            _mul3(R_up[k, i], M[k], R[k, i])
            for r in range(3):
                end[k, i, r] = o_lo[k, i, r] - lengths[k] * R[k, i, r, 2]


@eager((F2, F2, F2))
def _mul3(A, B, out):
    """out = A @ B for (3, 3) arrays (out must not alias A or B)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]


@njit(**JIT)
def _segments(x, R0, upper_consts, lower_base, lower_consts, signs, lower_length,
              torso_length, seg_R, seg_o, seg_end, work):
    """Forward kinematics of N states to every segment's frame (closed form of eqs 1-8).

    Args:
        x: (N, 38) states (layout of body.state), metres and radians.
        R0: (3, 3) CPC R_0; upper_consts (3, 3, 3), lower_base (3, 3), lower_consts
            (2, 3, 3): the model's constant factors; signs: (4, 5) sign parameters.
        lower_length: (4,) forearm/shank lengths, m; torso_length: pelvis to neck, m.
        seg_R: (N, 9, 3, 3), seg_o, seg_end: (N, 9, 3) outputs, world, PARTS order.
        work: (5, 3, 3) float64 scratch.
    """
    n = x.shape[0]
    eye, Rb, T, chain = work[2], work[3], work[4], work[:2]
    # the identity by hand: np.eye compiles as a function of its own
    for r in range(3):
        for c in range(3):
            eye[r, c] = 1.0 if r == c else 0.0
    for i in range(n):
        _euler_into(x[i, 3], x[i, 4], x[i, 5], seg_R[i, 0])
        for r in range(3):
            seg_o[i, 0, r] = x[i, r]
            seg_end[i, 0, r] = x[i, r] + seg_R[i, 0, r, 2] * torso_length
    for limb in range(4):
        a0, p0 = 6 + 5 * limb, 26 + 3 * limb
        iu = 1 + limb + 2 * (limb // 2)  # PARTS: 1, 2, 5, 6
        il = iu + 2  # 3, 4, 7, 8
        side = 1.0 if limb % 2 == 0 else -1.0
        # the upper chain into the lower segment's frames first (scratch), then the upper
        # segment's frame from it; the lower chain into them, then the lower frame
        _chain_rotations(eye, upper_consts, signs[limb, :3], x[:, a0:a0 + 3], seg_R[:, il],
                         chain)
        for i in range(n):
            _mul3(seg_R[i, 0], R0, Rb)
            _mul3(Rb, seg_R[i, il], seg_R[i, iu])
        _chain_rotations(lower_base, lower_consts, signs[limb, 3:], x[:, a0 + 3:a0 + 5],
                         seg_R[:, il], chain)
        for i in range(n):
            _mul3(seg_R[i, 0], R0, Rb)
            for r in range(3):
                for c in range(3):
                    T[r, c] = seg_R[i, il, r, c]
            _mul3(seg_R[i, iu], T, seg_R[i, il])
            for r in range(3):
                o = x[i, r] - Rb[r, 0] * x[i, p0 + 1] + Rb[r, 1] * side * x[i, p0]
                e = o - seg_R[i, iu, r, 2] * x[i, p0 + 2]
                seg_o[i, iu, r] = o
                seg_end[i, iu, r] = e
                seg_o[i, il, r] = e
                seg_end[i, il, r] = e - seg_R[i, il, r, 2] * lower_length[limb]
