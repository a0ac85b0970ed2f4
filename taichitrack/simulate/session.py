"""Simulate a whole session file: a subject performing a motion in front of the camera."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..body.camera import Camera, look_at_camera
from ..body.model import BodyModel
from ..body.subject import HARD, Measurements, Subject
from ..capture.protocol import AccelCalibration
from ..errors import InputError
from ..session import SessionWriter


@dataclass(frozen=True)
class SimOptions:
    fps: float = 10.0
    width: int = 320
    height: int = 240
    seconds: float | None = None
    measurement_error: float = 0.05  # relative sd of the six hard measurements (clipped 2x)
    accel_noise: float = 1.0         # times the default noise
    mounting_error_deg: float = 0.0
    shadow: float = 1.0
    flicker: float = 1.0
    yaw_deg: float = 0.0
    background_frames: int = 20
    encoding: str = "jpeg"
    # session time of the sensor box's first tick, s; None: SensorStyle's default, slightly
    # before video frame 0 (``simulate --loose`` uses 0.0: its serial log's first frame is
    # sampled at video frame 0, the import rule)
    accel_start_s: float | None = None

    def __post_init__(self):
        if not (1.0 <= self.fps <= 120.0):
            raise ValueError(f"--fps must be within 1..120, got {self.fps}")
        if not (32 <= self.width <= 1920 and 24 <= self.height <= 1080):
            raise ValueError(f"--size must be between 32x24 and 1920x1080, got "
                             f"{self.width}x{self.height}")
        if self.seconds is not None and not (1.0 <= self.seconds <= 3600.0):
            raise ValueError(f"--seconds must be within 1..3600, got {self.seconds}")
        if not (0.0 <= self.measurement_error <= 0.3):
            raise ValueError("--measurement-error must be within 0..0.3")


def default_camera(width: int = 320, height: int = 240) -> Camera:
    """The simulated webcam: 3.3 m in front of the origin, 1.15 m high, ~56 deg wide."""
    f = 300.0 * width / 320.0
    return look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95), width, height, f,
                          dist=(-0.12, 0.03, 0.0008, -0.0005, 0.0))


def true_subject(rng: np.random.Generator) -> Subject:
    """A random adult around the default measurements (about +-5 %)."""
    m = Measurements()
    f = {k.name: float(np.clip(rng.normal(1.0, 0.04), 0.9, 1.1))
         for k in dataclasses.fields(Measurements) if k.name not in ("height", "head_radius",
                                                                     "ankle_height")}
    m = m.scaled(**f)
    h = (m.ankle_height + m.shank_length + m.thigh_length + m.hip_drop + m.torso_length
         + m.neck_length + m.head_radius)
    return Subject(dataclasses.replace(m, height=h), name="simulated subject")


def measured_subject(true: Subject, rel_error: float, rng: np.random.Generator) -> Subject:
    """What a tape measure gives: the six hard measurements off by N(0, rel_error)."""
    f = {k: float(np.clip(rng.normal(1.0, rel_error), 1 - 2 * rel_error, 1 + 2 * rel_error))
         for k in HARD}
    return Subject(true.measurements.scaled(**f), true.shape, None, true.name)


def build_motion(model: BodyModel, motion_name, bvh_path, seconds, yaw):
    from .motions import builtin_motion

    if bvh_path is not None:
        from .bvh_motion import motion_from_bvh

        p = Path(bvh_path)
        if not p.is_file():
            raise InputError(p, "BVH file not found")
        try:
            # centre the clip's path on the capture area (a walk would otherwise leave
            # the camera's view): start where its mean floor position lands on the origin
            m0 = motion_from_bvh(p, model, yaw=yaw)
            xy = m0.states(np.linspace(0.0, m0.duration, 200))[:, 0:2].mean(axis=0)
            return motion_from_bvh(p, model, x=-xy[0], y=-xy[1], yaw=yaw)
        except InputError:
            raise
        except (ValueError, UnicodeDecodeError) as exc:
            raise InputError(p, str(exc)) from None
    return builtin_motion(motion_name, model, seconds=seconds, yaw=yaw)


@dataclass
class Simulation:
    """One simulated session, drawn but not yet rendered (:func:`prepare_simulation`).

    Attributes:
        options: the SimOptions.
        camera: the simulated webcam; subject: the subject as measured (what the session
            stores); true_subject: the subject the motion was made with.
        times: (N,) float64 video frame times, s, session clock (frame i at i / fps).
        gt_states: (N, 38) float64 true states (body/state.py layout, radians, metres).
        gt_joints: (N, 15, 3) float64 true named joints, metres, world frame.
        accel: the dict of :func:`~taichitrack.simulate.sensors.simulate_accel` (the box's
            frames as sent, lost frames absent, and the clock map).
        renderer, rng: draw the frames; the frames' noise comes from ``rng``, so render the
            background frames first, then the video frames, each once and in order.
    """

    options: SimOptions
    camera: Camera
    subject: Subject
    true_subject: Subject
    times: np.ndarray
    gt_states: np.ndarray
    gt_joints: np.ndarray
    accel: dict
    renderer: object
    rng: np.random.Generator

    def background_frames(self):
        """Yield (t_s, bgr): the empty scene before the session, t_s < 0 session seconds,
        bgr (height, width, 3) uint8 BGR."""
        m = self.options.background_frames
        for k in range(m):
            t = -(m - k) * 0.1 - 1.0
            yield t, self.renderer.render_background(t, self.rng)

    def video_frames(self, progress: bool = False):
        """Yield (t_s, bgr) for every video frame: t_s session seconds, bgr (height, width, 3)
        uint8 BGR as the camera sees it."""
        for i in tqdm(range(self.times.size), desc="simulate", unit="frame",
                      disable=not progress, leave=False):
            yield float(self.times[i]), self.renderer.render(self.gt_states[i],
                                                             float(self.times[i]), self.rng)

    def store_accel_and_truth(self, w: SessionWriter) -> None:
        """Write the accelerometer frames, their clock map and the ground truth into ``w``."""
        acc = self.accel
        cal = AccelCalibration.default()
        w.add_accel(acc["counts"], acc["t_us"], acc["seq"], acc["t_s"])
        w.set_accel_meta(cal.offset, cal.counts_per_g, lost_frames=int(acc["lost_frames"]),
                         clock_offset_s=float(acc["clock_offset_s"]),
                         clock_drift=float(acc["clock_drift"]))
        w.set_ground_truth(self.gt_states, self.gt_joints, self.true_subject)

    def summary(self) -> dict:
        """video_frames, accel_frames (as sent), duration_s."""
        n = int(self.times.size)
        return {"video_frames": n, "accel_frames": int(self.accel["counts"].shape[0]),
                "duration_s": n / self.options.fps}


def prepare_simulation(motion_name=None, bvh_path=None, seed: int = 0,
                       options: SimOptions | None = None) -> Simulation:
    """Draw a simulated session: subject, motion, ground truth, sensor frames."""
    from .render import Renderer, SceneStyle
    from .sensors import SensorStyle, simulate_accel

    o = options or SimOptions()
    rng = np.random.default_rng(seed)
    subj = true_subject(rng)
    model = BodyModel(subj)
    yaw = np.deg2rad(o.yaw_deg)
    motion = build_motion(model, motion_name, bvh_path, o.seconds, yaw)
    duration = motion.duration
    if o.seconds is not None and bvh_path is not None:
        duration = min(duration, o.seconds)
    camera = default_camera(o.width, o.height)
    n = int(np.floor(duration * o.fps)) + 1
    times = np.arange(n) / o.fps
    gt_states = motion.states(times)
    gt_joints = model.joints(gt_states)
    scene = SceneStyle().scale(shadow=o.shadow, flicker=o.flicker) \
        if (o.shadow != 1.0 or o.flicker != 1.0) else SceneStyle()
    renderer = Renderer(model, camera, scene)
    sstyle = dataclasses.replace(SensorStyle(), noise_sigma=SensorStyle().noise_sigma *
                                 o.accel_noise, mounting_error_deg=o.mounting_error_deg)
    if o.accel_start_s is not None:
        sstyle = dataclasses.replace(sstyle, start_s=float(o.accel_start_s))
    acc = simulate_accel(model, motion, float(times[-1]), rng, sstyle)
    measured = measured_subject(subj, o.measurement_error, rng)
    return Simulation(o, camera, measured, subj, times, gt_states, gt_joints, acc, renderer,
                      rng)


def simulate_session(path, motion_name=None, bvh_path=None, seed: int = 0,
                     options: SimOptions | None = None, progress: bool = True) -> dict:
    """Write a complete simulated session to ``path`` (a new file). Returns a summary."""
    sim = prepare_simulation(motion_name, bvh_path, seed, options)
    o = sim.options
    with SessionWriter(path, "simulate", sim.camera, sim.subject, o.width, o.height,
                       encoding=o.encoding) as w:
        for t, img in sim.background_frames():
            w.add_background_frame(img, t)
        for t, img in sim.video_frames(progress):
            w.add_video_frame(img, t)
        sim.store_accel_and_truth(w)
    return sim.summary()
