"""From wire bytes to the session file's accelerometer arrays, and the device clock's map.

``decode_stream`` turns bytes off the wire (a serial log, or a recording's journal) into
the arrays of ``/accel`` (docs/session-format.md) and the receiver's counters;
``ClockMap`` maps the device clock onto the session clock,
``t_session = offset_s + (1 + drift) * device_s``; ``fit_clock`` estimates it from the
host times at which the frames arrived.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .protocol import FrameParser, frames_to_arrays, unwrap_counter

N_SENSORS = 9


@dataclass(frozen=True)
class AccelStream:
    """Decoded accelerometer frames, in the order received.

    counts: (K, 9, 3) uint16 ADC counts. t_us: (K,) uint32 device clock as sent, us.
    seq: (K,) uint16 counters as sent. device_s: (K,) float64 the device clock unwrapped,
    s, 0 at the first frame. crc_failures, lost_frames, bytes_dropped: the receiver's
    counters (protocol.FrameParser). other_sizes: frames dropped for carrying a number of
    sensors other than 9.
    """

    counts: np.ndarray
    t_us: np.ndarray
    seq: np.ndarray
    device_s: np.ndarray
    crc_failures: int = 0
    lost_frames: int = 0
    bytes_dropped: int = 0
    other_sizes: int = 0
    arrival_s: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_us.shape[0])


def decode_stream(chunks, times=None, parser: FrameParser | None = None) -> AccelStream:
    """Decode byte chunks (bytes, or an iterable of bytes) as they came off the wire.

    Frames that do not carry 9 sensors are counted in ``other_sizes`` and dropped; gaps in
    seq are counted, never filled. ``times``: the host time (s) at which each chunk was
    read, one per chunk; each frame then arrives with the chunk that completes it.
    ``parser``: continue an existing FrameParser (its counters are reported; it is
    flushed at the end)."""
    parser = parser or FrameParser()
    if isinstance(chunks, (bytes, bytearray, memoryview)):
        chunks = [bytes(chunks)]
    chunks = list(chunks)
    if times is not None and len(times) != len(chunks):
        raise ValueError(f"Expected one time per chunk ({len(chunks)}), got {len(times)}")
    frames, arrival = [], []
    for k, chunk in enumerate(chunks):
        new = parser.feed(chunk)
        frames += new
        arrival += [times[k] if times is not None else 0.0] * len(new)
    tail = parser.flush()
    frames += tail
    arrival += [times[-1] if times is not None and times else 0.0] * len(tail)
    keep = [k for k, f in enumerate(frames) if f.counts.shape[0] == N_SENSORS]
    kept = [frames[k] for k in keep]
    counts, t_us, seq = frames_to_arrays(kept)
    if not kept:
        counts = np.zeros((0, N_SENSORS, 3), np.uint16)
    device_s = (unwrap_counter(t_us, 2**32) - (int(t_us[0]) if kept else 0)) * 1e-6
    arrival_s = np.array([arrival[k] for k in keep], np.float64) if times is not None else None
    return AccelStream(counts, t_us, seq, device_s.astype(np.float64), parser.crc_failures,
                       parser.lost_frames, parser.bytes_dropped, len(frames) - len(kept),
                       arrival_s)


@dataclass(frozen=True)
class ClockMap:
    """Device clock -> session clock: t = offset_s + (1 + drift) * device_s.

    offset_s: s, the session time of device_s = 0. drift: the device's rate error as a
    fraction (4e-5 = 40 ppm; the box drifts by up to 100 ppm)."""

    offset_s: float = 0.0
    drift: float = 0.0

    def __call__(self, device_s: np.ndarray) -> np.ndarray:
        """(K,) float64 device seconds -> (K,) float64 session seconds."""
        return self.offset_s + (1.0 + self.drift) * np.asarray(device_s, np.float64)

    def stored_offset(self, t_us0: int) -> float:
        """The session file's ``clock_offset_s`` (docs/session-format.md), whose device
        clock counts from the raw t_us of the first frame, ``t_us0``, rather than from 0
        at that frame as ``device_s`` does."""
        return self.offset_s - (1.0 + self.drift) * int(t_us0) * 1e-6


def fit_clock(device_s: np.ndarray, arrival_s: np.ndarray, max_drift: float = 1e-3) -> ClockMap:
    """The clock map from when frames arrived on the host.

    A frame arrives some time after it was sampled (transmission, USB polling, the
    reader's chunking): arrival = map(device_s) + latency, latency >= 0 and jittery. The
    map is therefore fitted to the lower envelope of the arrivals: the drift from a line
    through the fastest arrival of each of ~20 stretches of the recording, the offset at
    the fastest arrival overall, so that no sample is placed after it arrived.

    Args:
        device_s: (K,) float64 device clock unwrapped, s (AccelStream.device_s).
        arrival_s: (K,) float64 session-clock time at which each frame was read, s.
        max_drift: a fitted drift beyond +-this (a clock far outside the spec, or a
            recording too short to tell) is set to 0.
    """
    d = np.asarray(device_s, np.float64)
    a = np.asarray(arrival_s, np.float64)
    if d.shape != a.shape or d.ndim != 1:
        raise ValueError(f"Expected device_s and arrival_s of one shape (K,), got {d.shape} "
                         f"and {a.shape}")
    if d.size == 0:
        return ClockMap()
    drift = 0.0
    if d.size >= 40 and d[-1] - d[0] >= 10.0:
        edges = np.linspace(d[0], d[-1], 21)
        xs, ys = [], []
        for lo, hi in zip(edges[:-1], edges[1:]):
            m = (d >= lo) & (d <= hi)
            if m.any():
                k = np.argmin((a - d)[m])
                xs.append(d[m][k])
                ys.append((a - d)[m][k])
        if len(xs) >= 3:
            drift = float(np.polyfit(xs, ys, 1)[0])
            if abs(drift) > max_drift:
                drift = 0.0
    offset = float(np.min(a - (1.0 + drift) * d))
    return ClockMap(offset, drift)


#: a step of the device clock this far from what seq or the arrival times say is a restart
RESTART_TOLERANCE_S = 1.0


def restarts(stream: AccelStream, arrival_s: np.ndarray | None = None) -> np.ndarray:
    """Indices k where the box restarted between frames k-1 and k: its clock stepped back,
    or stepped otherwise than the frame counter (seq, at the nominal 30 Hz) — and, with
    ``arrival_s`` (K,) host seconds, than the arrival times — say, by more than
    RESTART_TOLERANCE_S. A restart after 35.8 min of uptime reads as a forward wrap of
    t_us; the counters and the arrivals tell it apart."""
    d = np.diff(stream.device_s)
    steps = (np.diff(stream.seq.astype(np.int64)) % 2**16) / 30.0
    bad = (d < 0) | (np.abs(d - steps) > RESTART_TOLERANCE_S)
    if arrival_s is not None:
        bad |= np.abs(d - np.diff(arrival_s)) > RESTART_TOLERANCE_S
    return np.flatnonzero(bad) + 1


def map_to_session(stream: AccelStream, arrival_s: np.ndarray):
    """Session times of every frame from the arrival times, restarts of the box included.

    Each stretch between restarts gets its own offset (the lower envelope of its
    arrivals, as :func:`fit_clock`); the drift is fitted on the longest stretch.

    Args:
        stream: the decoded frames. arrival_s: (K,) float64 session-clock seconds at which
            each frame arrived.
    Returns:
        t_s: (K,) float64 session seconds; clock: the first stretch's ClockMap (what the
        session file stores, docs/session-format.md); n_restarts: int.
    """
    d, a = stream.device_s, np.asarray(arrival_s, np.float64)
    cuts = np.concatenate(([0], restarts(stream, a), [len(d)]))
    stretches = [(lo, hi) for lo, hi in zip(cuts[:-1], cuts[1:]) if hi > lo]
    if not stretches:
        return np.zeros(0), ClockMap(), 0
    lo, hi = max(stretches, key=lambda s: s[1] - s[0])
    drift = fit_clock(d[lo:hi] - d[lo], a[lo:hi]).drift
    t_s = np.empty(len(d))
    maps = []
    for lo, hi in stretches:
        dd = d[lo:hi] - d[lo]
        off = float(np.min(a[lo:hi] - (1.0 + drift) * dd))
        t_s[lo:hi] = off + (1.0 + drift) * dd
        maps.append(ClockMap(off - (1.0 + drift) * d[lo], drift))
    return t_s, maps[0], len(stretches) - 1
