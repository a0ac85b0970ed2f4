"""Turn a recording journal into a session file (the end of ``record``, and ``repair``).

The session clock's 0 is the first video frame (the start of the reference-pose hold);
background frames and the accelerometer frames sampled before it get negative times.
The accelerometer frames' sample times come from the device clock, mapped onto the host's
clock from when they arrived (:func:`stream.map_to_session`: one offset per stretch between
restarts of the box, whose clock then starts again).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..body.camera import Camera
from ..body.subject import Subject
from ..errors import InputError
from ..session import SessionWriter
from .journal import journal_path, read_journal
from .protocol import AccelCalibration
from .stream import decode_stream, map_to_session

JOURNAL_FORMAT = "taichitrack-journal"


@dataclass(frozen=True)
class ReplaySummary:
    """What went into the session: frame counts, seconds of video, receiver counters,
    the clock map (the first stretch's), the bytes of a torn tail left out, the frames
    left out because they did not decode or came out of order, the bytes of damaged
    journal records left out, the sensor box's restarts, and the recording's events
    ((t_s, dict) pairs, t_s on the session clock)."""

    video_frames: int
    background_frames: int
    accel_frames: int
    duration_s: float
    crc_failures: int
    lost_frames: int
    bytes_dropped: int
    clock_offset_s: float
    clock_drift: float
    torn_bytes: int
    dropped_frames: int = 0
    damaged_bytes: int = 0
    box_restarts: int = 0
    events: tuple = ()


def _header_parts(path: Path, header: dict):
    if header.get("format") != JOURNAL_FORMAT:
        raise InputError(path, f"journal header is not a {JOURNAL_FORMAT} header")
    try:
        camera = Camera.from_dict({k: np.asarray(v) if isinstance(v, list) else v
                                   for k, v in header["camera"].items()})
        subject = Subject.from_dict(_toml(header["subject_toml"]))
        cal = header.get("accel_calibration")
        cal = (AccelCalibration(cal["offset"], cal["counts_per_g"]) if cal
               else AccelCalibration.default())
        encoding = header["encoding"]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"bad journal header ({exc})") from None
    return camera, subject, cal, encoding


def _toml(text: str) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    return tomllib.loads(text)


def replay(journal, session_path, progress: bool = False) -> ReplaySummary:
    """Write the session file ``session_path`` (must not exist) from the journal.

    Frames that do not decode, or come at a time not after the previous one, are left
    out (a camera's glitch must not cost the recording). ``progress``: a progress bar
    on stderr while the frames are written.
    Raises InputError for a journal without video frames."""
    journal = Path(journal)
    with read_journal(journal) as c:
        return _replay(journal, c, session_path, progress)


def _replay(journal: Path, c, session_path, progress: bool) -> ReplaySummary:
    camera, subject, cal, encoding = _header_parts(journal, c.header)
    if not c.video:
        raise InputError(journal, "holds no video frames of the performance: nothing to "
                         "make a session of")
    t0 = c.video[0][0]
    chunks = [b for _, b in c.serial]
    acc = decode_stream(chunks, times=[t for t, _ in c.serial])
    t_acc, clock, n_restarts = map_to_session(acc, acc.arrival_s - t0)
    with SessionWriter(session_path, "record", camera, subject, camera.width, camera.height,
                       encoding=encoding) as w, tqdm(total=len(c.video), desc="write",
                                                      unit="frame", leave=False,
                                                      disable=not progress) as bar:
        dropped = 0
        for entry in c.background:
            dropped += not _try(w.add_encoded_background_frame, c.frame(entry), entry[0] - t0)
        for entry in c.video:
            dropped += not _try(w.add_encoded_video_frame, c.frame(entry), entry[0] - t0)
            bar.update(1)
        w.add_accel(acc.counts, acc.t_us, acc.seq, t_acc)
        offset = clock.stored_offset(int(acc.t_us[0])) if len(acc) else clock.offset_s
        w.set_accel_meta(cal.offset, cal.counts_per_g, acc.crc_failures, acc.lost_frames,
                         acc.bytes_dropped, offset, clock.drift)
        n_video, n_bg = w.n_video_frames, w.n_background_frames
    events = tuple((t - t0, e) for t, e in c.events)
    return ReplaySummary(n_video, n_bg, len(acc), c.video[-1][0] - t0, acc.crc_failures,
                         acc.lost_frames, acc.bytes_dropped, offset, clock.drift,
                         c.torn, dropped, c.skipped, n_restarts, events)


def _try(add, buf, t) -> bool:
    """Add one frame; False (counted, reported) for one that does not decode or is out of
    order."""
    try:
        add(buf, t)
    except ValueError:
        return False
    return True


def find_journal(path) -> Path:
    """The journal ``repair`` means: ``path`` itself when it is a journal, else
    ``path``'s journal (SESSION.h5 -> SESSION.h5.journal)."""
    p = Path(path)
    if p.name.endswith(".journal"):
        return p
    j = journal_path(p)
    if not j.exists():
        if p.exists():
            raise InputError(p, f"has no unfinished recording to repair (no {j.name} beside "
                             "it)")
        raise InputError(j, "does not exist: no unfinished recording of that name")
    return j


def session_for(journal: Path) -> Path:
    """The session file a journal becomes: SESSION.h5.journal -> SESSION.h5."""
    return journal.with_name(journal.name[: -len(".journal")])
