"""Read a session file: :class:`Session` (read-only, validated on open, frames read lazily)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np

from ..body.camera import Camera
from ..body.subject import Subject
from ..errors import InputError
from . import format as fmt

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class Session:
    """One session file, open read-only.

    ``Session.open(path)`` (or ``Session(path)``) checks the whole layout and raises
    :class:`InputError` naming the file and one problem. Video frames are read one at a
    time; the small arrays (timestamps, accelerometer data) are read on first use.
    Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._f = None
        self._cache: dict = {}
        if self.path.is_dir():
            raise InputError(self.path, "is a folder, not a session file")
        if not self.path.is_file():
            journal = self.path.with_name(self.path.name + ".journal")
            if journal.is_file():
                raise InputError(self.path, f"not found, but a recording of it is in "
                                 f"{journal.name}: still recording, or it did not finish "
                                 f"(then run 'taichitrack repair {self.path}')")
            raise InputError(self.path, "file not found")
        try:
            is_h5 = h5py.is_hdf5(self.path)
        except OSError as exc:
            raise InputError(self.path, f"cannot be read ({exc})") from None
        if not is_h5:
            raise InputError(self.path, "not an HDF5 file (a session file is HDF5)")
        try:
            self._f = h5py.File(self.path, "r", rdcc_nbytes=fmt.READ_CACHE_BYTES)
        except OSError as exc:
            raise InputError(self.path, f"truncated or corrupt HDF5 file ({exc})") from None
        try:
            self._validate()
        except InputError:
            self.close()
            raise
        except (OSError, RuntimeError, ValueError, KeyError) as exc:
            self.close()
            raise InputError(self.path, f"truncated or corrupt HDF5 file ({exc})") from None

    @classmethod
    def open(cls, path) -> Session:
        """Open and validate a session file; raise :class:`InputError` if it is unusable."""
        return cls(path)

    def close(self) -> None:
        """Close the file (frames can no longer be read)."""
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> Session:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Session({str(self.path)!r})"

    def _bad(self, problem: str) -> InputError:
        return InputError(self.path, problem)

    @property
    def _file(self) -> h5py.File:
        if self._f is None:
            raise ValueError(f"Expected an open session, got {self.path} closed")
        return self._f

    # -- validation -------------------------------------------------------------------------
    def _layout(self, check, *args):
        """Run a format.* layout check, turning its LayoutError into InputError."""
        try:
            return check(*args)
        except fmt.LayoutError as exc:
            raise self._bad(str(exc)) from None

    def _text(self, obj, name: str) -> str:
        return self._layout(fmt.read_text_attr, obj, name)

    def _number(self, obj, name: str, integer: bool = False):
        return self._layout(fmt.read_number_attr, obj, name, integer)

    def _finite(self, path: str) -> np.ndarray:
        a = self._file[path][()]
        if not np.all(np.isfinite(a)):
            raise self._bad(f"NaN or infinite values in /{path}")
        return a

    def _validate(self) -> None:
        f = self._file
        try:
            form = fmt.get_text_attr(f, "format")
        except (KeyError, ValueError, UnicodeDecodeError):
            form = None
        if form != fmt.FORMAT:
            raise self._bad(f"not a taichitrack session (format attribute is {form!r}, "
                            f"expected {fmt.FORMAT!r})")
        version = self._number(f, "format_version", integer=True)
        if version != fmt.FORMAT_VERSION:
            raise self._bad(f"unsupported format_version {version} (this taichitrack reads "
                            f"format_version {fmt.FORMAT_VERSION})")
        for group in fmt.REQUIRED_GROUPS:
            if not isinstance(f.get(group), h5py.Group):
                raise self._bad(f"missing group /{group}")
        for group, names in fmt.REQUIRED_ATTRS.items():
            obj = f[group] if group else f
            for name in names:
                if name not in obj.attrs:
                    raise self._bad(f"missing attribute '{name}' on {obj.name}")
        self.source = self._text(f, "source")
        if self.source not in fmt.SOURCES:
            raise self._bad(f"unknown source {self.source!r} (expected one of "
                            f"{', '.join(fmt.SOURCES)})")
        self.format_version = version
        self.created_utc = self._text(f, "created_utc")
        self.software_version = self._text(f, "software_version")

        self._dims, self._first = {}, {}
        self._layout(fmt.check_datasets, f, fmt.REQUIRED_DATASETS, self._dims, self._first)

        cam = {k: self._finite(f"camera/{k}") for k in
               ("camera_matrix", "distortion_coefficients", "rotation", "translation")}
        cam["image_width"] = self._number(f[fmt.CAMERA], "image_width", integer=True)
        cam["image_height"] = self._number(f[fmt.CAMERA], "image_height", integer=True)
        try:
            self._camera = Camera.from_dict(cam)
        except ValueError as exc:
            raise self._bad(f"bad camera in /camera ({exc})") from None
        try:
            self._subject = Subject.from_dict(tomllib.loads(self._text(f[fmt.SUBJECT], "toml")))
        except (tomllib.TOMLDecodeError, ValueError, TypeError, KeyError) as exc:
            raise self._bad(f"bad subject in /subject ({exc})") from None

        self._frames = {}
        for group in (fmt.VIDEO, fmt.BACKGROUND):
            g = f[group]
            enc = self._text(g, "encoding")
            if enc not in fmt.ENCODINGS:
                raise self._bad(f"unknown encoding {enc!r} on /{group} (expected jpeg or png)")
            w = self._number(g, "width", integer=True)
            h = self._number(g, "height", integer=True)
            if (w, h) != (self._camera.width, self._camera.height):
                raise self._bad(f"/{group} frames are {w}x{h} but the camera's image is "
                                f"{self._camera.width}x{self._camera.height}")
            nbytes = g["nbytes"][()].astype(np.int64)
            if nbytes.size and (nbytes.min() < 1 or nbytes.max() > g["data"].shape[1]):
                raise self._bad(f"bad /{group}/nbytes (frame sizes must lie in "
                                f"1..{g['data'].shape[1]})")
            t = self._finite(f"{group}/t_s")
            self._frames[group] = (enc, w, h, nbytes, t, g["data"])
        t = self._frames[fmt.VIDEO][4]
        if t.size > 1 and np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0)) + 1
            raise self._bad(f"video timestamps are not increasing (frame {i} at {t[i]:g} s "
                            f"follows {t[i - 1]:g} s)")
        self._finite("accel/t_s")
        self._finite("accel/calibration/offset")
        cpg = self._finite("accel/calibration/counts_per_g")
        if np.any(cpg <= 0):
            raise self._bad("/accel/calibration/counts_per_g must be positive on every axis")
        acc = f[fmt.ACCEL]
        self._accel_meta = {name: self._number(acc, name, integer=True)
                            for name in ("crc_failures", "lost_frames", "bytes_dropped")}
        for name in ("clock_offset_s", "clock_drift", "nominal_rate_hz"):
            self._accel_meta[name] = self._number(acc, name)

    # -- recorded data ------------------------------------------------------------------------
    @property
    def camera(self) -> Camera:
        """The calibrated camera."""
        return self._camera

    @property
    def subject(self) -> Subject:
        """The subject as measured (stored TOML)."""
        return self._subject

    @property
    def n_video_frames(self) -> int:
        return int(self._dims["N"])

    @property
    def video_times(self) -> np.ndarray:
        """(N,) float64 video frame times, seconds, session clock (strictly increasing)."""
        return self._frames[fmt.VIDEO][4].copy()

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the video, pixels."""
        return self._camera.width, self._camera.height

    def _frame(self, group: str, i: int) -> np.ndarray:
        self._file  # noqa: B018 - raises if the session was closed
        enc, w, h, nbytes, _, data = self._frames[group]
        n = nbytes.size
        if not -n <= i < n:
            raise IndexError(f"Expected a frame index in 0..{n - 1}, got {i}")
        i %= n
        try:
            buf = data[i, :nbytes[i]]
        except (OSError, RuntimeError) as exc:
            raise self._bad(f"/{group} frame {i} cannot be read ({exc})") from None
        try:
            img = fmt.decode_frame(buf)
        except ValueError:
            raise self._bad(f"/{group} frame {i} is not a decodable {enc} image") from None
        if img.shape != (h, w, 3):
            raise self._bad(f"/{group} frame {i} is {img.shape[1]}x{img.shape[0]}, "
                            f"expected {w}x{h}")
        return img

    def video_frame(self, i: int) -> np.ndarray:
        """Video frame ``i`` as a (height, width, 3) uint8 BGR image (negative i from the end)."""
        return self._frame(fmt.VIDEO, int(i))

    def iter_video_frames(self, start: int = 0, stop: int | None = None):
        """Yield ``(i, t_s, bgr)`` for frames start..stop-1, reading one frame at a time.

        t_s: float seconds on the session clock; bgr: (height, width, 3) uint8 BGR image.
        """
        n = self.n_video_frames
        stop = n if stop is None else int(stop)
        start = int(start)
        if not 0 <= start <= n or not start <= stop <= n:
            raise IndexError(f"Expected 0 <= start <= stop <= {n}, got start={start}, "
                             f"stop={stop}")
        times = self._frames[fmt.VIDEO][4]

        def frames():
            for i in range(start, stop):
                yield i, float(times[i]), self._frame(fmt.VIDEO, i)

        return frames()

    @property
    def n_background_frames(self) -> int:
        return int(self._dims["M"])

    @property
    def background_times(self) -> np.ndarray:
        """(M,) float64 background frame times, seconds, session clock."""
        return self._frames[fmt.BACKGROUND][4].copy()

    def background_frames(self):
        """Iterator of the empty-scene frames, each (height, width, 3) uint8 BGR."""
        return (self._frame(fmt.BACKGROUND, i) for i in range(self.n_background_frames))

    def _accel(self, name: str) -> np.ndarray:
        if name not in self._cache:
            self._cache[name] = self._file[fmt.ACCEL][name][()]
        return self._cache[name].copy()

    @property
    def n_accel_frames(self) -> int:
        return int(self._dims["K"])

    @property
    def accel_counts(self) -> np.ndarray:
        """(K, 9, 3) uint16 raw ADC counts, sensor order of SENSOR_PROTOCOL.md, sensor axes."""
        return self._accel("counts").astype(np.uint16, copy=False)

    @property
    def accel_t_s(self) -> np.ndarray:
        """(K,) float64 accelerometer sample times, seconds, session clock."""
        return self._accel("t_s").astype(np.float64, copy=False)

    @property
    def accel_t_us(self) -> np.ndarray:
        """(K,) uint32 raw device clock, microseconds (wraps after 2^32)."""
        return self._accel("t_us").astype(np.uint32, copy=False)

    @property
    def accel_seq(self) -> np.ndarray:
        """(K,) uint16 raw frame counters."""
        return self._accel("seq").astype(np.uint16, copy=False)

    @property
    def accel_calibration(self) -> tuple[np.ndarray, np.ndarray]:
        """(offset, counts_per_g): each (9, 3) float64, ADC counts and counts per g."""
        cal = self._file[fmt.CALIBRATION]
        return (cal["offset"][()].astype(np.float64), cal["counts_per_g"][()].astype(np.float64))

    @property
    def accel_meta(self) -> dict:
        """Receiver counters (crc_failures, lost_frames, bytes_dropped: int) and the clock map
        (clock_offset_s, clock_drift, nominal_rate_hz: float)."""
        return dict(self._accel_meta)

    @property
    def duration_s(self) -> float:
        """Last video time - first, plus one (median) frame period; 0.0 below two frames."""
        t = self._frames[fmt.VIDEO][4]
        if t.size < 2:
            return 0.0
        return float(t[-1] - t[0] + np.median(np.diff(t)))

    # -- optional groups --------------------------------------------------------------------
    def _optional(self, group: str, table: dict, prefix: bool = False) -> dict | None:
        """Read an optional group; ``prefix``: it may cover only the first M <= N video
        frames (a tracking run with --max-frames)."""
        if group not in self._file:
            return None
        dims = {"N": self.n_video_frames}
        first = {"N": "video/t_s"}
        if prefix:
            name = f"{group}/state"
            if name in self._file:
                m = self._file[name].shape[0] if self._file[name].ndim else -1
                if not 1 <= m <= dims["N"]:
                    raise self._bad(f"/{name} has {m} rows; expected 1 to {dims['N']} "
                                    "(one per video frame, from the first)")
                dims = {"N": m}
                first = {"N": name}
        self._layout(fmt.check_datasets, self._file, table, dims, first)
        return {path.split("/", 1)[1]: self._finite(path) for path in table}

    @property
    def ground_truth(self) -> dict | None:
        """None, or dict(state (N, 38) float64, joints (N, 15, 3) float64 metres world frame,
        subject: the true Subject) for a simulated session."""
        out = self._optional(fmt.GROUND_TRUTH, fmt.GROUND_TRUTH_DATASETS)
        if out is not None:
            toml = self._text(self._file[fmt.GROUND_TRUTH], "subject_toml")
            try:
                out["subject"] = Subject.from_dict(tomllib.loads(toml))
            except (tomllib.TOMLDecodeError, ValueError, TypeError, KeyError) as exc:
                raise self._bad(f"bad subject in /ground_truth ({exc})") from None
        return out

    @property
    def tracking(self) -> dict | None:
        """None, or the tracker's results for the first M <= N video frames: dict(state
        (M, 38) float64, joints (M, 15, 3) float64 metres world frame, confidence (M, 9)
        float64 in [0, 1] in PARTS order,
        settings (dict), elapsed_s (float), completed_utc, software_version (str),
        refined_frames (int: how many of the M the refinement took; None when not stored))."""
        out = self._optional(fmt.TRACKING, fmt.TRACKING_DATASETS, prefix=True)
        if out is None:
            return None
        c = out["confidence"]
        if c.size and (c.min() < 0 or c.max() > 1):
            raise self._bad("/tracking/confidence has values outside [0, 1]")
        g = self._file[fmt.TRACKING]
        try:
            out["settings"] = json.loads(self._text(g, "settings_json"))
        except json.JSONDecodeError as exc:
            raise self._bad(f"attribute 'settings_json' on /tracking is not JSON ({exc})") \
                from None
        out["elapsed_s"] = self._number(g, "elapsed_s")
        out["completed_utc"] = self._text(g, "completed_utc")
        out["software_version"] = self._text(g, "software_version")
        out["refined_frames"] = (self._number(g, "refined_frames", integer=True)
                                 if "refined_frames" in g.attrs else None)
        return out

    @property
    def has_ground_truth(self) -> bool:
        return fmt.GROUND_TRUTH in self._file

    @property
    def tracked(self) -> bool:
        return fmt.TRACKING in self._file

    def info(self) -> dict:
        """A JSON-serialisable summary (what ``taichitrack info`` prints)."""
        offset, cpg = self.accel_calibration
        out = {
            "path": str(self.path),
            "source": self.source,
            "format_version": self.format_version,
            "created_utc": self.created_utc,
            "software_version": self.software_version,
            "duration_s": self.duration_s,
            "video_frames": self.n_video_frames,
            "video_fps": fmt.median_rate(self._frames[fmt.VIDEO][4]),
            "image_size": list(self.image_size),
            "encoding": self._frames[fmt.VIDEO][0],
            "background_frames": self.n_background_frames,
            "accel_frames": self.n_accel_frames,
            "accel_rate_hz": fmt.median_rate(np.sort(self._accel("t_s"))),
            "calibration": "default" if fmt.is_default_calibration(offset, cpg) else "per-axis",
            "has_ground_truth": self.has_ground_truth,
            "tracked": self.tracked,
        }
        out.update(self.accel_meta)
        if self.tracked:
            g = self._file[fmt.TRACKING]
            out["tracking_completed_utc"] = self._text(g, "completed_utc")
            out["tracking_elapsed_s"] = self._number(g, "elapsed_s")
            out["tracking_frames"] = int(g["state"].shape[0])
            if "refined_frames" in g.attrs:
                out["tracking_refined_frames"] = self._number(g, "refined_frames",
                                                              integer=True)
            try:
                settings = json.loads(self._text(g, "settings_json"))
            except (InputError, ValueError):
                settings = {}
            settings = settings if isinstance(settings, dict) else {}
            for key in ("method", "particles", "seed"):  # what a run is told apart by
                if key in settings:
                    out[f"tracking_{key}"] = settings[key]
        return out
