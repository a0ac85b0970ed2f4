"""Commands that capture: record, and repair of a recording that did not finish."""

from __future__ import annotations

import os
import sys

import click

from ._common import _friendly, no_stdout
from ._framing import check_recorded


@click.command()
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="session file to create (never overwritten)")
@click.option("--camera", "camera_spec", required=True, metavar="0|FILE|URL",
              help="camera index, a video file (plays at its own rate) or a stream URL")
@click.option("--serial", "serial_url", required=True, metavar="PORT|URL",
              help="the sensor box's serial port, or any pyserial URL (socket://, loop://)")
@click.option("--camera-calib", required=True, type=click.Path(dir_okay=False),
              help="camera file (CONVENTIONS.md); its image size is the video's size")
@click.option("--subject", "subject_path", required=True, type=click.Path(dir_okay=False),
              help="subject file (TOML, docs/subject-file.md)")
@click.option("--accel-calib", type=click.Path(dir_okay=False),
              help="per-axis accelerometer calibration (taichitrack calibrate accel)")
@click.option("--duration", type=float, help="seconds of performance (default: until Ctrl-C)")
@click.option("--fps", default=10.0, show_default=True, help="video frames kept per second")
@click.option("--baud", default=115200, show_default=True, help="serial baud rate")
@click.option("--background-seconds", default=3.0, show_default=True,
              help="length of the empty-scene phase")
@click.option("--countdown-seconds", default=5.0, show_default=True,
              help="time to step in before the reference-pose hold")
@click.option("--reference-seconds", default=2.0, show_default=True,
              help="length of the reference-pose hold (at least 1)")
@click.option("--yes", is_flag=True, help="unattended: never wait for Enter")
@click.option("--quiet", is_flag=True, help="no live status line")
@_friendly
def record(output, camera_spec, serial_url, camera_calib, subject_path, accel_calib, duration,
           fps, baud, background_seconds, countdown_seconds, reference_seconds, yes, quiet):
    """Record a session from a webcam and the body-sensor box.

    Guides the person on stderr: the empty scene, then the reference pose held still,
    then the performance, until Ctrl-C or --duration. Unattended (--yes, or stdin not a
    terminal) each phase lasts its set time. What is captured is synced to
    OUTPUT.journal at least every half second; if the recorder is killed, run
    'taichitrack repair OUTPUT'.
    """
    from ..body.camera import Camera
    from ..body.subject import Subject
    from ..capture.journal import journal_path
    from ..capture.recorder import Recorder, RecordOptions
    from ..capture.sources import SerialSource, VideoSource
    from ..errors import OutputError

    no_stdout(output, "a session file", ".h5")
    for path in (output, journal_path(output)):
        if os.path.lexists(path):
            raise OutputError(path, "already exists; refusing to overwrite a recording")
    folder = os.path.dirname(output) or "."
    if not os.path.isdir(folder):
        raise OutputError(output, f"folder {folder} does not exist")
    camera = Camera.load(camera_calib)
    subject = Subject.load(subject_path)
    calibration = None
    if accel_calib is not None:
        from ..capture.accel_calibration import load_accel_calibration

        calibration = load_accel_calibration(accel_calib)
    attended = not yes and sys.stdin.isatty()
    opts = RecordOptions(fps=fps, background_s=background_seconds, countdown_s=countdown_seconds,
                         reference_s=reference_seconds, duration_s=duration,
                         wait_for_enter=attended)
    serial = SerialSource(serial_url, baud)
    try:
        video = VideoSource(camera_spec, camera.width, camera.height, fps)
    except BaseException:
        serial.join(0.0)
        raise
    status = None if quiet else _StatusLine()
    rec = Recorder(output, camera, subject, video, serial, opts, calibration,
                   say=status.say if status else lambda m: click.echo(m, err=True),
                   status=status)
    s = rec.run()
    click.echo(f"wrote {output}: {s.video_frames} video frames ({s.duration_s:.1f} s), "
               f"{s.background_frames} background frames, {s.accel_frames} accelerometer "
               f"frames ({s.crc_failures} CRC failures, {s.lost_frames} lost)"
               + _notes(s), err=True)
    check_recorded(output)


def _notes(s) -> str:
    """What a replay summary ``s`` has to say beyond the counts."""
    out = ""
    if s.dropped_frames:
        out += f"; {s.dropped_frames} frames that did not decode left out"
    if s.damaged_bytes:
        out += f"; {s.damaged_bytes} bytes of damaged journal records left out"
    if s.box_restarts:
        out += (f"; the sensor box restarted {s.box_restarts} time"
                f"{'s' if s.box_restarts > 1 else ''} (each stretch timed on its own)")
    return out


class _StatusLine:
    """The live status line on stderr: rewritten in place on a terminal (guidance lines
    print above it), else printed every 5 s."""

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.shown = False
        self.last = 0.0

    def __call__(self, line):
        import time

        if line is None:
            self._clear()
        elif self.tty:
            click.echo(f"\r{line}\x1b[K", err=True, nl=False)
            self.shown = True
        elif time.monotonic() - self.last >= 5.0:
            self.last = time.monotonic()
            click.echo(line, err=True)

    def say(self, message: str) -> None:
        self._clear()
        click.echo(message, err=True)

    def _clear(self):
        if self.shown:
            click.echo("\r\x1b[K", err=True, nl=False)
            self.shown = False


@click.command(short_help="Rebuild the session file of an interrupted recording.")
@click.argument("recording", type=click.Path())
@_friendly
def repair(recording):
    """Make the session file of a recording that did not finish (killed, power cut).

    RECORDING is the session file that was being recorded (its OUTPUT.journal is
    read) or the journal itself. Everything synced before the end is kept."""
    from ..capture.replay import find_journal, replay, session_for
    from ..errors import OutputError

    journal = find_journal(recording)
    target = session_for(journal)
    if os.path.lexists(target):
        raise OutputError(target, f"already exists; move it away to rebuild it from "
                          f"{journal.name}")
    s = replay(journal, target, progress=True)
    journal.unlink()
    torn = f"; {s.torn_bytes} bytes of a torn last record left out" if s.torn_bytes else ""
    torn += _notes(s)
    click.echo(f"recovered {target}: {s.video_frames} video frames ({s.duration_s:.1f} s), "
               f"{s.background_frames} background frames, {s.accel_frames} accelerometer "
               f"frames{torn}", err=True)
