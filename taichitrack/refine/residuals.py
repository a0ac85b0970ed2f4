"""The refinement's residuals: one frame's silhouette (both ways), vertical extent and stance
for a batch of states; the accelerometers' body-motion term over three frames; the prior
around the filter's estimate. Each residual is scaled by its standard deviation, so the
objective is the sum of their squares.

States are (N, 38) float64 (taichitrack.body.state); the refinement moves the first 26
components (torso and joint angles) and keeps the subject parameters.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import threads
from ..body.limits import nearest_set
from ..body.model import LOWER_PART, BodyModel, standing
from ..filter.geometry import PartGeometry, Shapes, arms_over
from ..jit import INLINE, JIT
from ..likelihoods.accel import G
from ..likelihoods.extent import _edge_misfits
from .observations import FrameObs
from .settings import RefineSettings

#: state components the refinement moves: pelvis, torso rotation, the 20 joint angles
MOVED = 26
_ALONG = np.linspace(0.0, 1.0, 7)
_ACROSS = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
_L_ANKLE, _R_ANKLE = 11, 14
#: hypotheses from which the distance kernels share them among the threads (handing a
#: slice to another thread costs more than it saves on one or a few)
THREADED_FROM = 16


@njit(**INLINE)
def _cover_one(a, b, ra, rb, q, out, i):
    """``_cover_distance`` of hypothesis i alone (row i of out)."""
    p_n = ra.shape[0]
    for k in range(q.shape[0]):
        best = 1e9
        for p in range(p_n):
            if ra[p, i] < 0:
                continue
            dx, dy = b[p, i, 0] - a[p, i, 0], b[p, i, 1] - a[p, i, 1]
            wx, wy = q[k, 0] - a[p, i, 0], q[k, 1] - a[p, i, 1]
            t = (wx * dx + wy * dy) / (dx * dx + dy * dy + 1e-9)
            # min and max, int() written out (taichitrack.jit)
            t = 0.0 if 0.0 > t else t
            t = 1.0 if 1.0 < t else t
            ex, ey = wx - t * dx, wy - t * dy
            d = np.sqrt(ex * ex + ey * ey) - (ra[p, i] + t * (rb[p, i] - ra[p, i]))
            if d < best:
                best = d
                if best <= 0.0:  # covered: the result is 0 whatever the other shapes
                    break
        out[i, k] = 0.0 if 0.0 > best else best


@njit(**JIT)
def _cover_distance(a, b, ra, rb, q, out):
    """Distance from each point to the union of each hypothesis's shapes.

    Args:
        a, b: (P, N, 2) float64 shape ends, px; ra, rb: (P, N) half-widths at them, px
            (ra < 0: behind the camera, left out).
        q: (Q, 2) float64 points, px.
        out: (N, Q) float64, written: max(0, min over shapes of the distance to the
            shape's axis minus its half-width there), px.
    """
    for i in range(ra.shape[1]):
        _cover_one(a, b, ra, rb, q, out, i)


@njit(**INLINE)
def _outside_one(a, b, ra, rb, dist, out, i):
    """``_outside_distance`` of hypothesis i alone (row i of out)."""
    p_n = ra.shape[0]
    h, w = dist.shape
    s_n, u_n = _ALONG.shape[0], _ACROSS.shape[0]
    for p in range(p_n):
        dx, dy = b[p, i, 0] - a[p, i, 0], b[p, i, 1] - a[p, i, 1]
        length = np.sqrt(dx * dx + dy * dy) + 1e-9
        nx, ny = -dy / length, dx / length
        for si in range(s_n):
            s = _ALONG[si]
            half = ra[p, i] + s * (rb[p, i] - ra[p, i])
            for ui in range(u_n):
                k = (p * s_n + si) * u_n + ui
                if ra[p, i] <= 0:
                    out[i, k] = 0.0
                    continue
                x = a[p, i, 0] + s * dx + _ACROSS[ui] * half * nx
                y = a[p, i, 1] + s * dy + _ACROSS[ui] * half * ny
                # min and max, int() written out (taichitrack.jit)
                x = 0.0 if 0.0 > x else x
                x = w - 1.001 if w - 1.001 < x else x
                y = 0.0 if 0.0 > y else y
                y = h - 1.001 if h - 1.001 < y else y
                x0, y0 = np.int64(x), np.int64(y)
                fx, fy = x - x0, y - y0
                out[i, k] = (dist[y0, x0] * (1 - fx) * (1 - fy)
                             + dist[y0, x0 + 1] * fx * (1 - fy)
                             + dist[y0 + 1, x0] * (1 - fx) * fy
                             + dist[y0 + 1, x0 + 1] * fx * fy)


@njit(**JIT)
def _outside_distance(a, b, ra, rb, dist, out):
    """The distance map at 7 x 5 sample points over every shape (along its axis, across
    it from rim to rim), bilinearly interpolated and clamped to the image.

    Args:
        a, b: (P, N, 2) float64 shape ends, px; ra, rb: (P, N) half-widths, px (ra <= 0:
            behind the camera, its points read 0).
        dist: (H, W) float32 distance to the silhouette, px.
        out: (N, P * 35) float64, written, shape by shape, along-major.
    """
    for i in range(ra.shape[1]):
        _outside_one(a, b, ra, rb, dist, out, i)


def _sliced(serial):
    """``serial`` (a, b, ra, rb, x, out) with the hypotheses (ra's second axis) shared
    among the threads (taichitrack.threads; the same arithmetic per hypothesis: identical
    results)."""
    def run(a, b, ra, rb, x, out):
        threads.split(ra.shape[1], lambda _k, i0, i1: serial(
            a[:, i0:i1], b[:, i0:i1], ra[:, i0:i1], rb[:, i0:i1], x, out[i0:i1]))
    run.__doc__ = f"``{serial.__name__}`` with the hypotheses shared among the threads."
    return run


_cover_distance_threads = _sliced(_cover_distance)
_outside_distance_threads = _sliced(_outside_distance)


def _by_batch(serial, threaded):
    """A function of (a, b, ra, rb, x, out) that runs ``threaded`` on batches of
    THREADED_FROM hypotheses (ra's second axis) and more, ``serial`` on smaller ones."""
    def run(a, b, ra, rb, x, out):
        big = ra.shape[1] >= THREADED_FROM and threads.count() > 1
        (threaded if big else serial)(a, b, ra, rb, x, out)
    run.__doc__ = f"``{serial.__name__}``, on the threads from THREADED_FROM hypotheses."
    return run


cover_distance = _by_batch(_cover_distance, _cover_distance_threads)
outside_distance = _by_batch(_outside_distance, _outside_distance_threads)


def cauchy_loss(r: np.ndarray, c: float) -> np.ndarray:
    """The Cauchy loss c^2 log(1 + r^2 / c^2) of residuals r (any shape)."""
    return c * c * np.log1p((r / c) ** 2)


def cauchy(r: np.ndarray, c: float) -> np.ndarray:
    """A residual whose square is the Cauchy loss (``cauchy_loss``), sign kept."""
    return np.sign(r) * np.sqrt(cauchy_loss(r, c))


class Residuals:
    """Residuals of a subject's trajectory against a session's observations."""

    def __init__(self, model: BodyModel, geom: PartGeometry, settings: RefineSettings,
                 dt: float):
        self.model, self.geom, self.s, self.dt = model, geom, settings, dt
        pos, ang = settings.prior_pos_m, settings.prior_angle_rad
        #: (26,) prior sd per moved component (m for the pelvis, rad for the angles)
        self.prior_sd = np.r_[np.full(3, pos), np.full(MOVED - 3, ang)]

    # -- one frame -------------------------------------------------------------------------
    def frame(self, obs: FrameObs, states: np.ndarray, sigma_px: float) -> np.ndarray:
        """(N, M) residuals of N states (N, 38) against one frame's silhouette: the model's
        points outside it (distance map) and the silhouette's cells the model leaves
        uncovered, both with sd ``sigma_px`` (px), the head top and soles against its
        edges, and the stance ankle."""
        seg_R, seg_o, seg_end = self.model.segments(states)
        sh = self.geom.segment_shapes(seg_R, seg_o, seg_end)
        sil = self._silhouette(obs, sh, sigma_px)
        ext = self._extent(obs, sh, seg_R, seg_end)
        joints = self.model.named_joints(seg_R, seg_o, seg_end)
        stance = (np.minimum(joints[:, _L_ANKLE, 2], joints[:, _R_ANKLE, 2])
                  - self.model.m.ankle_height) / self.s.sigma_stance_m
        return np.concatenate([sil, ext, stance[:, None]], axis=1)

    def silhouette(self, obs: FrameObs, states: np.ndarray, sigma_px: float) -> np.ndarray:
        """(N, M) the silhouette residuals of N states (N, 38) against one frame: the
        first M of ``frame``'s (the model outside the silhouette, the silhouette left
        uncovered)."""
        sh = self.geom.segment_shapes(*self.model.segments(states))
        return self._silhouette(obs, sh, sigma_px)

    def silhouette_cost(self, obs: FrameObs, state: np.ndarray, sigma_px: float) -> float:
        """The sum of one state's (38,) squared ``silhouette`` residuals against one frame
        (squared sds): about 1-15 where the state fits the silhouette."""
        r = self.silhouette(obs, state[None], sigma_px)
        return float((r * r).sum())

    def _silhouette(self, obs: FrameObs, sh: Shapes, sigma_px: float) -> np.ndarray:
        n = sh.ra.shape[1]
        outside = np.empty((n, sh.ra.shape[0] * _ALONG.size * _ACROSS.size))
        outside_distance(sh.a, sh.b, sh.ra, sh.rb, obs.dist_out, outside)
        cover = np.empty((n, obs.points.shape[0]))
        cover_distance(sh.a, sh.b, sh.ra, sh.rb, obs.points, cover)
        return cauchy(np.concatenate([outside, cover], axis=1) / sigma_px, self.s.robust)

    def _extent(self, obs: FrameObs, sh: Shapes, seg_R, seg_end) -> np.ndarray:
        """(N, 3): the head disc's top against the silhouette's upper edge over the
        columns within half its radius (less those whose edge the state's own hand or arm
        makes), and each standing foot's lowest sole corner
        against the lower edge under its columns, 0 for a lifted one (the lower ankle
        stands, both when level within 2 cm, as in the filter; likelihoods.extent: an
        edge the image cuts off counts one way only)."""
        ob = obs.extent
        d = np.empty((sh.ra.shape[1], 3))
        _edge_misfits(np.ascontiguousarray(sh.a[1]), np.ascontiguousarray(sh.rb[1]),
                      *arms_over(sh), self.geom.soles(seg_R, seg_end), ob.col_top,
                      ob.col_bottom, float(ob.height), d)
        d[:, 1:] *= standing(seg_end[:, [LOWER_PART[2], LOWER_PART[3]], 2])
        return cauchy(d, self.s.robust_extent_px) / self.s.sigma_extent_px

    # -- the accelerometers over three frames ----------------------------------------------
    def sensors(self, states: np.ndarray):
        """(N, 38) states -> sensor positions (N, 9, 3) m and frames (N, 9, 3, 3), world."""
        seg_R, seg_o, _ = self.model.segments(states)
        p = seg_o + np.einsum("nsij,sj->nsi", seg_R, self.model.mount_p)
        return p, seg_R @ self.model.mount_R

    def accel(self, p3: np.ndarray, R: np.ndarray, fm: np.ndarray, ok: np.ndarray):
        """(N, 27) residuals of the readings at a frame t.

        Args:
            p3: (3, N, 9, 3) sensor positions at t - 1, t, t + 1, m, world.
            R: (N, 9, 3, 3) sensor frames at t.
            fm: (9, 3) triangle-weighted readings at t, m/s^2, sensor axes.
            ok: (9,) bool, the sensors that count.
        """
        a = (p3[2] - 2.0 * p3[1] + p3[0]) / self.dt ** 2
        a[..., 2] += G
        r = (np.einsum("nsji,nsj->nsi", R, a) - fm) * (ok[:, None] / self.s.sigma_accel)
        return r.reshape(r.shape[0], -1)

    def prior(self, states: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(N, 26) the moved components around the filter's estimate ``start`` (38,), or
        (N, 38) one per state, each limb's shoulder or hip angles around the set of
        start's nearer theirs (the same pose: body.limits.nearest_set)."""
        return (states[:, :MOVED] - nearest_set(states, start)[:, :MOVED]) / self.prior_sd
