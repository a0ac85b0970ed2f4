"""Robustness: the default tracker on a few base motions while one thing at a time gets
worse than in the baseline (accelerometer noise, sensor mounting, the subject file's
measurements, the video's size and rate, shadows and flicker, the subject's heading, a
self-occluding motion); errors against the simulator's ground truth, and where it breaks.

Every session goes through the accuracy section's :func:`benchmarks.accuracy.track_task`
(default method, accelerometers and video), so the baseline row is the accuracy table's
default column for the base motions."""

from __future__ import annotations

import contextlib
import functools
import inspect
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .accuracy import GOAL_MM, track_task
from .cache import kept, time_note, worker_time
from .common import SimSpec, md_table, num

#: Motions every variant is measured on (each at its own length): the Tai-Chi sequence
#: (arms across the chest, a 35-degree waist turn), big arm circles and straight-arm
#: stretches forward, overhead and to the sides.
BASE_MOTIONS = ("tai-chi", "circling", "extension")
QUICK_MOTIONS = ("circling",)
QUICK_VARIANTS = ("noise-x4", "yaw-40")
#: "Breaks": the mean MPJPE over the base motions above the project's goal or this many
#: times the baseline's mean (per motion, against that motion's baseline: "on" and the motions).
BREAK_RATIO = 1.5
#: The baseline is also measured with these seeds added to the plan's (simulator and
#: tracker), for the spread of its mean that the noise draws alone give (not with --quick).
SPREAD_SEEDS = (1, 2)
METRICS = ("mpjpe_mm", "root_relative_mpjpe_mm", "angle_error_deg")
#: Extra facts of each run (:func:`track_variant`), averaged over motions in the report.
FACTS = ("p95_frame_mpjpe_mm", "hold_mpjpe_mm", "start_heading_err_deg", "heading_err_deg",
         "arm_on_torso", "subject_file_err", "params_file_mm", "params_tracked_mm",
         "shadow_threshold", "subject_fitted")


@dataclass(frozen=True)
class Variant:
    """One row: ``options`` are SimOptions fields changed against the defaults; ``motions``
    replaces the base motions (None: the base motions); ``extra``: a level the issue does
    not ask for, measured to find where it breaks or what an option of ``track`` changes;
    ``track``: TrackSettings fields changed against the default method's, (field, value)
    pairs; ``speed``: the motion performed this many times as fast (:func:`seconds_at`);
    ``shift_px``: the session's images moved by (dx, dy) px, the camera with them
    (benchmarks/derived.py); ``sim_seed``: added to the simulator's seed (another draw of
    the noise and of the subject file's errors; the tracker's seed stays)."""

    key: str
    group: str
    level: str
    options: tuple = ()
    motions: tuple | None = None
    extra: bool = False
    track: tuple = ()
    speed: float = 1.0
    shift_px: tuple = (0, 0)
    sim_seed: int = 0

    @property
    def label(self) -> str:
        return "baseline" if self.group == "baseline" else f"{GROUPS[self.group][0]} {self.level}"


#: group: (name in the table, what its rows change; {fields} come from the simulator's
#: defaults, see :func:`_defaults`).
GROUPS = {
    "baseline": ("baseline", "the simulator's defaults"),
    "noise": ("accel. noise", "the accelerometers' white noise, times the default "
              "({noise:g} m/s² per axis and sample; the tracker's sigma is {sigma_accel:g} "
              "m/s²)"),
    "mounting": ("mounting", "every sensor's mounting turned by this angle about a random "
                 "axis (the tracker assumes the nominal mounting; default 0°)"),
    "subject": ("measurements", "the relative standard deviation of the errors of the six "
                "hard-to-measure subject measurements in the subject file (each clipped at "
                "twice that; default {meas:.0%}); the subject's true body is the same"),
    "video": ("video", "the video's size and frame rate (default {width}×{height} at "
              "{fps:g} fps)"),
    "shadow": ("shadow", "the strength of the soft shadow on the background, times the "
               "default ({shadow:g}, clipped at 1: black)"),
    "flicker": ("flicker", "the amplitude of the lighting's global flicker, times the default "
                "({flicker:.0%} at {flicker_hz:g} Hz)"),
    "heading": ("heading", "the subject faces this many degrees away from the camera, in the "
                "reference pose at the start and throughout (CONVENTIONS.md: within about "
                "30° at the start; the initialisation searches ±{init_yaw:g}° around facing "
                "the camera)"),
    "speed": ("speed", "the motion performed this many times as fast: the reference hold "
              "kept, the rest time-scaled (`simulate --seconds`; default ×1, the tracker's "
              "settings unchanged)"),
    "framing": ("framing", "the subject's image moved by this many pixels (of the "
                "{width}×{height}), the camera's principal point with it, so that the "
                "camera stays calibrated (`benchmarks/derived.py`): a student standing to one "
                "side of the camera's view, or a camera that leaves the feet out of the "
                "picture. The subject stands in the middle by default, the hands of the arms "
                "held out sideways at 89-230 px, the ankles at 197 px and the soles a few "
                "pixels lower: right 100 px takes the right hand out of the image in "
                "circling and extension, down 25 px brings the silhouette's lowest row to "
                "5 px from the border, and down 40 px the ankles to it, the soles past it"),
    "occlusion": ("self-occluding", "a motion in place of the base motions: `arms-folded`, "
                  "the built-in motion with the most arm on the torso's image when facing "
                  "the camera (the left forearm across the chest, the right one over it, "
                  "wrists past the midline, held 2.7 s), facing the camera and turned"),
}

#: ``track --subject-sd`` for rough measurements (docs/subject-file.md): the subject
#: parameters' prior (TrackSettings.param_prior; default 0.05)
WIDE_PRIOR = 0.2
#: ``track --fit-subject``: the subject file's measurements fitted to the recording first
#: (docs/subject-file.md)
FIT = (("subject_fit", True),)
#: ``track --shadow-threshold`` below the lowest the tracker chooses (0.4) for a lamp's
#: black shadow (docs/method.md)
LOW_SHADOW = 0.3

VARIANTS = (
    Variant("baseline", "baseline", ""),
    Variant("noise-x2", "noise", "×2", (("accel_noise", 2.0),)),
    Variant("noise-x4", "noise", "×4", (("accel_noise", 4.0),)),
    Variant("noise-x16", "noise", "×16", (("accel_noise", 16.0),), extra=True),
    Variant("mount-2", "mounting", "2°", (("mounting_error_deg", 2.0),), extra=True),
    Variant("mount-5", "mounting", "5°", (("mounting_error_deg", 5.0),)),
    Variant("mount-10", "mounting", "10°", (("mounting_error_deg", 10.0),)),
    Variant("meas-10", "subject", "10 %", (("measurement_error", 0.10),)),
    Variant("meas-20", "subject", "20 %", (("measurement_error", 0.20),)),
    # 5 %: the simulator's default, the baseline's sessions (SimSpec.stem)
    *(Variant(f"meas-{k}-sd", "subject", f"{k} %, `--subject-sd {WIDE_PRIOR:g}`",
              (("measurement_error", k / 100),), extra=True,
              track=(("param_prior", WIDE_PRIOR),)) for k in (5, 10, 20)),
    *(Variant(f"meas-{k}-fit", "subject", f"{k} %, `--fit-subject`",
              (("measurement_error", k / 100),), extra=True, track=FIT) for k in (10, 20)),
    # the three sessions of a row share one draw of the subject file's errors: two more
    *(Variant(f"meas-20-draw{d}{tag}", "subject", f"20 %, simulator seed +{d}{level}",
              (("measurement_error", 0.20),), extra=True, track=track, sim_seed=d)
      for d in (1, 2) for tag, level, track in (
          ("", "", ()), ("-fit", ", `--fit-subject`", FIT))),
    Variant("vga", "video", "640×480", (("width", 640), ("height", 480))),
    Variant("fps-30", "video", "30 fps", (("fps", 30.0),)),
    Variant("vga-30", "video", "640×480 at 30 fps", (("width", 640), ("height", 480),
                                                     ("fps", 30.0))),
    Variant("shadow-x2", "shadow", "×2", (("shadow", 2.0),)),
    Variant("shadow-x4", "shadow", "×4", (("shadow", 4.0),)),
    Variant("shadow-x2-fit", "shadow", "×2, `--fit-subject`", (("shadow", 2.0),), extra=True,
            track=FIT),
    Variant("shadow-x4-fit", "shadow", "×4, `--fit-subject`", (("shadow", 4.0),), extra=True,
            track=FIT),
    Variant("shadow-x2-fixed", "shadow", "×2, `--shadow-threshold 0.55`", (("shadow", 2.0),),
            extra=True, track=(("shadow_threshold", 0.55),)),
    Variant("shadow-x4-fixed", "shadow", "×4, `--shadow-threshold 0.55`", (("shadow", 4.0),),
            extra=True, track=(("shadow_threshold", 0.55),)),
    *(Variant(f"shadow-x{k}-low", "shadow", f"×{k}, `--shadow-threshold {LOW_SHADOW:g}`",
              (("shadow", float(k)),), extra=True, track=(("shadow_threshold", LOW_SHADOW),))
      for k in (2, 4)),
    Variant("flicker-x2", "flicker", "×2", (("flicker", 2.0),)),
    Variant("flicker-x4", "flicker", "×4", (("flicker", 4.0),)),
    Variant("yaw-10", "heading", "10°", (("yaw_deg", 10.0),), extra=True),
    Variant("yaw-20", "heading", "20°", (("yaw_deg", 20.0),)),
    Variant("yaw-20-fit", "heading", "20°, `--fit-subject`", (("yaw_deg", 20.0),),
            extra=True, track=FIT),
    Variant("yaw-30", "heading", "30°", (("yaw_deg", 30.0),)),
    Variant("yaw-40", "heading", "40°", (("yaw_deg", 40.0),)),
    *(Variant(f"yaw-{k}-poor", "heading",
              f"{k}°, refining the poorly fit windows alone (the turned start's rule off)",
              (("yaw_deg", float(k)),), extra=True, track=(("refine", "poor"),))
      for k in (30, 40)),
    Variant("fast-x2", "speed", "×2", speed=2.0, extra=True),
    Variant("fast-x3", "speed", "×3", speed=3.0, extra=True),
    Variant("fast-x2-refine", "speed", "×2, `--refine`", speed=2.0, extra=True,
            track=(("refine", "all"),)),
    Variant("fast-x3-refine", "speed", "×3, `--refine`", speed=3.0, extra=True,
            track=(("refine", "all"),)),
    Variant("fast-x3-starts", "speed", "×3, `--refine --starts 3`", speed=3.0, extra=True,
            track=(("refine", "all"), ("starts", 3))),
    Variant("edge-60", "framing", "right 60 px", shift_px=(60, 0), extra=True),
    Variant("edge-100", "framing", "right 100 px", shift_px=(100, 0), extra=True),
    Variant("feet-25", "framing", "down 25 px", shift_px=(0, 25), extra=True),
    Variant("feet-40", "framing", "down 40 px", shift_px=(0, 40), extra=True),
    Variant("feet-40-fit", "framing", "down 40 px, `--fit-subject`", shift_px=(0, 40),
            extra=True, track=FIT),
    Variant("occl-0", "occlusion", "arms-folded", motions=("arms-folded",)),
    Variant("occl-30", "occlusion", "arms-folded 30°", (("yaw_deg", 30.0),),
            motions=("arms-folded",)),
)
BY_KEY = {v.key: v for v in VARIANTS}


def selection(quick: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(base motions, variant keys) of a run; the baseline is always measured."""
    if quick:
        return QUICK_MOTIONS, ("baseline", *QUICK_VARIANTS)
    return BASE_MOTIONS, tuple(BY_KEY)


def _variant_motions(v: Variant, base) -> tuple[str, ...]:
    return tuple(base) if v.motions is None else v.motions


@functools.cache
def seconds_at(motion: str, speed: float) -> float | None:
    """The length, s, of a session of the built-in ``motion`` performed ``speed`` times as
    fast as its default timing (builtin_motion: the reference hold keeps its HOLD_S s), or
    None at speed 1 (its own length)."""
    if speed == 1.0:
        return None
    from taichitrack.body.model import BodyModel
    from taichitrack.simulate.motions import HOLD_S, keyframes
    from taichitrack.simulate.session import true_subject

    end = float(keyframes(motion, BodyModel(true_subject(np.random.default_rng(0))))[0][-1])
    return round(HOLD_S + (end - HOLD_S) / speed, 2)


def spec_of(v: Variant, motion: str, seed: int) -> SimSpec:
    return SimSpec(motion, motion=motion, seed=seed + v.sim_seed, options=v.options,
                   seconds=seconds_at(motion, v.speed), shift_px=tuple(v.shift_px))


def spread_seeds(plan) -> tuple[int, ...]:
    if plan.quick or "baseline" not in plan.robust_variants:
        return ()
    return tuple(plan.seed + k for k in SPREAD_SEEDS)


def specs(plan) -> list[SimSpec]:
    """The simulated sessions of a plan (``plan.robust_motions``, ``plan.robust_variants``,
    ``plan.seed``; then the baseline with the :data:`SPREAD_SEEDS`), unique, in order."""
    out = [spec_of(BY_KEY[k], m, plan.seed) for k in plan.robust_variants
           for m in _variant_motions(BY_KEY[k], plan.robust_motions)]
    out += [spec_of(BY_KEY["baseline"], m, seed) for seed in spread_seeds(plan)
            for m in plan.robust_motions]
    return list(dict.fromkeys(out))


# -- one run (in a worker) ----------------------------------------------------------------------
@contextlib.contextmanager
def _keep_result(box: dict):
    """While active, ``taichitrack.filter.run.track_session`` also leaves its TrackResult in
    ``box["result"]`` (track_task imports it when it is called)."""
    import taichitrack.filter.run as fr

    orig = fr.track_session

    def tracked(*args, **kwargs):
        box["result"] = orig(*args, **kwargs)
        return box["result"]

    fr.track_session = tracked
    try:
        yield box
    finally:
        fr.track_session = orig


def track_variant(path: str, particles: int, seed: int, track: tuple = ()) -> dict:
    """``track_task(path, "default", ...)`` (the accuracy section's numbers; ``track``: the
    Variant's TrackSettings changes) plus facts of
    the session and the run: the MPJPE while the subject holds the reference pose at the
    start, the torso's heading error on the first frame and on average, the share of the
    arms on the torso's image, the subject file's errors, the subject parameters' errors
    and the shadow threshold the silhouettes were made with (given, or chosen); with
    ``--fit-subject``, whether the fit was made (1) or declined (0: TrackResult.
    fit_declined)."""
    from taichitrack.body.model import BodyModel
    from taichitrack.session import Session
    from taichitrack.simulate.motions import HOLD_S
    from taichitrack.simulate.session import HARD

    with _keep_result({}) as box:
        out = track_task(path, "default", particles, seed, dict(track))
    if "result" not in box:
        raise RuntimeError("accuracy.track_task no longer looks up "
                           "taichitrack.filter.run.track_session when it runs")
    res = box["result"]
    n = res.states.shape[0]
    with Session.open(path) as s:
        gt, camera, subject = s.ground_truth, s.camera, s.subject
        t = s.video_times[:n]
    true_model = BodyModel(gt["subject"])
    gs = gt["state"][:n]
    frame_err = np.linalg.norm(res.joints - gt["joints"][:n], axis=2).mean(axis=1) * 1e3
    dyaw = np.degrees(np.abs((res.states[:, 3] - gs[:, 3] + np.pi) % (2 * np.pi) - np.pi))
    true_m, file_m = gt["subject"].measurements, subject.measurements
    rel = np.array([getattr(file_m, k) / getattr(true_m, k) - 1.0 for k in HARD])
    truth = gs[0, 26:38]
    out.update(
        hold_mpjpe_mm=float(frame_err[t < HOLD_S].mean()),
        start_heading_err_deg=float(dyaw[0]), heading_err_deg=float(dyaw.mean()),
        arm_on_torso=arm_on_torso(true_model, camera, gs),
        subject_file_err=float(np.sqrt(np.mean(rel**2))),
        params_file_mm=float(np.abs(BodyModel(subject).default_params() - truth).mean() * 1e3),
        params_tracked_mm=float(np.abs(res.states[0, 26:38] - truth).mean() * 1e3),
        shadow_threshold=float(res.settings.shadow_threshold),
        subject_fitted=float(res.subject is not None))
    return out


def arm_on_torso(model, camera, states: np.ndarray) -> float:
    """Share of points along the arms (a quarter, half, three quarters and the whole of each
    upper arm and forearm) whose image falls on the image of the torso's box: where the
    silhouette says nothing about the arm. states: (N, 38), the true ones."""
    import cv2

    R, o, e = model.segments(states)
    h = model.torso_half
    lo, hi = np.array([-h[0], -h[1], -model.m.hip_drop]), np.asarray(h, float)
    corners = np.array([np.where(b, hi, lo) for b in itertools.product((0, 1), repeat=3)])
    box = o[:, 0, None] + np.einsum("nij,kj->nki", R[:, 0], corners)
    f = np.array([0.25, 0.5, 0.75, 1.0])[None, :, None]
    pts = np.concatenate([o[:, s, None] + f * (e[:, s] - o[:, s])[:, None]
                          for s in (1, 2, 3, 4)], axis=1)  # the upper arms and forearms
    uv_box = camera.project(box, distort=False).astype(np.float32)
    uv = camera.project(pts, distort=False)
    hits = 0
    for i in range(states.shape[0]):
        hull = cv2.convexHull(uv_box[i])
        hits += sum(cv2.pointPolygonTest(hull, (float(a), float(b)), False) >= 0
                    for a, b in uv[i])
    return hits / uv[:, :, 0].size


# -- the measurement ------------------------------------------------------------------------------
def measure(plan, sim_specs: list[SimSpec], run_tasks, log=print) -> dict:
    """Simulate (cached sessions are kept) and track every session of the plan with
    ``run_tasks`` (benchmarks/run.py's pool, ``plan.jobs`` workers). Returns the result
    (rows and summary) for :func:`render` and :func:`plot`."""
    from .common import simulate_spec

    t0 = time.perf_counter()
    sims, runs = {}, {}

    # the tracker settings each session is tracked with: one run per (session, settings)
    tracks = {}
    for k in plan.robust_variants:
        v = BY_KEY[k]
        for m in _variant_motions(v, plan.robust_motions):
            tracks.setdefault(spec_of(v, m, plan.seed), []).append(v.track)
    for s in sim_specs:
        tracks.setdefault(s, [()])

    def track_job(spec, track):
        return (("track", spec, track), track_variant,
                (str(spec.path), plan.particles, spec.seed, track))

    def on_done(tag, out):
        kind, spec, track = tag
        name = f"{spec.stem:<40s}"
        if isinstance(out, Exception):
            err = {"error": f"{type(out).__name__}: {out}"}
            if kind == "sim":
                sims[spec] = err
            else:
                runs[spec, track] = err
            log(f"[robustness] {name} {kind}: FAILED {err['error']}")
            return []
        if kind == "sim":
            sims[spec] = out
            log(f"[robustness] {name} simulated: {out.get('video_frames', '?')} frames in "
                f"{out['wall_s']:.1f} s")
            return [track_job(spec, t) for t in dict.fromkeys(tracks[spec])]
        runs[spec, track] = out
        name += "".join(f" {k}={v:g}" if isinstance(v, (int, float)) else f" {k}={v}"
                        for k, v in track)
        log(f"[robustness] {name} MPJPE {out['mpjpe_mm']:6.1f} mm, root-rel "
            f"{out['root_relative_mpjpe_mm']:5.1f} mm, angle {out['angle_error_deg']:5.1f} "
            f"deg ({out['frames']} frames, {out['wall_s']:.1f} s{kept(out)})")
        return []

    todo = [s for s in sim_specs if not s.path.is_file()]
    for s in sim_specs:
        if s not in todo:
            sims[s] = {"path": str(s.path), "cached": True, "wall_s": 0.0}
    frames = {s: _frames_estimate(s) for s in sim_specs}
    todo.sort(key=lambda s: -frames[s])  # the longest first: they overlap with the rest
    first = [(("sim", s, ()), simulate_spec, (s, s.path)) for s in todo]
    first += [track_job(s, t) for s in sorted(sims, key=lambda s: -frames[s])
              for t in dict.fromkeys(tracks[s])]
    log(f"[robustness] {len(sim_specs)} sessions ({len(todo)} to simulate), "
        f"{plan.jobs} worker(s)")
    run_tasks(plan.jobs, first, on_done)
    def outcome(s, track=()):
        return (sims[s] if "error" in sims.get(s, {}) else
                runs.get((s, track), {"error": "not run"}))

    rows = [{"key": k, "runs": {m: outcome(spec_of(BY_KEY[k], m, plan.seed), BY_KEY[k].track)
                                for m in _variant_motions(BY_KEY[k], plan.robust_motions)},
             "sessions": {m: spec_of(BY_KEY[k], m, plan.seed).key()
                          for m in _variant_motions(BY_KEY[k], plan.robust_motions)}}
            for k in plan.robust_variants]
    spread = {seed: {m: outcome(spec_of(BY_KEY["baseline"], m, seed))
                     for m in plan.robust_motions} for seed in spread_seeds(plan)}
    return {"rows": rows, "spread": {str(k): v for k, v in spread.items()},
            "summary": summarize(rows, spread), "motions": list(plan.robust_motions),
            "particles": plan.particles, "seed": plan.seed, "jobs": plan.jobs,
            "defaults": _defaults(), "wall_s": time.perf_counter() - t0,
            "sim_s": sum(s.get("wall_s", 0.0) for s in sims.values()),
            "simulated": len(todo), **worker_time(runs.values())}


@functools.cache
def _own_length_s(motion: str) -> float:
    from taichitrack.body.model import BodyModel
    from taichitrack.body.subject import Subject
    from taichitrack.simulate.motions import keyframes

    return float(keyframes(motion, BodyModel(Subject()))[0][-1])


def _frames_estimate(spec: SimSpec) -> float:
    """Roughly how long a session takes (to start the longest first): frames, weighed by
    the image's side."""
    o = spec.sim_options()
    return (spec.seconds or _own_length_s(spec.motion)) * o.fps * (o.width / 320.0) ** 0.5


def _defaults() -> dict:
    """The simulator's and tracker's defaults quoted in the report."""
    from taichitrack.filter.init import initial_state, refine_subject
    from taichitrack.filter.settings import TrackSettings
    from taichitrack.simulate.render import SceneStyle
    from taichitrack.simulate.sensors import SensorStyle
    from taichitrack.simulate.session import SimOptions

    o, sc, ts = SimOptions(), SceneStyle(), TrackSettings()

    def arg(fn, name):
        return float(inspect.signature(fn).parameters[name].default)

    return {"noise": SensorStyle().noise_sigma, "sigma_accel": ts.sigma_accel,
            "meas": o.measurement_error, "width": o.width, "height": o.height, "fps": o.fps,
            "shadow": sc.shadow_strength, "flicker": sc.flicker_amplitude,
            "flicker_hz": sc.flicker_hz, "init_yaw": arg(initial_state, "yaw_range_deg"),
            "refine": arg(refine_subject, "rel"), "param_prior": ts.param_prior}


# -- summary ------------------------------------------------------------------------------------
def _good(run) -> bool:
    return isinstance(run, dict) and "error" not in run


def _mean(runs: dict, metric: str):
    vals = [r[metric] for r in runs.values() if _good(r) and metric in r]
    return float(np.mean(vals)) if vals and len(vals) == len(runs) else None


def summarize(rows: list[dict], spread: dict | None = None) -> dict:
    """Per row: means over its motions, the change against the baseline's mean MPJPE and
    the verdict (:data:`BREAK_RATIO`, the 40 mm goal). ``spread``: {seed: runs} of the
    baseline with other seeds, for the standard deviation of its mean MPJPE."""
    base = next((r for r in rows if r["key"] == "baseline"), None)
    base_runs = base["runs"] if base else {}
    b_mean = _mean(base_runs, "mpjpe_mm") if base else None
    out = {}
    for r in rows:
        means = {m: _mean(r["runs"], m) for m in METRICS + FACTS}
        mp = means["mpjpe_mm"]
        s = {"means": means, "delta_mm": None, "ratio": None, "verdict": "–", "over": []}
        if mp is not None and b_mean:
            s["delta_mm"], s["ratio"] = mp - b_mean, mp / b_mean
            over = []
            for m, run in r["runs"].items():
                ref = base_runs.get(m, {}).get("mpjpe_mm", b_mean) if _good(
                    base_runs.get(m)) else b_mean
                if run["mpjpe_mm"] > GOAL_MM or run["mpjpe_mm"] > BREAK_RATIO * ref:
                    over.append(m)
            s["over"] = over
            if mp > GOAL_MM or mp > BREAK_RATIO * b_mean:
                s["verdict"] = "yes"
            elif over:
                s["verdict"] = "on " + ", ".join(over)
            else:
                s["verdict"] = "no"
        elif any(not _good(run) for run in r["runs"].values()):
            s["verdict"] = "failed"
        out[r["key"]] = s
    res = {"rows": out, "baseline_mpjpe_mm": b_mean, "seed_means": {}, "seed_sd_mm": None}
    if b_mean is not None and spread:
        means = {k: _mean(runs, "mpjpe_mm") for k, runs in spread.items()}
        if all(v is not None for v in means.values()):
            vals = [b_mean, *means.values()]
            res["seed_means"] = {str(k): v for k, v in means.items()}
            res["seed_sd_mm"] = float(np.std(vals, ddof=1))
    return res


# -- report -------------------------------------------------------------------------------------
def _cell(run, metric, digits=1):
    if not isinstance(run, dict):
        return "–"
    return "error" if "error" in run else num(run.get(metric), digits)


def _bold_if(text: str, cond: bool) -> str:
    return f"**{text}**" if cond else text


def render(res: dict) -> str:
    rows, summ, motions, d = res["rows"], res["summary"], res["motions"], res["defaults"]
    srow = summ["rows"]
    lines = []
    total_frames = sum(r["frames"] for r in rows[0]["runs"].values() if _good(r)) \
        if rows and rows[0]["key"] == "baseline" else None
    fr = f" ({total_frames} frames at the baseline's 10 fps)" if total_frames else ""
    lines.append(
        f"Simulated sessions (seed {res['seed']}) of the base motions "
        f"{', '.join(f'`{m}`' for m in motions)}{fr}, each at its own length, tracked with "
        f"the default method (accelerometers and video), {res['particles']} particles per "
        f"part, tracker seed {res['seed']}, by the accuracy section's `track_task`; the "
        "baseline row uses the simulator's defaults (the sessions and settings of the "
        "accuracy table's default column for these motions) and every other row changes one "
        "thing against it. Errors are over all frames against the ground truth; means are "
        "over the row's motions. One seed per session"
        + ("; the baseline is also measured with other seeds, for the spread the noise draws "
           "alone give (below)." if summ.get("seed_sd_mm") is not None else
           ": a few millimetres either way may be the noise draws alone."))
    lines += ["", "What the rows change (levels marked † are not among those the issue asks "
              "for: they were added to find where it breaks, or to show what an option of "
              "`taichitrack track` changes):", ""]
    seen = []
    for r in rows:
        g = BY_KEY[r["key"]].group
        if g not in seen:
            seen.append(g)
    for g in seen:
        levels = [BY_KEY[r["key"]] for r in rows if BY_KEY[r["key"]].group == g]
        lv = ", ".join(v.level + (" †" if v.extra else "") for v in levels if v.level)
        name, what = GROUPS[g]
        lines.append(f"- **{name}**{' ' + lv if lv else ''}: {what.format(**d)}.")
    b = summ["baseline_mpjpe_mm"]
    lines += ["", f"**Breaks?** *yes* when the mean MPJPE over the row's motions is above "
              f"{GOAL_MM:.0f} mm (the project's goal) or above {BREAK_RATIO:g}× the baseline's "
              f"mean ({num(b)} mm, so above {num(BREAK_RATIO * b) if b else '–'} mm); *on* "
              "and the motions, when the mean holds but a motion's MPJPE is above "
              f"{GOAL_MM:.0f} mm or {BREAK_RATIO:g}× its own baseline; *no* otherwise.", ""]
    if summ.get("seed_sd_mm") is not None:
        seeds = [res["seed"], *(int(k) for k in summ["seed_means"])]
        vals = [b, *summ["seed_means"].values()]
        lines += [f"The noise draws alone: the baseline with the simulator and tracker seeds "
                  f"{', '.join(map(str, seeds))} gives a mean MPJPE of "
                  f"{', '.join(num(v) for v in vals)} mm (standard deviation "
                  f"{num(summ['seed_sd_mm'])} mm); a row that breaks by less than twice "
                  "that (of its mean and of the threshold) is marked borderline below.", ""]
    if res.get("plot"):
        lines += [f"![Mean MPJPE per variant against the baseline]({res['plot']})", ""]
    head = ["variant", *motions, "mean", "Δ mean", "× baseline", "breaks?"]
    table = []
    for r in rows:
        v, s = BY_KEY[r["key"]], srow[r["key"]]
        brk = s["verdict"] != "no" and s["verdict"] != "–"
        cells = [_cell(r["runs"].get(m), "mpjpe_mm") for m in motions]
        if v.motions is not None:  # not the base motions: the mean alone
            cells = ["–"] * len(motions)
        delta = "–" if s["delta_mm"] is None or r["key"] == "baseline" else \
            f"{s['delta_mm']:+.1f}"
        ratio = "–" if s["ratio"] is None or r["key"] == "baseline" else f"{s['ratio']:.2f}"
        table.append([_name(v), *cells,
                      _bold_if(num(s["means"]["mpjpe_mm"]), True), delta, ratio,
                      _bold_if(s["verdict"], brk)])
    lines += ["MPJPE (mm, 15 joints, world frame; the self-occluding rows track their own "
              "motion, so only their means are shown):", "",
              md_table(head, table, set(range(1, len(head) - 1))), ""]
    head = ["variant", *(f"root-rel. {m}" for m in motions), "root-rel. mean",
            *(f"angle {m}" for m in motions), "angle mean"]
    table = []
    for r in rows:
        v, s = BY_KEY[r["key"]], srow[r["key"]]
        per = [(m, r["runs"].get(m)) for m in motions]
        if v.motions is not None:
            per = [(m, None) for m in motions]
        table.append([_name(v),
                      *(_cell(run, "root_relative_mpjpe_mm") for _, run in per),
                      f"**{num(s['means']['root_relative_mpjpe_mm'])}**",
                      *(_cell(run, "angle_error_deg") for _, run in per),
                      f"**{num(s['means']['angle_error_deg'])}**"])
    lines += ["Root-relative MPJPE (mm, pelvis subtracted) and mean absolute joint-angle error "
              "(deg, torso and limb angles):", "", md_table(head, table), ""]
    head = ["variant", "p95 frame MPJPE", "MPJPE in the first 1.5 s", "heading error, frame 0",
            "heading error, mean", "arm on torso", "subject file error", "subject params, file",
            "… after tracking", "shadow threshold", "subject fitted"]
    table = []
    for r in rows:
        v, m = BY_KEY[r["key"]], srow[r["key"]]["means"]
        table.append([_name(v), num(m["p95_frame_mpjpe_mm"]),
                      num(m["hold_mpjpe_mm"]), num(m["start_heading_err_deg"]),
                      num(m["heading_err_deg"]),
                      _pct(m["arm_on_torso"]), _pct(m["subject_file_err"], 1),
                      num(m["params_file_mm"]), num(m["params_tracked_mm"]),
                      num(m["shadow_threshold"], 2),
                      _pct(m["subject_fitted"]) if dict(v.track).get("subject_fit") else "–"])
    lines += [
        "Diagnostics, means over the row's motions: the 95th percentile of the per-frame MPJPE "
        "(mm); the MPJPE while the subject still holds the reference pose at the start (mm: "
        "the initialisation); the torso's heading error on the first frame and its mean over "
        "all frames (deg); *arm on "
        "torso*: the share of points along the arms whose image falls on the torso's "
        "(where the silhouette cannot see the arm); the subject file's error (RMS relative "
        "error of the six hard measurements); and the mean absolute error of the 12 subject "
        "parameters (mm), from the subject file and after tracking (refined from the "
        f"reference pose, ±{d['refine']:.0%} searches, and by the filters, prior sd "
        f"{d['param_prior']:.0%}); the shadow threshold the silhouettes were made with "
        "(chosen from each session's frames unless the row gives it; mean over motions); "
        "with `--fit-subject`, the share of the row's sessions whose subject was fitted "
        "(`track` declines the fit where the silhouette is not the whole body: a shadow the "
        "chosen threshold cannot take out, the feet out of the picture):",
        "", md_table(head, table), ""]
    lines += ["**Where it breaks** (from the numbers above):", ""]
    lines += [f"- {s}" for s in where_it_breaks(res)]
    errors = [(BY_KEY[r["key"]].label, m, run["error"]) for r in rows
              for m, run in r["runs"].items() if isinstance(run, dict) and "error" in run]
    if errors:
        lines += ["", "Failures:", ""]
        lines += [f"- {lab} ({m}): `{msg}`" for lab, m, msg in errors]
    sim = f"{res['simulated']} sessions simulated in {res['sim_s']:.0f} s of worker time" \
        if res["simulated"] else "sessions cached"
    lines += ["", f"Section time {res['wall_s']:.0f} s with {res['jobs']} worker process(es) "
              f"({sim}, tracking {res['track_s']:.0f} s of worker time, {res['frames']} frames "
              f"tracked in all{time_note(res)})."]
    return "\n".join(lines)


def _name(v: Variant) -> str:
    return v.label + (" †" if v.extra else "")


def _pct(x, digits=0) -> str:
    return "–" if x is None else f"{100 * x:.{digits}f} %"


def where_it_breaks(res: dict) -> list[str]:
    """Sentences on each group of rows, written from the results."""
    rows, summ = res["rows"], res["summary"]
    srow, b = summ["rows"], summ["baseline_mpjpe_mm"]
    if b is None:
        return ["No baseline: no verdicts."]
    groups = {}
    for r in rows:
        g = BY_KEY[r["key"]].group
        if g != "baseline":
            groups.setdefault(g, []).append(r)
    out = [_in_short(groups, srow)]
    for g, rs in groups.items():
        name = GROUPS[g][0]
        measured = [r for r in rs if srow[r["key"]]["means"]["mpjpe_mm"] is not None]
        # the levels with the default method; the rows of an option of ``track`` apart
        done = [r for r in measured if not BY_KEY[r["key"]].track]
        if not done:
            out.append(f"**{name}**: not measured (failed).")
            continue

        def desc(r):
            s = srow[r["key"]]
            return f"{num(s['means']['mpjpe_mm'])} mm, {s['ratio']:.2f}× the baseline"

        options = [r for r in measured if BY_KEY[r["key"]].track]
        with_options = ("" if not options else " Tracked otherwise: "
                        + "; ".join(f"{BY_KEY[r['key']].level} {desc(r)} ("
                                    + ("holds" if srow[r["key"]]["verdict"] in ("no", "–")
                                       else "breaks") + ")" for r in options) + ".")

        broke = [r for r in done if srow[r["key"]]["verdict"] not in ("no", "–")]
        if g == "occlusion":
            out.append(_occlusion_sentence(done, srow, desc))
            continue
        if not broke:
            worst = max(done, key=lambda r: srow[r["key"]]["means"]["mpjpe_mm"])
            top = done[-1]
            text = (f"**{name}**: holds at every level up to {BY_KEY[top['key']].level} "
                    f"({desc(top)})")
            if worst is not top:
                text += f"; the worst is {BY_KEY[worst['key']].level} ({desc(worst)})"
            out.append(text + "." + with_options)
            continue
        first = broke[0]
        s = srow[first["key"]]
        how = "on average" if s["verdict"] == "yes" else s["verdict"]
        text = f"**{name}**: breaks at {BY_KEY[first['key']].level} ({how}: {desc(first)}"
        if s["verdict"] != "yes":
            text += "; " + ", ".join(f"{m} {num(first['runs'][m]['mpjpe_mm'])} mm"
                                     for m in s["over"])
        if _borderline(first, srow, summ):
            text += "; borderline: within the seeds' spread of the threshold"
        text += ")"
        before = done[:done.index(first)]
        if before:
            at = f" at {BY_KEY[before[-1]['key']].level}" if len(before) > 1 else ""
            text += (f"; it holds at {', '.join(BY_KEY[r['key']].level for r in before)} "
                     f"({desc(before[-1])}{at})")
        later = [r for r in done[done.index(first) + 1:]
                 if srow[r["key"]]["verdict"] in ("no", "–")]
        if later:
            text += (f"; {', '.join(BY_KEY[r['key']].level for r in later)} holds again "
                     "(see the table)")
        text += "."
        text += _why(g, first, srow)
        out.append(text + with_options)
    return out


def _borderline(r: dict, srow: dict, summ: dict) -> bool:
    """Whether a breaking row's mean MPJPE is within two standard deviations (of the row's
    mean and of the threshold, from the seeds' spread) of the threshold it crossed."""
    sd, b = summ.get("seed_sd_mm"), summ["baseline_mpjpe_mm"]
    s = srow[r["key"]]
    if sd is None or s["verdict"] != "yes":
        return False
    threshold = min(GOAL_MM, BREAK_RATIO * b)
    return s["means"]["mpjpe_mm"] - threshold < 2.0 * sd * np.hypot(1.0, BREAK_RATIO)


def _in_short(groups: dict, srow: dict) -> str:
    """One sentence over the groups, at the levels the issue asks for (not the † ones)."""
    holds, late, early = [], [], []
    for g, rs in groups.items():
        asked = [r for r in rs if not BY_KEY[r["key"]].extra
                 and srow[r["key"]]["means"]["mpjpe_mm"] is not None]
        if not asked:
            continue
        broke = [r for r in asked if srow[r["key"]]["verdict"] not in ("no", "–")]
        name = GROUPS[g][0] if g != "occlusion" else "a self-occluding motion"
        if not broke:
            holds.append(name)
        else:
            where = f"{name} ({BY_KEY[broke[0]['key']].level})"
            (early if broke[0] is asked[0] else late).append(where)
    parts = []
    if holds:
        parts.append(f"it holds at every level asked for: {', '.join(holds)}")
    if late:
        parts.append(f"it breaks at a stronger level asked for: {', '.join(late)}")
    if early:
        parts.append(f"it breaks already at the mildest level asked for: {', '.join(early)}")
    return "**In short**: " + ("; ".join(parts) or "nothing measured") + "."


def _occlusion_sentence(done, srow, desc) -> str:
    parts = []
    for r in done:
        m = srow[r["key"]]["means"]
        verdict = "breaks" if srow[r["key"]]["verdict"] not in ("no", "–") else "holds"
        text = (f"{BY_KEY[r['key']].level} {verdict} ({desc(r)}; arm on torso "
                f"{_pct(m['arm_on_torso'])})")
        if m["start_heading_err_deg"] is not None and m["start_heading_err_deg"] > 10.0:
            text += (f", but its heading on the first frame is off by "
                     f"{num(m['start_heading_err_deg'])}°, as in the heading rows: the turn "
                     "and the occlusion come together there")
        parts.append(text)
    return "**self-occlusion**: " + "; ".join(parts) + "."


def _why(group: str, r: dict, srow: dict) -> str:
    """What the diagnostics say about a breaking row, against the baseline (only what the
    numbers show)."""
    m, b = srow[r["key"]]["means"], srow.get("baseline", {}).get("means")
    if None in (m["mpjpe_mm"], m["start_heading_err_deg"]) or b is None:
        return ""
    v = BY_KEY[r["key"]]
    if group == "heading":
        turn = dict(v.options).get("yaw_deg", 0.0)
        e0 = m["start_heading_err_deg"]
        text = (f" The heading on the first frame is off by {num(e0)}° of the {turn:g}° "
                f"turn (baseline {num(b['start_heading_err_deg'])}°)")
        if e0 > 0.7 * turn:
            text += ": the initialisation takes the subject as facing the camera"
        return text + (f"; {num(m['heading_err_deg'])}° on average over all frames, and "
                       f"{num(m['hold_mpjpe_mm'])} mm MPJPE while the subject still holds the "
                       "reference pose.")
    if group == "subject":
        return (f" The subject file is off by {_pct(m['subject_file_err'], 1)} RMS; the 12 "
                f"subject parameters are off by {num(m['params_file_mm'])} mm in the file and "
                f"{num(m['params_tracked_mm'])} mm after tracking (baseline "
                f"{num(b['params_tracked_mm'])} mm).")
    if group == "mounting":
        return (f" The joint angles are off by {num(m['angle_error_deg'])}° on average "
                f"(baseline {num(b['angle_error_deg'])}°) and the torso's heading by "
                f"{num(m['heading_err_deg'])}° (baseline {num(b['heading_err_deg'])}°): the "
                "tracker takes every sensor's axes as mounted nominally.")
    text = ""
    if group == "shadow" and m["shadow_threshold"] is not None:
        text += (f" Its silhouettes were made with a shadow threshold of "
                 f"{num(m['shadow_threshold'], 2)} (mean over the motions; baseline "
                 f"{num(b['shadow_threshold'], 2)}).")
    rel = m["root_relative_mpjpe_mm"]
    if rel is not None and rel < 0.6 * m["mpjpe_mm"]:
        text += (f" Most of the error is where the body is: the root-relative MPJPE is "
                 f"{num(rel)} mm (baseline {num(b['root_relative_mpjpe_mm'])} mm).")
    if m["hold_mpjpe_mm"] > 1.8 * b["hold_mpjpe_mm"]:
        text += (f" It starts with the initialisation: {num(m['hold_mpjpe_mm'])} mm MPJPE "
                 f"while the subject still holds the reference pose (baseline "
                 f"{num(b['hold_mpjpe_mm'])} mm).")
    return text


def plot(res: dict, path) -> Path:
    """Bars: the mean MPJPE of every variant (red: breaks, orange: on some motions), the
    base motions' own MPJPE as markers; lines: the baseline, 1.5x it and the goal. Bars
    past the top of the axis carry their value."""
    from . import plots

    rows = [r for r in res["rows"] if r["key"] != "baseline"]
    srow, b = res["summary"]["rows"], res["summary"]["baseline_mpjpe_mm"]
    fig, ax = plots.figure(max(6.0, 0.42 * len(rows) + 2.0), 4.8)
    x = np.arange(len(rows))
    vals = [srow[r["key"]]["means"]["mpjpe_mm"] or 0.0 for r in rows]
    colours = [plots.RED if srow[r["key"]]["verdict"] == "yes" else plots.ORANGE
               if srow[r["key"]]["verdict"] not in ("no", "–") else plots.BLUE for r in rows]
    top = min(max(vals + [b or 0.0, GOAL_MM]) * 1.1, max(5.0 * (b or GOAL_MM), 2.5 * GOAL_MM))
    ax.bar(x, vals, color=colours, width=0.7, zorder=2)
    markers = dict(zip(res["motions"], "o^sDv"))
    for i, r in enumerate(rows):
        for m, run in r["runs"].items():
            if _good(run) and len(r["runs"]) > 1 and run["mpjpe_mm"] < top:
                ax.plot(i, run["mpjpe_mm"], markers.get(m, "x"), ms=4, color="black",
                        mfc="white", zorder=3)
        if vals[i] > top:
            ax.text(i, top * 0.98, f"{vals[i]:.0f}", ha="center", va="top", fontsize=7,
                    color="white", rotation=90, zorder=4)
    if b:
        ax.axhline(b, color=plots.GREY, lw=1.4, zorder=1, label=f"baseline {b:.1f} mm")
        sd = res["summary"].get("seed_sd_mm")
        if sd:
            ax.axhspan(b - sd, b + sd, color=plots.GREY, alpha=0.2, lw=0, zorder=1,
                       label="± its sd over seeds")
        ax.axhline(BREAK_RATIO * b, color=plots.GREY, lw=1.0, ls=":", zorder=1,
                   label=f"{BREAK_RATIO:g}× baseline")
    ax.axhline(GOAL_MM, color=plots.RED, lw=1.0, ls="--", zorder=1,
               label=f"goal {GOAL_MM:.0f} mm")
    if len(res["motions"]) > 1:
        for m, mk in markers.items():
            ax.plot([], [], mk, ms=4, color="black", mfc="white", label=m)
    ax.set_xticks(x, [_name(BY_KEY[r["key"]]) for r in rows], rotation=60, ha="right",
                  fontsize=8)
    ax.set_ylim(0, top)
    ax.set_xlim(-0.6, len(rows) - 0.4)
    plots.style(ax, ylabel="MPJPE (mm)")
    ax.set_title(f"Robustness: mean MPJPE over {', '.join(res['motions'])} "
                 f"({res['particles']} particles; red: breaks, orange: on some motions)",
                 fontsize=10, loc="left", pad=24)
    ax.legend(fontsize=7, ncol=7, loc="lower left", bbox_to_anchor=(0.0, 1.0),
              frameon=False, borderaxespad=0.2)
    return plots.save(fig, path)
