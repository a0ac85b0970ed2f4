"""The tracker's per-frame weighting of the accelerometers."""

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
