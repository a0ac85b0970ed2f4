"""Reseeding: a global search for one limb over a window, from candidates found frame by frame.

Levenberg-Marquardt only reaches the minimum nearest its start. When the filter left a
limb in the wrong place (an arm swung out that it never followed, an elbow bent where
the silhouette shows it straight), every nearby step makes the fit worse and the limb
stays. Here, for one limb at a time:

1. each frame whose silhouette the window fits poorly (and its neighbours) gets
   candidate joint angles for that limb, the rest of the body kept: drawn uniformly
   within the joint limits, then around the best of those and the previous frame's kept
   candidates, as they were and moved as the estimate's limb moved since (so a candidate
   carries on through frames whose silhouette cannot tell), ranked by that frame's
   silhouette residuals and the limb's prior, and kept when their elbow or wrist (knee or
   ankle) lies apart from every better one;
2. one choice per frame among the candidates and the current angles, by each frame's
   residuals and prior (Residuals.frame, Residuals.prior). With ``reseed_accel`` > 0 the
   limb's two accelerometers over every three frames count too, weighted by it
   (Residuals.accel; the other sensors do not change), and the choice is made for the
   whole window by dynamic programming over pairs of frames; at 1 that is the exact
   objective, and as the current angles are always a choice the window's cost never
   rises. The default is 0: the 30 Hz readings of fast swings and heel strikes, which the
   second difference of 10 fps positions cannot follow, made the true arm cost more than
   a wrong one that fits the silhouette far worse (docs/method.md, "Reseeding by the
   silhouette"); the accelerometers then act in the Levenberg-Marquardt steps that
   follow the reseeding, which can leave the exact cost above the one before it.
"""

from __future__ import annotations

import numpy as np

from ..body.model import LOWER_PART, UPPER_PART
from ..body.state import limb_angles as _limb
from ..filter.geometry import shape_index
from .residuals import (
    _ACROSS,
    _ALONG,
    _cover_distance,
    cauchy_loss,
    cover_distance,
    outside_distance,
)


def _shapes(li: int) -> list:
    """Limb li's three slots in PartGeometry.segment_shapes."""
    return [shape_index(li, w) for w in ("upper", "lower", "extra")]


def _ends(seg_o: np.ndarray, seg_end: np.ndarray, li: int) -> np.ndarray:
    """(N, 6) m limb li's elbow/knee and wrist/ankle from segment origins and ends
    (N, 9, 3), world."""
    return np.concatenate([seg_o[:, LOWER_PART[li]], seg_end[:, LOWER_PART[li]]], axis=1)


class Reseeder:
    """Candidates and the window-wide choice for one solver.Window, as its settings
    (RefineSettings.reseed_*) say; ``rng`` draws the candidates."""

    def __init__(self, win, rng: np.random.Generator):
        s = win.res.s
        self.win, self.rng = win, rng
        self.uniform, self.local, self.keep = s.reseed_uniform, s.reseed_local, s.reseed_keep
        self.local_sd = np.radians(s.reseed_local_deg)
        self.distinct_m = s.reseed_distinct_m
        #: (sigma_px, (T, 38) states, (T,) their silhouette sums) of poorly_fit's last
        #: call: the next sums again only the frames whose state changed (one limb's)
        self._fit = None

    # -- step 1: candidates of one frame ------------------------------------------------------
    def _rest_cover(self, t: int, x: np.ndarray, li: int):
        """(1, Q) px every coverage cell of frame t's distance to the nearest shape of the
        body x (38,) other than limb li's, and x's (1, 6) ``_ends``."""
        res, obs = self.win.res, self.win.obs[t]
        rest = [k for k in range(3 + 12) if k not in _shapes(li)]
        seg_R, seg_o, seg_end = res.model.segments(x[None])
        sh = res.geom.segment_shapes(seg_R, seg_o, seg_end)
        out = np.empty((1, obs.points.shape[0]))
        _cover_distance(*(np.ascontiguousarray(v[rest]) for v in (sh.a, sh.b, sh.ra, sh.rb)),
                        obs.points, out)
        return out, _ends(seg_o, seg_end, li)

    def _rough_cost(self, t: int, li: int, C: np.ndarray, d_rest: np.ndarray,
                    sigma_px: float):
        """Frame t's silhouette residuals that limb li's shapes change, for N candidates
        C (N, 38) that differ in that limb only, plus the limb's prior: the limb's points
        outside the silhouette and every coverage cell's distance to the nearest shape
        (d_rest: the rest of the body's, ``_rest_cover``). Returns the (N,) costs and the
        candidates' (N, 6) ``_ends``."""
        res, obs = self.win.res, self.win.obs[t]
        mine = _shapes(li)
        q = obs.points.shape[0]
        seg_R, seg_o, seg_end = res.model.segments(C)
        sh = res.geom.segment_shapes(seg_R, seg_o, seg_end)
        a, b, ra, rb = (np.ascontiguousarray(v[mine]) for v in (sh.a, sh.b, sh.ra, sh.rb))
        n = C.shape[0]
        out = np.empty((n, len(mine) * _ALONG.size * _ACROSS.size))
        outside_distance(a, b, ra, rb, obs.dist_out, out)
        cov = np.empty((n, q))
        cover_distance(a, b, ra, rb, obs.points, cov)
        np.minimum(cov, d_rest, out=cov)
        z = np.concatenate([out, cov], axis=1) / sigma_px
        p = res.prior(C, self.win.start[t])[:, _limb(li)]  # the others do not change
        cost = cauchy_loss(z, res.s.robust).sum(1) + (p * p).sum(1)
        return cost, _ends(seg_o, seg_end, li)

    def candidates(self, t: int, x: np.ndarray, li: int, sigma_px: float,
                   prev: np.ndarray | None = None) -> np.ndarray:
        """(K, 38), K <= keep + 1: x (38,) first, then limb li's kept candidates at frame
        t, best first. prev: (P, 5) rad the limb's angles kept at frame t - 1 (as they
        were and moved with the estimate): each is a candidate here too and a centre of
        the search around the best, so a candidate carries on from frame to frame where
        one frame's silhouette cannot tell."""
        lim = self.win.limits[li]  # (5, 2)
        rng = self.rng
        C = np.repeat(x[None], self.uniform, axis=0)
        C[:, _limb(li)] = lim[:, 0] + rng.random((self.uniform, 5)) * (lim[:, 1] - lim[:, 0])
        if prev is not None:
            P = np.repeat(x[None], prev.shape[0], axis=0)
            P[:, _limb(li)] = prev
            C = np.concatenate([C, self.win.clip(P)])
        d_rest, ends_x = self._rest_cover(t, x, li)
        cost, ends = self._rough_cost(t, li, C, d_rest, sigma_px)
        best = C[np.argsort(cost[:self.uniform], kind="stable")[:16]]  # and around the best
        if prev is not None:
            best = np.concatenate([best, C[self.uniform:]])
        L = best[rng.integers(0, best.shape[0], self.local)]
        L[:, _limb(li)] += rng.normal(0.0, self.local_sd, (self.local, 5))
        L = self.win.clip(L)
        C = np.concatenate([C, L])
        cost_l, ends_l = self._rough_cost(t, li, L, d_rest, sigma_px)
        cost = np.concatenate([cost, cost_l])
        ends = np.concatenate([ends_x, ends, ends_l])
        chosen = [0]  # x itself
        for k in np.argsort(cost, kind="stable"):
            e = ends[k + 1]
            if all(np.abs(e - ends[c]).max() > self.distinct_m for c in chosen):
                chosen.append(k + 1)
                if len(chosen) > self.keep:
                    break
        return np.concatenate([x[None], C])[chosen]

    # -- step 2: the window-wide choice ------------------------------------------------------
    def limb(self, X: np.ndarray, li: int, sigma_px: float) -> np.ndarray:
        """X (T, 38) with limb li's angles chosen per frame among its candidates."""
        win, res = self.win, self.win.res
        t_n = win.n
        active = self.poorly_fit(X, sigma_px)
        if not active.any():
            return X
        cands, prev = [], None
        for t in range(t_n):
            if not active[t]:  # the silhouette fits: nothing there to find
                cands.append(X[t:t + 1])
                prev = None
                continue
            if prev is not None:  # also carried along with the estimate's own motion
                prev = np.concatenate([prev, prev + (X[t, _limb(li)] - X[t - 1, _limb(li)])])
            cands.append(self.candidates(t, X[t], li, sigma_px, prev))
            prev = cands[-1][:, _limb(li)]
        k_n = max(c.shape[0] for c in cands)
        S = np.repeat(X[:, None], k_n, axis=1)  # (T, K, 38); missing candidates: x again
        U = np.full((t_n, k_n), np.inf)
        for t, c in enumerate(cands):
            S[t, :c.shape[0]] = c
            if c.shape[0] == 1:  # no choice here: its cost is the same on every path
                U[t, 0] = 0.0
                continue
            r = res.frame(win.obs[t], c, sigma_px)
            p = res.prior(c, win.start[t])
            U[t, :c.shape[0]] = (r * r).sum(1) + (p * p).sum(1)
        w = res.s.reseed_accel
        if w > 0.0:
            choice = viterbi2(U, w * self._accel(S, li))
        else:  # nothing links the frames: each frame's own best (the first on a tie)
            choice = np.argmin(U, axis=1)
        return S[np.arange(t_n), choice]

    def poorly_fit(self, X: np.ndarray, sigma_px: float) -> np.ndarray:
        """(T,) bool the frames within ``reseed_margin`` of one whose silhouette residuals
        (points outside, cells uncovered) sum to more than ``reseed_fit`` squared sds."""
        win, s = self.win, self.win.res.s
        if self._fit is None or self._fit[0] != sigma_px:
            self._fit = (sigma_px, np.full_like(X, np.nan), np.zeros(win.n))
        _, seen, sums = self._fit
        for t in np.flatnonzero((X != seen).any(axis=1)):  # the frames not yet summed so
            sums[t] = win.res.silhouette_cost(win.obs[t], X[t], sigma_px)
            seen[t] = X[t]
        bad = sums > s.reseed_fit
        out = bad.copy()
        for k in range(1, s.reseed_margin + 1):
            out[k:] |= bad[:-k]
            out[:-k] |= bad[k:]
        return out

    def _accel(self, S: np.ndarray, li: int) -> np.ndarray:
        """(T, K, K, K) the limb's accelerometer cost at frame t (1 <= t <= T - 2; 0 at
        the ends) for candidates i at t - 1, j at t and k at t + 1."""
        win, res = self.win, self.win.res
        t_n, k_n = S.shape[:2]
        sens = [UPPER_PART[li], LOWER_PART[li]]
        p, R = res.sensors(S.reshape(-1, 38))
        p = p.reshape(t_n, k_n, 9, 3)[:, :, sens]
        R = R.reshape(t_n, k_n, 9, 3, 3)[:, :, sens]
        A = np.zeros((t_n, k_n, k_n, k_n))
        i, j, k = np.indices((k_n,) * 3).reshape(3, -1)  # every (i, j, k), i-major
        for t in range(1, t_n - 1):
            p3 = np.stack([p[t - 1][i], p[t][j], p[t + 1][k]])
            r = res.accel(p3, R[t][j], win.fm[t, sens], win.ok[t, sens])
            A[t] = (r * r).sum(1).reshape(k_n, k_n, k_n)
        return A

    def run(self, X: np.ndarray, sigma_px: float) -> np.ndarray:
        """Every limb in turn (arms, then legs)."""
        for li in range(4):
            X = self.limb(X, li, sigma_px)
        return X


def viterbi2(U: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The choice (T,) int64 minimising sum_t U[t, c_t] + sum_t A[t, c_t-1, c_t, c_t+1].

    Args:
        U: (T, K) float64 unary costs (inf: no such candidate).
        A: (T, K, K, K) float64, A[t, i, j, k] the cost at frame t of i at t - 1, j at t
            and k at t + 1 (rows 0 and T - 1 unused).
    Ties go to the lower index (candidate 0 is the current state).
    """
    t_n, k_n = U.shape
    if t_n == 1:
        return np.array([int(np.argmin(U[0]))])
    D = U[0][:, None] + U[1][None, :]  # D[i, j]: best cost of frames ..t with (i, j) at t-1, t
    back = np.zeros((t_n, k_n, k_n), np.int64)
    for t in range(2, t_n):
        tot = D[:, :, None] + A[t - 1]  # (i, j, k)
        back[t] = np.argmin(tot, axis=0)  # best i for (j, k)
        D = np.min(tot, axis=0) + U[t][None, :]
    j, k = np.unravel_index(int(np.argmin(D)), D.shape)
    out = np.zeros(t_n, np.int64)
    out[-2], out[-1] = j, k
    for t in range(t_n - 1, 1, -1):
        out[t - 2] = back[t, out[t - 1], out[t]]
    return out
