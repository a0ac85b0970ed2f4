"""The generic CPC (complete and parametrically continuous) transform, paper eqs 1-8.

Plain NumPy, 4x4 homogeneous matrices. The tracker's Numba kernels use closed-form 3x3
equivalents of these products; the tests check them against this module.
"""

from __future__ import annotations

import numpy as np


def rotz(theta: float) -> np.ndarray:
    """Eq 4: (4, 4) rotation by ``theta`` radians about z."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(l) -> np.ndarray:
    """Eq 5: (4, 4) translation by ``l`` (3,), metres."""
    T = np.eye(4)
    T[:3, 3] = l
    return T


def r_of_b(b) -> np.ndarray:
    """Eq 8: (4, 4) rotation whose z column is the unit vector ``b`` (3,); b_z != -1."""
    bx, by, bz = np.asarray(b, float) / np.linalg.norm(b)
    if bz <= -1 + 1e-12:
        raise ValueError("Expected b_z > -1 (eq 8 is singular at b = -z), got b_z = -1")
    k = 1.0 / (1.0 + bz)
    return np.array([[1 - bx * bx * k, -bx * by * k, bx, 0],
                     [-bx * by * k, 1 - by * by * k, by, 0],
                     [-bx, -by, bz, 0],
                     [0, 0, 0, 1.0]])


def v_matrix(beta: float, b, l) -> np.ndarray:
    """Eq 7: V_i = Rotz(beta_i) R_i(b_i) Trans(l_i), (4, 4)."""
    return rotz(beta) @ r_of_b(b) @ trans(l)


def q_matrix(q_prime: float, sign: int) -> np.ndarray:
    """Eqs 2 and 6: Q_i = Rotz(s_i q'_i), (4, 4)."""
    return rotz(sign * q_prime)


def chain(T0: np.ndarray, V: list, signs, q_prime) -> list[np.ndarray]:
    """Eq 1 chained: T0 V0 Q1 V1 Q2 ... Returns the (4, 4) transform after each V_i.

    Args:
        T0: (4, 4) base transform (world from torso).
        V: list of k+1 (4, 4) V matrices V_0..V_k.
        signs: (k,) sign parameters s_i in {-1, +1}.
        q_prime: (k,) joint values q'_i, radians.
    Returns:
        [T0 V0, T0 V0 Q1 V1, ..., T0 V0 Q1 V1 ... Qk Vk], k+1 matrices (4, 4).
    """
    out = []
    T = T0 @ V[0]
    out.append(T)
    for i in range(len(signs)):
        T = T @ q_matrix(q_prime[i], signs[i]) @ V[i + 1]
        out.append(T)
    return out
