"""A simulated body-sensor box behind a pseudo-terminal, standing in for the serial port.

The box writes SENSOR_PROTOCOL.md frames at 30 Hz in real time to the pty's master side;
the recorder opens the slave side by its name, as it would /dev/ttyUSB0. Faults on the
line (flipped bytes, garbage, lost frames) and a pulled cable (the master closed) are
simulated; the box remembers every frame it sent intact.
"""

from __future__ import annotations

import os
import threading
import time
import tty

import numpy as np

from taichitrack.capture.protocol import encode_frame


class FakeBox:
    """Args: rate_hz: frames per second. flip_every: flip one byte of every n-th frame
    (0: never). garbage_every: insert junk bytes before every n-th frame. lose_every: never
    send every n-th frame (a gap in seq). seq0, t_us0: the first frame's counters (near
    their wraps by default). stop_after_s: pull the cable (close the master) after this
    long. restart_after_s: the box restarts after this long (seq and t_us start again
    from 0). seed: the generator of the counts and faults."""

    def __init__(self, rate_hz=30.0, flip_every=0, garbage_every=0, lose_every=0,
                 seq0=65500, t_us0=2**32 - 2_000_000, stop_after_s=None, restart_after_s=None,
                 seed=0):
        self.master, slave = os.openpty()
        self.port = os.ttyname(slave)
        self._slave = slave  # kept open so the line exists before the recorder opens it
        tty.setraw(slave)  # no line discipline: the bytes pass as sent
        self.rate_hz, self.flip_every = rate_hz, flip_every
        self.garbage_every, self.lose_every = garbage_every, lose_every
        self.seq0, self.t_us0, self.stop_after_s = seq0, t_us0, stop_after_s
        self.restart_after_s = restart_after_s
        self.rng = np.random.default_rng(seed)
        #: (seq, t_us, counts) of every frame sent intact, with the host time it was sent
        self.sent: list[tuple[int, int, np.ndarray, float]] = []
        self.corrupted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> FakeBox:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _run(self) -> None:
        t_start = time.monotonic()
        k = k0 = 0
        while not self._stop.is_set():
            due = t_start + k / self.rate_hz
            wait = due - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
            now = time.monotonic()
            if self.stop_after_s is not None and now - t_start >= self.stop_after_s:
                os.close(self.master)  # the cable is pulled
                self.master = -1
                return
            if self.restart_after_s is not None and now - t_start >= self.restart_after_s:
                self.restart_after_s, self.seq0, self.t_us0, k0 = None, 0, 0, k  # power cycle
            seq = (self.seq0 + k - k0) % 2**16
            t_us = (self.t_us0 + int(round((k - k0) * 1e6 / self.rate_hz))) % 2**32
            counts = np.clip(2048 + self.rng.normal(0, 300, (9, 3)), 0, 4095).astype(np.uint16)
            k += 1
            if self.lose_every and k % self.lose_every == 0:
                continue
            raw = bytearray(encode_frame(seq, t_us, counts))
            intact = True
            if self.flip_every and k % self.flip_every == 0:
                raw[int(self.rng.integers(2, len(raw)))] ^= 0x10
                intact = False
                self.corrupted += 1
            if self.garbage_every and k % self.garbage_every == 0:
                raw = bytearray(self.rng.integers(0, 256, 7, dtype=np.uint8).tobytes()) + raw
            try:
                os.write(self.master, bytes(raw))
            except OSError:
                return
            if intact:
                self.sent.append((seq, t_us, counts, now))

    def __enter__(self) -> FakeBox:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
