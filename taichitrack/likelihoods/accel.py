"""Accelerometer measurement model (paper eqs 13-15, CONVENTIONS.md "Accelerometer mounting").

A sensor reads its specific force in its own axes: f = R_s^T (d^2 p_s/dt^2 - g), with
g = (0, 0, -9.80665) m/s^2 in the world frame. The tracker predicts d^2 p_s/dt^2 by the
second difference of the sensor position over the last three video frames (the paper's
eq 14); ``dynamics=False`` keeps the gravity term alone (eq 15).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import INLINE, JIT

G = 9.80665
GRAVITY_W = np.array([0.0, 0.0, -G])


def specific_force(acc_w: np.ndarray, R_sensor: np.ndarray) -> np.ndarray:
    """What an ideal accelerometer reads.

    Args:
        acc_w: (..., 3) second derivative of the sensor position, m/s^2, world frame.
        R_sensor: (..., 3, 3) sensor frame -> world (columns: sensor axes in W).
    Returns:
        (..., 3) specific force, m/s^2, sensor axes.
    """
    return np.einsum("...ji,...j->...i", R_sensor, np.asarray(acc_w) - GRAVITY_W)


@njit(**INLINE)
def _accel_loglik(seg_R, seg_o, mount_p, mount_R, p_prev1, p_prev2, inv_dt2, f_meas, sat,
                  sat_value, inv_2var, dynamics, out, work):
    """Log-likelihood (eq 13) of one sensor's reading for every particle.

    Args:
        seg_R: (N, 3, 3) segment anatomical frame -> world. seg_o: (N, 3) origins, m, world.
        mount_p: (3,) sensor position, m, segment frame. mount_R: (3, 3) sensor axes in the
            segment frame (columns).
        p_prev1, p_prev2: (3,) the sensor's estimated world position at the two previous
            video frames, m.
        inv_dt2: 1 / dt^2, 1/s^2 (video frame period dt).
        f_meas: (3,) measured specific force, m/s^2, sensor axes.
        sat: (3,) int8, +1 / -1 where the axis is saturated high / low, else 0.
        sat_value: (3,) the acceleration a saturated axis reads, m/s^2.
        inv_2var: 1 / (2 sigma_a^2), s^4/m^2.
        dynamics: include the body-motion term (eq 14) or gravity alone (eq 15).
        out: (N,) float64, written: the log-likelihood (0 = perfect agreement).
        work: (4, 3) float64 scratch.
    """
    n = seg_R.shape[0]
    Rs = work[:3]
    a = work[3]
    for i in range(n):
        for r in range(3):
            p = seg_o[i, r]
            for c in range(3):
                p += seg_R[i, r, c] * mount_p[c]
                acc = 0.0
                for k in range(3):
                    acc += seg_R[i, r, k] * mount_R[k, c]
                Rs[r, c] = acc
            if dynamics:
                a[r] = (p - 2.0 * p_prev1[r] + p_prev2[r]) * inv_dt2
            else:
                a[r] = 0.0
        a[2] += G  # a - g
        err = 0.0
        for c in range(3):
            f = Rs[0, c] * a[0] + Rs[1, c] * a[1] + Rs[2, c] * a[2]
            d = f - f_meas[c]
            # min and max written out (taichitrack.jit)
            if sat[c] > 0:  # true value at or above the saturated reading
                d = f - sat_value[c]
                d = 0.0 if 0.0 < d else d
            elif sat[c] < 0:
                d = f - sat_value[c]
                d = 0.0 if 0.0 > d else d
            err += d * d
        out[i] = -err * inv_2var


@njit(**JIT)
def _accel_loglik_limbs(seg_R, seg_o, parts, mount_p, mount_R, hist, inv_dt2, f_meas, sat,
                        sat_value, valid, inv_2var, dynamics, out, work):
    """``_accel_loglik`` of L segments' filters side by side.

    Args:
        seg_R: (L, N, 3, 3), seg_o: (L, N, 3) the hypotheses of segments ``parts`` (L,)
            int64 (PARTS indices).
        mount_p: (9, 3), mount_R: (9, 3, 3) every sensor's mounting; hist: (2, 9, 3) the
            sensors' estimated positions at the two previous frames, m, world.
        f_meas, sat_value: (9, 3) m/s^2; sat: (9, 3) int8; valid: (9,) bool, a reading.
        inv_2var: (9,) 1 / (2 sigma_a^2) per sensor, s^4/m^2.
        inv_dt2, dynamics: as ``_accel_loglik``.
        out: (L, N) float64, written: the log-likelihood; 0 where the segment's sensor has
            no reading. work: (4, 3) float64 scratch.
    """
    L, n = seg_o.shape[0], seg_o.shape[1]
    for k in range(L):
        s = parts[k]
        if valid[s]:
            _accel_loglik(seg_R[k], seg_o[k], mount_p[s], mount_R[s], hist[0, s], hist[1, s],
                          inv_dt2, f_meas[s], sat[s], sat_value[s], inv_2var[s], dynamics,
                          out[k], work)
        else:
            for i in range(n):
                out[k, i] = 0.0
