"""Bring a session recorded by other tools in: a video file, a serial log, the camera file and
the subject file become one session file (docs/import.md).

The clocks (docs/session-format.md, "Clocks and frames"):

- **Video**: frame i is at ``t_s = i / fps``; the session clock has its 0 at video frame 0.
  ``fps`` is the file's frame rate (``CAP_PROP_FPS``) unless the caller gives one; a file
  without a usable rate is refused. The container's own time stamps
  (``CAP_PROP_POS_MSEC``) are only compared with ``i / fps``: a disagreement of more than
  half a frame (a variable frame rate) is reported as a warning.
- **Accelerometers**: the serial log's first complete frame was sampled at video frame 0
  plus ``accel_offset_s``; every frame's time follows from the device clock,
  ``t_s = ClockMap(accel_offset_s, drift=0)(device_s)``. A log carries no host times, so
  the box's drift (up to 100 ppm, SENSOR_PROTOCOL.md) cannot be estimated from it and is
  taken as 0: over a 10-minute session the accelerometer times may be off by up to 60 ms
  at the end.

The file stores the clock map in the format's terms,
``t_s = clock_offset_s + (1 + clock_drift) * t_device_unwrapped_s`` with the device clock
unwrapped from the first frame's raw ``t_us`` (as ``simulate`` stores it), so
``clock_offset_s = accel_offset_s - t_us[0] * 1e-6``.
"""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from ..body.camera import Camera
from ..body.state import JOINTS, STATE_DIM
from ..body.subject import Subject
from ..errors import InputError, OutputError
from .protocol import AccelCalibration
from .quiet import native_stderr_silenced
from .stream import N_SENSORS, AccelStream, ClockMap, decode_stream, restarts

#: Frames of a background video kept at most (spread evenly over a longer video).
MAX_BACKGROUND_FRAMES = 300
#: Frame rates accepted from a file or the caller, Hz.
FPS_RANGE = (0.1, 1000.0)
#: Bytes read from the serial log at a time.
_LOG_CHUNK = 1 << 16
#: Keys of a ground-truth file (``simulate --loose`` writes one).
GROUND_TRUTH_KEYS = ("state", "joints", "subject_toml")


def _bgr(frame, path: Path) -> np.ndarray:
    """A frame as OpenCV returned it -> (H, W, 3) uint8 BGR."""
    if frame.dtype != np.uint8:
        raise InputError(path, f"frames of dtype {frame.dtype} are not supported (8-bit "
                               f"video only)")
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.ndim == 3 and frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    if frame.ndim == 3 and frame.shape[2] == 3:
        return frame
    raise InputError(path, f"frames of shape {frame.shape} are not images")


class VideoFile:
    """A video file that OpenCV reads (cv2.VideoCapture), read frame by frame.

    Attributes:
        path: the file.
        rate_hz: the frame rate the file declares (CAP_PROP_FPS), Hz; NaN when it has none.
        frame_count: the number of frames the file declares, or None when unknown (the
            declared count can be wrong; the frames read are what counts).

    OpenCV and FFmpeg print their own complaints about a damaged file on descriptor 2;
    :func:`import_session` reads with it silenced (``native_stderr_silenced``).
    """

    def __init__(self, path, what: str = "video"):
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(self.path, f"{what} file not found" if not self.path.exists()
                             else f"is a folder, not a {what} file")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise InputError(self.path, "OpenCV cannot read it as a video (not a video file, "
                                        "an unknown codec or a damaged file)")
        self._cap = cap
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        self.rate_hz = fps if math.isfinite(fps) and fps > 0 else math.nan
        count = cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count = int(count) if math.isfinite(count) and 0 < count < 2**31 else None

    def read(self):
        """The next frame: (pos_s, bgr) or None at the end.

        pos_s: the container's time stamp of the frame (CAP_PROP_POS_MSEC / 1000), s, or
        NaN when it gives none; bgr: (H, W, 3) uint8 BGR.
        """
        ok, frame = self._cap.read()
        if not ok or frame is None:
            return None
        pos = float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
        return (pos if math.isfinite(pos) else math.nan), _bgr(frame, self.path)

    def skip(self) -> bool:
        """Move past one frame without converting it; False at the end."""
        return bool(self._cap.grab())

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> VideoFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_size(path: Path, bgr: np.ndarray, camera: Camera, camera_path) -> None:
    h, w = bgr.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise InputError(path, f"frames are {w}x{h} pixels but the camera file {camera_path} "
                               f"is calibrated for {camera.width}x{camera.height}")


def frame_rate(video: VideoFile, fps: float | None) -> float:
    """The frame rate to time the video by, Hz: ``fps`` if given, else the file's."""
    lo, hi = FPS_RANGE
    if fps is not None:
        fps = float(fps)
        if not (math.isfinite(fps) and lo <= fps <= hi):
            raise ValueError(f"--fps must be within {lo:g}..{hi:g} frames per second, "
                             f"got {fps:g}")
        return fps
    if math.isnan(video.rate_hz):
        raise InputError(video.path, "the file declares no frame rate; give it with --fps")
    if not lo <= video.rate_hz <= hi:
        raise InputError(video.path, f"the file declares an implausible frame rate of "
                                     f"{video.rate_hz:g} frames per second; give the real "
                                     f"one with --fps")
    return video.rate_hz


def read_serial_log(path) -> AccelStream:
    """Decode a serial log (frames back to back as they came off the wire), in chunks.

    Refuses a log without valid 9-sensor frames and one in which the box restarted (its
    clock steps back, or away from its frame counter: one offset cannot place both parts).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "serial log not found" if not path.exists()
                         else "is a folder, not a serial log")

    def chunks():
        with open(path, "rb") as fh:
            while True:
                b = fh.read(_LOG_CHUNK)
                if not b:
                    return
                yield b

    size = path.stat().st_size
    stream = decode_stream(chunks())
    if len(stream) == 0:
        if stream.other_sizes:
            raise InputError(path, f"none of its {stream.other_sizes} frames carries "
                                   f"{N_SENSORS} sensors (the standard suit's)")
        raise InputError(path, f"no valid sensor frame in its {size} bytes (CRC failures: "
                               f"{stream.crc_failures}); is it a serial log of the box "
                               f"(SENSOR_PROTOCOL.md)?")
    back = restarts(stream)
    if back.size:
        k = int(back[0])
        raise InputError(path, f"the device clock jumps at frame {k} (seq "
                               f"{int(stream.seq[k])}) against its frame counter: did the box "
                               f"restart? Split the log there and import each part")
    return stream


def load_ground_truth(path) -> dict:
    """Read a ground-truth file (``simulate --loose`` writes ``ground_truth.npz``).

    Returns a dict with state (N, 38) float64 (body/state.py layout), joints (N, 15, 3)
    float64 metres world frame, and subject, the true Subject; N is checked against the
    video by the caller.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "ground-truth file not found")
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":  # what np.load would try next is a pickle
            raise InputError(path, "not a ground-truth .npz file (a NumPy .npz archive, as "
                                   "simulate --loose writes)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in GROUND_TRUTH_KEYS if k not in z.files]
            if missing:
                raise InputError(path, f"ground-truth file lacks '{missing[0]}'")
            state = np.asarray(z["state"], np.float64)
            joints = np.asarray(z["joints"], np.float64)
            toml = str(z["subject_toml"])
    except InputError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(path, f"not a ground-truth .npz file ({exc})") from None
    n = state.shape[0] if state.ndim == 2 else -1
    if state.shape != (n, STATE_DIM) or n < 1:
        raise InputError(path, f"'state' must have shape (N, {STATE_DIM}), got {state.shape}")
    if joints.shape != (n, len(JOINTS), 3):
        raise InputError(path, f"'joints' must have shape ({n}, {len(JOINTS)}, 3), got "
                               f"{joints.shape}")
    if not (np.isfinite(state).all() and np.isfinite(joints).all()):
        raise InputError(path, "the ground truth contains NaN or inf")
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python < 3.11
        import tomli as tomllib
    try:
        subject = Subject.from_dict(tomllib.loads(toml))
    except (tomllib.TOMLDecodeError, ValueError, TypeError) as exc:
        raise InputError(path, f"bad 'subject_toml' ({exc})") from None
    return {"state": state, "joints": joints, "subject": subject}


@dataclass(frozen=True)
class _Inputs:
    camera: Camera
    subject: Subject
    stream: AccelStream
    ground_truth: dict | None


def _check_output(output: Path) -> None:
    if output.is_dir():
        raise OutputError(output, "is a folder, not a session file")
    if os.path.lexists(output):
        raise OutputError(output, "already exists; refusing to overwrite it")
    folder = output.parent
    if not folder.is_dir():
        raise OutputError(output, f"folder {folder} does not exist")


def import_session(output, video, serial_log, camera_file, subject_file, background=None,
                   accel_offset_s: float = 0.0, fps: float | None = None,
                   calibration: AccelCalibration | None = None, ground_truth=None,
                   max_background_frames: int = MAX_BACKGROUND_FRAMES,
                   encoding: str = "jpeg", quality: int = 90, progress: bool = True) -> dict:
    """Write a new session file (source "import") from loose recorded files.

    Everything is checked before the session file is begun, except what only reading the
    whole video shows; on any error nothing is left at ``output`` (SessionWriter).

    Args:
        output: the session file to create; an existing file is refused.
        video: any video file OpenCV reads; its frames must be the camera's image size.
        serial_log: the box's frames back to back as they came off the wire.
        camera_file: the camera file (OpenCV FileStorage YAML, CONVENTIONS.md).
        subject_file: the subject file (TOML, docs/subject-file.md).
        background: optional video of the empty scene; all its frames are stored, or
            ``max_background_frames`` spread evenly over a longer one, with t_s 0.0
            (unknown).
        accel_offset_s: session time, s, at which the log's first complete frame was
            sampled (0: at video frame 0).
        fps: the video's frame rate, Hz, overriding the file's (None: the file's).
        calibration: a per-axis accelerometer calibration with (9, 3) arrays (offset in
            counts, counts_per_g), or None for the protocol's default.
        ground_truth: optional ground-truth file (``load_ground_truth``) stored as
            /ground_truth; one row per video frame.
        encoding, quality: how frames are stored ("jpeg" at ``quality``, or "png").
        progress: a progress bar on stderr while the video is read.
    Returns:
        dict: video_frames, fps, duration_s, background_frames, accel_frames,
        crc_failures, lost_frames, bytes_dropped, accel_span_s ((first, last) t_s),
        warnings (list of str, each "<file>: <problem>").
    """
    from ..session import SessionWriter

    output = Path(output)
    offset = float(accel_offset_s)
    if not math.isfinite(offset):
        raise ValueError(f"--accel-offset must be a finite number of seconds, got {offset}")
    if calibration is not None and calibration.offset.shape != (N_SENSORS, 3):
        raise ValueError(f"Expected an accelerometer calibration for {N_SENSORS} sensors, "
                         f"got offset of shape {calibration.offset.shape}")
    cal = calibration or AccelCalibration.default(N_SENSORS)
    mb = int(max_background_frames)
    if mb < 0:
        raise ValueError(f"Expected max_background_frames >= 0, got {max_background_frames}")
    _check_output(output)
    inputs = _Inputs(Camera.load(camera_file), Subject.load(subject_file),
                     read_serial_log(serial_log),
                     load_ground_truth(ground_truth) if ground_truth is not None else None)
    cam = inputs.camera
    warnings: list[str] = []
    stream = inputs.stream
    if stream.other_sizes:
        warnings.append(f"{serial_log}: {stream.other_sizes} frames carrying other than "
                        f"{N_SENSORS} sensors were left out")

    with contextlib.ExitStack() as stack:
        err = stack.enter_context(native_stderr_silenced())  # left last, after the writer
        vid = stack.enter_context(VideoFile(video))
        rate = frame_rate(vid, fps)
        first = vid.read()
        if first is None:
            raise InputError(vid.path, "holds no video frames")
        _check_size(vid.path, first[1], cam, camera_file)
        bg = stack.enter_context(VideoFile(background, "background video")) \
            if background is not None else None

        clock = ClockMap(offset, 0.0)
        t_s = clock(stream.device_s)
        file_offset = clock.stored_offset(int(stream.t_us[0]))

        w = stack.enter_context(SessionWriter(output, "import", cam, inputs.subject,
                                              cam.width, cam.height, encoding=encoding,
                                              quality=quality))
        n_bg = _copy_background(w, bg, cam, camera_file, mb) if bg is not None else 0
        pos, n = _copy_video(w, vid, first, rate, cam, camera_file, progress, err)
        w.add_accel(stream.counts, stream.t_us, stream.seq, t_s)
        w.set_accel_meta(cal.offset, cal.counts_per_g, crc_failures=stream.crc_failures,
                         lost_frames=stream.lost_frames, bytes_dropped=stream.bytes_dropped,
                         clock_offset_s=file_offset, clock_drift=clock.drift)
        gt = inputs.ground_truth
        if gt is not None:
            if gt["state"].shape[0] != n:
                raise InputError(ground_truth, f"has {gt['state'].shape[0]} rows but the "
                                               f"video {video} has {n} frames")
            w.set_ground_truth(gt["state"], gt["joints"], gt["subject"])

    warnings += _timing_warnings(video, pos, rate, fps is not None)
    if vid.frame_count is not None and vid.frame_count - n > max(2, 0.01 * vid.frame_count):
        warnings.append(f"{video}: read {n} frames of the {vid.frame_count} the file "
                        f"declares (a damaged or cut file?)")
    video_end = (n - 1) / rate
    if t_s[-1] < 0.0 or t_s[0] > video_end:
        warnings.append(f"{serial_log}: its frames ({t_s[0]:.2f} .. {t_s[-1]:.2f} s) do not "
                        f"overlap the video (0 .. {video_end:.2f} s); check --accel-offset")
    if background is None or n_bg < 2:
        warnings.append(f"{output}: {n_bg} background frames; tracking with the video needs "
                        f"at least 2 (give --background, or track with --no-video)")
    return {"video_frames": n, "fps": rate, "duration_s": n / rate,
            "background_frames": n_bg, "accel_frames": len(stream),
            "crc_failures": stream.crc_failures, "lost_frames": stream.lost_frames,
            "bytes_dropped": stream.bytes_dropped,
            "accel_span_s": (float(t_s[0]), float(t_s[-1])), "warnings": warnings}


def _copy_video(w, vid: VideoFile, first, rate: float, cam: Camera, camera_file, progress,
                err):
    """Stream every frame of ``vid`` into ``w`` at t_s = i / rate, the progress bar on
    ``err``; return the container's time stamps (N,) float64 s (NaN where none) and N."""
    pos = [first[0]]
    w.add_video_frame(first[1], 0.0)
    with tqdm(total=vid.frame_count, desc="import", unit="frame", disable=not progress,
              leave=False, file=err) as bar:
        bar.update(1)
        while True:
            nxt = vid.read()
            if nxt is None:
                break
            _check_size(vid.path, nxt[1], cam, camera_file)
            w.add_video_frame(nxt[1], len(pos) / rate)
            pos.append(nxt[0])
            bar.update(1)
    return np.asarray(pos, np.float64), len(pos)


def _copy_background(w, bg: VideoFile, cam: Camera, camera_file, cap: int) -> int:
    """Store the background video's frames (at most ``cap``, spread evenly when its
    declared frame count is larger), t_s 0.0 (unknown); return how many."""
    stride = 1
    if bg.frame_count is not None and bg.frame_count > cap > 0:
        stride = -(-bg.frame_count // cap)
    kept = i = 0
    while kept < cap:
        if i % stride:
            if not bg.skip():
                break
        else:
            nxt = bg.read()
            if nxt is None:
                break
            _check_size(bg.path, nxt[1], cam, camera_file)
            w.add_background_frame(nxt[1], 0.0)
            kept += 1
        i += 1
    if kept == 0 and cap > 0:
        raise InputError(bg.path, "holds no video frames")
    return kept


def _timing_warnings(video, pos: np.ndarray, rate: float, fps_given: bool) -> list[str]:
    """Compare the container's time stamps (N,) s with i / rate (the rule)."""
    if fps_given or pos.size < 2 or not np.isfinite(pos).all():
        return []
    rel = pos - pos[0]
    if not (np.diff(rel) > 0).all():  # no usable stamps (all 0, or not per frame)
        return []
    dev = np.abs(rel - np.arange(pos.size) / rate)
    worst = float(dev.max())
    if worst <= 0.5 / rate:
        return []
    return [f"{video}: the container's frame times differ from i / {rate:g} fps by up to "
            f"{worst:.3f} s (a variable frame rate?); the session uses i / fps"]
