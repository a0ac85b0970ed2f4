"""The top-down tracker (paper section III-C): one particle filter per body part.

Order per video frame: torso; upper arms and thighs; forearms and shanks. Each filter
samples its part's transition (random walk inside the joint limits), weights by eq 12 (its
silhouette and its accelerometer), picks its estimate (eq 18 or the weighted mean) and
resamples; children are then tracked in the frame of their parent's estimate.
"""

from __future__ import annotations

import time

import numpy as np

from ..body.model import LOWER_PART, TORSO_LIMITS, UPPER_PART, BodyModel
from ..likelihoods.accel import _accel_loglik
from .geometry import PartGeometry, Primitives, shape_index
from .particles import _systematic_resample, estimate, propagate
from .settings import TrackSettings

_DEG = np.pi / 180


class FrameInput:
    """One frame's observations (see likelihoods.observation).

    sil: a SilhouetteScorer over the frame's silhouette (ideal image), or None without video.
    cell_centres: (Hc, Wc, 2) pixel coordinates of its coverage cells.
    f, sat, sat_value: (9, 3) accelerometer readings (m/s^2), saturation flags and values.
    valid: (9,) bool accelerometer available.
    """

    __slots__ = ("sil", "cell_centres", "f", "sat", "sat_value", "valid")

    def __init__(self, sil, cell_centres, f, sat, sat_value, valid):
        self.sil, self.cell_centres = sil, cell_centres
        self.f, self.sat, self.sat_value, self.valid = f, sat, sat_value, valid


class Tracker:
    """Per-part particle filters over one session.

    Args:
        model: the subject's body model. geometry: its camera projection.
        settings: TrackSettings. dt: video frame period, s.
    """

    def __init__(self, model: BodyModel, geometry: PartGeometry, settings: TrackSettings,
                 dt: float):
        self.model = model
        self.geom = geometry
        self.s = settings
        self.dt = dt
        self.rng = np.random.default_rng(settings.seed)
        n = settings.particles
        self.n = n
        k = np.sqrt(dt / 0.1)
        s = settings
        self.sig_torso = np.array([s.noise_torso_pos_m] * 3
                                  + [s.noise_torso_rot_deg * _DEG] * 3) * k
        self.sig_upper = np.array([s.noise_upper_deg * _DEG] * 3 + [s.noise_param_m] * 3) * k
        self.sig_lower = np.array([s.noise_lower_deg * _DEG] * 2) * k
        inf = np.inf
        tl = TORSO_LIMITS
        self.lim_torso = (np.array([-inf, -inf, -inf, -inf, tl[0, 0], tl[1, 0]]),
                          np.array([inf, inf, inf, inf, tl[0, 1], tl[1, 1]]))
        pb = model.param_bounds()
        self.lim_upper = [(np.r_[model.limits[li, :3, 0], pb[3 * li:3 * li + 3, 0]],
                           np.r_[model.limits[li, :3, 1], pb[3 * li:3 * li + 3, 1]])
                          for li in range(4)]
        self.lim_lower = [(model.limits[li, 3:, 0].copy(), model.limits[li, 3:, 1].copy())
                          for li in range(4)]
        self.inv_2var_a = 1.0 / (2 * s.sigma_accel**2)
        self.inv_2var_s = 1.0 / (2 * s.sigma_silhouette**2)
        self.inv_2var_c = 1.0 / (2 * s.sigma_coverage**2)
        self.inv_dt2 = 1.0 / dt**2
        self.inv_2var_st = 1.0 / (2 * s.sigma_stance_m**2)
        self.state = None  # (38,) the last estimate
        self.pose = None  # its forward kinematics
        self.hist = None  # (2, 9, 3) estimated sensor positions at t-1, t-2, m, world
        #: seconds spent per stage of the filter, summed over the frames
        self.timing: dict[str, float] = {}

    # -- setup ----------------------------------------------------------------------------
    def start(self, state0: np.ndarray, spread: float = 1.0):
        """Initialise every part's particles around the (38,) state ``state0``."""
        x = np.asarray(state0, float)
        self.state = x.copy()
        self.anchor = [None, None]  # where each standing foot's ankle landed
        # the subject parameters' prior: where initialisation found them, sd param_prior
        # relative on |y| and the length, absolute (as a fraction of 0.5 m) on the height
        self.params0 = [x[26 + 3 * li:29 + 3 * li].copy() for li in range(4)]
        self.params_scale = [np.array([p[0], 0.5, p[2]]) for p in self.params0]
        n, rng = self.n, self.rng
        self.p_torso = x[0:6] + rng.standard_normal((n, 6)) * self.sig_torso * spread
        self.p_upper, self.p_lower = [], []
        for li in range(4):
            a0, p0 = 6 + 5 * li, 26 + 3 * li
            xu = np.r_[x[a0:a0 + 3], x[p0:p0 + 3]]
            pu = xu + rng.standard_normal((n, 6)) * self.sig_upper * spread
            pl = x[a0 + 3:a0 + 5] + rng.standard_normal((n, 2)) * self.sig_lower * spread
            pu[:, 3:] = xu[3:]  # subject parameters start from the initial estimate
            for arr, (lo, hi) in ((pu, self.lim_upper[li]), (pl, self.lim_lower[li])):
                np.clip(arr, lo, hi, out=arr)
            self.p_upper.append(pu)
            self.p_lower.append(pl)
        self.pose = self.model.forward(self.state)
        self.hist = np.stack([self.pose.sensor_p, self.pose.sensor_p])

    # -- likelihood pieces ----------------------------------------------------------------
    def _silhouette(self, prims: list[Primitives], obs: FrameInput, claim) -> np.ndarray:
        """Eq 16 (predicted pixels outside the silhouette) and, given the claimable cells,
        the coverage term (claimable silhouette cells the hypothesis leaves unexplained)."""
        out = obs.sil.score(prims, claim)
        frac = out[:, 0] / out[:, 1]
        ll = -(frac * frac) * self.inv_2var_s
        if claim is not None:
            n_claim = int(claim.sum())
            if n_claim >= 4:
                miss = 1.0 - out[:, 2] / n_claim
                ll -= (miss * miss) * self.inv_2var_c
        return ll

    def _acc(self, part: int, R, o, obs: FrameInput, dynamics: bool) -> np.ndarray:
        m = self.model
        return _accel_loglik(R, o, m.mount_p[part], m.mount_R[part], self.hist[0, part],
                             self.hist[1, part], self.inv_dt2, obs.f[part], obs.sat[part],
                             obs.sat_value[part], self.inv_2var_a, dynamics)

    def _tick(self, stage: str, since: float) -> float:
        now = time.perf_counter()
        self.timing[stage] = self.timing.get(stage, 0.0) + now - since
        return now

    def _stance(self, ankles: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """Motion prior: the stance ankle (N, 3) m stays on the floor and does not slide
        from ``previous`` (3,) m."""
        d2 = ((ankles[:, :2] - previous[:2]) ** 2).sum(axis=1)
        d2 += (ankles[:, 2] - self.model.m.ankle_height) ** 2
        return -d2 * self.inv_2var_st

    @staticmethod
    def _claimable(obs: FrameInput, context: _Context, skip: tuple, center=None,
                   radius=None) -> np.ndarray:
        """(Hc, Wc) uint8 silhouette cells not explained by the other parts' current or
        previous estimates, optionally within ``radius`` px of ``center``."""
        claim = context.claimable(skip)
        if center is not None:
            d2 = ((obs.cell_centres - center) ** 2).sum(axis=2)
            claim[d2 > radius * radius] = 0
        return claim

    # -- one frame --------------------------------------------------------------------------
    def step(self, obs: FrameInput, dynamics: bool | None = None):
        """Track one frame; returns the (38,) estimate and (9,) per-part confidence."""
        s, g, n, rng = self.s, self.geom, self.n, self.rng
        dyn = s.use_dynamics if dynamics is None else dynamics
        video = s.use_video and obs.sil is not None
        cover = video and s.use_coverage
        look = s.use_lookahead
        conf = np.zeros(9)
        prev = self.state
        est = prev.copy()
        prev_pose = self.pose  # forward kinematics of prev, computed once
        context = _Context(obs.sil, g.pose_primitives([prev_pose])) if cover else None
        # stance: the lower ankle (both when level) stays where it landed: its anchor is
        # set when it becomes a stance foot and kept until it lifts (no drift while planted)
        ank = prev_pose.seg_end[[LOWER_PART[2], LOWER_PART[3]]]
        stance = {}
        for k in range(2):
            if s.use_stance and ank[k, 2] <= ank[:, 2].min() + 0.02:
                if self.anchor[k] is None:
                    self.anchor[k] = ank[k].copy()
                stance[2 + k] = self.anchor[k]
            else:
                self.anchor[k] = None
        clock = time.perf_counter()
        # -- torso --------------------------------------------------------------------
        X = propagate(self.p_torso, self.sig_torso, *self.lim_torso, rng)
        R, o, neck = g.torso_frames(X)
        ll = np.zeros(n)
        if s.use_accel and obs.valid[0]:
            ll += self._acc(0, R, o, obs, dyn)
        if video:
            prims = g.torso_shapes(R, o, neck)
            if look:  # the limbs ride along at their previous joint angles
                for li in range(4):
                    up, lo = g.carried_limb(li, R, o, prev_pose)
                    prims += g.limb_shapes(li, up, lo)
                    if li in stance:
                        ll += self._stance(lo[2], stance[li])
            claim = None
            if cover:
                skip = tuple(range(len(context.cells))) if look else (0, 1, 2)
                claim = self._claimable(obs, context, skip)
            ll += self._silhouette(prims, obs, claim)
        xt, b = estimate(X, ll, s.estimator)
        est[0:6] = xt
        conf[0] = np.exp(ll[b])
        self.p_torso = X[_systematic_resample(ll, rng.random())]
        Rt, ot, nt = g.torso_frames(xt[None])
        if cover:
            for k, p in enumerate(g.torso_shapes(Rt, ot, nt)):
                context.set(k, p)
        clock = self._tick("torso", clock)
        # -- upper segments ------------------------------------------------------------
        upper_est = []
        for li in range(4):
            part = UPPER_PART[li]
            X = propagate(self.p_upper[li], self.sig_upper, *self.lim_upper[li], rng)
            R, o, end = g.upper_frames(li, Rt[0], ot[0], X)
            ll = np.zeros(n)
            if s.use_accel and obs.valid[part]:
                ll += self._acc(part, R, o, obs, dyn)
            lower = None
            if look:  # the lower segment rides along at its previous elbow/knee angles
                lp = LOWER_PART[li]
                lower = g.carried_lower(li, R, end, prev_pose.seg_R[part], prev_pose.seg_R[lp])
                if s.use_accel and obs.valid[lp]:
                    ll += self._acc(lp, lower[0], lower[1], obs, False)
                if li in stance:
                    ll += self._stance(lower[2], stance[li])
            if video:
                if look:
                    prims = g.limb_shapes(li, (R, o, end), lower)
                    skip = tuple(shape_index(li, w) for w in ("upper", "lower", "extra"))
                    reach = X[0, 5] + self.model.lower_length[li] + 0.15
                else:
                    prims = [g.capsule(o, end, self.model.radius[part - 1])]
                    skip = (shape_index(li, "upper"),)
                    reach = X[0, 5]
                claim = None
                if cover:
                    c, rad = self._region(o[0], reach, self.model.radius[part - 1])
                    claim = self._claimable(obs, context, skip, c, rad)
                ll += self._silhouette(prims, obs, claim)
            if s.param_prior > 0:  # measurement uncertainty around the initial estimate
                dz = (X[:, 3:] - self.params0[li]) / (s.param_prior * self.params_scale[li])
                ll -= 0.5 * (dz * dz).sum(axis=1)
            xu, b = estimate(X, ll, s.estimator)
            a0, p0 = 6 + 5 * li, 26 + 3 * li
            est[a0:a0 + 3], est[p0:p0 + 3] = xu[:3], xu[3:]
            conf[part] = np.exp(ll[b])
            self.p_upper[li] = X[_systematic_resample(ll, rng.random())]
            Ru, ou, eu = g.upper_frames(li, Rt[0], ot[0], xu[None])
            upper_est.append((Ru[0], eu[0]))
            if cover:
                context.set(shape_index(li, "upper"),
                            g.capsule(ou, eu, self.model.radius[part - 1]))
        clock = self._tick("upper arms and thighs", clock)
        # -- lower segments ------------------------------------------------------------
        for li in range(4):
            part = LOWER_PART[li]
            Ru, eu = upper_est[li]
            X = propagate(self.p_lower[li], self.sig_lower, *self.lim_lower[li], rng)
            R, o, end = g.lower_frames(li, Ru, eu, X)
            ll = np.zeros(n)
            if s.use_accel and obs.valid[part]:
                ll += self._acc(part, R, o, obs, dyn)
            if video:
                prims = [g.capsule(o, end, self.model.radius[part - 1]),
                         g.appendage(li, R, end)]
                claim = None
                if cover:
                    c, rad = self._region(eu, self.model.lower_length[li] + 0.15,
                                          self.model.radius[part - 1])
                    skip = (shape_index(li, "lower"), shape_index(li, "extra"))
                    claim = self._claimable(obs, context, skip, c, rad)
                ll += self._silhouette(prims, obs, claim)
            if li in stance:
                ll += self._stance(end, stance[li])
            xl, b = estimate(X, ll, s.estimator)
            a0 = 6 + 5 * li
            est[a0 + 3:a0 + 5] = xl
            conf[part] = np.exp(ll[b])
            self.p_lower[li] = X[_systematic_resample(ll, rng.random())]
            if cover:  # later parts' claimable cells see this estimate
                Rl, ol, el = g.lower_frames(li, Ru, eu, xl[None])
                context.set(shape_index(li, "lower"),
                            g.capsule(ol, el, self.model.radius[part - 1]))
                context.set(shape_index(li, "extra"), g.appendage(li, Rl, el))
        self._tick("forearms and shanks", clock)
        self.state = est
        self.pose = self.model.forward(est)
        self.hist = np.stack([self.pose.sensor_p, self.hist[0]])
        return est, conf

    def _region(self, origin_w: np.ndarray, length: float, radius: float):
        """Pixel disc around a proximal joint that its segment can reach."""
        uv, z = self.geom.project(origin_w[None])
        px = self.geom.fx * (length + 2 * radius) / max(float(z[0]), 0.1)
        return uv[0], 1.1 * px + 4.0


class _Context:
    """The body's 15 shapes at the current estimate (the previous frame's, replaced part by
    part as this frame's estimates come in) and the silhouette cells each one covers.

    Args:
        scorer: the frame's SilhouetteScorer. prims: 15 Primitives of one hypothesis each,
            in the order of :func:`shape_index`.
    """

    def __init__(self, scorer, prims: list[Primitives]):
        self.scorer = scorer
        self.cells = np.stack([scorer.covered([p]) for p in prims]).astype(np.int16)
        self.count = self.cells.sum(axis=0)

    def set(self, k: int, prim: Primitives):
        """Replace shape k by ``prim`` (one hypothesis)."""
        new = self.scorer.covered([prim]).astype(np.int16)
        self.count += new - self.cells[k]
        self.cells[k] = new

    def claimable(self, skip: tuple) -> np.ndarray:
        """(Hc, Wc) uint8: silhouette cells that no shape outside ``skip`` covers."""
        own = self.cells[list(skip)].sum(axis=0)
        return (self.scorer.fg & (self.count == own)).astype(np.uint8)
