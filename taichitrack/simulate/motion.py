"""Continuous motions: a posture state as a C2-smooth function of time.

The simulator needs the second derivative of every sensor position, so motions are
interpolated with continuous acceleration: quintic Hermite segments between keyframes
(velocities of Catmull-Rom, zero acceleration at the keys) or a natural cubic spline
through dense samples (mocap).
"""

from __future__ import annotations

import numpy as np

from ..body.state import STATE_DIM


class Motion:
    """A motion over ``[0, duration]`` seconds.

    Build with :meth:`from_keyframes` or :meth:`from_samples`; evaluate with :meth:`states`.
    """

    def __init__(self, times, values, kind: str, name: str = ""):
        t = np.asarray(times, dtype=np.float64)
        x = np.asarray(values, dtype=np.float64)
        if t.ndim != 1 or x.shape != (t.size, STATE_DIM):
            raise ValueError(f"Expected times (K,) and states (K, {STATE_DIM}), got "
                             f"{t.shape} and {x.shape}")
        if t.size < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(x)):
            raise ValueError("Expected at least 2 finite keyframes at increasing times")
        self.t = t - t[0]
        self.x = x
        self.kind = kind
        self.name = name
        if kind == "keyframes":
            v = np.zeros_like(x)
            v[1:-1] = (x[2:] - x[:-2]) / (self.t[2:] - self.t[:-2])[:, None]
            self._v = v
        elif kind == "spline":
            self._m = _natural_spline_moments(self.t, x)
        else:
            raise ValueError(f"Expected kind 'keyframes' or 'spline', got {kind!r}")

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @classmethod
    def from_keyframes(cls, times, states, name: str = "") -> Motion:
        """Key postures (K, 38) at times (K,) s; the motion stops smoothly at the ends."""
        return cls(times, states, "keyframes", name)

    @classmethod
    def from_samples(cls, times, states, name: str = "") -> Motion:
        """Dense samples (K, 38) at times (K,) s (e.g. mocap frames), natural cubic spline."""
        return cls(times, states, "spline", name)

    def states(self, t) -> np.ndarray:
        """States at times ``t`` (T,) s, clamped to [0, duration]. Returns (T, 38)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        t0, t1 = self.t[k], self.t[k + 1]
        h = (t1 - t0)[:, None]
        s = ((t - t0) / (t1 - t0))[:, None]
        x0, x1 = self.x[k], self.x[k + 1]
        if self.kind == "keyframes":
            v0, v1 = self._v[k] * h, self._v[k + 1] * h
            s2, s3 = s * s, s * s * s
            s4, s5 = s3 * s, s3 * s2
            h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
            h10 = s - 6 * s3 + 8 * s4 - 3 * s5
            h01 = 10 * s3 - 15 * s4 + 6 * s5
            h11 = -4 * s3 + 7 * s4 - 3 * s5
            return h00 * x0 + h10 * v0 + h01 * x1 + h11 * v1
        m0, m1 = self._m[k], self._m[k + 1]
        a = 1 - s
        return (a * x0 + s * x1
                + ((a**3 - a) * m0 + (s**3 - s) * m1) * (h * h) / 6.0)


def _natural_spline_moments(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Second derivatives (K, D) at the knots of the natural cubic spline (Thomas algorithm)."""
    n = t.size
    m = np.zeros_like(x)
    if n < 3:
        return m
    h = np.diff(t)
    rhs = 6.0 * ((x[2:] - x[1:-1]) / h[1:, None] - (x[1:-1] - x[:-2]) / h[:-1, None])
    diag = 2.0 * (h[:-1] + h[1:])
    off = h[1:-1]
    c = np.zeros(n - 2)
    d = np.zeros_like(rhs)
    c[0] = off[0] / diag[0] if n > 3 else 0.0
    d[0] = rhs[0] / diag[0]
    for i in range(1, n - 2):
        den = diag[i] - off[i - 1] * c[i - 1]
        c[i] = off[i] / den if i < n - 3 else 0.0
        d[i] = (rhs[i] - off[i - 1] * d[i - 1]) / den
    sol = np.zeros_like(rhs)
    sol[-1] = d[-1]
    for i in range(n - 4, -1, -1):
        sol[i] = d[i] - c[i] * sol[i + 1]
    m[1:-1] = sol
    return m


def with_reference_lead_in(motion: Motion, reference: np.ndarray, hold_s: float = 1.5,
                           blend_s: float = 1.0, rate_hz: float = 100.0) -> Motion:
    """Prepend ``hold_s`` seconds in the (38,) reference pose and a smooth ``blend_s``
    transition into the motion's first posture; sessions always start in the reference."""
    n = max(int(round(motion.duration * rate_hz)), 2)
    tm = np.linspace(0.0, motion.duration, n + 1)
    xm = motion.states(tm)
    key_t = np.array([0.0, hold_s, hold_s + blend_s])
    key_x = np.stack([reference, reference, xm[0]])
    lead = Motion.from_keyframes(key_t, key_x)
    tl = np.arange(0.0, hold_s + blend_s, 1.0 / rate_hz)
    xl = lead.states(tl)
    t_all = np.concatenate([tl, hold_s + blend_s + tm])
    x_all = np.concatenate([xl, xm])
    return Motion.from_samples(t_all, x_all, motion.name)
