"""What the pictures show: a session's tracking result (and, for comparison, another
file's result for the same recording, or the simulator's ground truth) as plain arrays."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..body.subject import Subject
from ..errors import InputError
from ..session import Session


@dataclass
class Run:
    """One posture sequence over the first M video frames.

    Attributes:
        label: how captions and legends name it (a file name, "ground truth").
        states: (M, 38) float64 posture states (body/state.py).
        joints: (M, 15, 3) float64 named joints, metres, world frame.
        confidence: (M, 9) float64 in [0, 1] per body part (PARTS order), or None.
        settings: the tracker settings it was made with ({} for the ground truth).
        subject: the subject the postures belong to (the session's subject file, with
            the feet's radius the tracker fitted and, where it fitted the subject to the
            recording, the six measurements as tracked; the true subject for the ground
            truth).
        meta: elapsed_s, completed_utc, software_version and refined_frames (None where not
            stored) of a tracking run ({} else).
    """

    label: str
    states: np.ndarray
    joints: np.ndarray
    confidence: np.ndarray | None
    settings: dict
    subject: Subject
    meta: dict = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return int(self.states.shape[0])


def tracked_run(session: Session, label: str | None = None) -> Run:
    """The tracking result stored in an open session; InputError when it has none."""
    tr = session.tracking
    if tr is None:
        raise InputError(session.path, f"not tracked yet (run: taichitrack track "
                                       f"{session.path})")
    if tr["state"].shape[0] == 0:
        raise InputError(session.path, "/tracking holds no frames")
    meta = {k: tr[k] for k in ("elapsed_s", "completed_utc", "software_version",
                               "refined_frames")}
    settings = tr.get("settings", {})
    # the subject the tracker had: as tracked where it fitted it (track --fit-subject;
    # results stored before the option existed name no subject_fit)
    subject = tracked_subject(session, tr) if settings.get("subject_fit") is True \
        else session.subject
    foot = _stored_foot_radius(session.path, settings)
    if foot is not None:  # the feet the tracker's silhouette model had (fitted at the start)
        subject = replace(subject, shape=replace(subject.shape, foot_radius=foot))
    return Run(label or Path(session.path).name, tr["state"], tr["joints"],
               tr["confidence"], settings, subject, meta)


def tracked_subject(session: Session, tracking: dict) -> Subject:
    """The session's subject with its six hard-to-measure measurements as tracked: those
    of the session-wide subject parameters of ``tracking`` (``session.tracking``; columns
    26-37 of its state, the same in every row); InputError where they are no body's."""
    from ..body.model import BodyModel

    params = np.median(tracking["state"][:, 26:38], axis=0)
    try:
        return BodyModel(session.subject).fitted_subject(params)
    except ValueError as exc:  # a measurement out of range: not the tracker's output
        raise InputError(session.path, f"bad subject parameters in /tracking/state "
                                       f"({exc})") from None


def _stored_foot_radius(path, settings: dict) -> float | None:
    """The feet's radius (m) a tracking run's stored settings name, checked as the
    tracker checks it (TrackSettings); None where they name none."""
    from ..filter.settings import TrackSettings

    try:
        return TrackSettings(foot_radius_m=settings.get("foot_radius_m")).foot_radius_m
    except (TypeError, ValueError) as exc:
        raise InputError(path, f"bad foot_radius_m in its tracking settings ({exc})") from None


def truth_run(session: Session) -> Run | None:
    """The simulator's ground truth of an open session, or None."""
    gt = session.ground_truth
    if gt is None:
        return None
    return Run("ground truth", gt["state"], gt["joints"], None, {}, gt["subject"])


def compared_run(session: Session, other_path) -> Run:
    """The tracking result in ``other_path``, checked to be of the same recording as
    ``session``: the same video size and frame times, and the same middle and last
    frames (a copy of the session tracked otherwise)."""
    with Session.open(other_path) as other:
        if other.image_size != session.image_size:
            raise InputError(other_path, f"is not the same recording as {session.path} "
                                         f"(images {other.image_size[0]}x"
                                         f"{other.image_size[1]}, not "
                                         f"{session.image_size[0]}x{session.image_size[1]})")
        a, b = session.video_times, other.video_times
        n = min(a.size, b.size)
        if a.size != b.size or not np.allclose(a[:n], b[:n], atol=1e-4):
            raise InputError(other_path, f"is not the same recording as {session.path} "
                                         "(its video frames are at other times)")
        for i in sorted({n // 2, n - 1}):
            d = np.abs(session.video_frame(i).astype(np.int16) - other.video_frame(i))
            if d.mean() > 1.0:
                raise InputError(other_path, f"is not the same recording as {session.path} "
                                             f"(video frame {i} differs)")
        return tracked_run(other)

