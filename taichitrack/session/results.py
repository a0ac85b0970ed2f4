"""Store the tracker's results in a session file: :func:`write_tracking`.

``track`` computes everything in memory and calls :func:`write_tracking` once at the end, so
an interrupted ``track`` leaves the file as it was. The write itself touches no recorded
dataset: it builds ``/tracking_new``, flushes, then swaps it in for ``/tracking``, with
SIGINT and SIGTERM held back until it is done.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import threading

import h5py
import numpy as np

from .. import __version__
from ..errors import OutputError
from . import format as fmt
from .reader import Session
from .writer import utc_now


@contextlib.contextmanager
def deferred_signals(signums=(signal.SIGINT, signal.SIGTERM)):
    """Hold back ``signums`` inside the block, then deliver any that arrived.

    Outside the main thread (where handlers cannot be installed) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {}
    for s in signums:
        previous[s] = signal.signal(s, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        for s in dict.fromkeys(received):
            signal.raise_signal(s)


def write_tracking(path, state: np.ndarray, joints: np.ndarray, confidence: np.ndarray,
                   settings: dict, elapsed_s: float, refined_frames: int | None = None) -> None:
    """Add or replace ``/tracking`` in an existing session file.

    Close any :class:`Session` open on ``path`` first. Every argument is checked before the
    file is opened for writing; recorded datasets are never touched.

    Args:
        path: an existing session file.
        state: (N, 38) float64 tracked state vector per video frame (body/state.py layout),
            N = the session's number of video frames.
        joints: (N, 15, 3) float64 tracked joint positions, metres, world frame, JOINTS order.
        confidence: (N, 9) float64 in [0, 1], per body part (PARTS order) and frame.
        settings: the tracker's settings, a JSON-serialisable dict (stored as JSON text).
        elapsed_s: float, wall-clock seconds the tracking took.
        refined_frames: how many of the N frames the refinement took (stored when given).
    Raises:
        ValueError: a bad argument (nothing written).
        InputError: ``path`` is not a valid session.
        OutputError: the file cannot be opened or written.
    """
    st = fmt.check_array("state", state, ("N", 38), np.float64)
    n = st.shape[0]
    jt = fmt.check_array("joints", joints, (n, fmt.N_JOINTS, 3), np.float64)
    conf = fmt.check_array("confidence", confidence, (n, fmt.N_SENSORS), np.float64)
    if conf.size and (conf.min() < 0 or conf.max() > 1):
        raise ValueError(f"Expected confidence in [0, 1], got values {conf.min():g}.."
                         f"{conf.max():g}")
    if not isinstance(settings, dict):
        raise ValueError(f"Expected settings as a dict, got {type(settings).__name__}")
    try:
        settings_json = json.dumps(settings, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Expected JSON-serialisable settings, got {exc}") from None
    elapsed = fmt.check_scalar("elapsed_s", elapsed_s, minimum=0.0)
    if refined_frames is not None and (isinstance(refined_frames, bool) or not (
            isinstance(refined_frames, (int, np.integer)) and 0 <= refined_frames <= n)):
        raise ValueError(f"Expected refined_frames a whole number in 0..{n}, got "
                         f"{refined_frames!r}")
    with Session.open(path) as session:
        n_video = session.n_video_frames
    if not 1 <= n <= n_video:
        raise ValueError(f"Expected one row per video frame from the first (1 to "
                         f"{n_video} rows), got {n} rows")
    check_room(path, n)

    try:
        f = h5py.File(path, "r+", libver=fmt.LIBVER)
    except OSError as exc:
        raise OutputError(path, f"cannot be opened for writing ({exc})") from None
    try:
        with deferred_signals():
            _swap_in(f, st, jt, conf, settings_json, elapsed, refined_frames)
    except (OSError, RuntimeError) as exc:  # h5py raises RuntimeError when a flush fails
        raise OutputError(path, f"could not write the tracking results ({exc})") from None
    finally:
        f.close()


#: bytes a stored /tracking takes besides its arrays (groups, the attributes and their
#: settings' JSON text of a few KiB, HDF5's metadata), with a margin
TRACKING_OVERHEAD = 256 * 1024


def tracking_bytes(n_frames: int) -> int:
    """Bytes the session file may grow by when ``write_tracking`` stores ``n_frames``
    frames: the arrays (state, joints, confidence; float64) and TRACKING_OVERHEAD."""
    per_frame = sum(8 * int(np.prod(shape[1:])) for shape, _ in fmt.TRACKING_DATASETS.values())
    return n_frames * per_frame + TRACKING_OVERHEAD


def _writable(path) -> bool:
    return os.access(path, os.W_OK)


def check_room(path, n_frames: int) -> None:
    """OutputError unless the session file ``path`` can be written and its device has room
    for ``n_frames`` frames of results (``tracking_bytes``), checked before anything is
    written: a write that runs out of space midway can leave HDF5's state in memory broken
    (h5py fails, then crashes on close) and the file grown."""
    if not _writable(path):
        raise OutputError(path, "cannot be written (no permission, or a read-only file "
                                "system); the tracking results are stored in the session "
                                "file: track a copy in a writable folder")
    need = tracking_bytes(n_frames)
    try:
        free = shutil.disk_usage(os.path.dirname(os.path.abspath(path))).free
    except OSError:  # nothing to ask: the write itself will tell
        return
    if free < need:
        raise OutputError(path, f"no room to store the tracking results: they need about "
                                f"{need / 1024:.0f} KiB, the device has {free / 1024:.0f} "
                                f"KiB free")


def _swap_in(f: h5py.File, state, joints, confidence, settings_json: str,
             elapsed_s: float, refined_frames: int | None = None) -> None:
    """Write /tracking_new, flush, then replace /tracking with it."""
    if fmt.TRACKING_NEW in f:  # left by an earlier write that died (power loss, SIGKILL)
        del f[fmt.TRACKING_NEW]
    try:
        g = f.create_group(fmt.TRACKING_NEW)
        g.create_dataset("state", data=state)
        g.create_dataset("joints", data=joints)
        g.create_dataset("confidence", data=confidence)
        fmt.set_text_attr(g, "settings_json", settings_json)
        g.attrs["elapsed_s"] = np.float64(elapsed_s)
        if refined_frames is not None:
            g.attrs["refined_frames"] = np.int64(refined_frames)
        fmt.set_text_attr(g, "completed_utc", utc_now())
        fmt.set_text_attr(g, "software_version", __version__)
        f.flush()
    except BaseException:
        if fmt.TRACKING_NEW in f:
            del f[fmt.TRACKING_NEW]
        raise
    if fmt.TRACKING in f:
        del f[fmt.TRACKING]
    f.move(fmt.TRACKING_NEW, fmt.TRACKING)
    f.flush()


def read_tracking(path) -> dict | None:
    """The ``/tracking`` results of a session file (see :attr:`Session.tracking`), or None."""
    with Session.open(path) as session:
        return session.tracking
