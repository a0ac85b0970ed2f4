"""Keep what native libraries (OpenCV, FFmpeg) print on stderr out of taichitrack's output."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def native_stderr_silenced():
    """Silence what native code prints on file descriptor 2 while OpenCV opens or reads videos.

    OpenCV's AVI parser and FFmpeg's decoders print lines such as ``Unexpected element`` or
    ``[mjpeg @ 0x...] overread 8`` for a damaged file; taichitrack reports what it finds
    as one clear line instead. Yields the stream that progress output should go to: the
    real stderr (a duplicate of the original descriptor 2), or sys.stderr itself when that
    is not descriptor 2 (a test runner capturing it). The redirection is process-wide:
    whatever else writes to descriptor 2 meanwhile (another thread) is lost too.
    """
    try:
        sys.stderr.flush()
        own = sys.stderr.fileno() == 2
    except (OSError, ValueError, AttributeError):  # a captured stderr without a descriptor
        own = False
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2 at all: nothing to silence
        yield sys.stderr
        return
    stream = os.fdopen(os.dup(saved), "w", buffering=1) if own else sys.stderr
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
        finally:
            os.close(devnull)
        yield stream
    finally:
        if own:
            stream.close()
        else:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
