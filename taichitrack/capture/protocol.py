"""Wire protocol v1 of the body-sensor box (see SENSOR_PROTOCOL.md).

Frame: sync ``A5 5A``, version (u8 = 1), n (u8), seq (u16), t_us (u32), n x (x, y, z) u16
12-bit ADC counts, CRC-16/CCITT-FALSE (u16) over bytes 2 .. 10+6n-1. Little-endian.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

FRAME_SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1
MAX_SENSORS = 32
MAX_COUNT = 4095
_HEADER = struct.Struct("<2sBBHI")  # sync, version, n, seq, t_us: 10 bytes
_CRC = struct.Struct("<H")
_INCOMPLETE = object()  # FrameParser: a candidate frame still missing bytes

DEFAULT_OFFSET = 2048.0
DEFAULT_COUNTS_PER_G = 682.67
G = 9.80665


def _crc_table_entry(c: int) -> int:
    for _ in range(8):
        c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
    return c & 0xFFFF


_CRC_TABLE = tuple(_crc_table_entry(i << 8) for i in range(256))


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) of ``data``."""
    crc = 0xFFFF
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ b]
    return crc


def frame_size(n_sensors: int) -> int:
    """Bytes in one frame carrying ``n_sensors`` sensors: 10 header + 6n samples + 2 CRC."""
    return _HEADER.size + 6 * n_sensors + _CRC.size


@dataclass(frozen=True)
class Frame:
    """One decoded frame. seq: uint16 frame counter. t_us: uint32 device clock [us].
    counts: (n, 3) uint16 ADC counts 0..4095, sensor-major (x, y, z), read-only.
    """

    seq: int
    t_us: int
    counts: np.ndarray

    def __post_init__(self):
        counts = np.array(self.counts, dtype=np.uint16)
        if counts.ndim != 2 or counts.shape[1] != 3:
            raise ValueError(f"Expected counts of shape (n, 3), got {counts.shape}")
        counts.setflags(write=False)
        object.__setattr__(self, "counts", counts)

    def __eq__(self, other):
        if not isinstance(other, Frame):
            return NotImplemented
        same_header = (self.seq, self.t_us) == (other.seq, other.t_us)
        return same_header and np.array_equal(self.counts, other.counts)

    def __hash__(self):
        return hash((self.seq, self.t_us, self.counts.shape, self.counts.tobytes()))


def encode_frame(seq: int, t_us: int, counts) -> bytes:
    """Encode one frame. seq: frame counter, taken modulo 2**16. t_us: device clock [us], taken
    modulo 2**32. counts: (n, 3) integer ADC counts 0..4095 (any integer dtype), 1 <= n <= 32.
    """
    for name, value in (("seq", seq), ("t_us", t_us)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"Expected an integer {name}, got {value!r}")
    counts = np.asarray(counts)
    if counts.ndim != 2 or counts.shape[1] != 3 or not 1 <= counts.shape[0] <= MAX_SENSORS:
        raise ValueError(f"Expected counts of shape (n, 3) with 1 <= n <= {MAX_SENSORS}, "
                         f"got {counts.shape}")
    if counts.dtype.kind not in "iu":
        raise ValueError(f"Expected integer counts, got dtype {counts.dtype}")
    if counts.min() < 0 or counts.max() > MAX_COUNT:
        raise ValueError(f"Expected counts in 0..{MAX_COUNT}, "
                         f"got range {counts.min()}..{counts.max()}")
    header = _HEADER.pack(FRAME_SYNC, PROTOCOL_VERSION, counts.shape[0],
                          int(seq) % 2**16, int(t_us) % 2**32)
    body = header[2:] + counts.astype("<u2").tobytes()
    return FRAME_SYNC + body + _CRC.pack(crc16_ccitt_false(body))


class FrameParser:
    """Streaming, resynchronising decoder of a byte stream of frames.

    Counters: ``frames_ok`` (frames emitted), ``crc_failures`` (candidates with a good header
    and a bad CRC), ``range_failures`` (good CRC but a count above 4095: a false sync),
    ``bytes_dropped`` (bytes skipped that were not part of an emitted frame), ``lost_frames``
    (seq gaps between consecutive emitted frames, modulo 2**16) and ``seq_anomalies``
    (repeated or backwards seq, i.e. a step of 0 or >= 2**15 modulo 2**16).

    Whatever the input, it never raises, never emits a frame with a bad CRC and never holds
    more than one maximum-size frame (204 bytes) of unparsed data between calls.
    """

    def __init__(self):
        self._buf = bytearray()
        self.frames_ok = 0
        self.crc_failures = 0
        self.range_failures = 0
        self.bytes_dropped = 0
        self.lost_frames = 0
        self.seq_anomalies = 0
        self._last_seq: int | None = None

    @property
    def buffered(self) -> int:
        """Bytes received but not yet emitted or dropped."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Frame]:
        """Add ``data`` (the next bytes off the wire); return the frames completed, in order."""
        self._buf += data
        return self._scan(final=False)

    def flush(self) -> list[Frame]:
        """End of stream: rescan what is left, count the trailing partial frame as dropped.

        Returns frames found in the tail (usually none: only when an incomplete false
        candidate was hiding an intact frame behind it). Leaves the buffer empty.
        """
        return self._scan(final=True)

    def _scan(self, final: bool) -> list[Frame]:
        buf, out, pos = self._buf, [], 0
        while True:
            start = buf.find(FRAME_SYNC, pos)
            if start < 0:  # keep a trailing 0xA5: it may begin the next sync
                keep = 1 if (not final and len(buf) > pos and buf[-1] == 0xA5) else 0
                self.bytes_dropped += len(buf) - pos - keep
                pos = len(buf) - keep
                break
            self.bytes_dropped += start - pos
            pos = start
            frame = self._candidate(pos)
            if frame is _INCOMPLETE and not final:
                break  # wait for more bytes (at end of stream: it never completes, skip it)
            if isinstance(frame, Frame):
                pos += frame_size(frame.counts.shape[0])
                out.append(frame)
                self._count(frame.seq)
            else:  # bad candidate: look for a sync one byte further on
                pos += 1
                self.bytes_dropped += 1
        del buf[:pos]
        return out

    def _candidate(self, pos: int):
        """The frame whose sync is at ``pos``, None if invalid, _INCOMPLETE if cut short."""
        buf = self._buf
        if len(buf) - pos < 4:
            return _INCOMPLETE
        version, n = buf[pos + 2], buf[pos + 3]
        if version != PROTOCOL_VERSION or not 1 <= n <= MAX_SENSORS:
            return None
        size = frame_size(n)
        if len(buf) - pos < size:
            return _INCOMPLETE
        raw = bytes(buf[pos:pos + size])
        (crc,) = _CRC.unpack_from(raw, size - 2)
        if crc16_ccitt_false(raw[2:-2]) != crc:
            self.crc_failures += 1
            return None
        counts = np.frombuffer(raw, dtype="<u2", count=3 * n, offset=_HEADER.size)
        if counts.max() > MAX_COUNT:
            self.range_failures += 1
            return None
        _, _, _, seq, t_us = _HEADER.unpack_from(raw)
        return Frame(seq, t_us, counts.reshape(n, 3))

    def _count(self, seq: int) -> None:
        self.frames_ok += 1
        if self._last_seq is not None:
            step = (seq - self._last_seq) % 2**16
            if step == 0 or step >= 2**15:
                self.seq_anomalies += 1
            else:
                self.lost_frames += step - 1
        self._last_seq = seq


def parse_log(data: bytes) -> tuple[list[Frame], FrameParser]:
    """Decode a whole serial log (frames back to back); return the frames and the parser."""
    parser = FrameParser()
    frames = parser.feed(data)
    frames += parser.flush()
    return frames, parser


def frames_to_arrays(frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack K frames of equal n into counts (K, n, 3) uint16, t_us (K,) uint32 [us] and
    seq (K,) uint16. No frames gives shapes (0, 0, 3), (0,), (0,)."""
    frames = list(frames)
    sizes = {f.counts.shape[0] for f in frames}
    if len(sizes) > 1:
        raise ValueError(f"Expected frames with one number of sensors, got {sorted(sizes)}")
    n = sizes.pop() if sizes else 0
    counts = np.array([f.counts for f in frames], dtype=np.uint16).reshape(len(frames), n, 3)
    t_us = np.array([f.t_us for f in frames], dtype=np.uint32)
    seq = np.array([f.seq for f in frames], dtype=np.uint16)
    return counts, t_us, seq


def unwrap_counter(values: np.ndarray, modulus: int) -> np.ndarray:
    """Undo the wraps of a counter: values (K,) integers in 0..modulus-1 (seq: 2**16,
    t_us: 2**32) -> (K,) int64 starting at values[0]. Assumes consecutive values differ by
    less than modulus / 2 (a larger step is read as going backwards)."""
    values = np.asarray(values, dtype=np.int64)
    if values.ndim != 1:
        raise ValueError(f"Expected a 1-D array of counter values, got shape {values.shape}")
    if values.size == 0:
        return values.copy()
    half = modulus // 2
    steps = (np.diff(values) + half) % modulus - half
    return np.concatenate(([values[0]], values[0] + np.cumsum(steps)))


@dataclass(frozen=True)
class AccelCalibration:
    """Per-axis calibration: offset (n, 3) float64 [counts] and counts_per_g (n, 3) float64
    [counts per g]; a [m/s^2] = (count - offset) / counts_per_g * G."""

    offset: np.ndarray
    counts_per_g: np.ndarray

    def __post_init__(self):
        offset = np.array(self.offset, dtype=np.float64)
        counts_per_g = np.array(self.counts_per_g, dtype=np.float64)
        if offset.ndim != 2 or offset.shape[1] != 3 or counts_per_g.shape != offset.shape:
            raise ValueError(f"Expected offset and counts_per_g of one shape (n, 3), "
                             f"got {offset.shape} and {counts_per_g.shape}")
        if not (np.isfinite(offset).all() and np.isfinite(counts_per_g).all()
                and (counts_per_g != 0).all()):
            raise ValueError(f"Expected finite offset and non-zero counts_per_g, got "
                             f"{offset.tolist()} and {counts_per_g.tolist()}")
        for name, arr in (("offset", offset), ("counts_per_g", counts_per_g)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def default(cls, n: int = 9) -> AccelCalibration:
        """Offset 2048 and 682.67 counts per g (+-3 g over 12 bits) on every axis."""
        return cls(np.full((n, 3), DEFAULT_OFFSET), np.full((n, 3), DEFAULT_COUNTS_PER_G))


def _calibration_for(arr: np.ndarray, calibration, what: str) -> AccelCalibration:
    if calibration is None:
        calibration = AccelCalibration.default(arr.shape[-2] if arr.ndim >= 2 else 0)
    if arr.shape[-2:] != calibration.offset.shape:
        raise ValueError(f"Expected {what} of shape (..., {calibration.offset.shape[0]}, 3), "
                         f"got {arr.shape}")
    return calibration


def counts_to_mps2(counts, calibration: AccelCalibration | None = None) -> np.ndarray:
    """ADC counts (..., n, 3), any integer dtype -> specific force (..., n, 3) float64 [m/s^2].

    calibration: its (n, 3) arrays broadcast over the leading axes; None means the default.
    """
    counts = np.asarray(counts)
    calibration = _calibration_for(counts, calibration, "counts")
    return (counts - calibration.offset) / calibration.counts_per_g * G


def mps2_to_counts(accel_mps2, calibration: AccelCalibration | None = None,
                   rng=None) -> np.ndarray:
    """Specific force (..., n, 3) float [m/s^2] -> ADC counts (..., n, 3) uint16, rounded
    and clipped to 0..4095 (the inverse of counts_to_mps2). No noise is added: ``rng`` is
    accepted for the simulator's calling convention and ignored. +-inf clips; NaN raises."""
    del rng
    accel = np.asarray(accel_mps2, dtype=np.float64)
    if np.isnan(accel).any():
        raise ValueError("Expected accel_mps2 without NaN, got NaN")
    calibration = _calibration_for(accel, calibration, "accel_mps2")
    counts = np.rint(accel / G * calibration.counts_per_g + calibration.offset)
    return np.clip(counts, 0, MAX_COUNT).astype(np.uint16)


def saturation(counts) -> np.ndarray:
    """counts (...) integer ADC counts -> (...) int8: +1 at 4095, -1 at 0, else 0."""
    counts = np.asarray(counts)
    return (counts >= MAX_COUNT).astype(np.int8) - (counts <= 0).astype(np.int8)
