"""Live sources for ``record``: a camera (or a video file playing as one) and the sensor
box's serial port, each read on its own thread and stamped on the host's monotonic clock.

Each source puts ``(kind, t_s, payload)`` items on a queue: ``("frame", t, jpeg bytes)`` or
``("data", t, bytes)``, and once, when it stops by itself, ``("end", t, reason)``.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import cv2

from ..errors import InputError
from ..session import format as fmt
from .quiet import native_stderr_silenced

#: a live camera that delivers no frame for this long is lost, s
CAMERA_TIMEOUT_S = 2.0
#: a stream URL's open and read timeouts, ms
URL_TIMEOUT_MS = 5000
#: the serial reader's timeout: bytes are stamped at most this late, s
READ_S = 0.01


class VideoSource:
    """Frames from a camera index ("0"), a video file, or a stream URL OpenCV opens.

    A live camera is asked for ``width`` x ``height`` at ``fps``; whatever it delivers,
    frames are kept at ``fps`` at most (by their host times) and must be
    ``width`` x ``height`` (the camera file's image size). A video file plays at its own
    frame rate, as a live camera would, and ends the recording when it ends.

    Args:
        spec: "0", "1", ... (a camera index), a path, or a URL.
        width, height: pixels. fps: frames kept per second.
        quality: JPEG quality of the stored frames.
    """

    def __init__(self, spec: str, width: int, height: int, fps: float, quality: int = 90):
        self.spec, self.width, self.height, self.fps = str(spec), width, height, float(fps)
        self.quality = quality
        self.is_file = Path(self.spec).is_file()
        with native_stderr_silenced():  # OpenCV and FFmpeg print their own warnings
            cap = self._open()
        self._cap = cap
        self._thread = None

    def _open(self):
        width, height, fps = self.width, self.height, self.fps
        if self.spec.isdigit() and not self.is_file:
            cap = cv2.VideoCapture(int(self.spec))
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
            cap.set(cv2.CAP_PROP_FPS, fps)
        elif self.is_file or "://" in self.spec:
            cap = (cv2.VideoCapture(self.spec) if self.is_file else cv2.VideoCapture(
                self.spec, cv2.CAP_ANY, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, URL_TIMEOUT_MS,
                                         cv2.CAP_PROP_READ_TIMEOUT_MSEC, URL_TIMEOUT_MS]))
        else:
            raise InputError(self.spec, "no such camera: give a camera index (0, 1, ...), a "
                             "video file or a stream URL")
        if not cap.isOpened():
            if self.is_file:
                raise InputError(self.spec, "not a video OpenCV can read (a camera index, a "
                                 "video file or a stream URL)")
            raise InputError(self.spec, "the camera does not open (is it plugged in, and not "
                             "used by another program?)")
        ok, frame = cap.read()
        if not ok or frame is None:
            cap.release()
            raise InputError(self.spec, "the video file has no frames" if self.is_file else
                             "the camera opened but delivers no frames")
        if frame.shape[:2] != (height, width):
            cap.release()
            raise InputError(self.spec, f"delivers {frame.shape[1]}x{frame.shape[0]} frames "
                             f"but the camera file is calibrated for {width}x{height}")
        self.file_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) if self.is_file else 0.0
        if self.is_file and not 0.5 <= self.file_fps <= 1000:
            cap.release()
            raise InputError(self.spec, f"the video file gives no usable frame rate "
                             f"({self.file_fps:g})")
        self._pending = frame  # the first frame, read to check the size
        return cap

    def start(self, out: queue.Queue, stop: threading.Event) -> None:
        self._thread = threading.Thread(target=self._run, args=(out, stop), daemon=True,
                                        name="camera")
        self._thread.start()

    def join(self, timeout: float = 2.0) -> None:
        """Wait for the reader thread; release the camera once it is out of ``read``
        (a read that never returns keeps it: releasing under a read is undefined)."""
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                return
        self._cap.release()

    def _run(self, out: queue.Queue, stop: threading.Event) -> None:
        period, start = 1.0 / self.fps, time.monotonic()
        due, last_ok, i = 0.0, start, 0
        frame = self._pending
        while not stop.is_set():
            if frame is None:
                if self.is_file:  # play at the file's own rate
                    wait = start + i / self.file_fps - time.monotonic()
                    if wait > 0:
                        stop.wait(wait)
                ok, frame = self._cap.read()
                if not ok or frame is None:
                    frame = None
                    now = time.monotonic()
                    if self.is_file:
                        out.put(("end", now, "the video file ended"))
                        return
                    if now - last_ok > CAMERA_TIMEOUT_S:
                        out.put(("end", now, f"the camera delivered no frame for "
                                 f"{CAMERA_TIMEOUT_S:g} s (unplugged?)"))
                        return
                    stop.wait(0.01)
                    continue
            t = time.monotonic()
            last_ok, i = t, i + 1
            if frame.shape[:2] != (self.height, self.width):
                out.put(("end", t, f"the camera changed its frame size to "
                         f"{frame.shape[1]}x{frame.shape[0]}"))
                return
            if t >= due - 0.25 * period:  # keep at most fps frames a second
                due = max(due + period, t + 0.5 * period) if due else t + period
                out.put(("frame", t, fmt.encode_frame(frame, "jpeg", self.quality).tobytes()))
            frame = None


class SerialSource:
    """The sensor box's byte stream from a serial port or any pyserial URL (``socket://``,
    ``loop://``, ``rfc2217://``): chunks as read, stamped when read."""

    def __init__(self, url: str, baudrate: int = 115200):
        import serial

        self.url = str(url)
        try:
            # a read returns what came within READ_S: one chunk per call, whatever the port
            # (a socket:// port's in_waiting says only 0 or 1)
            self._port = serial.serial_for_url(self.url, baudrate=baudrate, timeout=READ_S)
        except serial.SerialException as exc:
            text = str(exc)
            hint = (" (add yourself to the 'dialout' group, then log in again)"
                    if "ermission" in text else "")
            raise InputError(self.url, f"cannot open the serial port: {text}{hint}") from None
        except ValueError as exc:
            raise InputError(self.url, f"not a serial port or pyserial URL ({exc})") from None
        self._serial_error = serial.SerialException
        self._thread = None

    def start(self, out: queue.Queue, stop: threading.Event) -> None:
        self._thread = threading.Thread(target=self._run, args=(out, stop), daemon=True,
                                        name="serial")
        self._thread.start()

    def join(self, timeout: float = 2.0) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
        try:
            self._port.close()
        except (OSError, self._serial_error):  # already gone with the cable
            pass

    def _run(self, out: queue.Queue, stop: threading.Event) -> None:
        port = self._port
        while not stop.is_set():
            try:
                data = port.read(65536)
            except (OSError, self._serial_error) as exc:
                out.put(("end", time.monotonic(), f"the serial port failed ({exc}; cable "
                         "pulled?)"))
                return
            if data:
                out.put(("data", time.monotonic(), data))
