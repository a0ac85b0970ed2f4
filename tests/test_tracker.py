"""The tracker's per-frame weighting of the accelerometers."""

import cv2
import numpy as np

from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.geometry import PartGeometry
from taichitrack.filter.settings import TrackSettings
from taichitrack.filter.tracker import FrameInput, Tracker
from taichitrack.likelihoods.accel import G


def _tracker(**kw):
    model = BodyModel(Subject())
    geom = PartGeometry(model, look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95)))
    return Tracker(model, geom, TrackSettings(particles=10, **kw), 0.1)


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
    assert TrackSettings().recovery == 2.5 and TrackSettings(method="paper").recovery == 0.0


def test_the_recovery_search_finds_a_body_that_moved_away():
    """The estimate is 0.2 m to the side of and 20 degrees off the body in the image: the
    wide search around it finds the body's place within half a grid step (the heading, which
    one camera sees poorly, is left no worse)."""
    from taichitrack.filter.tracker import _Context
    from taichitrack.likelihoods.observation import SilhouetteObserver
    from taichitrack.likelihoods.silhouette import SilhouetteScorer
    from taichitrack.simulate.render import Renderer

    t = _tracker()
    cam = t.geom.cam
    truth = t.model.reference_state(0.0, 0.2, np.radians(20.0))
    truth[6 + 1] = truth[6 + 5 + 1] = np.radians(40.0)  # both arms raised forward
    ideal = cv2.remap(Renderer(t.model, cam).model_mask(truth, include_extras=True),
                      *cam.undistort_maps(), cv2.INTER_NEAREST)
    observer = SilhouetteObserver(cam, background=None)  # the silhouette is given
    sil = SilhouetteScorer(*observer.scorer_inputs(ideal), observer.cell, 2)
    obs = FrameInput(sil, observer.cell_centres, np.tile([0.0, 0.0, G], (9, 1)),
                     np.zeros((9, 3), np.int8), np.zeros((9, 3)), np.ones(9, bool))
    start = truth.copy()
    start[1] -= 0.2
    start[3] -= np.radians(20.0)
    t.start(start)
    found = t._search_torso(obs, t.model.forward(truth),
                            _Context(sil, t.geom.pose_shapes(t.model.forward(start))))
    assert abs(found[1] - truth[1]) <= 0.05 and abs(found[0] - truth[0]) <= 0.05, found[:4]
    assert abs(np.degrees(found[3] - truth[3])) <= 20.0 + 1e-9, found[:4]
