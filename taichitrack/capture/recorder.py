"""``record``: guide the person through the session's phases and capture both streams.

Phases: the empty scene (background frames), a countdown to step in, the reference pose
held still (the first video frames: the tracker starts from them), then the performance,
until Ctrl-C, ``duration_s``, or a source that ends. Everything captured goes to the
journal (capture.journal) as it arrives; the session file is made from it at the end.
"""

from __future__ import annotations

import contextlib
import queue
import select
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..body.camera import Camera
from ..body.subject import Subject
from ..errors import OutputError, TaichitrackError
from ..session.writer import utc_now
from . import journal as J
from .protocol import AccelCalibration, FrameParser
from .replay import JOURNAL_FORMAT, ReplaySummary, replay

REFERENCE_POSE = ("stand upright facing the camera, feet hip-width apart, arms hanging "
                  "straight down at your sides, palms to the thighs")


@dataclass(frozen=True)
class RecordOptions:
    """fps: video frames kept per second. background_s, countdown_s, reference_s: the
    phases' lengths, s. duration_s: the performance's length (None: until Ctrl-C or a
    source ends). wait_for_enter: ask for Enter before the empty-scene phase (a person
    at the keyboard); unattended otherwise. status_every_s: the status line's period."""

    fps: float = 10.0
    background_s: float = 3.0
    countdown_s: float = 5.0
    reference_s: float = 2.0
    duration_s: float | None = None
    wait_for_enter: bool = False
    status_every_s: float = 0.5

    def __post_init__(self):
        if not 1.0 <= self.fps <= 120.0:
            raise ValueError(f"Expected --fps within 1..120, got {self.fps}")
        for name in ("background_s", "countdown_s", "reference_s"):
            if not 0.0 <= getattr(self, name) <= 600.0:
                raise ValueError(f"Expected {name} within 0..600 s, got {getattr(self, name)}")
        if self.reference_s < 1.0:
            raise ValueError(f"Expected --reference-seconds of at least 1 (the tracker starts "
                             f"from a held reference pose), got {self.reference_s}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"Expected --duration > 0, got {self.duration_s}")


class Cancelled(TaichitrackError):
    """The recording stopped before the performance began: nothing was kept. Exit code
    130 when stopped by Ctrl-C or SIGTERM, 1 when a source ended."""

    def __init__(self, message: str, interrupted: bool):
        super().__init__(message)
        self.exit_code = 130 if interrupted else 1


class Recorder:
    """Record one session.

    Args:
        output: the session file to make (must not exist, nor its journal).
        camera, subject: the calibrated camera and the measured subject.
        video: a started-able capture.sources.VideoSource; serial: a SerialSource.
        options: RecordOptions. calibration: the sensors' per-axis calibration, or None.
        say: callable(str) for the guidance lines (stderr); status: callable(str) for the
            live status line, or None.
    """

    def __init__(self, output, camera: Camera, subject: Subject, video, serial,
                 options: RecordOptions, calibration: AccelCalibration | None = None,
                 say=print, status=None):
        self.output = Path(output)
        self.journal_path = J.journal_path(self.output)
        if self.output.exists():
            raise OutputError(self.output, "already exists; refusing to overwrite a session")
        self.camera, self.subject, self.video, self.serial = camera, subject, video, serial
        self.o, self.cal, self.say, self.status = options, calibration, say, status
        self.parser = FrameParser()  # live counters for the status line
        self.counts = {"background": 0, "video": 0, "bytes": 0}
        self._video_times: list[float] = []
        self._last_data = time.monotonic()  # when serial bytes last arrived

    def _header(self) -> dict:
        cam = {k: (v.tolist() if hasattr(v, "tolist") else v)
               for k, v in self.camera.to_dict().items()}
        cal = None if self.cal is None else {"offset": self.cal.offset.tolist(),
                                             "counts_per_g": self.cal.counts_per_g.tolist()}
        return {"format": JOURNAL_FORMAT, "version": 1, "created_utc": utc_now(),
                "software_version": __version__, "camera": cam,
                "subject_toml": self.subject.to_toml(), "encoding": "jpeg",
                "fps": self.o.fps, "camera_source": self.video.spec,
                "serial_source": self.serial.url, "accel_calibration": cal}

    def run(self) -> ReplaySummary:
        """Record; return what went into the session file. Raises Cancelled when stopped
        before the performance (the journal is then deleted: it holds no performance).
        Ctrl-C and SIGTERM end the capture; once it has ended, further ones are ignored
        while the session file is written (the journal keeps everything meanwhile)."""
        self.journal = J.JournalWriter(self.journal_path, self._header())
        q: queue.Queue = queue.Queue()
        stop = threading.Event()
        self.reason, self.t_perform, self.phase = "stopped", None, "ready"
        interrupted = False
        try:
            self._capture(q, stop)
        except KeyboardInterrupt as exc:  # Ctrl-C; the CLI turns SIGTERM into one too
            self.reason = str(exc) or "stopped by Ctrl-C"
            interrupted = True
        finally:
            with _signals_ignored():
                stop.set()
                self.serial.join()
                self.video.join()
                self._drain(q, "perform" if self.phase == "done" else self.phase, 0.0)
                if self.status is not None:
                    self.status(None)
                self.journal.event("stop", time.monotonic(), reason=self.reason)
                self.journal.close()
        with _signals_ignored():
            return self._finish(interrupted)

    def _capture(self, q: queue.Queue, stop: threading.Event) -> None:
        o = self.o
        self.serial.start(q, stop)
        self.video.start(q, stop)
        self.phase = "ready" if o.wait_for_enter else "background"
        if o.wait_for_enter:
            self.say("1/3 Step out of the camera's view and press Enter.")
        else:
            self._announce_background()
        t_phase, last_status = time.monotonic(), 0.0
        while True:
            now = time.monotonic()
            self.phase, t_phase = self._advance(self.phase, t_phase, now)
            if self.phase == "done" or not self._drain(q, self.phase, timeout=0.02):
                return
            self.journal.maybe_sync()
            if self.status is not None and now - last_status >= o.status_every_s:
                self.status(self._status_line(self.phase, now))
                last_status = now

    def _finish(self, interrupted: bool) -> ReplaySummary:
        """The journal -> the session file (or nothing, when there was no performance)."""
        if self.t_perform is None or self.counts["video"] == 0:
            self.journal_path.unlink()
            raise Cancelled(f"{self.output}: {self.reason} before the performance began; "
                            "nothing was written", interrupted)
        self.say(f"Recording ended ({self.reason}); writing {self.output} ...")
        try:
            summary = replay(self.journal_path, self.output)
        except Exception as exc:
            raise OutputError(self.output, f"could not be written ({exc}); the recording is "
                              f"safe in {self.journal_path}: run 'taichitrack repair "
                              f"{self.output}'") from None
        self.journal_path.unlink()
        return summary

    # -- phases ---------------------------------------------------------------------------
    def _announce_background(self):
        self.say(f"1/3 Recording the empty scene for {self.o.background_s:g} s: stay out of "
                 "the camera's view.")

    def _advance(self, phase: str, t_phase: float, now: float):
        o, j = self.o, self.journal
        if phase == "ready" and _enter_pressed():
            self._announce_background()
            return "background", now
        if phase == "background" and now - t_phase >= o.background_s:
            j.event("background_end", now)
            when = f" Recording starts in {o.countdown_s:g} s." if o.countdown_s else ""
            self.say(f"2/3 Step in and hold the reference pose: {REFERENCE_POSE}.{when}")
            return "countdown", now
        if phase == "countdown" and now - t_phase >= o.countdown_s:
            j.event("reference_start", now)
            self.say(f"    Hold still for {o.reference_s:g} s ...")
            return "reference", now
        if phase == "reference" and now - t_phase >= o.reference_s:
            j.event("perform_start", now)
            self.t_perform = now
            until = f" for {o.duration_s:g} s" if o.duration_s else ""
            self.say(f"3/3 Perform{until}. Press Ctrl-C to stop.")
            return "perform", now
        if phase == "perform" and o.duration_s and now - t_phase >= o.duration_s:
            self.reason = f"{o.duration_s:g} s recorded"
            return "done", now
        return phase, t_phase

    def _drain(self, q: queue.Queue, phase: str, timeout: float) -> bool:
        """Journal every item waiting; False when a source ended."""
        j = self.journal
        while True:
            try:
                kind, t, payload = q.get(timeout=timeout)
            except queue.Empty:
                return True
            timeout = 0.0
            if kind == "data":
                j.append(J.SERIAL, payload, t)
                self.parser.feed(payload)
                self.counts["bytes"] += len(payload)
                self._last_data = t
            elif kind == "frame":
                if phase == "background":
                    j.append(J.BACKGROUND, payload, t)
                    self.counts["background"] += 1
                elif phase in ("reference", "perform"):
                    j.append(J.VIDEO, payload, t)
                    self.counts["video"] += 1
                    self._video_times.append(t)
            elif kind == "end":
                j.event("source_end", t, reason=payload)
                self.reason = payload
                return False

    def _status_line(self, phase: str, now: float) -> str:
        vt = self._video_times[-20:]
        fps = (len(vt) - 1) / (vt[-1] - vt[0]) if len(vt) > 1 and vt[-1] > vt[0] else 0.0
        t0 = self.t_perform
        p = self.parser
        quiet = now - self._last_data
        warn = f"  NO SERIAL DATA for {quiet:.0f} s" if quiet >= 2.0 else ""
        return (f"{phase:10s} {now - t0 if t0 else 0.0:7.1f} s  video {fps:4.1f} fps "
                f"{self.counts['video']:6d} frames  serial {p.frames_ok:7d} frames  "
                f"CRC failures {p.crc_failures}  lost {p.lost_frames}{warn}")


@contextlib.contextmanager
def _signals_ignored():
    """Ignore SIGINT and SIGTERM inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _enter_pressed() -> bool:
    """Whether a line is waiting on stdin (never blocks)."""
    try:
        ready, _, _ = select.select([sys.stdin], [], [], 0)
    except (OSError, ValueError):
        return True
    if ready:
        sys.stdin.readline()
        return True
    return False
