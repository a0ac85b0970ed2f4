"""Where rendered frames go: an MP4 or AVI video, or a folder of PNG images, written
atomically (a temporary sibling renamed onto the target once the last frame is in)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import cv2
import numpy as np
from cv2.utils import logging as _cv_log

from ..atomic import _umask, temp_beside
from ..capture.quiet import native_stderr_silenced
from ..errors import OutputError

#: video containers by suffix: (FourCC, what it is)
VIDEO_CODECS = {".mp4": ("mp4v", "MPEG-4 Part 2 in MP4"), ".avi": ("MJPG", "Motion JPEG in AVI"),
                ".webm": ("VP80", "VP8 in WebM")}
#: what a render may write, for the messages: ".mp4, .avi or .webm file, or a folder ..."
_KINDS = (", ".join(list(VIDEO_CODECS)[:-1]) + f" or {list(VIDEO_CODECS)[-1]} file, or a "
          "folder for PNG frames")
#: the longest side an MPEG-4 Part 2 frame may have, px
MP4_MAX_SIDE = 8190


def output_kind(path) -> str:
    """"mp4", "avi", "webm" or "png" (a folder of PNG frames) for an output path; ValueError for
    anything else. A folder is a path with no suffix, one ending in a slash, or an
    existing folder."""
    s = str(path)
    p = Path(s)
    if s in ("", "-"):
        raise ValueError(f"frames cannot go to {'stdout' if s else 'an empty path'}; give "
                         f"a {_KINDS}")
    if p.name.lower() in VIDEO_CODECS:  # ".mp4": a hidden file with no name
        raise ValueError(f"{s}: give the video a name, e.g. overlay{p.name}")
    if s.endswith(("/", os.sep)) or p.is_dir() or p.suffix == "":
        return "png"
    if p.suffix.lower() in VIDEO_CODECS:
        return p.suffix.lower()[1:]
    raise ValueError(f"{s}: cannot write '{p.suffix}' files; give a {_KINDS}")


class FrameSink:
    """Receives rendered frames of one size and puts them at ``path`` when closed.

    Use as a context manager: on success the output appears at once (a video replaces an
    existing file; a folder must not exist or be empty); on an exception nothing changes
    at ``path``.

    Args:
        path: .mp4, .avi, .webm or a folder (see :func:`output_kind`).
        fps: frames per second of a video. size: (width, height) px of every frame.
    """

    def __init__(self, path, fps: float, size: tuple[int, int]):
        self.path = Path(str(path).rstrip("/" + os.sep) or str(path))
        self.kind = output_kind(path)
        self.size = (int(size[0]), int(size[1]))
        # MPEG-4 needs even sides: such frames get a black column or row added
        even = self.kind == "mp4"
        #: (width, height) of the frames as written, px
        self.frame_size = tuple(v + (v % 2 if even else 0) for v in self.size)
        if even and max(self.frame_size) > MP4_MAX_SIDE:
            raise OutputError(self.path, f"frames of {self.size[0]}x{self.size[1]} px are "
                                         f"too large for MP4 (at most {MP4_MAX_SIDE} px a "
                                         "side); use a smaller --scale, .avi or a folder")
        self.fps = float(fps)
        self.count = 0
        folder = self.path.parent
        if not folder.is_dir():
            raise OutputError(self.path, f"folder {folder} does not exist")
        if self.kind == "png":
            if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
                raise OutputError(self.path, "already exists and is not an empty folder; "
                                             "refusing to overwrite it")
            self._tmp = temp_beside(self.path, folder=True)
            self._writer = None
        else:
            if self.path.is_dir():
                raise OutputError(self.path, "is a folder")
            self._tmp = temp_beside(self.path, suffix=f".tmp.{self.kind}")
            fourcc = cv2.VideoWriter_fourcc(*VIDEO_CODECS["." + self.kind][0])
            with native_stderr_silenced():
                self._writer = cv2.VideoWriter(str(self._tmp), fourcc, self.fps,
                                               self.frame_size)
            if not self._writer.isOpened():
                self._discard()
                raise OutputError(self.path, f"OpenCV cannot write {self.kind} video here "
                                             f"(no {VIDEO_CODECS['.' + self.kind][1]} "
                                             "encoder)")

    def write(self, frame: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 BGR frame."""
        if frame.shape != (self.size[1], self.size[0], 3) or frame.dtype != np.uint8:
            raise ValueError(f"Expected a ({self.size[1]}, {self.size[0]}, 3) uint8 frame, "
                             f"got {frame.shape} {frame.dtype}")
        if self._writer is not None:
            if self.frame_size != self.size:
                frame = cv2.copyMakeBorder(frame, 0, self.frame_size[1] - self.size[1], 0,
                                           self.frame_size[0] - self.size[0],
                                           cv2.BORDER_CONSTANT, value=(0, 0, 0))
            level = _cv_log.getLogLevel()
            _cv_log.setLogLevel(_cv_log.LOG_LEVEL_ERROR)  # a failed write: judged at the end
            try:
                self._writer.write(frame)
            finally:
                _cv_log.setLogLevel(level)
        else:
            name = self._tmp / f"frame_{self.count:05d}.png"
            if not cv2.imwrite(str(name), frame):
                raise OutputError(name, "could not be written")
        self.count += 1

    def __enter__(self) -> FrameSink:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._discard()
            return
        try:
            self._commit()
        except BaseException:
            self._discard()
            raise

    def _commit(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            if self.count and self._tmp.stat().st_size == 0:
                raise OutputError(self.path, "OpenCV wrote an empty video")
            readable = _frames_in(self._tmp)
            if readable != self.count:  # OpenCV's writer reports no failed write
                raise OutputError(self.path, f"the video could not be written whole ("
                                             f"{readable} of its {self.count} frames read "
                                             "back; is the disk full?)")
            os.chmod(self._tmp, 0o666 & ~_umask())
            os.replace(self._tmp, self.path)
            return
        os.chmod(self._tmp, 0o777 & ~_umask())
        if self.path.is_dir():
            self.path.rmdir()  # empty (checked at the start); fails if it filled meanwhile
        os.rename(self._tmp, self.path)

    def _discard(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self._tmp.is_dir():
            shutil.rmtree(self._tmp, ignore_errors=True)
        elif self._tmp.exists():
            self._tmp.unlink()


def _frames_in(path: Path) -> int:
    """How many frames of the video file ``path`` OpenCV can read back: the count its
    header gives, if its last frame is there (a seek to it and one frame read, not the
    whole video decoded); else the frames up to where reading stopped (0 when it does not
    open: an MP4 cut short has no index)."""
    with native_stderr_silenced():
        cap = cv2.VideoCapture(str(path))
        try:
            if not cap.isOpened():
                return 0
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            if n > 0:
                cap.set(cv2.CAP_PROP_POS_FRAMES, n - 1)
                if not cap.grab():
                    return max(0, int(cap.get(cv2.CAP_PROP_POS_FRAMES)))
            return max(n, 0)
        finally:
            cap.release()
