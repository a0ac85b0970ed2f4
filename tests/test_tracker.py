"""The tracker: its weighting of the accelerometers, the torso drift, the stance foot,
the passes over a frame, the arms it gives the extent term."""

import numpy as np
import pytest

import taichitrack.filter.tracker as tracker_module
from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.geometry import PartGeometry
from taichitrack.filter.settings import TrackSettings
from taichitrack.filter.tracker import FrameInput, Tracker
from taichitrack.likelihoods.accel import G
from taichitrack.likelihoods.background import BackgroundModel
from taichitrack.likelihoods.extent import SilhouetteExtent, extent_loglik
from taichitrack.likelihoods.observation import SilhouetteObserver
from taichitrack.likelihoods.silhouette import SilhouetteScorer
from taichitrack.simulate.render import Renderer


def _tracker(particles=10, **kw):
    model = BodyModel(Subject())
    geom = PartGeometry(model, look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95)))
    return Tracker(model, geom, TrackSettings(particles=particles, **kw), 0.1)


def _obs(f):
    return FrameInput(None, None, f, np.zeros((9, 3), np.int8), np.zeros((9, 3)),
                      np.ones(9, bool))


def test_a_reading_that_is_not_gravity_alone_counts_less():
    f = np.tile([0.0, 0.0, G], (9, 1))
    f[3] *= 2.0  # a forearm accelerating at 1 g on top of gravity
    f[5] = [0.3 * G, 0.0, 0.0]  # a thigh in free fall, nearly
    t = _tracker(sigma_accel=0.4, accel_robust=0.5)
    w = t._gravity_weights(_obs(f))
    np.testing.assert_allclose(w[[0, 1, 2, 4, 6, 7, 8]], 0.5 / 0.4**2)
    np.testing.assert_allclose(w[3], 0.5 / (0.4**2 + (0.5 * G) ** 2))
    np.testing.assert_allclose(w[5], 0.5 / (0.4**2 + (0.5 * 0.7 * G) ** 2))
    # with eq 14 (the body's acceleration modelled), or switched off: sigma_accel alone
    np.testing.assert_allclose(t.inv_2var_a, 0.5 / 0.4**2)
    off = _tracker(sigma_accel=0.4, accel_robust=0.0)
    np.testing.assert_allclose(off._gravity_weights(_obs(f)), 0.5 / 0.4**2)


def test_the_papers_method_trusts_every_reading():
    assert TrackSettings().robust_accel == 0.5
    assert TrackSettings(method="paper").robust_accel == 0.0
    assert TrackSettings(method="paper", accel_robust=1.0).robust_accel == 1.0


def _gravity_frame(model):
    """Readings of a subject standing still in the reference pose (gravity alone)."""
    pose = model.forward(model.reference_state())
    return _obs(np.einsum("sji,j->si", pose.sensor_R, [0.0, 0.0, G]))


def test_the_torso_drifts_on_with_the_last_frames_motion():
    """The pelvis keeps 0.7 of its last displacement (default method), none for the paper's
    method; settling on the first frame starts from rest. The accelerometers see no
    translation, so with the random walk switched off the estimate moves by the drift."""
    for method, share in (("default", 0.7), ("paper", 0.0)):
        t = _tracker(method=method, use_video=False, noise_torso_pos_m=0.0,
                     noise_torso_rot_deg=0.0)
        x0 = t.model.reference_state()
        t.start(x0)
        obs = _gravity_frame(t.model)
        t.settle(obs, 2)
        assert (t.velocity == 0).all()
        start = t.state[:3].copy()
        t.velocity = np.array([0.05, -0.02, 0.0])
        est, _ = t.step(obs)
        np.testing.assert_allclose(est[:3] - start, share * np.array([0.05, -0.02, 0.0]),
                                   atol=1e-12)
        np.testing.assert_allclose(t.velocity, est[:3] - start, atol=1e-12)
    assert TrackSettings(torso_drift=0.3).drift == 0.3
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match="torso_drift"):
            TrackSettings(torso_drift=bad)


def test_the_stance_foot_stands_on_the_floor_without_an_anchor():
    t = _tracker()
    t.start(t.model.reference_state())
    h = t.model.m.ankle_height
    ankles = np.array([[[0.0, 0.0, h], [0.5, 0.3, h], [0.0, 0.0, h + 0.03]]])
    ll = t._stance(ankles)
    assert ll[0, 0] == ll[0, 1] == 0.0  # anywhere on the floor
    np.testing.assert_allclose(ll[0, 2], -(0.03**2) / (2 * 0.015**2))
    assert t._stance_legs(t.pose) == [2, 3]  # both feet level in the reference pose
    assert _tracker(stance=False)._stance_legs(t.pose) == []


def test_a_frame_the_torso_does_not_fit_is_passed_over_again():
    """A subject leaning forward by 40 degrees, tracked from upright with the
    accelerometers alone: one random-walk step (2.5 degrees sd) gets a fifth of the way,
    the torso fits poorly, and each further pass steps on from the last; a still subject
    that the estimate already fits is passed over once."""
    lean = _tracker().model.reference_state()
    lean[4] = np.radians(40.0)
    errors = {}
    for most in (1, 5):
        t = _tracker(particles=200, use_video=False, passes=most)
        t.start(t.model.reference_state())
        pose = t.model.forward(lean)
        est, conf = t.step(_obs(np.einsum("sji,j->si", pose.sensor_R, [0.0, 0.0, G])))
        errors[most] = abs(est[4] - lean[4])
        assert t.passes == most  # each pass still short of the lean (best log-lik. < -0.6)
        assert conf[0] < t.retry_conf
    assert errors[1] > np.radians(25.0)
    assert errors[5] < 0.2 * errors[1]
    t = _tracker(use_video=False)
    t.start(t.model.reference_state())
    t.step(_gravity_frame(t.model))
    assert t.passes == 1


def test_the_papers_method_passes_over_a_frame_once():
    assert TrackSettings().n_passes == 5
    assert TrackSettings(method="paper").n_passes == 1
    assert TrackSettings(method="paper", passes=3).n_passes == 3
    with pytest.raises(ValueError, match="passes"):
        TrackSettings(passes=0)


def test_the_shadow_threshold_makes_the_background_settings():
    from taichitrack.likelihoods.background import BackgroundSettings

    assert TrackSettings().background() == BackgroundSettings()
    assert TrackSettings(shadow_threshold=0.5).background() == BackgroundSettings(
        dark_threshold=0.5)
    for bad in (0.0, 1.0, -0.2, 1.5):
        with pytest.raises(ValueError, match="shadow_threshold"):
            TrackSettings(shadow_threshold=bad)


def test_a_further_pass_tries_the_mirror_heading():
    """A torso turned by +a from facing the camera is also tried at -a, on the branch of
    the angle nearest its own (no 2 pi jumps for the weighted mean)."""
    t = _tracker(particles=4, mirror_share=1.0)
    t.start(t.model.reference_state())
    c = t.geom.cam.center_world  # (3.3, 0, 1.15): facing it is a heading of 0 from x = 0
    t.p_torso[:, :3] = [0.0, 0.0, 0.9]
    t.p_torso[:, 3] = [0.3, -0.5, 2 * np.pi + 0.3, 0.0]
    t._mirror_headings()
    np.testing.assert_allclose(t.p_torso[:, 3], [-0.3, 0.5, 2 * np.pi - 0.3, 0.0],
                               atol=1e-12)
    # seen from behind the camera's side of the body: facing it is a heading of pi
    t.p_torso[:, :3] = [2 * c[0], 0.0, 0.9]
    t.p_torso[:, 3] = [np.pi - 0.1, 0.2, -np.pi + 0.1, np.pi]
    t._mirror_headings()
    np.testing.assert_allclose(t.p_torso[:, 3], [np.pi + 0.1, -0.2, -np.pi - 0.1, np.pi],
                               atol=1e-12)
    half = _tracker(particles=10, mirror_share=0.5)
    half.start(half.model.reference_state())
    before = half.p_torso.copy()
    half._mirror_headings()
    assert (half.p_torso[:, 3] != before[:, 3]).sum() == 5
    assert (half.p_torso[:, [0, 1, 2, 4, 5]] == before[:, [0, 1, 2, 4, 5]]).all()
    assert TrackSettings().mirror == 0.1 and TrackSettings(method="paper").mirror == 0.0
    with pytest.raises(ValueError, match="mirror_share"):
        TrackSettings(mirror_share=1.5)


def test_a_big_mirror_jump_pays_on_every_pass():
    """A hypothesis facing the camera mirrors onto itself and pays nothing, one 5 degrees
    off jumps 10 degrees and pays 3.5 (1 - exp(-(10 / 15)^2)), a subject turned by 35
    degrees mirrored to -35 pays nearly the whole 3.5 nats; further passes over the frame
    (a poor fit) pay the same for their jumps. The paper's method mirrors none, so pays
    none."""
    t = _tracker(particles=3, mirror_share=1.0)
    t.start(t.model.reference_state())
    t.p_torso[:, :3] = [0.0, 0.0, 0.9]  # facing the camera is a heading of 0 from here
    t.p_torso[:, 3] = np.radians([0.0, 5.0, 35.0])
    cost = t._mirror_headings()
    np.testing.assert_allclose(t.p_torso[:, 3], np.radians([0.0, -5.0, -35.0]), atol=1e-12)
    jump = np.array([0.0, 10.0, 70.0]) / 15.0
    np.testing.assert_allclose(cost, 3.5 * (1 - np.exp(-jump**2)), rtol=1e-9)
    assert cost[0] == 0.0 and cost[2] > 0.999 * 3.5
    t.passes = 1  # a further pass: the hypotheses jump back, and pay as much
    again = t._mirror_headings()
    np.testing.assert_allclose(t.p_torso[:, 3], np.radians([0.0, 5.0, 35.0]), atol=1e-12)
    np.testing.assert_allclose(again, cost, rtol=1e-9)
    assert TrackSettings().mirror_jump_cost == 3.5
    assert TrackSettings(method="paper").mirror_jump_cost == 0.0
    with pytest.raises(ValueError, match="mirror_cost_deg"):
        TrackSettings(mirror_cost_deg=0.0)


def test_the_mirror_cost_is_paid_in_the_torso_stage_and_settling_mirrors_none():
    """Every hypothesis mirrored from a heading 35 degrees off the camera's: the torso's
    best log-likelihood is the accelerometers' less the cost. Settling on the first frame
    keeps every heading where it was."""
    def torso_conf(cost):
        t = _tracker(particles=50, use_video=False, mirror_share=1.0, mirror_cost=cost,
                     passes=1)
        start = t.model.reference_state(0.0, 0.0, np.radians(35.0))
        t.start(start)
        t.step(_gravity_frame(t.model))
        return t.step(_gravity_frame(t.model))[1][0]
    np.testing.assert_allclose(torso_conf(3.5) / torso_conf(0.0),
                               np.exp(-3.5 * (1 - np.exp(-(70 / 15) ** 2))), rtol=0.02)
    t = _tracker(particles=50, use_video=False, mirror_share=1.0)
    t.start(t.model.reference_state(0.0, 0.0, np.radians(35.0)), spread=0.0)
    t.settle(_gravity_frame(t.model), 3)  # mirroring all three times would end at -35
    assert np.all(np.abs(t.p_torso[:, 3] - np.radians(35.0)) < np.radians(25.0))


def test_mounting_calibration_recovers_a_sensor_tilted_on_its_segment():
    """A sensor strapped 6 degrees off: from the readings of the reference hold (segment z
    straight up) the calibration recovers where its segment's up points in the sensor's
    frame; the turn about the vertical it cannot see is all that remains."""
    from taichitrack.filter.init import _rotation_between, calibrate_mounting
    from taichitrack.simulate.sensors import random_rotation

    rng = np.random.default_rng(3)
    nominal = np.stack([random_rotation(rng.uniform(0, np.pi), rng) for _ in range(9)])
    true = np.stack([m @ random_rotation(np.radians(6.0), rng) for m in nominal])
    up = np.array([0.0, 0.0, 1.0])
    f = np.einsum("sji,j->si", true, up * 9.80665)[None] + rng.normal(0, 0.04, (10, 9, 3))
    valid, sat = np.ones((10, 9), bool), np.zeros((10, 9, 3), np.int8)
    fixed = calibrate_mounting(nominal, f, valid, sat)
    for s in range(9):
        before = np.degrees(np.arccos(np.clip((nominal[s].T @ up) @ (true[s].T @ up), -1, 1)))
        after = np.degrees(np.arccos(np.clip((fixed[s].T @ up) @ (true[s].T @ up), -1, 1)))
        assert before > 1.0 and after < 0.5, (s, before, after)
        # what is left is a turn about the segment's vertical only
        left = fixed[s] @ true[s].T  # segment frame -> segment frame
        assert np.allclose(left @ up, up, atol=0.01)
        assert np.allclose(fixed[s].T @ fixed[s], np.eye(3), atol=1e-9)
    # a sensor without usable readings, or one reading far from 1 g, keeps its mounting
    valid[:, 2] = False
    sat[:, 4, 1] = 1
    f[:, 6] *= 1.5
    fixed = calibrate_mounting(nominal, f, valid, sat)
    for s in (2, 4, 6):
        assert np.array_equal(fixed[s], nominal[s])
    a, b = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    assert np.allclose(_rotation_between(a, b) @ a, b)
    assert np.allclose(_rotation_between(a, a), np.eye(3))


def _rendered_frame(t: Tracker, x: np.ndarray) -> FrameInput:
    """The frame of the (38,) state x rendered by t's camera on a grey background, its
    accelerometers reading gravity alone."""
    cam = t.geom.cam
    mask = Renderer(t.model, cam).model_mask(x, include_extras=True)
    grey = np.full((cam.height, cam.width, 3), 128, np.uint8)
    observer = SilhouetteObserver(cam, BackgroundModel.fit([grey, grey]))
    sil = SilhouetteScorer(*observer.scorer_inputs(mask), observer.cell,
                           t.s.row_step(cam.height), t.s.use_censor)
    f = np.einsum("sji,j->si", t.model.forward(x).sensor_R, [0.0, 0.0, G])
    return FrameInput(sil, observer.cell_centres, f, np.zeros((9, 3), np.int8),
                      np.zeros((9, 3)), np.ones(9, bool), SilhouetteExtent(mask))


def test_the_torso_stage_reads_the_head_beside_the_hand_it_carries(monkeypatch):
    """The left hand raised in front of the head (rendered): the torso stage gives the
    extent term the arms its hypotheses carry (each one's hand over its head), which
    leaves the hand's columns out of the head's window: the head's top is read beside
    the hand (0.58 px off, the renderer's boundary pixels), not at the hand's (5.58)."""
    t = _tracker(particles=50, noise_torso_pos_m=0.0, noise_torso_rot_deg=0.0)
    x = t.model.reference_state(0.0, 0.0, 0.0)
    x[6], x[9] = np.radians(-150.0), np.radians(90.0)  # left shoulder and elbow
    fi = _rendered_frame(t, x)
    calls = []

    def spy(obs, head, head_r, soles, sigma, robust, over=None):
        calls.append((head, head_r, soles, over))
        return extent_loglik(obs, head, head_r, soles, sigma, robust, over)

    monkeypatch.setattr(tracker_module, "extent_loglik", spy)
    t.start(x, spread=0.0)  # every torso hypothesis at the true pose
    t.step(fi, max_passes=1)
    assert len(calls) == 1
    head, head_r, soles, over = calls[0]
    assert over is not None and over[0].shape == (6, 50, 2)
    a, b, ra, rb = over
    hand_top = np.minimum(a[2, :, 1] - ra[2], b[2, :, 1] - rb[2])  # the left hand's slot
    assert (hand_top < head[:, 1] - head_r).all()
    no_feet = np.empty((50, 0, 3))  # the head's term alone
    with_arms = extent_loglik(fi.extent, head, head_r, no_feet, 2.0, 4.0, over)
    without = extent_loglik(fi.extent, head, head_r, no_feet, 2.0, 4.0)
    cauchy = 16.0 * np.log1p(np.array([0.58, 5.58]) ** 2 / 16.0) / (2 * 2.0**2)
    np.testing.assert_allclose(with_arms, -cauchy[0], atol=0.02)  # 0.58 px, as without
    np.testing.assert_allclose(without, -cauchy[1], atol=0.02)  # a hand over the head


def test_the_claims_and_the_coverage_term_of_each_group():
    """The cells each group may claim (``Tracker._claims``: silhouette cells that no slot
    of the estimate outside the group's own covers, optionally within its reach) against
    the naive twin on cells; the estimate's slots replaced (``_Context.set_slots``); and
    the coverage term counting each hypothesis against its own group's claims."""
    import naive

    from taichitrack.likelihoods.silhouette import unpack_cells

    t = _tracker(particles=6)
    x = t.model.reference_state(0.0, 0.0, 0.0)
    fi = _rendered_frame(t, x)
    sil = fi.sil
    ctx = tracker_module._Context(sil, t.geom.pose_shapes(t.model.forward(x)))
    before = ctx.cells.copy()
    moved = x.copy()
    moved[0] += 0.08  # the torso 8 cm to the side
    torso = t.geom.torso_shapes(*t.geom.torso_frames(moved[None, :6]))
    ctx.set_slots(slice(0, 3), torso)
    np.testing.assert_array_equal(ctx.cells[:3], sil.cells(torso))
    np.testing.assert_array_equal(ctx.cells[3:], before[3:])
    assert (ctx.cells[:3] != before[:3]).any()

    wc = sil.fg.shape[1]
    cells = unpack_cells(ctx.cells, wc).astype(np.int16)
    groups = [(0, 3), (3, 15)]
    centres, radii = np.array([[160.0, 100.0], [150.0, 150.0]]), np.array([40.0, 60.0])
    for c, r in ((None, None), (centres, radii)):
        claims = t._claims(fi, ctx, groups, c, r)
        assert claims.bits.shape == (2,) + sil.fg_bits.shape
        for k, (lo, hi) in enumerate(groups):
            cx, cy, r2 = (0.0, 0.0, -1.0) if c is None else (*c[k], r[k] ** 2)
            want = naive.claimable_cells(sil.fg, cells, cells.sum(axis=0), lo, hi,
                                         fi.cell_centres, cx, cy, r2)
            np.testing.assert_array_equal(unpack_cells(claims.bits[k], wc), want)
            assert claims.counts[k] == want.sum() >= 4
    assert claims.counts[0] != claims.counts[1]

    shapes = t.geom.body_shapes(np.stack([x, moved]))
    for claim_of in (np.array([0, 1]), np.array([1, 0])):
        got = t._silhouette(shapes, fi, claims, claim_of)
        out = sil.score(shapes, claims.bits, claim_of)
        frac, n = out[:, 0] / out[:, 1], claims.counts[claim_of]
        miss = 1.0 - out[:, 2] / n
        np.testing.assert_allclose(got, -frac**2 * t.inv_2var_s - miss**2 * t.inv_2var_c)
