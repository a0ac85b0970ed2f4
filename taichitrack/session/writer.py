"""Write a session file in one go (simulator, importer): :class:`SessionWriter`.

Everything goes into a temporary sibling ``.<name>.<random>.tmp``; only a successful
:meth:`SessionWriter.close` renames it onto the target. The layout is created whole when the
writer opens (fixed-size types only), as SWMR mode will need for live recording.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..atomic import temp_beside
from ..body.camera import Camera
from ..body.subject import Subject
from ..errors import OutputError
from . import format as fmt

#: the first bytes of an encoded frame, per encoding
_MAGIC = {"jpeg": b"\xff\xd8\xff", "png": b"\x89PNG"}


def utc_now() -> str:
    """The current UTC time as ISO 8601 text, e.g. ``2026-05-09T07:35:25.123456Z``."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat().replace("+00:00", "Z")


class SessionWriter:
    """Create one session file.

    Args:
        path: the session file to create; must not exist (unless ``overwrite``).
        source: "simulate", "record" or "import".
        camera: the calibrated camera (image size must equal ``width`` x ``height``).
        subject: the subject as measured (stored as its TOML text).
        width, height: video frame size, pixels.
        encoding: "jpeg" (lossy, small) or "png" (lossless) for /video and /background.
        quality: JPEG quality 1..100.
        overwrite: replace an existing file at ``path`` (never used for recordings).

    Use as a context manager: leaving the ``with`` normally calls :meth:`close`, an
    exception calls :meth:`abort` (the temporary file is deleted, ``path`` untouched).
    """

    def __init__(self, path, source: str, camera: Camera, subject: Subject, width: int,
                 height: int, encoding: str = "jpeg", quality: int = 90,
                 overwrite: bool = False):
        self.path = Path(path)
        if source not in fmt.SOURCES:
            raise ValueError(f"Expected source one of {fmt.SOURCES}, got {source!r}")
        if encoding not in fmt.ENCODINGS:
            raise ValueError(f"Expected encoding 'jpeg' or 'png', got {encoding!r}")
        if not isinstance(camera, Camera):
            raise ValueError(f"Expected camera as a Camera, got {type(camera).__name__}")
        if not isinstance(subject, Subject):
            raise ValueError(f"Expected subject as a Subject, got {type(subject).__name__}")
        self.width, self.height = fmt.check_count("width", width), fmt.check_count(
            "height", height)
        if (self.width, self.height) != (camera.width, camera.height):
            raise ValueError(f"Expected a video size equal to the camera's image size "
                             f"{camera.width}x{camera.height}, got {self.width}x{self.height}")
        q = fmt.check_count("quality", quality)
        if not 1 <= q <= 100:
            raise ValueError(f"Expected quality 1..100, got {quality!r}")
        self.encoding, self.quality, self.overwrite = encoding, q, bool(overwrite)
        if self.path.is_dir():
            raise OutputError(self.path, "is a folder, not a session file")
        if self.path.exists() and not self.overwrite:
            raise OutputError(self.path, "already exists; refusing to overwrite it")
        folder = self.path.parent
        if not folder.is_dir():
            raise OutputError(self.path, f"folder {folder} does not exist")
        self.tmp_path = temp_beside(self.path)
        self._last_t = -np.inf
        self._closed = False
        try:
            self._f = h5py.File(self.tmp_path, "w", libver=fmt.LIBVER, fs_strategy="fsm",
                                fs_persist=True, rdcc_nbytes=fmt.CHUNK_CACHE_BYTES)
            self._create_layout(source, camera, subject)
        except BaseException:
            self.abort()
            raise

    # -- layout ---------------------------------------------------------------------------
    def _create_layout(self, source: str, camera: Camera, subject: Subject) -> None:
        f = self._f
        fmt.set_text_attr(f, "format", fmt.FORMAT)
        f.attrs["format_version"] = np.int64(fmt.FORMAT_VERSION)
        fmt.set_text_attr(f, "created_utc", utc_now())
        fmt.set_text_attr(f, "source", source)
        fmt.set_text_attr(f, "software_version", __version__)

        cam = f.create_group(fmt.CAMERA)
        cam.attrs["image_width"] = np.int64(camera.width)
        cam.attrs["image_height"] = np.int64(camera.height)
        cam.create_dataset("camera_matrix", data=camera.K.astype(np.float64))
        cam.create_dataset("distortion_coefficients", data=camera.dist.reshape(5))
        cam.create_dataset("rotation", data=camera.R.astype(np.float64))
        cam.create_dataset("translation", data=camera.t.reshape(3))

        fmt.set_text_attr(f.create_group(fmt.SUBJECT), "toml", subject.to_toml())

        self._row_bytes = fmt.max_frame_bytes(self.width, self.height)
        for group in (fmt.VIDEO, fmt.BACKGROUND):
            g = f.create_group(group)
            fmt.set_text_attr(g, "encoding", self.encoding)
            g.attrs["width"] = np.int64(self.width)
            g.attrs["height"] = np.int64(self.height)
            nb = self._row_bytes
            g.create_dataset("data", shape=(0, nb), maxshape=(None, nb), dtype=np.uint8,
                             chunks=(1, min(nb, fmt.FRAME_CHUNK)), compression="lzf",
                             fillvalue=0)
            g.create_dataset("nbytes", shape=(0,), maxshape=(None,), dtype=np.int32,
                             chunks=(fmt.ACCEL_CHUNK,))
            g.create_dataset("t_s", shape=(0,), maxshape=(None,), dtype=np.float64,
                             chunks=(fmt.ACCEL_CHUNK,))

        acc = f.create_group(fmt.ACCEL)
        c = fmt.ACCEL_CHUNK
        acc.create_dataset("counts", shape=(0, fmt.N_SENSORS, 3),
                           maxshape=(None, fmt.N_SENSORS, 3), dtype=np.uint16,
                           chunks=(c, fmt.N_SENSORS, 3), compression="lzf")
        for name, dtype in (("t_us", np.uint32), ("seq", np.uint16), ("t_s", np.float64)):
            acc.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(c,))
        cal = f.create_group(fmt.CALIBRATION)
        cal.create_dataset("offset", data=np.full((fmt.N_SENSORS, 3), fmt.DEFAULT_OFFSET))
        cal.create_dataset("counts_per_g",
                           data=np.full((fmt.N_SENSORS, 3), fmt.DEFAULT_COUNTS_PER_G))
        self._write_accel_attrs(0, 0, 0, 0.0, 0.0)

    def _write_accel_attrs(self, crc_failures, lost_frames, bytes_dropped, clock_offset_s,
                           clock_drift) -> None:
        a = self._f[fmt.ACCEL].attrs
        a["crc_failures"] = np.int64(crc_failures)
        a["lost_frames"] = np.int64(lost_frames)
        a["bytes_dropped"] = np.int64(bytes_dropped)
        a["clock_offset_s"] = np.float64(clock_offset_s)
        a["clock_drift"] = np.float64(clock_drift)
        a["nominal_rate_hz"] = np.float64(fmt.NOMINAL_RATE_HZ)

    # -- appending --------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"Expected an open SessionWriter, got one already closed "
                             f"({self.path})")

    def _check_frame(self, bgr) -> np.ndarray:
        return fmt.check_array("frame", bgr, (self.height, self.width, 3), np.uint8)

    def _append_frame(self, group: str, img: np.ndarray, t_s: float) -> None:
        self._append_encoded(group, fmt.encode_frame(img, self.encoding, self.quality), t_s)

    def _append_encoded(self, group: str, buf: np.ndarray, t_s: float) -> None:
        if buf.size > self._row_bytes:  # pragma: no cover - max_frame_bytes leaves room
            raise ValueError(f"Expected an encoded frame of at most {self._row_bytes} bytes, "
                             f"got {buf.size}")
        data, nbytes, times = self._frame_datasets(group)
        n = times.shape[0]
        for ds in (data, nbytes, times):
            ds.resize(n + 1, axis=0)
        data[n, :buf.size] = buf  # the chunks past the frame stay unwritten (zeros)
        nbytes[n] = buf.size
        times[n] = t_s

    def _frame_datasets(self, group: str):
        """(data, nbytes, t_s) of /video or /background, looked up once (an h5py lookup
        costs about as much as writing a small frame)."""
        cache = self.__dict__.setdefault("_datasets", {})
        if group not in cache:
            g = self._f[group]
            cache[group] = (g["data"], g["nbytes"], g["t_s"])
        return cache[group]

    def _check_encoded(self, buf) -> np.ndarray:
        """An encoded frame in the writer's encoding that decodes to the camera's size."""
        arr = np.frombuffer(bytes(buf), np.uint8)
        magic = _MAGIC[self.encoding]
        if arr[:len(magic)].tobytes() != magic:
            raise ValueError(f"Expected a {self.encoding} frame, got {arr.size} bytes that "
                             f"start {arr[:4].tobytes()!r}")
        self._check_frame(fmt.decode_frame(arr))
        return arr

    def _next_video_time(self, t_s: float) -> float:
        t = fmt.check_scalar("t_s", t_s)
        if t <= self._last_t:
            raise ValueError(f"Expected video t_s increasing beyond {self._last_t} s, got {t}")
        return t

    def add_video_frame(self, bgr: np.ndarray, t_s: float) -> None:
        """Append one video frame.

        Args:
            bgr: (height, width, 3) uint8 image, BGR (OpenCV order), as the camera saw it
                (lens distortion included).
            t_s: float, seconds on the session clock (host monotonic, 0 = session start);
                must be greater than the previous frame's.
        """
        self._check_open()
        img = self._check_frame(bgr)
        t = self._next_video_time(t_s)
        self._append_frame(fmt.VIDEO, img, t)
        self._last_t = t

    def add_encoded_video_frame(self, buf: bytes, t_s: float) -> None:
        """Append one video frame already encoded (a recorder's JPEG), stored as it is.

        Args:
            buf: the encoded image file's bytes, in the writer's encoding; it must decode
                to a (height, width, 3) image.
            t_s: as in :meth:`add_video_frame`.
        """
        self._check_open()
        arr = self._check_encoded(buf)
        t = self._next_video_time(t_s)
        self._append_encoded(fmt.VIDEO, arr, t)
        self._last_t = t

    def add_background_frame(self, bgr: np.ndarray, t_s: float = 0.0) -> None:
        """Append one frame of the empty scene.

        Args:
            bgr: (height, width, 3) uint8 BGR image of the scene without the subject.
            t_s: float, seconds on the session clock (0.0 when not known).
        """
        self._check_open()
        img = self._check_frame(bgr)
        self._append_frame(fmt.BACKGROUND, img, fmt.check_scalar("t_s", t_s))

    def add_encoded_background_frame(self, buf: bytes, t_s: float = 0.0) -> None:
        """Append one frame of the empty scene already encoded (see
        :meth:`add_encoded_video_frame`); t_s as in :meth:`add_background_frame`."""
        self._check_open()
        arr = self._check_encoded(buf)
        self._append_encoded(fmt.BACKGROUND, arr, fmt.check_scalar("t_s", t_s))

    def add_accel(self, counts: np.ndarray, t_us: np.ndarray, seq: np.ndarray,
                  t_s: np.ndarray) -> None:
        """Append k accelerometer frames (may be called any number of times).

        Args:
            counts: (k, 9, 3) uint16 raw 12-bit ADC counts (0..4095), sensor order of
                SENSOR_PROTOCOL.md, axes x, y, z of each sensor's own frame.
            t_us: (k,) uint32 device clock, microseconds, as sent (wraps after 2^32 us).
            seq: (k,) uint16 frame counters as sent (wrap 65535 -> 0).
            t_s: (k,) float64 sample times on the session clock, seconds.
        """
        self._check_open()
        c = fmt.check_array("counts", counts, ("k", fmt.N_SENSORS, 3), np.uint16)
        k = c.shape[0]
        tu = fmt.check_array("t_us", t_us, (k,), np.uint32)
        sq = fmt.check_array("seq", seq, (k,), np.uint16)
        ts = fmt.check_array("t_s", t_s, (k,), np.float64)
        if k == 0:
            return
        g = self._f[fmt.ACCEL]
        n = g["t_s"].shape[0]
        for name, arr in (("counts", c), ("t_us", tu), ("seq", sq), ("t_s", ts)):
            g[name].resize(n + k, axis=0)
            g[name][n:n + k] = arr

    def set_accel_meta(self, offset: np.ndarray, counts_per_g: np.ndarray,
                       crc_failures: int = 0, lost_frames: int = 0, bytes_dropped: int = 0,
                       clock_offset_s: float = 0.0, clock_drift: float = 0.0) -> None:
        """Store the calibration and the receiver's statistics.

        Args:
            offset: (9, 3) float64 ADC counts at 0 g, per sensor and axis.
            counts_per_g: (9, 3) float64 ADC counts per g (9.80665 m/s^2), positive.
            crc_failures, lost_frames, bytes_dropped: receiver counters (frames with a bad
                CRC, gaps in seq, bytes skipped while resynchronising).
            clock_offset_s, clock_drift: the device-to-session clock map,
                ``t_session = clock_offset_s + (1 + clock_drift) * t_device_unwrapped_s``.
        """
        self._check_open()
        off = fmt.check_array("offset", offset, (fmt.N_SENSORS, 3), np.float64)
        cpg = fmt.check_array("counts_per_g", counts_per_g, (fmt.N_SENSORS, 3), np.float64)
        if np.any(cpg <= 0):
            raise ValueError(f"Expected positive counts_per_g, got minimum {cpg.min()}")
        args = (fmt.check_count("crc_failures", crc_failures),
                fmt.check_count("lost_frames", lost_frames),
                fmt.check_count("bytes_dropped", bytes_dropped),
                fmt.check_scalar("clock_offset_s", clock_offset_s),
                fmt.check_scalar("clock_drift", clock_drift))
        cal = self._f[fmt.CALIBRATION]
        cal["offset"][...] = off
        cal["counts_per_g"][...] = cpg
        self._write_accel_attrs(*args)

    def set_ground_truth(self, state: np.ndarray, joints: np.ndarray, subject: Subject) -> None:
        """Store the simulator's truth (one row per video frame; checked at close).

        Args:
            state: (N, 38) float64 true state vector per video frame (body/state.py layout).
            joints: (N, 15, 3) float64 true joint positions, metres, world frame, JOINTS order.
            subject: the true subject (its measurements may differ from /subject's).
        """
        self._check_open()
        st = fmt.check_array("state", state, ("N", 38), np.float64)
        jt = fmt.check_array("joints", joints, (st.shape[0], fmt.N_JOINTS, 3), np.float64)
        if not isinstance(subject, Subject):
            raise ValueError(f"Expected subject as a Subject, got {type(subject).__name__}")
        if fmt.GROUND_TRUTH in self._f:
            del self._f[fmt.GROUND_TRUTH]
        g = self._f.create_group(fmt.GROUND_TRUTH)
        g.create_dataset("state", data=st)
        g.create_dataset("joints", data=jt)
        fmt.set_text_attr(g, "subject_toml", subject.to_toml())

    # -- finishing --------------------------------------------------------------------------
    @property
    def n_video_frames(self) -> int:
        """Video frames written so far."""
        return int(self._f[fmt.VIDEO]["t_s"].shape[0])

    @property
    def n_background_frames(self) -> int:
        """Background frames written so far."""
        return int(self._f[fmt.BACKGROUND]["t_s"].shape[0])

    @property
    def n_accel_frames(self) -> int:
        """Accelerometer frames written so far."""
        return int(self._f[fmt.ACCEL]["t_s"].shape[0])

    def close(self) -> None:
        """Finish the file and rename it onto ``path``; on failure nothing is left there."""
        if self._closed:
            return
        try:
            if fmt.GROUND_TRUTH in self._f:
                n = self._f[fmt.GROUND_TRUTH]["state"].shape[0]
                if n != self.n_video_frames:
                    raise ValueError(f"Expected ground truth with one row per video frame "
                                     f"({self.n_video_frames}), got {n} rows")
            self._f.flush()
            self._f.close()
            with open(self.tmp_path, "rb") as fh:
                os.fsync(fh.fileno())
            self._publish()
        except BaseException:
            self.abort()
            raise
        self._closed = True

    def _publish(self) -> None:
        from ..atomic import _umask, sync_folder

        os.chmod(self.tmp_path, 0o666 & ~_umask())  # mkstemp made it 0600
        if self.overwrite:
            os.replace(self.tmp_path, self.path)
        else:
            try:  # a hard link never replaces an existing file: no race with a newcomer
                os.link(self.tmp_path, self.path)
            except FileExistsError:
                self._keep_and_refuse()
            except OSError:  # file system without hard links
                if self.path.exists():
                    self._keep_and_refuse()
                os.replace(self.tmp_path, self.path)
            else:
                os.unlink(self.tmp_path)
        sync_folder(self.path.parent)

    def _keep_and_refuse(self) -> None:
        """``path`` appeared while writing: keep the finished session beside it and refuse."""
        kept = self.tmp_path.with_name(self.tmp_path.name[1:-len(".tmp")] + ".h5")
        os.replace(self.tmp_path, kept)
        self._closed = True
        raise OutputError(self.path, f"appeared while writing; refusing to overwrite it (the "
                          f"new session was kept as {kept})")

    def abort(self) -> None:
        """Drop everything written: close and delete the temporary file."""
        f = getattr(self, "_f", None)
        if f is not None:
            try:
                f.close()
            except Exception:  # noqa: BLE001 - already failing; the file is deleted anyway
                pass
        if self.tmp_path.exists():
            self.tmp_path.unlink()
        self._closed = True

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
