"""Particle-filter building blocks: transition (random walk inside the joint limits),
weights in log space, systematic resampling, estimates (eq 18 MAP or weighted mean)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..body.limits import nearer_limits
from ..jit import INLINE, JIT


@njit(**JIT)
def _reflect_into(x, lo, hi):
    """Fold values back into [lo, hi] by reflection at the bounds, in place.

    Args:
        x: (N, d) float64 particles. lo, hi: (d,) bounds (lo < hi; +-inf = unbounded).
    """
    n, d = x.shape
    for j in range(d):
        if not (np.isfinite(lo[j]) and np.isfinite(hi[j])):
            continue
        span = hi[j] - lo[j]
        for i in range(n):
            v = x[i, j]
            if v < lo[j] or v > hi[j]:
                r = (v - lo[j]) % (2.0 * span)
                x[i, j] = lo[j] + (r if r <= span else 2.0 * span - r)


@njit(**INLINE)
def _systematic_resample(logw, u0, c, idx):
    """Systematic resampling.

    Args:
        logw: (N,) float64 log-weights (unnormalised).
        u0: one uniform number in [0, 1), drawn by the caller.
        c: (N,) float64 scratch. idx: (N,) int64 output, the indices of the particles kept.
    """
    n = logw.shape[0]
    m = logw[0]  # the largest (NaN if any is), as logw.max()
    for i in range(1, n):
        if logw[i] > m or np.isnan(logw[i]):
            m = logw[i]
    # c: cumulative weights, np.cumsum(np.exp(logw - m)) in loops (NumPy's functions in a
    # kernel compile as functions of their own: 0.5 s cold)
    total = 0.0
    for i in range(n):
        total += np.exp(logw[i] - m)
        c[i] = total
    j = 0
    for i in range(n):
        u = (u0 + i) / n * total
        while j < n - 1 and c[j] < u:
            j += 1
        idx[i] = j


@njit(**JIT)
def _systematic_resample_groups(logw, u0, out, c):
    """``_systematic_resample`` of G filters side by side: logw (G, N), u0 (G,) ->
    out (G, N) int64, written: the indices into each filter's own particles; c (N,)
    float64 scratch (arrays the caller makes: taichitrack.jit)."""
    for k in range(logw.shape[0]):
        _systematic_resample(logw[k], u0[k], c, out[k])


def resample(logw: np.ndarray, u0: np.ndarray) -> np.ndarray:
    """Systematic resampling of G filters side by side: logw (G, N) float64 log-weights,
    u0 (G,) uniform numbers in [0, 1) -> (G, N) int64 indices of the particles kept."""
    out = np.empty(logw.shape, np.int64)
    _systematic_resample_groups(logw, u0, out, np.empty(logw.shape[1]))
    return out


def propagate(particles: np.ndarray, sigma: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              rng: np.random.Generator, triples: bool = False) -> np.ndarray:
    """Step 1: sample the transition p(x_t | x_t-1): Gaussian random walk kept in limits.

    Args:
        particles: (N, d) float64, the part's state (radians / metres), or (G, N, d) for
            G filters side by side.
        sigma: (d,) step standard deviations, same units.
        lo, hi: (d,) limits; (G, d), one row per filter, with (G, N, d) particles.
        triples: the first three components are a shoulder's or hip's angles: a step that
            leaves their limits takes the other set of the same pose when that lies nearer
            them (body.limits), before the reflection.
    Returns:
        new particles, the shape of ``particles``.
    """
    x = particles + rng.standard_normal(particles.shape) * sigma
    if triples:
        lim = np.stack([lo[..., :3], hi[..., :3]], axis=-1)  # (3, 2) or (G, 3, 2)
        x[..., :3] = nearer_limits(x[..., :3], lim if x.ndim == 2 else lim[:, None])
    if x.ndim == 2:
        _reflect_into(x, lo, hi)
    else:
        for k in range(x.shape[0]):
            _reflect_into(x[k], lo[k], hi[k])
    return x


def estimate(particles: np.ndarray, logw: np.ndarray, how: str):
    """Step 3: the estimate (eq 18: the particle of largest weight) or the weighted mean.

    Args:
        particles: (N, d), or (G, N, d) for G filters. logw: (N,) or (G, N) log-weights.
    Returns:
        the (d,) or (G, d) estimate and the index (or (G,) indices) of the best particle.
    """
    best = np.argmax(logw, axis=-1)
    if how == "map":
        return np.take_along_axis(particles, best[..., None, None], axis=-2)[..., 0, :], best
    w = np.exp(logw - logw.max(axis=-1, keepdims=True))
    w /= w.sum(axis=-1, keepdims=True)
    return np.einsum("...n,...nd->...d", w, particles), best
