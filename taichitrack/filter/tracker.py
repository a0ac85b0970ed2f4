"""The top-down tracker (paper section III-C): one particle filter per body part.

Order per video frame: torso; upper arms and thighs; forearms and shanks (the four limbs'
filters of a stage side by side, one batch through each kernel). Each filter samples its
part's transition (random walk inside the joint limits), weights by eq 12 (its silhouette
and its accelerometer), picks its estimate (eq 18 or the weighted mean) and resamples;
children are then tracked in the frame of their parent's estimate. A frame whose torso
fits poorly is passed over again (``Tracker.step``).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from ..body.limits import _sum3, aligned, nearer_limits
from ..body.model import LOWER_PART, TORSO_LIMITS, UPPER_PART, BodyModel, standing
from ..likelihoods.accel import G, _accel_loglik_limbs
from ..likelihoods.extent import extent_loglik
from ..likelihoods.shapes import BODY_SLOTS
from ..likelihoods.silhouette import _claimable_cells
from .geometry import PartGeometry, Shapes, arms_over, shape_index
from .particles import estimate, propagate, resample
from .settings import TrackSettings

_DEG = np.pi / 180


class FrameInput:
    """One frame's observations (see likelihoods.observation).

    sil: a SilhouetteScorer over the frame's silhouette (ideal image), or None without video.
    cell_centres: (Hc, Wc, 2) pixel coordinates of its coverage cells.
    extent: the silhouette's SilhouetteExtent (likelihoods.extent), or None.
    f, sat, sat_value: (9, 3) accelerometer readings (m/s^2), saturation flags and values.
    valid: (9,) bool accelerometer available.
    """

    __slots__ = ("sil", "cell_centres", "f", "sat", "sat_value", "valid", "extent")

    def __init__(self, sil, cell_centres, f, sat, sat_value, valid, extent=None):
        self.sil, self.cell_centres, self.extent = sil, cell_centres, extent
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
        #: (4 N,) int64 the limb of each of the four limbs' side-by-side hypotheses
        self.limb_of = np.repeat(np.arange(4, dtype=np.int64), n)
        #: (4,) the limbs' upper and lower segments' radii, m
        self.radius_upper, self.radius_lower = model.radius[_UPPER - 1], model.radius[_LOWER - 1]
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
        pb = pb.reshape(4, 3, 2)
        self.lim_upper = (np.concatenate([model.limits[:, :3, 0], pb[:, :, 0]], axis=1),
                          np.concatenate([model.limits[:, :3, 1], pb[:, :, 1]], axis=1))
        self.lim_lower = (np.ascontiguousarray(model.limits[:, 3:, 0]),
                          np.ascontiguousarray(model.limits[:, 3:, 1]))
        #: (9,) 1 / (2 sigma_a^2) per sensor: with eq 14, and gravity alone (this frame)
        self.inv_2var_a = np.full(9, 1.0 / (2 * s.sigma_accel**2))
        self.inv_2var_g = self.inv_2var_a.copy()
        self.inv_2var_s = 1.0 / (2 * s.sigma_silhouette**2)
        self.inv_2var_c = 1.0 / (2 * s.sigma_coverage**2)
        self.inv_dt2 = 1.0 / dt**2
        self.inv_2var_st = 1.0 / (2 * s.sigma_stance_m**2)
        #: a pass is repeated while the torso's confidence (best likelihood) is below this
        self.retry_conf = np.exp(-s.retry_fit)
        self.passes = 0  # passes over the last frame
        self.cam_centre = geometry.cam.center_world  # (3,) m, world
        self.state = None  # (38,) the last estimate
        self.pose = None  # its forward kinematics
        self.hist = None  # (2, 9, 3) estimated sensor positions at t-1, t-2, m, world
        self._work = np.empty((4, 3))  # the accelerometer kernel's scratch
        #: seconds spent per stage of the filter, summed over the frames
        self.timing: dict[str, float] = {}

    # -- setup ----------------------------------------------------------------------------
    def start(self, state0: np.ndarray, spread: float = 1.0):
        """Initialise every part's particles around the (38,) state ``state0``."""
        x = np.asarray(state0, float)
        self.state = x.copy()
        #: (3,) m the pelvis's displacement over the last frame (the torso's drift)
        self.velocity = np.zeros(3)
        # the subject parameters' prior: where initialisation found them, sd param_prior
        # relative on |y| and the length, absolute (as a fraction of 0.5 m) on the height
        self.params0 = x[26:38].reshape(4, 3).copy()
        self.params_scale = self.params0 * [1.0, 0.0, 1.0] + [0.0, 0.5, 0.0]
        n, rng = self.n, self.rng
        self.p_torso = x[0:6] + rng.standard_normal((n, 6)) * self.sig_torso * spread
        angles = x[6:26].reshape(4, 5)
        xu = np.concatenate([angles[:, :3], self.params0], axis=1)  # (4, 6)
        pu = xu[:, None] + rng.standard_normal((4, n, 6)) * self.sig_upper * spread
        pl = angles[:, None, 3:] + rng.standard_normal((4, n, 2)) * self.sig_lower * spread
        pu[:, :, 3:] = xu[:, None, 3:]  # subject parameters start from the initial estimate
        self.p_upper = np.clip(pu, self.lim_upper[0][:, None], self.lim_upper[1][:, None])
        self.p_lower = np.clip(pl, self.lim_lower[0][:, None], self.lim_lower[1][:, None])
        self.pose = self.model.forward(self.state)
        self.hist = np.stack([self.pose.sensor_p, self.pose.sensor_p])

    # -- likelihood pieces ----------------------------------------------------------------
    def _silhouette(self, shapes: Shapes, obs: FrameInput, claims=None,
                    claim_of=None) -> np.ndarray:
        """Eq 16 (predicted pixels outside the silhouette) and, given the claimable cells
        (``Claims`` of G sets, claim_of (N,) the set of each hypothesis, None with one
        set), the coverage term (claimable silhouette cells the hypothesis leaves
        unexplained)."""
        out = obs.sil.score(shapes, None if claims is None else claims.bits, claim_of)
        frac = out[:, 0] / out[:, 1]
        ll = -(frac * frac) * self.inv_2var_s
        if claims is not None:
            n_claim = claims.counts[claim_of if claim_of is not None else 0]
            miss = 1.0 - out[:, 2] / np.maximum(n_claim, 1)
            ll -= np.where(n_claim >= 4, miss * miss, 0.0) * self.inv_2var_c
        return ll

    def _acc(self, part: int, R, o, obs: FrameInput, dynamics: bool) -> np.ndarray:
        """The accelerometer term of N hypotheses R (N, 3, 3), o (N, 3) of one part: the
        limbs' kernel on one filter (one kernel to compile for both, not two)."""
        return self._accel(_ONE_PART[part], R[None], o[None], obs, dynamics)[0]

    def _gravity_weights(self, obs: FrameInput) -> np.ndarray:
        """(9,) 1 / (2 sigma^2) of each sensor this frame for the gravity-only term (eq 15).
        Gravity alone cannot explain a reading whose magnitude differs from g: the body's
        own acceleration is in it, so the reading's direction says less about the
        segment's tilt; sigma^2 = sigma_accel^2 + (robust_accel * | |f| - g |)^2
        (TrackSettings). With eq 14 the body's acceleration is modelled: sigma_accel."""
        var = np.full(9, self.s.sigma_accel**2)
        k = self.s.robust_accel
        if k > 0:
            dev = np.abs(np.linalg.norm(obs.f, axis=1) - G)
            var += (k * dev) ** 2
        return 0.5 / var

    def _tick(self, stage: str, since: float) -> float:
        now = time.perf_counter()
        self.timing[stage] = self.timing.get(stage, 0.0) + now - since
        return now

    def _stance(self, ankles: np.ndarray) -> np.ndarray:
        """Motion prior: each stance ankle (k, N, 3) m stays at its height above the
        floor. Returns (k, N)."""
        d = ankles[..., 2] - self.model.m.ankle_height
        return -(d * d) * self.inv_2var_st

    def _claims(self, obs: FrameInput, context: _Context, slots, centres=None, radii=None):
        """Per group, the silhouette cells that no shape of the current estimate outside the
        group's own slots slots[g] = (first, stop) explains, optionally within radii[g] px
        of centres[g] (px), as ``Claims``."""
        fg = obs.sil.fg_bits
        out = np.empty((len(slots),) + fg.shape, np.uint64)
        counts = np.empty(len(slots), np.int64)
        for k, (lo, hi) in enumerate(slots):
            cx, cy, r2 = ((0.0, 0.0, -1.0) if centres is None else
                          (centres[k, 0], centres[k, 1], radii[k] ** 2))
            counts[k] = _claimable_cells(fg, context.cells, lo, hi, obs.cell_centres, float(cx),
                                         float(cy), float(r2), out[k])
        return Claims(out, counts)

    def _accel_limbs(self, parts, R, o, obs: FrameInput, dynamics: bool) -> np.ndarray:
        """(4, N) accelerometer log-likelihood of the limbs' segments ``parts`` (4,) with
        frames R (4, N, 3, 3) and origins o (4, N, 3)."""
        if not self.s.use_accel:
            return np.zeros(R.shape[:2])
        return self._accel(parts, R, o, obs, dynamics)

    def _accel(self, parts, R, o, obs: FrameInput, dynamics: bool) -> np.ndarray:
        """(L, N) the accelerometer kernel on segments ``parts`` (L,), R (L, N, 3, 3),
        o (L, N, 3)."""
        m = self.model
        out = np.empty(R.shape[:2])
        _accel_loglik_limbs(R, o, parts, m.mount_p, m.mount_R, self.hist, self.inv_dt2, obs.f,
                            obs.sat, obs.sat_value, obs.valid,
                            self.inv_2var_a if dynamics else self.inv_2var_g, dynamics, out,
                            self._work)
        return out

    def _regions(self, origins: np.ndarray, lengths: np.ndarray, radii: np.ndarray):
        """Pixel discs around the proximal joints origins (4, 3) (world m) that segments
        of ``lengths`` and ``radii`` (4,) m can reach: centres (4, 2) px, radii (4,) px."""
        uv, z = self.geom.project(origins)
        px = self.geom.fx * (lengths + 2 * radii) / np.maximum(z, 0.1)
        return uv, 1.1 * px + 4.0

    # -- one frame --------------------------------------------------------------------------
    def step(self, obs: FrameInput, dynamics: bool | None = None, max_passes: int | None = None,
             mirror: bool = True):
        """Track one frame; returns the (38,) estimate and (9,) per-part confidence.

        Before each pass over the frame (unless ``mirror`` is False), a share of the torso
        hypotheses is turned to its mirror heading (``_mirror_headings``). While the
        torso's best hypothesis fits poorly (log-likelihood below -retry_fit), the frame
        is passed over again, at most
        TrackSettings.n_passes times in all (``max_passes`` overrides it): each pass starts
        from the last one's resampled particles, steps them once more through the
        transition, and carries the limbs (look-ahead, coverage, stance) at the last
        pass's estimate; the last pass's estimate is the frame's."""
        s = self.s
        dyn = s.use_dynamics if dynamics is None else dynamics
        self.inv_2var_g = self._gravity_weights(obs)
        if s.drift > 0:  # the pelvis keeps moving as it did over the last frame
            self.p_torso[:, :3] += s.drift * self.velocity
        ahead = self.pose  # forward kinematics of the previous estimate
        self.passes = 0
        while True:
            cost = self._mirror_headings() if mirror else None
            est, conf = self._pass(obs, dyn, ahead, cost)
            self.passes += 1
            if self.passes >= (max_passes or s.n_passes) or conf[0] >= self.retry_conf:
                break
            ahead = self.model.forward(est)
        self.velocity = est[0:3] - self.state[0:3]
        self.state = est
        self.pose = self.model.forward(est)
        self.hist = np.stack([self.pose.sensor_p, self.hist[0]])
        return est, conf

    def _mirror_headings(self) -> np.ndarray | None:
        """Turn a share (TrackSettings.mirror) of the torso hypotheses, drawn at random, to
        their mirror heading about the line of sight: yaw' = 2 yaw_c - yaw, yaw_c the
        heading that faces the camera from the hypothesis's pelvis, on the branch nearest
        yaw. One camera sees a turn of +a from facing it much like one of -a.

        On every pass a mirrored hypothesis pays
        mirror_jump_cost (1 - exp(-(jump / mirror_cost_deg)^2)) of log-weight, jump =
        2 |yaw - yaw_c|: a hypothesis near facing the camera jumps little and pays little;
        one of a subject who stands turned is not flipped to the other side, which the
        silhouette barely tells apart, unless the evidence outweighs the cost, also on the
        further passes over a frame that fits poorly (docs/method.md).

        Returns the (N,) log-weight each torso hypothesis pays for it, or None (none pays).
        """
        p, k = self.p_torso, int(round(self.s.mirror * self.n))
        if k == 0:
            return None
        i = self.rng.permutation(self.n)[:k]
        c = self.cam_centre
        d = p[i, 3] - np.arctan2(c[1] - p[i, 1], c[0] - p[i, 0])
        d = (d + np.pi) % (2 * np.pi) - np.pi  # the heading off the camera's, [-pi, pi)
        new = p[i, 3] - 2 * d
        p[i, 3] = new + 2 * np.pi * np.round((p[i, 3] - new) / (2 * np.pi))
        cost = self.s.mirror_jump_cost
        if cost == 0:
            return None
        jump = 2 * d / (self.s.mirror_cost_deg * _DEG)
        out = np.zeros(self.n)
        out[i] = cost * -np.expm1(-jump * jump)
        return out

    def _pass(self, obs: FrameInput, dyn: bool, prev_pose, mirror_cost=None):
        """One pass of the three stages over a frame, the limbs carried at ``prev_pose``
        (a BodyModel.forward result), the torso hypotheses paying ``mirror_cost`` (N,)
        (``_mirror_headings``) or nothing; returns the (38,) estimate and (9,)
        confidence."""
        s, g, n, rng = self.s, self.geom, self.n, self.rng
        video = s.use_video and obs.sil is not None
        cover = video and s.use_coverage
        look = s.use_lookahead
        conf = np.zeros(9)
        est = self.state.copy()
        context = _Context(obs.sil, g.pose_shapes(prev_pose)) if cover else None
        legs = self._stance_legs(prev_pose)
        clock = time.perf_counter()
        # -- torso --------------------------------------------------------------------
        X = propagate(self.p_torso, self.sig_torso, *self.lim_torso, rng)
        R, o = g.torso_frames(X)
        ll = np.zeros(n) if mirror_cost is None else -mirror_cost
        if s.use_accel and obs.valid[0]:
            ll += self._acc(0, R, o, obs, dyn)
        if video:
            if look:  # the limbs ride along at their previous joint angles
                seg_R, seg_o, seg_end = g.carried_body(R, o, prev_pose)
                shapes = g.segment_shapes(seg_R, seg_o, seg_end)
                if legs:
                    ankles = seg_end[:, [LOWER_PART[li] for li in legs]].transpose(1, 0, 2)
                    ll += self._stance(ankles).sum(axis=0)
                if s.use_extent and obs.extent is not None:
                    soles = g.soles(seg_R, seg_end)
                    if legs:  # the feet that stand: a lifted one's edge is no floor's
                        soles = soles[:, [li - 2 for li in legs]]
                    ll += extent_loglik(obs.extent, shapes.a[1], shapes.ra[1], soles,
                                        s.sigma_extent_px, s.robust_extent_px,
                                        arms_over(shapes))
            else:
                shapes = g.torso_shapes(R, o)
            claims = None
            if cover:
                claims = self._claims(obs, context, [(0, BODY_SLOTS if look else 3)])
            ll += self._silhouette(shapes, obs, claims)
        xt, b = estimate(X, ll, s.estimator)
        est[0:6] = xt
        conf[0] = np.exp(ll[b])
        self.p_torso = X[resample(ll[None], np.array([rng.random()]))[0]]
        Rt, ot = g.torso_frames(xt[None])
        if cover:
            context.set_slots(slice(0, 3), g.torso_shapes(Rt, ot))
        clock = self._tick("torso", clock)
        # -- upper segments: the four limbs' filters side by side ----------------------
        U = propagate(self.p_upper, self.sig_upper, *self.lim_upper, rng, triples=True)
        R, o, end = g.upper_frames(Rt[0], ot[0], U)
        ll = self._accel_limbs(_UPPER, R, o, obs, dyn)
        if look:  # the lower segments ride along at their previous elbow/knee angles
            Rl, el = g.carried_lower(R, end, prev_pose)
            ll += self._accel_limbs(_LOWER, Rl, end, obs, False)
            if legs:
                ll[legs] += self._stance(el[legs])
        if video:
            if look:
                shapes = g.limbs_shapes(Rl, o, end, el)
                reach = U[:, 0, 5] + self.model.lower_length + 0.15
            else:
                shapes = g.limbs_upper_capsules(o, end)
                reach = U[:, 0, 5]
            claims = None
            if cover:
                first = [shape_index(li, "upper") for li in range(4)]
                c, rad = self._regions(o[:, 0], reach, self.radius_upper)
                claims = self._claims(obs, context, [(f, f + shapes.ra.shape[0])
                                                     for f in first], c, rad)
            ll += self._silhouette(shapes, obs, claims, self.limb_of).reshape(4, n)
        if s.param_prior > 0:  # measurement uncertainty around the initial estimate
            dz = (U[:, :, 3:] - self.params0[:, None]) / (s.param_prior
                                                          * self.params_scale[:, None])
            ll -= 0.5 * _sum3(dz * dz)  # the same sums, without a reduction's overhead
        xu, b = self._upper_estimate(U, ll)
        ang = est[6:26].reshape(4, 5)
        ang[:, :3] = xu[:, :3]
        est[26:38] = xu[:, 3:].reshape(-1)
        conf[_UPPER] = np.exp(ll[_LIMBS, b])
        self.p_upper = U[_LIMBS[:, None], resample(ll, rng.random(4))]
        Ru, ou, eu = (v[:, 0] for v in g.upper_frames(Rt[0], ot[0], xu[:, None]))
        if cover:
            context.set_slots([shape_index(li, "upper") for li in range(4)],
                              g.limbs_upper_capsules(ou[:, None], eu[:, None]).flat())
        clock = self._tick("upper arms and thighs", clock)
        # -- lower segments: the four limbs' filters side by side ----------------------
        V = propagate(self.p_lower, self.sig_lower, *self.lim_lower, rng)
        R, o, end = g.lower_frames(Ru, eu, V)
        ll = self._accel_limbs(_LOWER, R, o, obs, dyn)
        if video:
            shapes = g.limbs_shapes(R, o, o, end, with_upper=False)
            claims = None
            if cover:
                c, rad = self._regions(eu, self.model.lower_length + 0.15, self.radius_lower)
                claims = self._claims(obs, context, [(shape_index(li, "lower"),
                                                      shape_index(li, "extra") + 1)
                                                     for li in range(4)], c, rad)
            ll += self._silhouette(shapes, obs, claims, self.limb_of).reshape(4, n)
        if legs:
            ll[legs] += self._stance(end[legs])
        xl, b = estimate(V, ll, s.estimator)
        ang[:, 3:] = xl
        conf[_LOWER] = np.exp(ll[_LIMBS, b])
        self.p_lower = V[_LIMBS[:, None], resample(ll, rng.random(4))]
        self._tick("forearms and shanks", clock)
        return est, conf

    def _upper_estimate(self, U: np.ndarray, ll: np.ndarray):
        """The four upper filters' estimates (4, 6) and best particles (4,) from particles
        U (4, N, 6) and log-weights ll (4, N). The mean is taken with every particle's
        shoulder or hip angles in the set nearer the best particle's (the same poses,
        body.limits.aligned), then brought back within the limits."""
        if self.s.estimator == "map":
            return estimate(U, ll, "map")
        best = np.argmax(ll, axis=1)
        Ua = U.copy()
        Ua[:, :, :3] = aligned(U[:, :, :3], U[_LIMBS, best, None, :3])
        xu, b = estimate(Ua, ll, "mean")
        lo, hi = self.lim_upper
        xu[:, :3] = nearer_limits(xu[:, :3], np.stack([lo[:, :3], hi[:, :3]], axis=-1))
        return np.clip(xu, lo, hi), b

    def settle(self, obs: FrameInput, iterations: int):
        """Refine the start on one frame of a subject standing still: ``iterations`` steps
        without body motion and without mirror headings (the start's heading comes from the
        silhouette's search, filter.init); the motion history then restarts at the
        result."""
        for _ in range(iterations):
            self.step(obs, dynamics=False, max_passes=1, mirror=False)
            self.velocity[:] = 0.0
        self.hist[:] = self.pose.sensor_p

    def _stance_legs(self, pose) -> list:
        """The legs (limbs 2, 3) whose ankle is the lower one in ``pose`` (both when level
        within 2 cm): their foot stands on the floor."""
        if not self.s.use_stance:
            return []
        up = standing(pose.seg_end[[LOWER_PART[2], LOWER_PART[3]], 2])
        return [2 + k for k in range(2) if up[k]]


_LIMBS = np.arange(4)
#: (1,) int64 each part's index alone, for the limbs' kernels on one filter (Tracker._acc)
_ONE_PART = [np.array([k], np.int64) for k in range(9)]
_UPPER = np.array(UPPER_PART, np.int64)
_LOWER = np.array(LOWER_PART, np.int64)


class Claims(NamedTuple):
    """The silhouette cells each of G groups of hypotheses may claim (``Tracker._claims``)."""

    bits: np.ndarray    #: (G, Hc, NW) uint64 bit rows (likelihoods.silhouette.claim_bits)
    counts: np.ndarray  #: (G,) int64 the cells set in each


class _Context:
    """The body's 15 shapes at the current estimate (the previous frame's, replaced part by
    part as this frame's estimates come in) and the silhouette cells each one covers.

    Args:
        scorer: the frame's SilhouetteScorer. shapes: the 15 slots (order of
            :func:`shape_index`) of one hypothesis.
    """

    def __init__(self, scorer, shapes: Shapes):
        self.scorer = scorer
        #: (15, Hc, NW) uint64 bit rows: the cells each slot covers
        self.cells = scorer.cells(shapes)

    def set_slots(self, slots, shapes: Shapes):
        """Replace slots ``slots`` (a list or slice) by the slots of ``shapes`` (one
        hypothesis), in order."""
        self.cells[slots] = self.scorer.cells(shapes)
