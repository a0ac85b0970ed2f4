"""Observations at the video times: accelerometer resampling, gaps, saturation; the
batch post-processing of the tracker."""

import numpy as np

from taichitrack.capture.protocol import AccelCalibration, mps2_to_counts
from taichitrack.filter.run import session_wide_params, smooth_states
from taichitrack.likelihoods.observation import MAX_ACCEL_GAP_S, accel_at_video_times

#: no joint limits: the smoothing tests below are about the smoothing alone
LIMITS = np.tile([-np.inf, np.inf], (4, 5, 1))


def _counts(values_mps2):
    cal = AccelCalibration.default()
    return mps2_to_counts(values_mps2, cal), cal


def test_linear_interpolation_at_video_times():
    t = np.arange(0, 2, 1 / 30)
    a = np.zeros((t.size, 9, 3))
    a[:, 0, 0] = 9.80665 + np.sin(t)  # a slow signal on the torso's x axis
    counts, cal = _counts(a)
    vt = np.arange(0.05, 1.9, 0.1)
    out = accel_at_video_times(vt, t, counts, cal.offset, cal.counts_per_g)
    assert out.valid.all()
    np.testing.assert_allclose(out.f[:, 0, 0], 9.80665 + np.sin(vt), atol=0.02)
    assert not out.sat.any()


def test_gaps_and_span_are_never_invented():
    t = np.r_[np.arange(0, 1, 1 / 30), np.arange(1.5, 2, 1 / 30)]  # 0.5 s lost
    counts, cal = _counts(np.zeros((t.size, 9, 3)))
    vt = np.array([-0.2, 0.5, 1.2, 1.7, 2.5])
    out = accel_at_video_times(vt, t, counts, cal.offset, cal.counts_per_g)
    assert out.valid[:, 0].tolist() == [False, True, False, True, False]
    assert MAX_ACCEL_GAP_S < 0.5


def test_saturated_axes_are_flagged_with_their_reading():
    t = np.arange(0, 1, 1 / 30)
    a = np.zeros((t.size, 9, 3))
    a[:, 3, 1] = 50.0  # beyond +3 g: saturates high
    a[:, 4, 2] = -50.0
    counts, cal = _counts(a)
    assert counts[0, 3, 1] == 4095 and counts[0, 4, 2] == 0
    out = accel_at_video_times(np.array([0.5]), t, counts, cal.offset, cal.counts_per_g)
    assert out.sat[0, 3, 1] == 1 and out.sat[0, 4, 2] == -1
    assert out.sat_value[0, 3, 1] > 29.0 and out.sat_value[0, 4, 2] < -29.0
    assert (out.sat[0] != 0).sum() == 2


def test_session_wide_params_and_smoothing():
    rng = np.random.default_rng(3)
    st = rng.normal(size=(50, 38))
    out = session_wide_params(st)
    np.testing.assert_allclose(out[:, 26:], np.median(st[:, 26:], axis=0)[None].repeat(50, 0))
    np.testing.assert_array_equal(out[:, :26], st[:, :26])
    sm = smooth_states(out, 1.0, LIMITS)
    assert np.std(np.diff(sm[:, :26], axis=0)) < np.std(np.diff(out[:, :26], axis=0))
    np.testing.assert_array_equal(sm[:, 26:], out[:, 26:])
    line = np.linspace(0, 1, 50)[:, None] * np.ones((1, 38))
    np.testing.assert_allclose(smooth_states(line, 1.0, LIMITS)[5:-5], line[5:-5], atol=1e-12)
    np.testing.assert_array_equal(smooth_states(out, 0.0, LIMITS), out)
