"""Track a whole session: observations frame by frame, filters, session-wide subject
parameters, named joints. Nothing is written here (see session.results)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from tqdm import tqdm

from .. import threads
from ..body.limits import unwrapped, within_limits
from ..body.model import BodyModel
from ..body.subject import Subject
from ..errors import InputError
from ..likelihoods.background import BackgroundModel
from ..likelihoods.extent import SilhouetteExtent
from ..likelihoods.framing import edges_reached
from ..likelihoods.observation import SilhouetteObserver, accel_at_video_times
from ..likelihoods.shadow import ShadowCheck, choose_dark_threshold, session_frames
from ..likelihoods.silhouette import SilhouetteScorer
from ..refine.run import refine, session_readings
from .geometry import PartGeometry
from .init import calibrate_mounting, fit_foot_radius, initial_state
from .settings import TrackSettings
from .tracker import FrameInput, Tracker


@dataclass
class TrackResult:
    """states (N, 38), joints (N, 15, 3) m world, confidence (N, 9) in [0, 1], passes (N,)
    int the tracker's passes over each frame (Tracker.step), refined_frames how many of
    the N frames the refinement took (TrackSettings.refine_windows). settings are those
    the session was tracked with, the shadow threshold and the feet's radius chosen filled
    in."""

    states: np.ndarray
    joints: np.ndarray
    confidence: np.ndarray
    passes: np.ndarray
    settings: TrackSettings
    elapsed_s: float
    timings: dict = field(default_factory=dict)
    refined_frames: int = 0         # frames whose window the refinement took
    #: how the shadow threshold was chosen (None: given, or no video); the threshold used is
    #: settings.shadow_threshold
    shadow: ShadowCheck | None = None
    #: how far the subject stood turned from facing the camera at the start, deg
    #: (``turn_from_camera`` of the first frame's estimate)
    start_turn_deg: float = 0.0
    #: the subject fitted to the recording (TrackSettings.subject_fit): its hard
    #: measurements those of the result's session-wide subject parameters (which the
    #: tracking refines from where the fitting pass left them); None: not fitted
    subject: Subject | None = None
    #: why the subject fit asked for (TrackSettings.subject_fit) was not made, a sentence
    #: (``fit_declined``; settings.subject_fit is then False); "" otherwise
    fit_declined: str = ""


def track_session(session, settings: TrackSettings, progress: bool = True,
                  max_frames: int | None = None, helper=None) -> TrackResult:
    """Run the tracker over an open :class:`~taichitrack.session.reader.Session`.

    helper: the cold-start helper (``filter.warmup.Helper``) or None: on the first frame,
    its ``take_early`` is called before the start is searched and its ``catch_up`` once
    the start is found, before the filters first run."""
    t_start = time.perf_counter()
    # decode, silhouette: the seconds spent on them (on a worker thread, threads.ahead);
    # observations: those the tracking waited for them
    timings = {"decode": 0.0, "silhouette": 0.0, "observations": 0.0, "filter": 0.0,
               "init": 0.0}
    model = BodyModel(session.subject)
    geom = _geometry(model, session.camera, settings)
    vt = session.video_times
    n = vt.size if max_frames is None else min(vt.size, max_frames)
    if n < 3:
        raise InputError(session.path, f"only {n} video frames; tracking needs at least 3")
    dt = float(np.median(np.diff(vt[:n])))
    observer = shadow = None
    if settings.use_video:
        if session.n_background_frames < 2:
            raise InputError(session.path, "fewer than 2 background frames; the silhouette "
                                           "model cannot be trained (use --no-video)")
        background = BackgroundModel.fit(session.background_frames(), settings.background())
        if settings.choose_shadow_threshold:
            shadow = choose_dark_threshold(background, session_frames(session, n))
            background = background.with_dark_threshold(shadow.threshold)
            settings = replace(settings, shadow_threshold=shadow.threshold)
        observer = SilhouetteObserver(session.camera, background)
    offset, cpg = session.accel_calibration
    acc = accel_at_video_times(vt[:n], session.accel_t_s, session.accel_counts, offset, cpg)
    if settings.use_accel and not acc.valid.any():
        raise InputError(session.path, "no accelerometer frames overlap the video "
                                       "(use --no-accel)")
    if settings.use_accel and settings.calibrate_mounting:
        k = max(3, int(round(settings.reference_hold_s / dt)))
        model.mount_R = calibrate_mounting(model.mount_R, acc.f[:k], acc.valid[:k],
                                           acc.sat[:k])
    declined = fit_declined(shadow, background, session) if settings.subject_fit else ""
    if declined:
        settings = replace(settings, subject_fit=False)
    if settings.subject_fit:
        t_f = time.perf_counter()
        model, geom = _fit_subject(session, settings, model, geom, observer, acc, dt, n,
                                   progress, helper)
        helper = None
        timings["fit subject"] = time.perf_counter() - t_f
    mode = settings.refine_windows
    starts = settings.starts if mode == "all" else 1
    runs = [_filter(session, replace(settings, seed=settings.seed + k), model, geom, observer,
                    acc, dt, n, timings, progress, "track" if starts == 1 else
                    f"track {k + 1}/{starts}", helper if k == 0 else None)
            for k in range(starts)]
    states, conf, passes, tracker = runs[0]
    if settings.fit_foot:  # the radius every run's start found (the same first frame)
        settings = replace(settings, foot_radius_m=geom.foot_radius)
    turn = turn_from_camera(states[0], geom.cam.center_world)
    after = settings.refine_windows_after_start(turn)
    if after != mode:  # a turned start: every window refined, and stored so
        mode, settings = after, replace(settings, refine=after)
    states = smooth_states(session_wide_params(states), settings.smoothing, model.limits)
    refined_frames = 0
    if mode != "off":
        t_r = time.perf_counter()
        others = [smooth_states(session_wide_params(r[0]), settings.smoothing, model.limits)
                  for r in runs[1:]]
        refined = _refine(session, [states, *others], model, geom, observer, acc, settings,
                          dt, progress, poorly_fit_only=mode == "poor")
        states, frames = refined.states, np.arange(n)
        refined_frames = int(refined.refined.sum())
        # each frame reports the filter run its window's refinement started from
        conf = np.stack([r[1] for r in runs])[refined.kept, frames]
        passes = np.stack([r[2] for r in runs])[refined.kept, frames]
        timings["refine"] = time.perf_counter() - t_r
    joints = model.joints(states)
    # the fitted subject as tracked: the result's session-wide parameters
    fitted = model.fitted_subject(states[0, 26:38]) if settings.subject_fit else None
    timings.update({f"filter: {k}": v for k, v in tracker.timing.items()})  # the first run
    return TrackResult(states, joints, conf, passes, settings, time.perf_counter() - t_start,
                       timings, refined_frames, shadow, turn, fitted, declined)


def fit_declined(shadow: ShadowCheck | None, background: BackgroundModel, session) -> str:
    """Why the subject's measurements are not to be fitted to this recording ("": they
    may be): the fitting pass fits the body to the silhouette, and where the silhouette is
    not the body's whole outline it fits the wrong body, which the tracking then holds
    (docs/method.md, "Fitting the subject to the recording": a black shadow, the feet out
    of the picture). ``shadow``: the shadow threshold's choice (None: given); the first
    frame is segmented by ``background`` in the camera's own image."""
    if shadow is not None and shadow.unresolved:
        return (f"a deep shadow joins the silhouette along the subject's edge even at the "
                f"lowest shadow threshold chosen automatically ({shadow.threshold:g})")
    if "bottom" in edges_reached(background.segment(session.video_frame(0))):
        return ("the subject's silhouette reaches the image's bottom edge at the start (the "
                "feet are out of the picture)")
    return ""


def _fit_subject(session, settings, model, geom, observer, acc, dt, n, progress, helper):
    """TrackSettings.subject_fit: one filter run over the first n frames, about
    subject_fit_step_s apart (every stride-th frame), with the subject parameters' prior
    widened to subject_fit_sd and no refinement, its session-wide parameters (their
    median over its frames, as ``session_wide_params``) read as the subject's measurements
    (BodyModel.fitted_subject); ``geom`` is the file's subject's PartGeometry. Returns the
    fitted subject's BodyModel (the sensors' mounting calibration kept) and a PartGeometry
    for it (the feet's radius given or, with fit_foot, fitted again at the start)."""
    loose = replace(settings, param_prior=settings.subject_fit_sd, refine="off", starts=1)
    timings = dict.fromkeys(("decode", "silhouette", "observations", "filter", "init"), 0.0)
    stride = max(1, round(settings.subject_fit_step_s / dt))
    states = _filter(session, loose, model, geom, observer, acc, dt, n, timings, progress,
                     "fit subject", helper, stride)[0]
    fitted = BodyModel(model.fitted_subject(np.median(states[:, 26:38], axis=0)))
    fitted.mount_R = model.mount_R
    return fitted, _geometry(fitted, session.camera, settings)


def _geometry(model, camera, settings) -> PartGeometry:
    """The PartGeometry of ``model`` seen by ``camera``, with the feet's radius
    settings.foot_radius_m where given (else the subject file's, until the start fits it)."""
    geom = PartGeometry(model, camera)
    if settings.foot_radius_m is not None:
        geom.set_foot_radius(settings.foot_radius_m)
    return geom


def _filter(session, settings, model, geom, observer, acc, dt, n, timings, progress, desc,
            helper=None, stride=1):
    """One particle-filter run over the first n frames (every stride-th of them, 0 first,
    m = ceil(n / stride) frames): states (m, 38), confidence (m, 9), passes (m,) and the
    Tracker (its timing). Adds its stage times to ``timings``. helper: the cold-start
    helper (``track_session``), or None."""
    tracker = Tracker(model, geom, settings, dt * stride)
    row_step = settings.row_step(session.camera.height)
    video = range(0, n, stride)
    m = len(video)
    states = np.zeros((m, 38))
    conf = np.zeros((m, 9))
    passes = np.zeros(m, np.int64)
    bar = tqdm(total=m, desc=desc, unit="frame", disable=not progress, leave=False)
    centres = observer.cell_centres if observer is not None else None

    def observe(i):
        """Frame i's observations: its decoded image's silhouette scorer and extent, and
        the seconds spent decoding and on the silhouette."""
        t0 = time.perf_counter()
        frame = session.video_frame(i) if observer is not None else None
        t1 = time.perf_counter()
        sil = extent = None
        if observer is not None:
            mask = observer.mask(frame)
            sil = SilhouetteScorer(*observer.scorer_inputs(mask), observer.cell, row_step,
                                   settings.use_censor)
            extent = SilhouetteExtent(mask) if settings.use_extent else None
        return sil, extent, t1 - t0, time.perf_counter() - t1

    # the next frame's observations are made on a worker thread while this one is tracked
    frames = threads.ahead(video, observe)
    try:
        t0 = time.perf_counter()
        for j, (i, (sil, extent, t_decode, t_sil)) in enumerate(zip(video, frames)):
            t2 = time.perf_counter()
            timings["observations"] += t2 - t0
            timings["decode"] += t_decode
            timings["silhouette"] += t_sil
            fi = FrameInput(sil, centres, acc.f[i], acc.sat[i], acc.sat_value[i], acc.valid[i],
                            extent)
            if j == 0:
                if helper is not None:
                    helper.take_early()
                state0 = _start_state(model, geom, sil, settings)
                if helper is not None:
                    helper.catch_up()
                tracker.start(state0, spread=1.5)
                tracker.settle(fi, settings.init_iterations)
                t2b = time.perf_counter()
                timings["init"] += t2b - t2
                t2 = t2b
            states[j], conf[j] = tracker.step(fi)
            passes[j] = tracker.passes
            t0 = time.perf_counter()
            timings["filter"] += t0 - t2
            bar.update(1)
    finally:  # an error mid-way: the frame in flight ends, the worker is free again
        frames.close()
    bar.close()
    return states, conf, passes, tracker


def _refine(session, starts, model, geom, observer, acc, settings, dt, progress,
            poorly_fit_only):
    """The filter's trajectories (each (n, 38), the first the result's seed) refined
    against the whole recording, window by window the best fit kept (with
    ``poorly_fit_only`` only the windows the first fits poorly); all share the median of
    their session-wide subject parameters (one skeleton). Returns refine.run.Refined (the
    states, the run each frame comes from, the frames refined)."""
    n = starts[0].shape[0]
    params = np.median([s[0, 26:] for s in starts], axis=0)
    starts = [np.concatenate([s[:, :26], np.broadcast_to(params, (n, 12))], 1) for s in starts]
    vt = session.video_times[:n]
    if settings.use_accel:
        fm, ok = session_readings(session, vt, acc.valid[:n, 0], dt)
    else:
        fm, ok = np.zeros((n, 9, 3)), np.zeros((n, 9), bool)

    def masks(frames: list):
        return [observer.mask(session.video_frame(i)) for i in frames]

    return refine(starts, masks, model, geom, fm, ok, observer, dt, progress=progress,
                  poorly_fit_only=poorly_fit_only)


def _start_state(model, geom, sil, settings):
    """The (38,) state the filters start from; with ``settings.fit_foot`` also fits the
    feet's radius into ``geom`` (from the subject file's, whatever an earlier run left)."""
    if sil is not None:
        cov = settings.sigma_coverage if settings.use_coverage else 1e3
        base = model.subject.shape.foot_radius
        if settings.fit_foot:
            geom.set_foot_radius(base)
        state = initial_state(model, geom, sil, settings.sigma_silhouette, cov)
        if settings.fit_foot:
            fit_foot_radius(geom, sil, state, base, settings.sigma_silhouette, cov)
        return state
    cam = geom.cam
    c = cam.center_world
    axis = cam.R[2]
    s = (model.m.pelvis_height - c[2]) / axis[2] if abs(axis[2]) > 1e-3 else 3.0
    p = c + max(s, 1.0) * axis if s > 0 else c + 3.0 * axis
    return model.reference_state(p[0], p[1], facing_camera(p, c))


def facing_camera(xy: np.ndarray, cam_centre: np.ndarray) -> float:
    """The heading, rad (world, about +z), that faces the camera whose centre is
    ``cam_centre`` (3,) m, world, from the floor point ``xy`` (2+,) m, world."""
    return float(np.arctan2(cam_centre[1] - xy[1], cam_centre[0] - xy[0]))


def turn_from_camera(state: np.ndarray, cam_centre: np.ndarray) -> float:
    """How far, deg in [-180, 180), the torso of the (38,) ``state`` is turned from
    facing the camera whose centre is ``cam_centre`` (3,) m, world: its heading less the
    one that faces the camera from its pelvis (positive: turned anticlockwise, seen from
    above)."""
    face = facing_camera(state[:2], cam_centre)
    return float(np.degrees((state[3] - face + np.pi) % (2 * np.pi) - np.pi))


def session_wide_params(states: np.ndarray) -> np.ndarray:
    """The subject does not change shape: replace the per-frame subject parameters
    (indices 26-37) by their median over the session. Returns a copy."""
    out = states.copy()
    out[:, 26:38] = np.median(states[:, 26:38], axis=0)
    return out


def smooth_states(states: np.ndarray, sigma_frames: float, limits: np.ndarray) -> np.ndarray:
    """Zero-phase Gaussian smoothing of the posture over time (a batch tracker sees the
    whole recording). states: (N, 38); the subject parameters are left alone. Each limb's
    shoulder or hip angles are smoothed in one set along the trajectory (the same poses:
    body.limits.unwrapped) and brought back within ``limits`` (4, 5, 2) rad."""
    if sigma_frames <= 0 or states.shape[0] < 3:
        return states
    r = int(np.ceil(3 * sigma_frames))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_frames) ** 2)
    k /= k.sum()
    x = unwrapped(states)[:, :26]
    pad = np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)])
    out = states.copy()
    out[:, :26] = np.stack([np.convolve(pad[:, j], k, mode="valid") for j in range(26)], 1)
    return within_limits(out, limits)
