"""A synthetic body-sensor box: nine tri-axis accelerometers on a moving body.

Each sensor reads its specific force in its own axes, f = R_s^T (d^2 p_s/dt^2 - g) with
g = (0, 0, -9.80665) m/s^2 (CONVENTIONS.md), p_s and R_s from the body model's forward
kinematics of the motion. The box then applies what a real one does (SENSOR_PROTOCOL.md):
a per-axis scale error and bias, white noise, the 12-bit ADC (default calibration: offset
2048, 682.67 counts per g; rounding, saturation at 0 and 4095), a device clock that drifts
and jitters against the session clock, and lost frames (gaps in seq).

Clocks: the session clock is the video clock (video frame i is at t = i / fps). The device
clock D (seconds, ``t_us`` unwrapped from the first frame returned, / 1e6) maps to it as the
session file stores it: ``t_session = clock_offset_s + (1 + clock_drift) * D``, so the
device clock ticks 1 / (1 + clock_drift) device-seconds per session-second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.model import BodyModel
from ..capture.protocol import AccelCalibration, mps2_to_counts
from ..likelihoods.accel import specific_force
from .motion import Motion

_WRAP = 2**32
_H = 1e-3  # step of the central second difference, s


@dataclass(frozen=True)
class SensorStyle:
    """Imperfections of the simulated sensor box. None: drawn at random from the rng.

    Attributes:
        noise_sigma: white noise per axis and sample, m/s^2.
        bias_sigma: spread of the constant per-axis bias, m/s^2.
        scale_sigma: spread of the constant per-axis relative scale error.
        mounting_error_deg: each sensor's mounting turned by a random rotation of this
            angle (random axis), degrees; the true specific force is that of the turned
            sensor.
        rate_hz: nominal sample rate on the device clock, Hz.
        clock_drift_ppm: ``clock_drift`` * 1e6 (module docstring); None: uniform in
            +-100 ppm.
        jitter_ms: each t_us stamp is off by a uniform error in +-jitter_ms, ms.
        loss_probability: probability that a frame is lost.
        t_us_start: device clock at the first tick, microseconds (0 .. 2**32 - 1); None:
            random, one time in three close enough below 2**32 to wrap during the session.
        seq_start: seq of the first tick (0 .. 65535); None: random.
        start_s: session time of the first tick, s (slightly before the first video frame).
    """

    noise_sigma: float = 0.04
    bias_sigma: float = 0.05
    scale_sigma: float = 0.01
    mounting_error_deg: float = 0.0
    rate_hz: float = 30.0
    clock_drift_ppm: float | None = None
    jitter_ms: float = 1.0
    loss_probability: float = 0.002
    t_us_start: int | None = None
    seq_start: int | None = None
    start_s: float = -0.05

    def __post_init__(self):
        for name in ("noise_sigma", "bias_sigma", "scale_sigma", "mounting_error_deg",
                     "jitter_ms"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"Expected {name} >= 0, got {getattr(self, name)!r}")
        if not self.rate_hz > 0:
            raise ValueError(f"Expected rate_hz > 0, got {self.rate_hz!r}")
        if not 0.0 <= self.loss_probability < 1.0:
            raise ValueError(f"Expected loss_probability in [0, 1), got "
                             f"{self.loss_probability!r}")
        if self.clock_drift_ppm is not None and not abs(self.clock_drift_ppm) < 1e5:
            raise ValueError(f"Expected clock_drift_ppm within +-1e5, got "
                             f"{self.clock_drift_ppm!r}")
        if self.t_us_start is not None and not 0 <= self.t_us_start < _WRAP:
            raise ValueError(f"Expected t_us_start in 0 .. 2**32 - 1, got {self.t_us_start!r}")
        if self.seq_start is not None and not 0 <= self.seq_start < 2**16:
            raise ValueError(f"Expected seq_start in 0 .. 65535, got {self.seq_start!r}")


def random_rotation(angle_rad: float, rng: np.random.Generator) -> np.ndarray:
    """(3, 3) float64 rotation by ``angle_rad`` radians about a uniformly random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1 - np.cos(angle_rad)) * (k @ k)


def sensor_kinematics(model: BodyModel, motion: Motion, t_s: np.ndarray):
    """Sensor positions, orientations and accelerations along a motion.

    Args:
        model: the body model (true subject and mounting).
        motion: the C2 motion; evaluated with its clamping to [0, duration] (the body is
            at rest before and after).
        t_s: (K,) float64 session times, s.
    Returns:
        p: (K, 9, 3) float64 sensor positions, m, world frame.
        R: (K, 9, 3, 3) float64 sensor frame -> world (columns: sensor axes in W).
        acc: (K, 9, 3) float64 d^2 p / dt^2 by a central difference with h = 1 ms, m/s^2,
            world frame.
    """
    t_s = np.asarray(t_s, dtype=np.float64).reshape(-1)
    k = t_s.size
    states = motion.states(np.concatenate([t_s - _H, t_s, t_s + _H]))
    poses = [model.forward(s) for s in states]
    P = np.stack([p.sensor_p for p in poses]).reshape(3, k, 9, 3)
    R = np.stack([p.sensor_R for p in poses[k:2 * k]]).reshape(k, 9, 3, 3)
    acc = (P[2] - 2.0 * P[1] + P[0]) / (_H * _H)
    return P[1], R, acc


def _device_clock(duration_s: float, style: SensorStyle, rng: np.random.Generator):
    """Draw the clock: (drift, t_us_start (int), seq_start (int))."""
    if style.clock_drift_ppm is None:
        drift = float(rng.uniform(-100e-6, 100e-6))
    else:
        drift = float(style.clock_drift_ppm) * 1e-6
    if style.t_us_start is not None:
        t0 = int(style.t_us_start)
    elif rng.random() < 1 / 3:  # wrap within the session
        t0 = _WRAP - int(rng.uniform(0.1, max(duration_s, 0.2)) * 1e6)
    else:
        t0 = int(rng.integers(10_000, _WRAP - 10_000))
    seq0 = int(rng.integers(0, 2**16)) if style.seq_start is None else int(style.seq_start)
    return drift, t0, seq0


def simulate_accel(model: BodyModel, motion: Motion, camera_times_end: float,
                   rng: np.random.Generator, style: SensorStyle | None = None) -> dict:
    """Simulate the sensor box's frames during a motion.

    The device ticks every 1 / rate_hz device-seconds from session time ``style.start_s``
    until ``camera_times_end``; lost frames are removed (seq keeps counting).

    Args:
        model: the body model of the true subject (its mounting places the sensors).
        motion: the posture as a C2 function of session time (s).
        camera_times_end: session time of the last video frame, s.
        rng: the only source of randomness.
        style: the box's imperfections; None: ``SensorStyle()``.
    Returns:
        dict with
        counts: (K, 9, 3) uint16 ADC counts 0..4095, sensor axes, SENSORS order.
        t_us: (K,) uint32 device clock stamps, microseconds (jittered, wrapping at 2**32).
        seq: (K,) uint16 frame counter (wrapping at 2**16; gaps at lost frames).
        t_s: (K,) float64 true sample times, s, session (= video) clock.
        clock_offset_s, clock_drift: float, the map of the module docstring (exact for the
            unjittered stamps).
        lost_frames: int, frames removed.
        true_specific_force: (K, 9, 3) float64 specific force, m/s^2, sensor axes, before
            scale, bias, noise and quantisation.
        bias: (9, 3) float64 m/s^2 and scale: (9, 3) float64 (1 = exact) per axis.
        mounting_error: (9, 3, 3) float64 rotation of each sensor's axes (sensor frame).
        calibration: the AccelCalibration used for the counts (the default).
    """
    style = style or SensorStyle()
    end = float(camera_times_end)
    if not np.isfinite(end) or end < style.start_s:
        raise ValueError(f"Expected camera_times_end >= start_s = {style.start_s}, got {end!r}")
    drift, t0, seq0 = _device_clock(end - style.start_s, style, rng)
    step = (1.0 + drift) / style.rate_hz  # session seconds per tick
    n = int(np.floor((end - style.start_s) / step + 1e-9)) + 1
    k = np.arange(n)
    t_s = style.start_s + k * step
    jitter = rng.uniform(-1.0, 1.0, n) * style.jitter_ms * 1e3
    stamp = np.rint(t0 + k * (1e6 / style.rate_hz) + jitter).astype(np.int64)
    keep = rng.random(n) >= style.loss_probability
    lost = int(n - keep.sum())
    k, t_s, stamp = k[keep], t_s[keep], stamp[keep]
    # the reader unwraps t_us from the first frame it gets: the map's D starts there
    wraps0 = int(np.floor(stamp[0] / _WRAP)) if stamp.size else 0
    offset = style.start_s - (1.0 + drift) * (t0 - wraps0 * _WRAP) * 1e-6
    t_us = (stamp % _WRAP).astype(np.uint32)
    seq = ((seq0 + k) % 2**16).astype(np.uint16)

    mount_err = np.stack([random_rotation(np.deg2rad(style.mounting_error_deg), rng)
                          for _ in range(9)])
    if t_s.size:
        _, R, acc = sensor_kinematics(model, motion, t_s)
        f_true = specific_force(acc, R @ mount_err)
    else:
        f_true = np.zeros((0, 9, 3))
    scale = 1.0 + rng.normal(0.0, style.scale_sigma, (9, 3))
    bias = rng.normal(0.0, style.bias_sigma, (9, 3))
    f_meas = f_true * scale + bias + rng.normal(0.0, style.noise_sigma, f_true.shape)
    calibration = AccelCalibration.default(9)
    counts = mps2_to_counts(f_meas, calibration)
    return {"counts": counts, "t_us": t_us, "seq": seq, "t_s": t_s,
            "clock_offset_s": float(offset), "clock_drift": drift, "lost_frames": lost,
            "true_specific_force": f_true, "bias": bias, "scale": scale,
            "mounting_error": mount_err, "calibration": calibration}
