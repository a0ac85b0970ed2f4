"""``render``: every video frame of a tracked session with the posture drawn over it, into
a video or a folder of PNGs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..errors import InputError
from ..likelihoods.background import BackgroundModel
from ..session import Session
from .draw import COMPARED, TRACKED, TRUTH
from .panels import FrameComposer, auto_scale
from .runs import compared_run, tracked_run, truth_run
from .sinks import FrameSink, output_kind


@dataclass(frozen=True)
class RenderOptions:
    """How ``render`` draws.

    layout: "overlay" or "fig6"; compare: another tracked file of the same recording
    (drawn in yellow) or None; truth: also draw the ground truth (green); scale: output px
    per camera px, None = :func:`~taichitrack.visualise.panels.auto_scale`; draw: "both",
    "outline" or "wireframe"; max_frames: render at most this many frames (None: all).
    """

    layout: str = "overlay"
    compare: str | None = None
    truth: bool = False
    scale: float | None = None
    draw: str = "both"
    max_frames: int | None = None


def composer_for(session: Session, options: RenderOptions) -> FrameComposer:
    """The FrameComposer of an open, tracked session."""
    runs = [(tracked_run(session), TRACKED)]
    if options.compare is not None:
        runs.append((compared_run(session, options.compare), COMPARED))
    if options.truth:
        gt = truth_run(session)
        if gt is None:
            raise InputError(session.path, "has no ground truth to draw (--truth)")
        runs.append((gt, TRUTH))
    background = None
    if options.layout == "fig6":
        if session.n_background_frames < 2:
            raise InputError(session.path, "fewer than 2 background frames: the fig6 "
                                           "layout cannot show the observed silhouette")
        background = BackgroundModel.fit(session.background_frames(),
                                         _background_settings(session.path, runs[0][0]))
    scale = options.scale or auto_scale(session.camera.height)
    return FrameComposer(session.camera, runs, options.layout, scale, options.draw,
                         background)


def _background_settings(path, run):
    """The BackgroundSettings of the silhouettes the tracker saw: with the
    --shadow-threshold the tracked ``run`` (of the session at ``path``) was made with."""
    from ..filter.settings import TrackSettings

    try:
        return TrackSettings(shadow_threshold=run.settings.get("shadow_threshold")).background()
    except (TypeError, ValueError) as exc:
        raise InputError(path, f"bad shadow_threshold in its tracking settings "
                               f"({exc})") from None


def average_rate(times: np.ndarray) -> float:
    """Frames per second over a whole recording, (N,) times in s: a video played at this
    rate lasts as long as the session, dropped frames included; 10 below two frames."""
    if times.size < 2 or not times[-1] > times[0]:
        return 10.0
    return float((times.size - 1) / (times[-1] - times[0]))


def render_session(path, out, options: RenderOptions = RenderOptions(),
                   progress: bool = True) -> tuple[int, int, tuple[int, int]]:
    """Render every video frame of a tracked session (the first ``max_frames``) to
    ``out`` (.mp4, .avi or a folder of PNGs), atomically. Frames after the end of a
    partial tracking result show the camera image and the caption only.

    Returns (frames written, of them tracked, (width, height) px as written)."""
    output_kind(out)  # an unsupported output fails before any work
    with Session.open(path) as s:
        comp = composer_for(s, options)
        n = min(s.n_video_frames, options.max_frames or s.n_video_frames)
        with FrameSink(out, average_rate(s.video_times), comp.size) as sink, tqdm(
                total=n, desc="render", unit="frame", disable=not progress,
                leave=False) as bar:
            for i, t, frame in s.iter_video_frames(0, n):
                sink.write(comp.compose(i, t, frame))
                bar.update(1)
    return n, min(n, comp.runs[0][0].frames), sink.frame_size
