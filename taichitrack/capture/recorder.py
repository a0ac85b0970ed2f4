"""``record``: guide the person through the session's phases and capture both streams.

Phases: the empty scene (background frames), a countdown to step in, the reference pose
held still (the first video frames: the tracker starts from them), then the performance,
until Ctrl-C, ``duration_s``, or a source that ends. Everything captured goes to the
journal (capture.journal) as it arrives; the session file is made from it at the end.
"""

from __future__ import annotations

import collections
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
from .sources import CAMERA_TIMEOUT_S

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
        video: a capture.sources.VideoSource, not yet started; serial: a SerialSource.
        options: RecordOptions. calibration: the sensors' per-axis calibration, or None.
        say: callable(str) for the guidance lines (default: stderr); status:
            callable(str | None) for the live status line (None: the recording has
            ended), or None for no status line.
    """

    def __init__(self, output, camera: Camera, subject: Subject, video, serial,
                 options: RecordOptions, calibration: AccelCalibration | None = None,
                 say=None, status=None):
        self.output = Path(output)
        self.journal_path = J.journal_path(self.output)
        if self.output.exists():
            raise OutputError(self.output, "already exists; refusing to overwrite a session")
        self.camera, self.subject, self.video, self.serial = camera, subject, video, serial
        self.o, self.cal, self.status = options, calibration, status
        self.say = say or (lambda m: print(m, file=sys.stderr))
        self.parser = FrameParser()  # live counters for the status line
        self.n_video = 0  # video frames journalled
        self._video_times: collections.deque = collections.deque(maxlen=20)  # the latest
        now = time.monotonic()
        self._last_data = self._last_frame = self._last_valid = now
        self._valid_seen = 0
        #: (host time, phase) of every phase change: frames go to the phase of their time
        self._bounds: list[tuple[float, str]] = []
        self._stop_reason: str | None = None  # set by a signal
        self.reason, self.t_perform, self.phase = "stopped", None, "ready"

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

        Ctrl-C and SIGTERM (in the main thread) only ask the capture loop to stop, so they
        never cut a journal record in half; once capture has ended they are ignored while
        the session file is written (the journal keeps everything meanwhile)."""
        q: queue.Queue = queue.Queue()
        stop = threading.Event()
        with _signals_to(self._on_signal):
            self.journal = J.JournalWriter(self.journal_path, self._header())
            failure = None
            try:
                self._capture(q, stop)
            except OSError as exc:  # the journal cannot be written (a full disk)
                failure = exc
                self.reason = f"the journal could not be written ({exc.strerror or exc})"
            finally:
                stop.set()
                self.serial.join()
                self.video.join()
                try:
                    self._drain(q, 0.0)
                    self.journal.event("stop", time.monotonic(), reason=self.reason)
                    self.journal.close()
                except OSError as exc:
                    failure = failure or exc
                if self.status is not None:
                    self.status(None)
        if failure is not None:
            raise OutputError(self.journal_path, f"{self.reason}; what was synced before is "
                              f"kept: free some space, then run 'taichitrack repair "
                              f"{self.output}'")
        with _signals_to(None):
            return self._finish(self._stop_reason is not None)

    def _on_signal(self, signum, frame) -> None:
        name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        self._stop_reason = self._stop_reason or f"stopped by {name}"

    def _capture(self, q: queue.Queue, stop: threading.Event) -> None:
        o = self.o
        self.serial.start(q, stop)
        self.video.start(q, stop)
        self._enter("ready" if o.wait_for_enter else "background", time.monotonic())
        if o.wait_for_enter:
            self.say("1/3 Step out of the camera's view and press Enter.")
        else:
            self._announce_background()
        t_phase, last_status = time.monotonic(), 0.0
        while True:
            now = time.monotonic()
            if self._stop_reason is not None:
                self.reason = self._stop_reason
                return
            if now - self._last_frame > CAMERA_TIMEOUT_S + 1.0:  # a read that never returns
                self.reason = f"the camera delivered no frame for {now - self._last_frame:.0f} s"
                self.journal.event("source_end", now, reason=self.reason)
                return
            phase, t_phase = self._advance(self.phase, t_phase, now)
            if phase != self.phase:
                self._enter(phase, now)
            if self.phase == "done" or not self._drain(q, timeout=0.02):
                return
            self.journal.maybe_sync()
            if self.status is not None and now - last_status >= o.status_every_s:
                self.status(self._status_line(self.phase, now))
                last_status = now

    def _enter(self, phase: str, now: float) -> None:
        self.phase = phase
        self._bounds.append((now, phase))

    def _phase_at(self, t: float) -> str:
        """The phase a frame captured at host time ``t`` belongs to."""
        phase = "ready"
        for start, name in self._bounds:
            if start > t:
                break
            phase = name
        return "perform" if phase == "done" else phase

    def _finish(self, interrupted: bool) -> ReplaySummary:
        """The journal -> the session file (or nothing, when there was no performance)."""
        if self.t_perform is None or self.n_video == 0:
            self.journal_path.unlink()
            raise Cancelled(f"{self.output}: {self.reason} before the performance began; "
                            "nothing was written", interrupted)
        self.say(f"Recording ended ({self.reason}); writing {self.output} ...")
        if self.parser.frames_ok == 0:
            self.say("Warning: no valid frame came from the sensor box (is --baud right? is "
                     "it the box's port?); the session has no accelerometer data.")
        try:
            summary = replay(self.journal_path, self.output, progress=self.status is not None)
        except Exception as exc:
            where = (f"the recording is safe in {self.journal_path}: run 'taichitrack repair "
                     f"{self.output}'" if self.journal_path.exists() else
                     f"and its journal {self.journal_path} is gone")
            raise OutputError(self.output, f"could not be written ({exc}); {where}") from None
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

    def _drain(self, q: queue.Queue, timeout: float) -> bool:
        """Journal every item waiting, each frame in the phase of its capture time; False
        when a source ended."""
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
                self._last_data = t
                if self.parser.frames_ok > self._valid_seen:
                    self._valid_seen, self._last_valid = self.parser.frames_ok, t
            elif kind == "frame":
                self._last_frame = t
                phase = self._phase_at(t)
                if phase == "background":
                    j.append(J.BACKGROUND, payload, t)
                elif phase in ("reference", "perform"):
                    j.append(J.VIDEO, payload, t)
                    self.n_video += 1
                    self._video_times.append(t)
            elif kind == "end":
                j.event("source_end", t, reason=payload)
                self.reason = payload
                return False

    def _status_line(self, phase: str, now: float) -> str:
        vt = self._video_times
        fps = (len(vt) - 1) / (vt[-1] - vt[0]) if len(vt) > 1 and vt[-1] > vt[0] else 0.0
        t0 = self.t_perform
        p = self.parser
        warn = ""
        if now - self._last_data >= 2.0:
            warn += f"  NO SERIAL DATA for {now - self._last_data:.0f} s"
        elif now - self._last_valid >= 2.0:
            warn += "  NO VALID FRAMES (wrong --baud?)"
        if now - self._last_frame >= 1.0:
            warn += f"  NO VIDEO for {now - self._last_frame:.0f} s"
        return (f"{phase:10s} {now - t0 if t0 else 0.0:7.1f} s  video {fps:4.1f} fps "
                f"{self.n_video:6d} frames  serial {p.frames_ok:7d} frames  "
                f"CRC failures {p.crc_failures}  lost {p.lost_frames}{warn}")


@contextlib.contextmanager
def _signals_to(handler):
    """SIGINT and SIGTERM call ``handler`` (None: ignored) inside the block; main thread
    only (elsewhere the block runs as it is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    h = signal.SIG_IGN if handler is None else handler
    old = {s: signal.signal(s, h) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, prev in old.items():
            signal.signal(s, prev)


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
