"""The session file's schema (format_version 1) and the helpers its writer and reader share.

A session is one HDF5 file; docs/session-format.md describes every group, dataset and
attribute. This module holds the names, the dataset table both sides check against, frame
encoding (OpenCV JPEG/PNG) and fixed-length text attributes (no variable-length types, so the
layout stays usable under SWMR).
"""

from __future__ import annotations

import cv2
import h5py
import numpy as np

FORMAT = "taichitrack-session"
FORMAT_VERSION = 1

#: Where a session came from (root attribute ``source``).
SOURCES = ("simulate", "record", "import")
#: Frame encodings of /video and /background (attribute ``encoding``).
ENCODINGS = ("jpeg", "png")

# Group names (HDF5 paths without the leading slash).
CAMERA = "camera"
SUBJECT = "subject"
VIDEO = "video"
BACKGROUND = "background"
ACCEL = "accel"
CALIBRATION = "accel/calibration"
GROUND_TRUTH = "ground_truth"
TRACKING = "tracking"
#: Temporary name of a /tracking group being written (see results.write_tracking).
TRACKING_NEW = "tracking_new"

#: Groups every session has, in the order the reader checks them.
REQUIRED_GROUPS = (CAMERA, SUBJECT, VIDEO, BACKGROUND, ACCEL, CALIBRATION)

N_SENSORS = 9
N_JOINTS = 15
#: Default calibration of every axis (SENSOR_PROTOCOL.md "Counts to acceleration").
DEFAULT_OFFSET = 2048.0
DEFAULT_COUNTS_PER_G = 682.67
NOMINAL_RATE_HZ = 30.0

#: HDF5 file-format bounds: readable by HDF5 >= 1.10 and able to go into SWMR mode.
LIBVER = ("v110", "v110")
#: Raw-data chunk cache of a session being written, bytes: a growing accelerometer chunk
#: is written row by row and must stay cached.
CHUNK_CACHE_BYTES = 16 * 1024 * 1024
#: ... and of a session being read: frames are read once each, in order, and the rest is
#: read whole, so a cache would only fill up (16 MiB over a few hundred frames).
READ_CACHE_BYTES = 1024 * 1024
#: Rows per chunk of the accelerometer datasets (about 34 s at 30 Hz).
ACCEL_CHUNK = 1024
#: bytes per chunk of a frame row: reading a frame decompresses only the chunks it fills
FRAME_CHUNK = 16384

#: Datasets every session has: path -> (shape, dtype). A string in a shape is a length
#: that must agree wherever the same letter appears (N video frames, M background frames,
#: K accelerometer frames, B and C bytes per stored frame row).
REQUIRED_DATASETS = {
    "camera/camera_matrix": ((3, 3), "f8"),
    "camera/distortion_coefficients": ((5,), "f8"),
    "camera/rotation": ((3, 3), "f8"),
    "camera/translation": ((3,), "f8"),
    "video/data": (("N", "B"), "u1"),
    "video/nbytes": (("N",), "i4"),
    "video/t_s": (("N",), "f8"),
    "background/data": (("M", "C"), "u1"),
    "background/nbytes": (("M",), "i4"),
    "background/t_s": (("M",), "f8"),
    "accel/counts": (("K", N_SENSORS, 3), "u2"),
    "accel/t_us": (("K",), "u4"),
    "accel/seq": (("K",), "u2"),
    "accel/t_s": (("K",), "f8"),
    "accel/calibration/offset": ((N_SENSORS, 3), "f8"),
    "accel/calibration/counts_per_g": ((N_SENSORS, 3), "f8"),
}

#: Attributes every session has: group path ("" = root) -> names.
REQUIRED_ATTRS = {
    "": ("format", "format_version", "created_utc", "source", "software_version"),
    CAMERA: ("image_width", "image_height"),
    SUBJECT: ("toml",),
    VIDEO: ("encoding", "width", "height"),
    BACKGROUND: ("encoding", "width", "height"),
    ACCEL: ("crc_failures", "lost_frames", "bytes_dropped", "clock_offset_s", "clock_drift",
            "nominal_rate_hz"),
}

#: Optional groups: /ground_truth (simulated sessions) and /tracking (written by `track`).
GROUND_TRUTH_DATASETS = {
    "ground_truth/state": (("N", 38), "f8"),
    "ground_truth/joints": (("N", N_JOINTS, 3), "f8"),
}
TRACKING_DATASETS = {
    "tracking/state": (("N", 38), "f8"),
    "tracking/joints": (("N", N_JOINTS, 3), "f8"),
    "tracking/confidence": (("N", N_SENSORS), "f8"),
}
TRACKING_ATTRS = ("settings_json", "elapsed_s", "completed_utc", "software_version")


def max_frame_bytes(width: int, height: int) -> int:
    """Bytes per stored frame row: room for any encoded ``width`` x ``height`` BGR frame.

    The raw pixels (3 * width * height) plus what PNG adds to incompressible data (one
    filter byte per row, about 0.2 % of chunk and deflate framing) plus 1024 bytes of
    headers. JPEG at quality <= 100 stays below that. The zero padding costs nothing on
    disk: the rows are lzf-compressed.
    """
    raw = 3 * int(width) * int(height)
    return raw + raw // 256 + int(height) + 1024


def encode_frame(bgr: np.ndarray, encoding: str, quality: int = 90) -> np.ndarray:
    """Encode one image with OpenCV.

    Args:
        bgr: (H, W, 3) uint8 image, OpenCV channel order (blue, green, red).
        encoding: "jpeg" (lossy, ``quality`` 1..100) or "png" (lossless; ``quality`` unused).
        quality: JPEG quality 1..100.
    Returns:
        (n,) uint8, the encoded file bytes (what ``cv2.imencode`` gives).
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"Expected encoding 'jpeg' or 'png', got {encoding!r}")
    img = np.asarray(bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"Expected a (H, W, 3) uint8 BGR image, got {img.shape} {img.dtype}")
    if encoding == "jpeg":
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    else:
        ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:  # pragma: no cover - OpenCV failing on a valid uint8 image
        raise ValueError(f"Expected an image OpenCV can encode as {encoding}, got {img.shape}")
    return buf.reshape(-1)


def decode_frame(buf: np.ndarray) -> np.ndarray:
    """Decode one encoded frame.

    Args:
        buf: (n,) uint8, an encoded JPEG or PNG file (trailing zero padding removed).
    Returns:
        (H, W, 3) uint8 BGR image.
    """
    arr = np.ascontiguousarray(np.asarray(buf, dtype=np.uint8).reshape(-1))
    img = cv2.imdecode(arr, cv2.IMREAD_COLOR) if arr.size else None
    if img is None:
        raise ValueError(f"Expected an encoded JPEG or PNG image, got {arr.size} bytes that "
                         "do not decode")
    return img


# -- text attributes (fixed-length UTF-8, never variable-length) --------------------------
def set_text_attr(obj, name: str, text: str) -> None:
    """Store ``text`` as a fixed-length UTF-8 string attribute of an HDF5 object."""
    data = str(text).encode("utf-8")
    dtype = h5py.string_dtype("utf-8", max(1, len(data)))
    obj.attrs.create(name, data=np.array(data, dtype=dtype))


def get_text_attr(obj, name: str) -> str:
    """Read a string attribute (fixed- or variable-length) as ``str``; KeyError if absent."""
    value = obj.attrs[name]
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if isinstance(value, (bytes, np.bytes_)):
        return bytes(value).decode("utf-8")
    if isinstance(value, str):
        return value
    raise ValueError(f"attribute '{name}' of {obj.name} is not text")


# -- layout checks (the reader turns LayoutError into InputError naming the file) ----------
class LayoutError(Exception):
    """A session file does not follow the schema; the message is one problem sentence."""


def read_text_attr(obj, name: str) -> str:
    """A text attribute, or LayoutError if it is missing or not UTF-8 text."""
    try:
        return get_text_attr(obj, name)
    except KeyError:
        raise LayoutError(f"missing attribute '{name}' on {obj.name}") from None
    except (ValueError, UnicodeDecodeError):
        raise LayoutError(f"attribute '{name}' on {obj.name} is not UTF-8 text") from None


def read_number_attr(obj, name: str, integer: bool = False):
    """A scalar numeric attribute as int (``integer``) or finite float, else LayoutError."""
    try:
        v = np.asarray(obj.attrs[name])
    except KeyError:
        raise LayoutError(f"missing attribute '{name}' on {obj.name}") from None
    if v.shape not in ((), (1,)) or v.dtype.kind not in ("iu" if integer else "iuf"):
        kind = "an integer" if integer else "a number"
        raise LayoutError(f"attribute '{name}' on {obj.name} is not {kind}")
    value = v.reshape(()).item()
    if integer:
        return int(value)
    if not np.isfinite(value):
        raise LayoutError(f"attribute '{name}' on {obj.name} is NaN or infinite")
    return float(value)


def check_datasets(f: h5py.File, table: dict, dims: dict, first: dict) -> None:
    """Check presence, shape and dtype of ``table``'s datasets (see REQUIRED_DATASETS).

    ``dims`` maps length letters to the lengths seen so far and ``first`` to the dataset
    that set them; both are updated. Raises LayoutError on the first problem.
    """
    for path, (shape, dtype) in table.items():
        obj = f.get(path)
        if not isinstance(obj, h5py.Dataset):
            raise LayoutError(f"missing dataset /{path}")
        want, got = np.dtype(dtype), obj.dtype
        if obj.ndim != len(shape) or got.kind != want.kind or got.itemsize != want.itemsize:
            raise LayoutError(f"dataset /{path} has shape {obj.shape} and dtype {got}, "
                              f"expected {_shape_text(shape)} {want}")
        for axis, (s, n) in enumerate(zip(shape, obj.shape, strict=True)):
            if isinstance(s, str):
                if s not in dims:
                    dims[s], first[s] = n, path
                elif dims[s] != n:
                    raise LayoutError(f"inconsistent lengths: /{path} has {n} entries along "
                                      f"axis {axis}, /{first[s]} has {dims[s]}")
            elif s != n:
                raise LayoutError(f"dataset /{path} has shape {obj.shape}, expected {s} "
                                  f"along axis {axis}")


# -- argument checks ------------------------------------------------------------------------
def _shape_text(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def check_array(name: str, value, shape, dtype, finite: bool = True) -> np.ndarray:
    """Return ``value`` as an array of ``shape`` and ``dtype`` or raise ValueError.

    ``shape`` holds ints (fixed lengths) and strings (free lengths, named in the message).
    Float dtypes accept any real input and are checked finite unless ``finite=False``;
    integer dtypes accept integer input whose values fit.
    """
    a = np.asarray(value)
    if a.ndim != len(shape) or any(isinstance(s, int) and s != d
                                   for s, d in zip(shape, a.shape, strict=False)):
        raise ValueError(f"Expected {name} of shape {_shape_text(shape)}, got {a.shape}")
    dt = np.dtype(dtype)
    if dt.kind == "f":
        if a.dtype.kind not in "fiu":
            raise ValueError(f"Expected {name} of a real dtype, got {a.dtype}")
        a = a.astype(dt, copy=False)
        if finite and not np.all(np.isfinite(a)):
            raise ValueError(f"Expected finite {name}, got NaN or infinite values")
        return a
    if a.dtype.kind not in "iu":
        raise ValueError(f"Expected {name} of dtype {dt}, got {a.dtype}")
    if a.dtype != dt and a.size:
        info = np.iinfo(dt)
        lo, hi = a.min(), a.max()
        if lo < info.min or hi > info.max:
            raise ValueError(f"Expected {name} within {info.min}..{info.max} ({dt}), got "
                             f"values {lo}..{hi}")
    return a.astype(dt, copy=False)


def check_scalar(name: str, value, minimum: float | None = None) -> float:
    """Return ``value`` as a finite float (>= ``minimum`` if given) or raise ValueError."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Expected {name} as a number, got {value!r}") from None
    if not np.isfinite(v) or (minimum is not None and v < minimum):
        bound = f" >= {minimum}" if minimum is not None else ""
        raise ValueError(f"Expected a finite {name}{bound}, got {value!r}")
    return v


def check_count(name: str, value) -> int:
    """Return ``value`` as a non-negative int or raise ValueError."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"Expected {name} as a non-negative integer, got {value!r}")
    return int(value)


def median_rate(t: np.ndarray) -> float | None:
    """Rate in Hz from the median interval of (N,) timestamps in seconds; None below 2."""
    if t.size < 2:
        return None
    dt = float(np.median(np.diff(t)))
    return 1.0 / dt if dt > 0 else None


def is_default_calibration(offset: np.ndarray, counts_per_g: np.ndarray) -> bool:
    """Whether a (9, 3) calibration is the protocol's default on every axis."""
    return bool(np.allclose(offset, DEFAULT_OFFSET, rtol=0, atol=1e-9)
                and np.allclose(counts_per_g, DEFAULT_COUNTS_PER_G, rtol=0, atol=1e-9))
