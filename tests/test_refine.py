"""The batch refinement (``track --refine``): its kernel and solver against plain NumPy, the
readings it compares with, and what it does to a trajectory on a simulated session."""

from __future__ import annotations

from dataclasses import replace

import naive
import numpy as np
import pytest

from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.geometry import PartGeometry, arms_over
from taichitrack.filter.init import calibrate_mounting
from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.likelihoods.background import BackgroundModel
from taichitrack.likelihoods.extent import SilhouetteExtent, _edge_misfits, _over_arrays
from taichitrack.likelihoods.observation import SilhouetteObserver, accel_at_video_times
from taichitrack.refine.observations import FrameObs, triangle_readings
from taichitrack.refine.reseed import Reseeder, viterbi2
from taichitrack.refine.residuals import (
    Residuals,
    _cover_distance,
    _cover_distance_threads,
    _outside_distance,
    _outside_distance_threads,
    cover_distance,
    outside_distance,
)
from taichitrack.refine.run import Refined, refine_states, session_readings, windows
from taichitrack.refine.run import refine as refine_with_source
from taichitrack.refine.settings import RefineSettings
from taichitrack.refine.solver import ND, Window, band_solve
from taichitrack.session import Session
from taichitrack.simulate.render import Renderer
from taichitrack.simulate.session import SimOptions, simulate_session

SECONDS = 4


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A 4 s simulated circling session, opened, with what the refinement needs."""
    path = tmp_path_factory.mktemp("refine") / "circling.h5"
    simulate_session(path, motion_name="circling", seed=0,
                     options=SimOptions(seconds=SECONDS), progress=False)
    with Session.open(path) as s:
        model = BodyModel(s.subject)
        geom = PartGeometry(model, s.camera)
        vt = s.video_times
        dt = float(np.median(np.diff(vt)))
        offset, cpg = s.accel_calibration
        acc = accel_at_video_times(vt, s.accel_t_s, s.accel_counts, offset, cpg)
        model.mount_R = calibrate_mounting(model.mount_R, acc.f[:10], acc.valid[:10],
                                           acc.sat[:10])
        observer = SilhouetteObserver(s.camera, BackgroundModel.fit(s.background_frames()))
        masks = [observer.mask(f) for _i, _t, f in s.iter_video_frames()]
        fm, ok = session_readings(s, vt, acc.valid[:, 0], dt)
        truth = s.ground_truth["state"]
        true_joints = s.ground_truth["joints"]
    obs = [FrameObs.from_mask(m, observer) for m in masks]
    return dict(model=model, geom=geom, dt=dt, observer=observer, masks=masks, obs=obs,
                fm=fm, ok=ok, truth=truth, true_joints=true_joints, path=path)


def _window(sim, start, settings=None):
    """The refinement's objective over the whole simulated session, around ``start``."""
    res = Residuals(sim["model"], sim["geom"], settings or RefineSettings(), sim["dt"])
    return Window(res, sim["obs"], sim["fm"], sim["ok"], start)


def _limbs_turned(truth, rng, sd_deg, frames=slice(None)):
    """The truth with every joint angle of ``frames`` turned by sd_deg degrees (sd)."""
    out = truth.copy()
    n = out[frames].shape[0]
    out[frames, 6:ND] += np.radians(rng.normal(0, sd_deg, (n, ND - 6)))
    return out


def _masks(sim):
    """The ``masks`` argument of refine.run.refine: the simulated frames' silhouettes."""
    return lambda frames: [sim["masks"][i] for i in frames]


def _mpjpe_mm(model, states, joints):
    return float(np.linalg.norm(model.joints(states) - joints, axis=-1).mean() * 1000)


# -- kernel and solver ---------------------------------------------------------------------
@pytest.mark.parametrize("kernel", [_cover_distance, _cover_distance_threads])
@pytest.mark.parametrize("n", [7, 40])
def test_cover_distance_matches_its_numpy_twin(kernel, n):
    rng = np.random.default_rng(4)
    p, q = 5, 40
    a = rng.uniform(0, 100, (p, n, 2))
    b = a + rng.normal(0, 20, (p, n, 2))
    b[0, 0] = a[0, 0]  # a disc
    ra = rng.uniform(1, 8, (p, n))
    rb = rng.uniform(1, 8, (p, n))
    ra[2, 3] = -1.0  # behind the camera: left out
    pts = rng.uniform(-10, 110, (q, 2))
    out = np.empty((n, q))
    kernel(a, b, ra, rb, pts, out)
    np.testing.assert_allclose(out, naive.cover_distance(a, b, ra, rb, pts), atol=1e-9)
    assert (out == 0).any() and (out > 0).any()


@pytest.mark.parametrize("kernel", [_outside_distance, _outside_distance_threads])
@pytest.mark.parametrize("n", [6, 40])
def test_outside_distance_matches_its_numpy_twin(kernel, n):
    rng = np.random.default_rng(6)
    p = 4
    a = rng.uniform(-20, 120, (p, n, 2))  # some points fall off the 100 x 80 image
    b = a + rng.normal(0, 25, (p, n, 2))
    b[1, 2] = a[1, 2]  # a disc
    ra, rb = rng.uniform(1, 9, (p, n)), rng.uniform(1, 9, (p, n))
    ra[3, 0] = -1.0
    dist = rng.uniform(0, 30, (80, 100)).astype(np.float32)
    out = np.empty((n, p * 35))
    kernel(a, b, ra, rb, dist, out)
    np.testing.assert_allclose(out, naive.outside_distance(a, b, ra, rb, dist), atol=1e-9)
    assert (out[0, 3 * 35:] == 0).all() and (out > 0).mean() > 0.9


def test_the_distance_dispatchers_give_the_serial_kernels_results():
    """cover_distance and outside_distance run the threaded kernels on batches of
    THREADED_FROM hypotheses and more: bit for bit the serial results."""
    rng = np.random.default_rng(9)
    p, q = 6, 30
    for n in (1, 40):
        a = rng.uniform(0, 100, (p, n, 2))
        b = a + rng.normal(0, 20, (p, n, 2))
        ra, rb = rng.uniform(1, 8, (p, n)), rng.uniform(1, 8, (p, n))
        pts = rng.uniform(0, 100, (q, 2))
        dist = rng.uniform(0, 30, (80, 100)).astype(np.float32)
        for run, serial, x, width in ((cover_distance, _cover_distance, pts, q),
                                      (outside_distance, _outside_distance, dist, p * 35)):
            got, want = np.empty((n, width)), np.empty((n, width))
            run(a, b, ra, rb, x, got)
            serial(a, b, ra, rb, x, want)
            np.testing.assert_array_equal(got, want)


def test_edge_misfits_match_their_numpy_twin():
    rng = np.random.default_rng(7)
    n, w, h = 60, 50, 80
    col_top = rng.uniform(-0.5, h + 0.5, w)
    col_top[:5] = h + 0.5  # empty columns
    col_top[20:23] = -0.5  # cut off at the top
    col_bottom = rng.uniform(50, h - 0.5, w)
    col_bottom[:5] = -0.5
    col_bottom[30:34] = h - 0.5  # cut off at the bottom
    head = np.stack([rng.uniform(-5, w + 5, n), rng.uniform(-10, 40, n)], 1)
    head_r = rng.uniform(2, 9, n)
    left = rng.uniform(-5, w, (n, 2))
    soles = np.stack([rng.uniform(60, 90, (n, 2)), left, left + rng.uniform(0, 9, (n, 2))], 2)
    oa, ob, ora, orb = naive.shapes_over_head(rng, head, col_top)
    out = np.empty((n, 3))
    _edge_misfits(head, head_r, oa, ob, ora, orb, soles, col_top, col_bottom, float(h), out)
    want = naive.edge_misfits(head, head_r, oa, ob, ora, orb, soles, col_top, col_bottom,
                              float(h))
    np.testing.assert_allclose(out, want, atol=1e-12)
    alone = np.empty((n, 3))
    _edge_misfits(head, head_r, *_over_arrays(None, n), soles, col_top, col_bottom,
                  float(h), alone)
    assert (alone[:, 0] != out[:, 0]).any()
    assert (out[:, 0] != 0).any() and (out[:, 1:] != 0).any() and (out[:, 1:] == 0).any()


def test_band_solve_matches_a_dense_solve():
    rng = np.random.default_rng(5)
    for t_n in (1, 2, 5, 8):
        H = rng.normal(0, 1, (t_n, 3, ND, ND))
        dense = np.zeros((t_n * ND, t_n * ND))
        for t in range(t_n):
            for k in range(3):
                if t + k < t_n:
                    blk = H[t, k] if k else H[t, 0] @ H[t, 0].T + 30 * np.eye(ND)
                    H[t, k] = blk
                    dense[t * ND:(t + 1) * ND, (t + k) * ND:(t + k + 1) * ND] = blk
                    dense[(t + k) * ND:(t + k + 1) * ND, t * ND:(t + 1) * ND] = blk.T
        g = rng.normal(0, 1, (t_n, ND))
        want = np.linalg.solve(dense, g.ravel()).reshape(t_n, ND)
        np.testing.assert_allclose(band_solve(H, g), want, atol=1e-9)


def test_windows_tile_the_session():
    for n, size, overlap in ((5, 120, 10), (120, 120, 10), (121, 120, 10), (500, 50, 7)):
        ws = windows(n, size, overlap)
        assert ws[0][2] == 0 and ws[-1][3] == n
        for (_s0, e0, _k0, ke0), (s1, _e1, k1, _ke1) in zip(ws, ws[1:]):
            assert ke0 == k1  # the kept parts tile [0, n)
            assert s1 == k1 - overlap and e0 - ke0 == overlap  # shared frames on both sides
        assert all(e - s <= size and s <= k < ke <= e for s, e, k, ke in ws)


# -- readings ------------------------------------------------------------------------------
def test_triangle_readings_of_a_ramp_and_a_saturated_sample():
    accel_t = np.arange(30) / 30.0
    f = np.zeros((30, 9, 3))
    f[:, :, 0] = 2.0 * accel_t[:, None]  # a ramp: its triangle mean is its middle value
    f[:, :, 2] = 9.8
    sat = np.zeros((30, 9, 3), bool)
    sat[15, 4, 1] = True  # t = 0.5 s, sensor 4
    video_t = np.array([0.2, 0.5, 0.8])
    fm, ok = triangle_readings(video_t, accel_t, f, sat, np.array([True, True, False]), 0.1)
    np.testing.assert_allclose(fm[:2, :, 0], [[0.4] * 9, [1.0] * 9], atol=1e-12)
    np.testing.assert_allclose(fm[:2, :, 2], 9.8, atol=1e-12)
    assert ok[0].all() and not ok[1, 4] and ok[1, [0, 1, 2, 3, 5, 6, 7, 8]].all()
    assert not ok[2].any()  # no readings at that video frame: nothing counts


def test_second_difference_of_the_true_motion_matches_the_readings(sim):
    """Sign of gravity, sensor frames and the triangle weights together: the true
    trajectory's predicted readings lie within the simulator's noise of the recorded
    ones, a trajectory with 1 cm of jitter does not (measured RMS 0.30 and 2.36 m/s^2)."""
    res = Residuals(sim["model"], sim["geom"], RefineSettings(), sim["dt"])
    truth = sim["truth"]
    rng = np.random.default_rng(0)
    jitter = truth.copy()
    jitter[:, :3] += rng.normal(0, 0.01, (truth.shape[0], 3))

    def rms(states):
        p, R = res.sensors(states)
        r = [res.accel(p[t - 1:t + 2, None], R[t:t + 1], sim["fm"][t], sim["ok"][t])
             for t in range(1, states.shape[0] - 1)]
        return float(np.sqrt(np.mean(np.concatenate(r) ** 2)))

    assert rms(truth) < 0.6
    assert rms(jitter) > 2 * rms(truth)


# -- the refinement ------------------------------------------------------------------------
def test_refinement_pulls_a_perturbed_trajectory_back(sim):
    """The truth with every frame's pelvis moved by 3 cm (sd) and every angle turned by
    10 degrees (sd): measured 133.8 mm MPJPE, refined 19.7 mm."""
    model, truth = sim["model"], sim["truth"]
    rng = np.random.default_rng(1)
    start = truth.copy()
    n = truth.shape[0]
    start[:, :3] += rng.normal(0, 0.03, (n, 3))
    start[:, 3:ND] += np.radians(rng.normal(0, 10, (n, ND - 3)))
    before = _mpjpe_mm(model, start, sim["true_joints"])
    out = refine_states(start, _masks(sim), model, sim["geom"], sim["fm"],
                        sim["ok"], sim["observer"], sim["dt"], progress=False)
    after = _mpjpe_mm(model, out, sim["true_joints"])
    np.testing.assert_array_equal(out[:, ND:], start[:, ND:])
    assert after < 30.0 and after < 0.3 * before, (before, after)


def test_each_window_keeps_the_start_that_refines_best(sim):
    """Two starts, one much further off: the result is the refinement of whichever ends
    with the lower cost (one window here), whatever their order, and that is the better
    one; the result never mixes in the other start's subject parameters."""
    model, truth = sim["model"], sim["truth"]
    rng = np.random.default_rng(3)
    n = truth.shape[0]
    near, far = truth.copy(), truth.copy()
    near[:, 6:ND] += np.radians(rng.normal(0, 5, (n, ND - 6)))
    far[:, 6:ND] += np.radians(rng.normal(0, 40, (n, ND - 6)))

    def refine(starts):
        return refine_states(starts, _masks(sim), model, sim["geom"],
                             sim["fm"], sim["ok"], sim["observer"], sim["dt"], progress=False)

    alone = {k: refine(x) for k, x in (("near", near), ("far", far))}
    both = refine([far, near])
    np.testing.assert_array_equal(both, refine([near, far]))
    np.testing.assert_array_equal(both, alone["near"])
    kept = refine_with_source([far, near], _masks(sim), model,
                              sim["geom"], sim["fm"], sim["ok"], sim["observer"], sim["dt"],
                              progress=False).kept
    np.testing.assert_array_equal(kept, np.ones(n, np.int64))  # the near one, every frame
    err = {k: _mpjpe_mm(model, x, sim["true_joints"]) for k, x in alone.items()}
    assert err["near"] < err["far"], err


def test_starts_are_chosen_by_the_data_not_their_own_priors(sim, monkeypatch):
    """Each start's prior is around that start, so the choice between starts leaves it
    out: a refinement that ended at the truth far from its start (a large prior) beats
    one that stayed at its start, 10 degrees off the truth (no prior at all). With the
    prior counted it lost (checked below)."""
    model, truth = sim["model"], sim["truth"]
    far, off = truth.copy(), truth.copy()
    far[:, [9, 10, 14, 15, *range(16, 26)]] += 1.2  # 69 degrees off: a large prior
    off[:, 11:14] += 0.1  # the right shoulder 6 degrees off, smoothly
    ends = {far.tobytes(): truth, off.tobytes(): off}  # start -> where it "refines" to
    monkeypatch.setattr(Window, "refine", lambda self, X: ends[self.start.tobytes()].copy())
    out = refine_states([off, far], _masks(sim), model, sim["geom"],
                        sim["fm"], sim["ok"], sim["observer"], sim["dt"], progress=False)
    np.testing.assert_array_equal(out, truth)
    win_far, win_off = _window(sim, far), _window(sim, off)
    sigma = RefineSettings().sigmas_px[-1]
    assert win_far.cost(truth, sigma) > win_off.cost(off, sigma)  # the prior would mislead
    prior = sum(float((win_far.res.prior(truth[t:t + 1], far[t]) ** 2).sum())
                for t in range(truth.shape[0]))
    assert win_far.cost(truth, sigma, prior=False) == pytest.approx(
        win_far.cost(truth, sigma) - prior, rel=1e-12)


def test_with_starts_each_frame_reports_the_filter_run_its_window_kept(sim, monkeypatch):
    """--starts: a frame's confidence and passes are those of the filter run whose
    refinement its window kept (a stand-in refinement keeps run 1 for the first 5 frames
    and run 0 after), not the first run's throughout."""
    from taichitrack.filter import run as filter_run

    def stand_in(session, starts, *args, **kwargs):
        kept = np.where(np.arange(starts[0].shape[0]) < 5, 1, 0)
        return Refined(starts[0], kept, np.ones(kept.size, bool))

    settings = TrackSettings(particles=20, seed=0, refine="off")
    with Session.open(sim["path"]) as s:
        runs = [track_session(s, replace(settings, seed=k), progress=False, max_frames=12)
                for k in (0, 1)]
        monkeypatch.setattr(filter_run, "_refine", stand_in)
        out = track_session(s, replace(settings, refine="all", starts=2), progress=False,
                            max_frames=12)
    assert not np.array_equal(runs[0].confidence[:5], runs[1].confidence[:5])
    for field in ("confidence", "passes"):
        got, want = getattr(out, field), [getattr(r, field) for r in runs]
        np.testing.assert_array_equal(got[:5], want[1][:5])
        np.testing.assert_array_equal(got[5:], want[0][5:])


def test_a_better_fit_costs_less(sim):
    """The objective ranks the truth far above a trajectory with its limbs turned by 10
    degrees (sd) in every frame (measured 265 against 157516)."""
    truth = sim["truth"]
    start = _limbs_turned(truth, np.random.default_rng(2), 10)
    win = _window(sim, start)
    sigma = RefineSettings().sigmas_px[-1]
    assert win.cost(truth, sigma) < 0.1 * win.cost(start, sigma)


def test_block_moves_skip_only_frames_that_would_try_the_same_again(sim):
    """The block moves pass over a frame whose frames t - 2 .. t + 2 did not change since
    it was last tried: the trajectory is the same, value for value, as trying every frame
    in every sweep, from a start whose limbs are off by 15 degrees (sd) everywhere (the
    moves change most frames in every sweep) or in 5 frames; where less changes, fewer
    frames are tried (measured 108 against 164 and 163 against 164)."""
    rng = np.random.default_rng(5)
    start = _limbs_turned(sim["truth"], rng, 15)
    _same_moves_either_way(_window(sim, start), start)
    start = _limbs_turned(sim["truth"], rng, 15, slice(10, 15))
    n_fast, n_plain = _same_moves_either_way(_window(sim, start), start)
    assert n_fast < 0.75 * n_plain, (n_fast, n_plain)


def _same_moves_either_way(win, start):
    """Block moves from start with and without skipping frames: the same result, and not
    the start; returns how many frames each tried."""
    tried = []
    local_cost = win.local_cost
    win.local_cost = lambda *args: tried.append(args[1]) or local_cost(*args)
    fast = win.hop(start, 4, 4.0)
    n_fast = len(tried)
    plain = win.hop(start, 4, 4.0, every_frame=True)
    np.testing.assert_array_equal(fast, plain)
    assert not np.array_equal(fast, start)
    return n_fast, len(tried) - n_fast


def test_settings_refuse_what_cannot_run():
    from taichitrack.filter.settings import TrackSettings

    with pytest.raises(ValueError, match="starts"):
        TrackSettings(starts=2)  # more than one start without refining
    with pytest.raises(ValueError, match="starts"):
        TrackSettings(refine="all", starts=0)
    with pytest.raises(ValueError, match="camera"):
        TrackSettings(refine="all", use_video=False)
    with pytest.raises(ValueError, match="camera"):
        TrackSettings(refine="poor", use_video=False)
    with pytest.raises(ValueError, match="starts"):
        TrackSettings(refine="poor", starts=2)  # the starts compete in every window
    with pytest.raises(ValueError, match="refine must be"):
        TrackSettings(refine=True)
    for bad in ({"sigmas_px": ()}, {"sigmas_px": (4.0, 0.0)}, {"iterations": -1},
                {"window": 20, "overlap": 10}, {"sigma_accel": 0.0}, {"step": float("nan")},
                {"reseed_keep": 0}, {"reseed_uniform": 0}, {"reseed_margin": -1},
                {"reseed_rounds": 0}, {"reseed_fit": 0.0}, {"reseed_accel": -0.1},
                {"reseed_accel": 1.5}, {"reseed_accel": float("nan")}, {"poor_step": 0},
                {"poor_fit": 0.0}):
        with pytest.raises(ValueError):
            RefineSettings(**bad)
    assert TrackSettings(refine="all", starts=3).starts == 3


def test_which_windows_a_method_refines():
    from taichitrack.filter.settings import TrackSettings

    assert TrackSettings().refine_windows == "poor"  # taichitrack's method, by default
    assert TrackSettings(use_accel=False).refine_windows == "poor"
    assert TrackSettings(method="paper").refine_windows == "off"  # as published
    assert TrackSettings(use_video=False).refine_windows == "off"  # nothing to refine with
    for mode in ("all", "poor", "off"):
        assert TrackSettings(refine=mode).refine_windows == mode
    assert TrackSettings(method="paper", refine="all").refine_windows == "all"


def test_the_fit_test_scales_with_the_image_width():
    """fitted_well's threshold is for 320 px wide images: the same sums (squared px) on a
    640 px wide image are a misfit half the size in the scene, a quarter of the sum."""
    from types import SimpleNamespace

    from taichitrack.refine.run import fitted_well

    def res(width, sums):
        it = iter(sums)
        return SimpleNamespace(geom=SimpleNamespace(cam=SimpleNamespace(width=width)),
                               s=RefineSettings(), silhouette_cost=lambda o, x, sg: next(it))

    def fits(width, top):  # ten frames, the 90th percentile of their sums is ``top``
        return fitted_well(res(width, [1.0] * 8 + [top, top]), [None] * 10,
                           np.zeros((10, 38)), 4.0)

    assert fits(320, 85.0) and not fits(320, 300.0)  # poor_fit 85
    assert fits(640, 300.0) and not fits(640, 400.0)  # 75 and 100 at 320 px


def test_only_the_windows_the_start_fits_poorly_are_refined(sim):
    """poorly_fit_only, windows of 20 frames over the 41: [0, 20) kept [0, 16), [12, 32)
    kept [16, 28), [24, 41) kept [28, 41). The truth fits its silhouettes (the 90th percentile
    of its frames' silhouette sums, every third frame, measured at 3.4 / 5.8 / 5.1 in
    the three windows, against poor_fit 85): it comes back bit for bit, no frame
    refined. Turned 40 degrees (sd) in every angle from frame 20 on (3.4 / 2107 / 3147),
    only the windows that hold such frames are refined, and the error falls."""
    model, truth = sim["model"], sim["truth"]
    n = truth.shape[0]
    far = _limbs_turned(truth, np.random.default_rng(3), 40.0, slice(20, None))
    s = RefineSettings(window=20, overlap=4)

    asked = []  # every frame index the refinement asks a silhouette for

    def masks(frames):
        asked.extend(frames)
        return _masks(sim)(frames)

    def run(start):
        return refine_with_source(start, masks, model, sim["geom"], sim["fm"],
                                  sim["ok"], sim["observer"], sim["dt"], s, progress=False,
                                  poorly_fit_only=True)

    kept = run(truth)
    np.testing.assert_array_equal(kept.states, truth)
    assert not kept.refined.any()
    # every third frame of each window, those of the overlaps (12, 15, 18; 24, 27, 30)
    # observed once
    assert n == 41 and len(asked) == len(set(asked)) == 7 + 4 + 3
    asked.clear()
    some = run(far)
    # the first window's 7 frames, then every frame of the two refined windows, each frame
    # once: neither the frames the test observed nor the windows' overlap observed again
    assert len(asked) == len(set(asked)) == 7 + 29 - 3
    np.testing.assert_array_equal(some.refined, np.arange(n) >= 16)
    np.testing.assert_array_equal(some.states[:16], far[:16])
    before, after = (_mpjpe_mm(model, x[20:], sim["true_joints"][20:])
                     for x in (far, some.states))
    assert after < 0.5 * before, (before, after)


# -- reseeding -----------------------------------------------------------------------------
def _brute_force(U, A):
    """The exhaustive twin of viterbi2: every choice sequence, lowest cost (first wins)."""
    import itertools

    t_n, k_n = U.shape
    best = None
    for c in itertools.product(range(k_n), repeat=t_n):
        cost = sum(U[t, c[t]] for t in range(t_n))
        cost += sum(A[t, c[t - 1], c[t], c[t + 1]] for t in range(1, t_n - 1))
        if best is None or cost < best[0]:
            best = (cost, c)
    return np.array(best[1])


@pytest.mark.parametrize("t_n, k_n, seed", [(1, 3, 0), (2, 3, 1), (5, 3, 2), (6, 4, 3)])
def test_viterbi2_finds_the_exhaustive_optimum(t_n, k_n, seed):
    rng = np.random.default_rng(seed)
    U = rng.uniform(0, 10, (t_n, k_n))
    U[min(1, t_n - 1), k_n - 1] = np.inf  # a frame with a candidate fewer
    A = rng.uniform(0, 10, (t_n, k_n, k_n, k_n))
    np.testing.assert_array_equal(viterbi2(U, A), _brute_force(U, A))


def test_viterbi2_keeps_the_current_state_on_a_tie():
    U = np.zeros((4, 3))
    A = np.zeros((4, 3, 3, 3))
    np.testing.assert_array_equal(viterbi2(U, A), np.zeros(4, np.int64))


def _lost_arm(truth):
    """The truth with the right arm swung to another pose over frames 10-29 (shoulder
    abduction and flexion +60 degrees, elbow bent 60 more), as a filter that lost it
    would leave it."""
    lost = truth.copy()
    lost[10:30, 11:16] += np.radians([60.0, 60.0, 0.0, 60.0, 0.0])  # the right arm
    return lost


def test_reseeding_finds_a_lost_arm(sim):
    """The lost arm of ``_lost_arm``. Measured: the wrist 741 mm off there before, 142 mm
    after one reseeding and 95 mm after the block moves and Levenberg-Marquardt that
    follow it in Window.refine (346 mm with those steps alone); the window's cost 91308
    before, 140421 just after the choice (made frame by frame: the motion term is not in
    it), 837 after those steps (2728 with them alone; the truth's: 510). Reseeding the
    truth itself changes nothing (its silhouette fits: no frame is searched)."""
    model, truth = sim["model"], sim["truth"]
    sigma = RefineSettings().sigmas_px[-1]
    win = _window(sim, truth)
    lost = win.clip(_lost_arm(truth))
    out = Reseeder(win, np.random.default_rng(0)).run(lost, sigma)

    def wrist_mm(X):
        return np.linalg.norm(model.joints(X)[10:30, 8] - sim["true_joints"][10:30, 8],
                              axis=-1).mean() * 1000

    assert wrist_mm(lost) > 500 and wrist_mm(out) < 0.4 * wrist_mm(lost), (
        wrist_mm(lost), wrist_mm(out))
    s = win.res.s
    fitted = win.levenberg_marquardt(win.hop(out, s.hop_sweeps, sigma), s.iterations, sigma)
    assert wrist_mm(fitted) < 0.2 * wrist_mm(lost)
    assert win.cost(fitted, sigma) < 0.02 * win.cost(lost, sigma)
    np.testing.assert_array_equal(Reseeder(win, np.random.default_rng(0)).run(truth, sigma),
                                  truth)


def test_the_choice_weighs_the_accelerometers_as_reseed_accel_says(sim):
    """The right arm of ``_lost_arm`` reseeded from the same draws. At reseed_accel 1 the
    choice is on the exact objective: the window's cost does not rise. At 0 every frame
    takes the candidate whose own silhouette residuals and prior cost least, so no frame's
    costs more than the one the accelerometers chose (and some frames choose otherwise:
    the accelerometers did count at 1)."""
    truth = sim["truth"]
    sigma = RefineSettings().sigmas_px[-1]
    out = {}
    for w in (0.0, 1.0):
        win = _window(sim, truth, RefineSettings(reseed_accel=w))
        lost = win.clip(_lost_arm(truth))
        out[w] = Reseeder(win, np.random.default_rng(0)).limb(lost, 1, sigma)
    assert win.cost(out[1.0], sigma) <= win.cost(lost, sigma)

    def own(X):  # (T,) each frame's silhouette residuals and prior
        return np.array([(win.res.frame(win.obs[t], X[t:t + 1], sigma) ** 2).sum()
                         + (win.res.prior(X[t:t + 1], win.start[t]) ** 2).sum()
                         for t in range(X.shape[0])])

    assert (own(out[0.0]) <= own(out[1.0]) + 1e-9).all()
    assert not np.array_equal(out[0.0], out[1.0])


def test_rounds_of_reseeding_draw_afresh_and_never_raise_the_cost(sim, monkeypatch):
    """Window.refine reseeds reseed_rounds times, round k with the draws of seed k; from
    the lost arm above (few candidates, to keep it quick), three rounds end no costlier
    than one at reseed_accel 1, where every choice is on the exact objective (measured
    2124 both: here the first round finds the arm)."""
    from taichitrack.refine import solver

    truth = sim["truth"]
    seeds = []

    class Recording(Reseeder):
        def __init__(self, win, rng):
            seeds.append(rng.bit_generator.seed_seq.entropy)
            super().__init__(win, rng)

    monkeypatch.setattr(solver, "Reseeder", Recording)
    lost = _lost_arm(truth)
    costs = {}
    for rounds in (1, 3):
        s = RefineSettings(reseed_rounds=rounds, reseed_uniform=8, reseed_local=8,
                           reseed_accel=1.0)
        win = _window(sim, truth, s)
        costs[rounds] = win.cost(win.refine(win.clip(lost)), s.sigmas_px[-1])
    assert seeds == [0, 0, 1, 2]
    assert costs[3] <= costs[1], costs


def test_reseeding_searches_only_around_frames_the_silhouette_does_not_fit(sim):
    """A frame is searched when its silhouette residuals sum to more than reseed_fit, and
    so are reseed_margin frames either side; the truth's frames fit (none searched). A
    second call sums only the frames whose state changed (here one), and answers as a
    fresh reseeder does."""
    truth = sim["truth"]
    settings = RefineSettings()
    win = _window(sim, truth, settings)
    res = win.res
    lost = truth.copy()
    lost[20, 11:16] += np.radians([60.0, 60.0, 0.0, 60.0, 0.0])
    rs = Reseeder(win, np.random.default_rng(0))
    sigma = settings.sigmas_px[-1]
    assert not rs.poorly_fit(truth, sigma).any()
    m = settings.reseed_margin
    summed = []
    silhouette = res.silhouette
    res.silhouette = lambda o, x, sd: summed.append(1) or silhouette(o, x, sd)
    np.testing.assert_array_equal(np.flatnonzero(rs.poorly_fit(lost, sigma)),
                                  np.arange(20 - m, 21 + m))
    assert len(summed) == 1
    fresh = Reseeder(win, np.random.default_rng(0))
    np.testing.assert_array_equal(fresh.poorly_fit(lost, sigma), rs.poorly_fit(lost, sigma))


def test_the_refinement_scores_the_standing_feet_alone(sim):
    """A foot lifted 10 cm is 5 px or more above the silhouette's lower edge under it: the
    refinement's extent leaves it out (its residual 0), as the filter does, and scores
    the standing foot as before."""
    model, geom, obs = sim["model"], sim["geom"], sim["obs"][0]
    res = Residuals(model, geom, RefineSettings(), sim["dt"])
    seg_R, seg_o, seg_end = model.segments(sim["truth"][:1])
    sh = geom.segment_shapes(seg_R, seg_o, seg_end)
    both = res._extent(obs, sh, seg_R, seg_end)
    lifted = seg_end.copy()
    lifted[:, 7, 2] += 0.10  # the left shank's end, the ankle
    one = res._extent(obs, sh, seg_R, lifted)
    assert one[0, 1] == 0.0 and one[0, 2] == both[0, 2] and one[0, 0] == both[0, 0]
    d = np.empty((1, 3))
    _edge_misfits(np.ascontiguousarray(sh.a[1]), np.ascontiguousarray(sh.rb[1]),
                  *arms_over(sh), geom.soles(seg_R, lifted), obs.extent.col_top,
                  obs.extent.col_bottom, float(obs.extent.height), d)
    assert d[0, 1] < -5.0


def test_the_refinement_leaves_out_the_head_columns_its_own_hand_reaches_over():
    """The left hand raised in front of the head (rendered): in the refinement's residuals
    the head's top is read beside the hand, as for hands at the sides (0.58 px, the
    renderer's boundary pixels); the same kernel without the arms reads the hand's top,
    5 px higher."""
    cam = look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95))
    model = BodyModel(Subject())
    geom = PartGeometry(model, cam)
    x = model.reference_state(0.0, 0.0, 0.0)
    x[6], x[9] = np.radians(-150.0), np.radians(90.0)  # left shoulder and elbow
    mask = Renderer(model, cam).model_mask(x, include_extras=True)
    obs = FrameObs(np.zeros(mask.shape, np.float32), np.zeros((0, 2)),
                   SilhouetteExtent(mask))
    res = Residuals(model, geom, RefineSettings(), 0.1)
    seg_R, seg_o, seg_end = model.segments(x[None])
    sh = geom.segment_shapes(seg_R, seg_o, seg_end)
    head = res._extent(obs, sh, seg_R, seg_end)[0, 0] * res.s.sigma_extent_px
    assert 0.3 < head < 1.0
    d = np.empty((1, 3))
    _edge_misfits(np.ascontiguousarray(sh.a[1]), np.ascontiguousarray(sh.rb[1]),
                  *_over_arrays(None, 1),
                  geom.soles(seg_R, seg_end), obs.extent.col_top, obs.extent.col_bottom,
                  float(obs.extent.height), d)
    assert d[0, 0] > 5.0
