"""Batched forward kinematics for the particle filters (Numba).

Private kernels; each has a NumPy twin in tests/naive.py. Rotations are (3, 3) float64
(frame -> world), positions metres in the world frame, angles radians.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import JIT


@njit(**JIT)
def _torso_rotations(euler):
    """(N, 3) yaw, pitch, roll radians -> (N, 3, 3) Rz(yaw) Ry(pitch) Rx(roll)."""
    n = euler.shape[0]
    out = np.empty((n, 3, 3))
    for i in range(n):
        cy, sy = np.cos(euler[i, 0]), np.sin(euler[i, 0])
        cp, sp = np.cos(euler[i, 1]), np.sin(euler[i, 1])
        cr, sr = np.cos(euler[i, 2]), np.sin(euler[i, 2])
        out[i, 0, 0] = cy * cp
        out[i, 0, 1] = cy * sp * sr - sy * cr
        out[i, 0, 2] = cy * sp * cr + sy * sr
        out[i, 1, 0] = sy * cp
        out[i, 1, 1] = sy * sp * sr + cy * cr
        out[i, 1, 2] = sy * sp * cr - cy * sr
        out[i, 2, 0] = -sp
        out[i, 2, 1] = cp * sr
        out[i, 2, 2] = cp * cr
    return out


@njit(**JIT)
def _chain_rotations(R_base, consts, signs, q):
    """R_base Rz(s1 q1) M1 Rz(s2 q2) M2 ... Rz(sk qk) Mk for every particle.

    Args:
        R_base: (3, 3) rotation of the chain's base, world.
        consts: (k, 3, 3) constant factors M_1..M_k (CPC R(b) products).
        signs: (k,) sign parameters s_i (eq 6).
        q: (N, k) joint values q'_i, radians.
    Returns:
        (N, 3, 3) rotations, world.
    """
    n, k = q.shape
    out = np.empty((n, 3, 3))
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    for i in range(n):
        A[:, :] = R_base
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
        out[i] = A
    return out


@njit(**JIT)
def _limb_origins(o_base, R_base, side, params):
    """Proximal joint (shoulder/hip) of every particle: o_base + R_base (-z, side*y, 0).

    Args:
        o_base: (3,) torso origin (pelvis), world metres.
        R_base: (3, 3) torso rotation times the CPC R_0, world.
        side: +1 left limb, -1 right limb.
        params: (N, 2+) per particle |y| lateral offset and z height, torso frame metres.
    Returns:
        (N, 3) world metres.
    """
    n = params.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        lx = -params[i, 1]
        ly = side * params[i, 0]
        for r in range(3):
            out[i, r] = o_base[r] + R_base[r, 0] * lx + R_base[r, 1] * ly
    return out


@njit(**JIT)
def _segment_ends(origins, rotations, lengths):
    """Distal ends: origin - length * (segment z axis).

    Args:
        origins: (N, 3) world metres. rotations: (N, 3, 3). lengths: (N,) metres.
    Returns:
        (N, 3) world metres.
    """
    n = origins.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        for r in range(3):
            out[i, r] = origins[i, r] - lengths[i] * rotations[i, r, 2]
    return out


@njit(**JIT)
def _rotate_all(R, M):
    """R_i @ M for every i. R: (N, 3, 3), M: (3, 3). Returns (N, 3, 3)."""
    n = R.shape[0]
    out = np.empty((n, 3, 3))
    for i in range(n):
        for r in range(3):
            for c in range(3):
                out[i, r, c] = R[i, r, 0] * M[0, c] + R[i, r, 1] * M[1, c] + R[i, r, 2] * M[2, c]
    return out


@njit(**JIT)
def _place_all(R, o, v):
    """o_i + R_i @ v for every i. R: (N, 3, 3), o: (N, 3), v: (3,). Returns (N, 3)."""
    n = R.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        for r in range(3):
            out[i, r] = o[i, r] + R[i, r, 0] * v[0] + R[i, r, 1] * v[1] + R[i, r, 2] * v[2]
    return out
