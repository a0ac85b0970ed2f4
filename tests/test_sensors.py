"""The synthetic sensor box: specific force, counts, clock, seq and saturation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.capture.protocol import counts_to_mps2, unwrap_counter
from taichitrack.likelihoods.accel import G
from taichitrack.simulate.motion import Motion
from taichitrack.simulate.sensors import SensorStyle, random_rotation, simulate_accel

IDEAL = SensorStyle(noise_sigma=0.0, bias_sigma=0.0, scale_sigma=0.0, jitter_ms=0.0,
                    loss_probability=0.0, clock_drift_ppm=0.0)
COUNT_MPS2 = G / 682.67  # one ADC count, m/s^2


@pytest.fixture(scope="module")
def model():
    return BodyModel(Subject())


def still(model, duration=2.0):
    ref = model.reference_state()
    return Motion.from_keyframes([0.0, duration], [ref, ref])


def test_static_reference_pose_reads_gravity(model):
    out = simulate_accel(model, still(model), 2.0, np.random.default_rng(0))
    k = out["t_s"].size
    assert out["counts"].shape == (k, 9, 3) and out["counts"].dtype == np.uint16
    assert out["t_us"].dtype == np.uint32 and out["seq"].dtype == np.uint16
    assert out["t_s"].dtype == np.float64 and 60 <= k <= 63
    expect = np.zeros((9, 3))
    expect[0, 0] = G  # torso x is up the spine
    expect[1:, 0] = -G  # limb x points down the limb
    np.testing.assert_allclose(out["true_specific_force"], np.broadcast_to(expect, (k, 9, 3)),
                               atol=1e-6)
    decoded = counts_to_mps2(out["counts"])
    st = SensorStyle()
    # within bias + scale error (4 sigma) + noise (5 sigma) + half a count
    bound = 4 * (st.bias_sigma + st.scale_sigma * G) + 5 * st.noise_sigma + COUNT_MPS2 / 2
    assert np.abs(decoded - expect).max() < bound
    # exactly: the scaled, biased truth within noise and quantisation
    model_f = out["true_specific_force"] * out["scale"] + out["bias"]
    assert np.abs(decoded - model_f).max() < 5 * st.noise_sigma + COUNT_MPS2 / 2 + 1e-9
    assert abs(np.std(decoded - model_f) - st.noise_sigma) < 0.01


def test_counts_quantise_the_ideal_sensor_to_half_a_count(model):
    out = simulate_accel(model, still(model), 1.0, np.random.default_rng(1), IDEAL)
    err = counts_to_mps2(out["counts"]) - out["true_specific_force"]
    assert np.abs(err).max() <= COUNT_MPS2 / 2 + 1e-9
    assert np.all(out["counts"][:, 1:, 0] == np.rint(2048 - 682.67))  # -1 g


def test_arm_spinning_forward_at_constant_rate_matches_centripetal_acceleration(model):
    omega, T = 3.0, 2.0
    t = np.linspace(0.0, T, 41)
    states = np.repeat(model.reference_state()[None], t.size, axis=0)
    states[:, 7] = omega * t  # left shoulder flexion: the arm swings forward, up and over
    motion = Motion.from_samples(t, states)
    out = simulate_accel(model, motion, T, np.random.default_rng(2), IDEAL)
    ts = out["t_s"]
    sel = (ts > 0.01) & (ts < T - 0.01)
    th = omega * ts[sel]
    m = model.m
    f = out["true_specific_force"][sel]
    for idx, r in ((1, 0.5 * m.upper_arm_length),
                   (3, m.upper_arm_length + 0.5 * m.forearm_length)):
        # sensor x along the limb (away from the shoulder): gravity and centripetal
        np.testing.assert_allclose(f[:, idx, 0], -G * np.cos(th) - omega**2 * r, atol=1e-4)
        # sensor y = z x x = -(segment x): tangential; no tangential acceleration
        np.testing.assert_allclose(f[:, idx, 1], -G * np.sin(th), atol=1e-4)
        np.testing.assert_allclose(f[:, idx, 2], 0.0, atol=1e-4)  # along the rotation axis
    np.testing.assert_allclose(f[:, 0], np.broadcast_to([G, 0, 0], f[:, 0].shape), atol=1e-6)
    err = counts_to_mps2(out["counts"]) - out["true_specific_force"]
    assert np.abs(err).max() <= COUNT_MPS2 / 2 + 1e-9


def test_seq_counts_up_with_gaps_at_lost_frames(model):
    style = SensorStyle(loss_probability=0.05, seq_start=65500)
    out = simulate_accel(model, still(model, 10.0), 10.0, np.random.default_rng(3), style)
    seq = unwrap_counter(out["seq"], 2**16)
    steps = np.diff(seq)
    assert np.all(steps >= 1)
    assert int((steps - 1).sum()) == out["lost_frames"] > 0
    assert seq[-1] > 65535  # the counter wrapped
    assert out["seq"][0] == 65500 or out["lost_frames"] > 0


@pytest.mark.parametrize("seed", range(6))
def test_t_us_follows_the_drifting_clock(model, seed):
    rng = np.random.default_rng(seed)
    # seed 0: a wrap half a second in; seed 1: the first tick sits on the wrap and is lost
    # with this rng (the map must start from the first frame returned, after the wrap)
    start = {0: 2**32 - 500_000, 1: 2**32 - 1}.get(seed)
    style = SensorStyle(t_us_start=start,
                        clock_drift_ppm=80.0 if seed < 3 else None, loss_probability=0.05)
    out = simulate_accel(model, still(model, 3.0), 3.0, rng, style)
    d = unwrap_counter(out["t_us"], 2**32) * 1e-6
    pred = out["clock_offset_s"] + (1 + out["clock_drift"]) * d
    # the map holds up to the stamp's jitter and its rounding to a microsecond
    assert np.abs(pred - out["t_s"]).max() <= style.jitter_ms * 1e-3 + 1e-6
    assert abs(out["clock_drift"]) <= 100e-6
    if seed < 3:
        assert out["clock_drift"] == pytest.approx(80e-6)
    if seed == 1:
        assert out["t_us"][0] < 10**6 and out["lost_frames"] > 0
    if seed == 0:
        assert np.any(np.diff(out["t_us"].astype(np.int64)) < 0)  # the clock wrapped
    period = np.diff(d)[np.diff(unwrap_counter(out["seq"], 2**16)) == 1]
    assert np.abs(period - 1 / 30).max() <= 2 * style.jitter_ms * 1e-3 + 2e-6
    assert out["t_s"][0] < 0.0 and out["t_s"][-1] <= 3.0


def test_drift_stretches_the_session_time_between_ticks(model):
    style = dataclasses.replace(IDEAL, clock_drift_ppm=100.0)
    out = simulate_accel(model, still(model, 3.0), 3.0, np.random.default_rng(4), style)
    np.testing.assert_allclose(np.diff(out["t_s"]), (1 + 100e-6) / 30, rtol=1e-9)
    np.testing.assert_allclose(np.diff(out["t_us"].astype(np.int64)), 33333, atol=1)


def test_violent_swing_saturates(model):
    ref = model.reference_state()
    swing = ref.copy()
    swing[7] = 3.0  # left shoulder: 3 rad in 0.15 s
    motion = Motion.from_keyframes([0.0, 0.5, 0.65, 0.8, 1.3], [ref, ref, swing, ref, ref])
    out = simulate_accel(model, motion, 1.3, np.random.default_rng(5))
    c = out["counts"]
    assert c.max() == 4095 and c.min() == 0
    f = out["true_specific_force"]
    assert np.all(np.abs(f[c == 0]) > 2.9 * G) and np.all(np.abs(f[c == 4095]) > 2.9 * G)
    assert np.all((c[:, [0, 2, 5, 6, 7, 8]] > 0) & (c[:, [0, 2, 5, 6, 7, 8]] < 4095))


def test_mounting_error_turns_each_sensor_by_its_angle(model):
    style = SensorStyle(mounting_error_deg=5.0)
    out = simulate_accel(model, still(model, 1.0), 1.0, np.random.default_rng(6), style)
    f = out["true_specific_force"][0]
    nominal = np.zeros((9, 3))
    nominal[0, 0], nominal[1:, 0] = G, -G
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), G, rtol=1e-9)
    cos = (f * nominal).sum(1) / G**2
    assert np.all(np.degrees(np.arccos(np.clip(cos, -1, 1))) <= 5.0 + 1e-6)
    R = random_rotation(0.3, np.random.default_rng(0))
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.trace(R), 1 + 2 * np.cos(0.3))


def test_is_deterministic_and_validates(model):
    a = simulate_accel(model, still(model, 1.0), 1.0, np.random.default_rng(7))
    b = simulate_accel(model, still(model, 1.0), 1.0, np.random.default_rng(7))
    for k in ("counts", "t_us", "seq", "t_s"):
        assert np.array_equal(a[k], b[k])
    with pytest.raises(ValueError, match="loss_probability"):
        SensorStyle(loss_probability=1.0)
    with pytest.raises(ValueError, match="camera_times_end"):
        simulate_accel(model, still(model, 1.0), -1.0, np.random.default_rng(0))
