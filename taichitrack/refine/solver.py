"""Levenberg-Marquardt over a window of frames, and block moves between neighbouring frames.

The unknowns are the 26 moved components of T frames. A frame's silhouette residuals
depend on that frame alone and the body-motion term at t on frames t - 1, t and t + 1, so
the normal equations are block-pentadiagonal: stored as H[t, k] = the (26, 26) block
between frames t and t + k (k = 0, 1, 2) and solved by pairing frames into a
block-tridiagonal system (``band_solve``). Jacobians are forward differences.
"""

from __future__ import annotations

import numpy as np

from ..body.limits import within_limits
from .observations import FrameObs
from .reseed import Reseeder
from .residuals import MOVED, Residuals

ND = MOVED


def band_solve(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve the symmetric block-pentadiagonal system H x = g.

    Args:
        H: (T, 3, 26, 26) float64, H[t, k] the block between frames t and t + k (blocks
            past the last frame are ignored).
        g: (T, 26) float64.
    Returns:
        (T, 26) float64 x.
    """
    t_n = g.shape[0]
    pairs = -(-t_n // 2)
    b = 2 * ND

    def block(i, j):
        if i >= t_n or j >= t_n:  # the padding frame of an odd T: x = 0 there
            return np.eye(ND) if i == j else np.zeros((ND, ND))
        if 0 <= j - i <= 2:
            return H[i, j - i]
        if 0 <= i - j <= 2:
            return H[j, i - j].T
        return np.zeros((ND, ND))

    D = np.empty((pairs, b, b))
    U = np.empty((pairs, b, b))
    rhs = np.zeros((pairs, b))
    for p in range(pairs):
        i = 2 * p
        D[p] = np.block([[block(i, i), block(i, i + 1)], [block(i + 1, i), block(i + 1, i + 1)]])
        U[p] = np.block([[block(i, i + 2), block(i, i + 3)],
                         [block(i + 1, i + 2), block(i + 1, i + 3)]])
        rhs[p, :ND] = g[i]
        if i + 1 < t_n:
            rhs[p, ND:] = g[i + 1]
    C, y = [D[0]], [rhs[0]]
    for p in range(1, pairs):
        L = np.linalg.solve(C[-1], U[p - 1]).T  # U^T C^-1 (C symmetric)
        C.append(D[p] - L @ U[p - 1])
        y.append(rhs[p] - L @ y[-1])
    x = [None] * pairs
    x[-1] = np.linalg.solve(C[-1], y[-1])
    for p in range(pairs - 2, -1, -1):
        x[p] = np.linalg.solve(C[p], y[p] - U[p] @ x[p + 1])
    return np.concatenate(x).reshape(-1, ND)[:t_n]


class Window:
    """The objective over T consecutive frames.

    Args:
        res: the residuals. obs: T FrameObs. fm (T, 9, 3), ok (T, 9): the readings
        (observations.triangle_readings). start: (T, 38) the filter's estimate (the
        prior's centre; the subject parameters are kept from it).
    """

    def __init__(self, res: Residuals, obs: list[FrameObs], fm, ok, start: np.ndarray):
        self.res, self.obs, self.fm, self.ok = res, obs, fm, ok
        self.start = start
        self.limits = res.model.limits  # (4, 5, 2)

    @property
    def n(self) -> int:
        return len(self.obs)

    def clip(self, X: np.ndarray) -> np.ndarray:
        """States (..., 38) with every joint angle inside its limits; a step out of the box
        may take a shoulder's other set of angles for the same pose
        (body.limits.within_limits)."""
        return within_limits(X, self.limits)

    def cost(self, X: np.ndarray, sigma_px: float, prior: bool = True) -> float:
        """Sum of squared residuals of the trajectory X (T, 38), the silhouette's at sd
        ``sigma_px`` (px); ``prior`` False leaves the prior around the filter's estimate
        out (the data's cost alone)."""
        c = sum(float((self.res.frame(o, X[t:t + 1], sigma_px) ** 2).sum())
                for t, o in enumerate(self.obs))
        p, R = self.res.sensors(X)
        for t in range(1, self.n - 1):
            c += float((self.res.accel(p[t - 1:t + 2, None], R[t:t + 1], self.fm[t],
                                       self.ok[t]) ** 2).sum())
        if prior:
            for r in self.res.prior(X, self.start):
                c += float((r ** 2).sum())
        return c

    def normal_equations(self, X: np.ndarray, sigma_px: float):
        """H (T, 3, 26, 26) and g (T, 26) of the Gauss-Newton step at X (T, 38)."""
        t_n, h = self.n, self.res.s.step
        H = np.zeros((t_n, 3, ND, ND))
        g = np.zeros((t_n, ND))
        P = np.repeat(X[:, None, :], ND + 1, axis=1)  # (T, 27, 38): X, then X + h e_j
        P[:, np.arange(1, ND + 1), np.arange(ND)] += h
        for t, o in enumerate(self.obs):
            r = self.res.frame(o, P[t], sigma_px)
            J = (r[1:] - r[0]).T / h
            H[t, 0] += J.T @ J
            g[t] += J.T @ r[0]
        sp, sR = self.res.sensors(P.reshape(-1, 38))
        sp, sR = sp.reshape(t_n, ND + 1, 9, 3), sR.reshape(t_n, ND + 1, 9, 3, 3)
        for t in range(1, t_n - 1):
            base = sp[t - 1:t + 2, 0]  # (3, 9, 3)
            r0 = self.res.accel(base[:, None], sR[t, :1], self.fm[t], self.ok[t])[0]
            Js = []
            for k in (-1, 0, 1):
                p3 = np.repeat(base[:, None], ND, axis=1)
                p3[k + 1] = sp[t + k, 1:]
                R = sR[t, 1:] if k == 0 else np.repeat(sR[t, :1], ND, axis=0)
                Js.append((self.res.accel(p3, R, self.fm[t], self.ok[t]) - r0).T / h)
            for i in range(3):
                g[t - 1 + i] += Js[i].T @ r0
                for j in range(i, 3):
                    H[t - 1 + i, j - i] += Js[i].T @ Js[j]
        w = 1.0 / self.res.prior_sd
        H[:, 0] += np.diag(w * w)
        g += w * self.res.prior(X, self.start)
        return H, g

    def levenberg_marquardt(self, X: np.ndarray, iterations: int, sigma_px: float,
                            lam: float = 1e-2):
        """Up to ``iterations`` damped Gauss-Newton steps from X (T, 38); stops when no
        damping up to 1e4 lowers the cost."""
        c = self.cost(X, sigma_px)
        for _ in range(iterations):
            H, g = self.normal_equations(X, sigma_px)
            diag = np.einsum("tii->ti", H[:, 0]).copy() + 1e-6
            while lam <= 1e4:
                Hd = H.copy()
                Hd[:, 0] += lam * np.einsum("ti,ij->tij", diag, np.eye(ND))
                Xn = X.copy()
                Xn[:, :ND] -= band_solve(Hd, g)
                Xn = self.clip(Xn)
                cn = self.cost(Xn, sigma_px)
                if cn < c:
                    X, c, lam = Xn, cn, max(lam / 3, 1e-4)
                    break
                lam *= 4
            else:  # no step lowered the cost: the next would be the same
                break
        return X

    # -- block moves --------------------------------------------------------------------
    def local_cost(self, X: np.ndarray, t: int, C: np.ndarray, sp, sR,
                   sigma_px: float) -> np.ndarray:
        """(K,) the cost terms that touch frame t, for K candidate states C (K, 38) there;
        sp (T, 9, 3), sR (T, 9, 3, 3) the sensors of X."""
        k_n = C.shape[0]
        c = (self.res.frame(self.obs[t], C, sigma_px) ** 2).sum(1)
        spc, sRc = self.res.sensors(C)
        for tt in (t - 1, t, t + 1):
            if 1 <= tt <= self.n - 2:
                p3 = np.repeat(sp[tt - 1:tt + 2, None], k_n, axis=1)
                p3[t - tt + 1] = spc
                R = sRc if tt == t else np.repeat(sR[tt:tt + 1], k_n, axis=0)
                c += (self.res.accel(p3, R, self.fm[tt], self.ok[tt]) ** 2).sum(1)
        return c + (self.res.prior(C, self.start[t]) ** 2).sum(1)

    def hop(self, X: np.ndarray, sweeps: int, sigma_px: float,
            every_frame: bool = False) -> np.ndarray:
        """Sweeps (forward, backward, ...) that try, at each frame, the torso, each limb,
        the limbs and the whole body copied from the previous and next frame, their mean
        and the constant-velocity extrapolations from either side; the best candidate is
        kept when it lowers the cost. A sweep passes over the frames whose neighbourhood
        nothing changed since they were last tried (they would try the same again);
        ``every_frame`` tries them anyway (the same result, more slowly)."""
        X = X.copy()
        blocks = ([slice(0, 6)] + [slice(6 + 5 * i, 11 + 5 * i) for i in range(4)]
                  + [slice(0, ND), slice(6, ND)])
        # a frame's candidates and their costs depend on frames t - 2 .. t + 2 alone: a
        # frame none of those changed since it was last tried would try the same again
        stale = np.ones(self.n, bool)
        for sweep in range(sweeps):
            sp, sR = self.res.sensors(X)
            order = range(self.n) if sweep % 2 == 0 else range(self.n - 1, -1, -1)
            for t in order:
                if not (stale[t] or every_frame):
                    continue
                stale[t] = False
                srcs = [X[t + d] for d in (-1, 1) if 0 <= t + d < self.n]
                if 0 < t < self.n - 1:
                    srcs.append(0.5 * (X[t - 1] + X[t + 1]))
                srcs += [2 * X[t + d] - X[t + 2 * d] for d in (-1, 1)
                         if 0 <= t + 2 * d < self.n]
                C = [X[t]]
                for src in srcs:
                    for b in blocks:
                        c = X[t].copy()
                        c[b] = src[b]
                        C.append(c)
                C = self.clip(np.array(C))
                cost = self.local_cost(X, t, C, sp, sR, sigma_px)
                k = int(np.argmin(cost))
                if k > 0 and cost[k] < cost[0]:
                    X[t] = C[k]
                    stale[max(t - 2, 0):t + 3] = True
                    p, R = self.res.sensors(C[k:k + 1])
                    sp[t], sR[t] = p[0], R[0]
        return X

    def refine(self, X: np.ndarray) -> np.ndarray:
        """Every stage of the settings' schedule (block moves, then Levenberg-Marquardt),
        then ``reseed_rounds`` rounds of reseeding (refine.reseed) at the last stage's sd,
        round k drawing its candidates from seed k, each that changed anything followed by
        block moves and Levenberg-Marquardt again. Every step but the reseeding's choice
        only ever lowers the cost (that choice too with ``reseed_accel`` = 1:
        refine.reseed); the draws are seeded, so the result is deterministic."""
        s = self.res.s
        for sigma in s.sigmas_px:
            X = self.hop(X, s.hop_sweeps, sigma)
            X = self.levenberg_marquardt(X, s.iterations, sigma)
        for k in range(s.reseed_rounds if s.reseed else 0):
            Xr = Reseeder(self, np.random.default_rng(k)).run(X, sigma)
            if not np.array_equal(Xr, X):  # it found something: fit the rest to it
                X = self.hop(Xr, s.hop_sweeps, sigma)
                X = self.levenberg_marquardt(X, s.iterations, sigma)
        return X
