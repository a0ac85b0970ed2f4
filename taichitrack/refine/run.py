"""Refine a tracked trajectory window by window (memory stays flat in session length)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..body.model import BodyModel
from ..capture.protocol import AccelCalibration, counts_to_mps2, saturation
from ..filter.geometry import PartGeometry
from .observations import FrameObs, triangle_readings
from .residuals import Residuals
from .settings import RefineSettings
from .solver import Window


def windows(n: int, size: int, overlap: int):
    """(start, stop, keep_start, keep_stop) of the windows over n frames: each refines
    [start, stop) and keeps [keep_start, keep_stop); the kept parts tile [0, n)."""
    out, keep = [], 0
    while keep < n:
        start = max(0, keep - overlap)
        stop = min(n, start + size)
        keep_stop = stop if stop == n else stop - overlap
        out.append((start, stop, keep, keep_stop))
        keep = keep_stop
    return out


def session_readings(session, video_t: np.ndarray, valid: np.ndarray, dt: float):
    """The session's readings in m/s^2, triangle-weighted at the video times:
    fm (T, 9, 3), ok (T, 9) (observations.triangle_readings)."""
    offset, cpg = session.accel_calibration
    counts = session.accel_counts
    f = counts_to_mps2(counts, AccelCalibration(offset=offset, counts_per_g=cpg))
    return triangle_readings(video_t, session.accel_t_s, f, saturation(counts) != 0, valid, dt)


@dataclass(frozen=True)
class Refined:
    """states: (T, 38) float64 the refined trajectory; kept: (T,) int64 the start (index
    into ``refine``'s starts) whose refinement each frame's window kept; refined: (T,)
    bool the frames whose window was refined (all of them unless ``poorly_fit_only``)."""

    states: np.ndarray
    kept: np.ndarray
    refined: np.ndarray


#: image width (px) at which RefineSettings.poor_fit was measured
POOR_FIT_WIDTH = 320


def fitted_well(res: Residuals, obs: list, states: np.ndarray, sigma_px: float) -> bool:
    """Whether the 90th percentile of the frames' silhouette residual sums (squared sds at
    ``sigma_px``, px) of states (K, 38) against obs (K FrameObs) is at most
    ``res.s.poor_fit``: the filter's estimate needs no refinement there. The sums are in
    squared pixels, so on images of another width than POOR_FIT_WIDTH they are scaled by
    the square of the width ratio (a misfit of the same size in the scene: at 640x480 the unscaled
    sums measured 4.4 and 6.8 times those at 320x240 on circling and tai-chi)."""
    sums = [res.silhouette_cost(o, x, sigma_px) for o, x in zip(obs, states)]
    scale = (POOR_FIT_WIDTH / res.geom.cam.width) ** 2
    return float(np.percentile(sums, 90)) * scale <= res.s.poor_fit


def refine_states(starts, masks: Callable[[list], list], model: BodyModel,
                  geom: PartGeometry, fm: np.ndarray, ok: np.ndarray, observer, dt: float,
                  settings: RefineSettings | None = None, progress: bool = True) -> np.ndarray:
    """``refine(...).states``: the (T, 38) refined trajectory alone."""
    return refine(starts, masks, model, geom, fm, ok, observer, dt, settings, progress).states


def refine(starts, masks: Callable[[list], list], model: BodyModel, geom: PartGeometry,
           fm: np.ndarray, ok: np.ndarray, observer, dt: float,
           settings: RefineSettings | None = None, progress: bool = True,
           poorly_fit_only: bool = False) -> Refined:
    """The filter's trajectory refined against the whole recording.

    Args:
        starts: (T, 38) float64 the filter's estimate (session-wide subject parameters), or
            a list of such estimates (filter runs with other seeds, the same subject
            parameters): each window refines every one and keeps the one whose data
            cost least (the prior left out: each start's is around itself).
        masks: masks(frames) -> the (H, W) uint8 silhouettes (ideal image) of the video
            frames whose indices the list ``frames`` holds, in its order.
        model, geom: the subject's body model (with the session's mounting calibration)
            and its projection.
        fm, ok: (T, 9, 3) readings m/s^2 and (T, 9) bool (session_readings); ok all False
            leaves the accelerometers out.
        observer: the session's SilhouetteObserver.
        dt: video frame period, s.
        poorly_fit_only: refine only the windows the first start does not fit well
            (``fitted_well`` on every ``poor_step``-th frame); the others keep it as it is.
    Returns:
        Refined: the (T, 38) float64 refined states (subject parameters unchanged),
        which start each frame comes from and which frames were refined.
    """
    settings = settings or RefineSettings()
    starts = [starts] if isinstance(starts, np.ndarray) else list(starts)
    res = Residuals(model, geom, settings, dt)
    out = starts[0].copy()
    n = out.shape[0]
    kept = np.zeros(n, np.int64)
    refined = np.zeros(n, bool)
    sigma = settings.sigmas_px[-1]
    bar = tqdm(total=n, desc="refine", unit="frame", disable=not progress, leave=False)
    #: frame -> FrameObs: each frame decoded and observed once, the overlap with the next
    #: window kept for it
    seen: dict = {}

    def observe(frames: list) -> None:
        todo = [i for i in frames if i not in seen]
        seen.update(zip(todo, (FrameObs.from_mask(m, observer) for m in masks(todo))))

    for start, stop, keep, keep_stop in windows(n, settings.window, settings.overlap):
        for i in [i for i in seen if i < start]:  # behind this window: never asked again
            del seen[i]
        if poorly_fit_only:
            some = list(range(start, stop, settings.poor_step))
            observe(some)
            if fitted_well(res, [seen[i] for i in some], starts[0][some], sigma):
                bar.update(keep_stop - keep)
                continue  # ``out`` holds the first start there already
        observe(list(range(start, stop)))
        obs = [seen[i] for i in range(start, stop)]
        refined[keep:keep_stop] = True
        best = None
        for k, states in enumerate(starts):
            win = Window(res, obs, fm[start:stop], ok[start:stop], states[start:stop])
            X = states[start:stop].copy()
            X[: keep - start] = out[start:keep]  # the part the last window refined
            X = win.refine(X)
            # the data's cost alone: each start's prior is around its own filter run
            cost = win.cost(X, sigma, prior=False) if len(starts) > 1 else 0.0
            if best is None or cost < best[0]:
                best = (cost, X, k)
        out[keep:keep_stop] = best[1][keep - start:keep_stop - start]
        kept[keep:keep_stop] = best[2]
        bar.update(keep_stop - keep)
    bar.close()
    return Refined(out, kept, refined)
