"""Is the subject framed whole at the start? ``record``, ``import`` and ``track`` warn
when not.

One camera sees the distance to the subject mostly through where the feet stand on the
floor; with the feet out of the picture it is tracked poorly (docs/method.md, "Framing":
the benchmark's subject moved 40 px down, the ankles at the image's bottom edge, is 66 mm
off against 22). Judged from the first frame's silhouette in the camera's own image (the
background model fitted again, as the tracker fits it: about 0.1 s; before the
undistortion, whose image has no edge of the real one's), not from the tracked start: the
start itself is what goes wrong then.
"""

from __future__ import annotations

import numpy as np

from ..likelihoods.framing import edges_reached

_ADVICE = "frame the whole body, feet included (docs/method.md, \"Framing\")"
_PROBLEMS = {
    "bottom": "the subject's silhouette reaches the image's bottom edge at the start: the "
              "feet are out of the picture, and the distance from the camera is tracked "
              f"poorly without them; {_ADVICE}",
    "top": f"the subject's silhouette reaches the image's top edge at the start: the head "
           f"is out of the picture; {_ADVICE}",
    "side": "the subject's silhouette reaches the image's side at the start: part of the "
            f"body is out of the picture; {_ADVICE}",
}


def framing_problems(mask: np.ndarray | None) -> list[str]:
    """What of the subject the image leaves out, one sentence each.

    Args:
        mask: (H, W) uint8 the first frame's silhouette (nonzero = subject) in the camera's
            image (``first_silhouette``); None (no video or background frames): none.
    """
    return [_PROBLEMS[edge] for edge in edges_reached(mask)]


def first_silhouette(session, settings=None) -> np.ndarray | None:
    """(H, W) uint8 the first video frame's silhouette of an open Session in the camera's
    image (not undistorted), segmented as ``track`` segments it with ``settings`` (the
    TrackSettings it returned: the shadow threshold chosen filled in; None: the background
    model's defaults); None without video or background frames."""
    from ..likelihoods.background import BackgroundModel, BackgroundSettings

    if session.n_video_frames < 1 or session.n_background_frames < 2:
        return None
    bs = BackgroundSettings() if settings is None else settings.background()
    return BackgroundModel.fit(session.background_frames(), bs).segment(session.video_frame(0))


def warn(path, problems) -> None:
    """Each of ``problems`` as one ``taichitrack: warning: PATH: ...`` line on stderr."""
    import click

    for problem in problems:
        click.echo(f"taichitrack: warning: {path}: {problem}", err=True)


def check_recorded(path) -> None:
    """After ``record`` or ``import``: warn of the framing problems of the session written
    to ``path``, while it can still be recorded again."""
    from ..errors import TaichitrackError
    from ..session import Session

    try:
        with Session.open(path) as s:
            mask = first_silhouette(s)
    except (TaichitrackError, ValueError, OSError) as exc:  # the session is written: warn
        warn(path, [f"the subject's framing could not be checked ({exc})"])
        return
    warn(path, framing_problems(mask))
