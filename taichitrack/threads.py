"""Kernels side by side on Python threads.

Every Numba kernel here is compiled with ``nogil`` (taichitrack.jit), so Python threads run
them at once on as many cores. That replaces Numba's ``parallel=True`` kernels: each of
those cost 1-1.6 s of compile on a cold start (a first ``taichitrack track`` after an
install compiled eight), for a parallel loop that only splits a batch of hypotheses into
contiguous slices. A hand-over costs tens of microseconds more than Numba's thread team
did (the tracker's span-scorer calls take 4-10 % longer), so only batches of a
millisecond or so are split: the span scorer's and the refinement's distance kernels'.

Every slice is computed by the serial kernel, so results do not depend on how many threads
there are or which one took which slice.

``ahead`` pipelines a loop instead: the next item's work (the tracker's next frame's
observations) on a worker thread while the caller works on this one's.
"""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager

import numpy as np
from numba import config

_count: int | None = None


class _Worker:
    """A daemon thread that runs one task at a time, handed over by two locks (a
    ThreadPoolExecutor's futures cost about twice as much per hand-over)."""

    def __init__(self):
        self._go, self._done = threading.Lock(), threading.Lock()
        self._go.acquire()
        self._done.acquire()
        self._task, self._error = None, None
        threading.Thread(target=self._loop, daemon=True, name="taichitrack").start()

    def _loop(self):
        while True:
            self._go.acquire()
            try:
                self._task()
            except BaseException as e:  # raised by the caller, in finish
                self._error = e
            self._done.release()

    def start(self, task):
        self._task, self._error = task, None
        self._go.release()

    def finish(self) -> BaseException | None:
        """Wait for the task started last (none: return at once); its exception or None."""
        if self._task is None:
            return None
        self._done.acquire()
        self._task = None
        return self._error


_workers: list[_Worker] = []
#: held by the split in flight: a split from another thread meanwhile runs on its own thread
_busy = threading.Lock()
#: ``ahead``'s worker (not one of split's: a split may run while it works) and its lock
_ahead: list[_Worker] = []
_ahead_busy = threading.Lock()


def _forget_workers():  # a forked child has none of its parent's threads
    global _busy, _ahead_busy
    _workers.clear()
    _busy = threading.Lock()
    _ahead.clear()
    _ahead_busy = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_workers)


def count() -> int:
    """Threads a split uses: ``set_count``'s, else NUMBA_NUM_THREADS (Numba's default: the
    CPUs this process may run on)."""
    return _count if _count is not None else max(1, int(config.NUMBA_NUM_THREADS))


def set_count(n: int) -> None:
    """Use ``n`` threads (>= 1) from now on; 1 runs every kernel on the calling thread."""
    global _count
    if int(n) != n or n < 1:
        raise ValueError(f"Expected a whole number of threads >= 1, got {n!r}")
    _count = int(n)


@contextmanager
def using(n: int):
    """``set_count(n)`` inside a with block; the count before it afterwards."""
    global _count
    before = _count
    set_count(n)
    try:
        yield
    finally:
        _count = before


def split(n: int, part, least: int = 1, most: int | None = None, weights=None) -> None:
    """Run ``part(k, lo, hi)`` on T contiguous slices lo..hi of range(n) at once (slice
    k of T), T = the thread count, at most ``most``, fewer so that each slice has at least
    ``least`` items (T = 1: one call ``part(0, 0, n)`` on this thread; so too while another
    thread's split is running). The slices hold equal numbers of items, or, given
    ``weights`` ((n,) float64, each item's expected cost; negative counts as 0), about
    equal sums of them. The calling thread takes slice 0; an exception in any slice is
    raised here once every slice has ended."""
    t = min(count(), n // max(least, 1), most or n)
    if t <= 1 or not _busy.acquire(blocking=False):
        part(0, 0, n)
        return
    try:
        if weights is None:
            edges = [n * k // t for k in range(t + 1)]
        else:
            c = np.cumsum(np.maximum(weights, 0.0))
            edges = [0, *np.searchsorted(c, c[-1] * np.arange(1, t) / t).tolist(), n]
        while len(_workers) < t - 1:
            _workers.append(_Worker())
        for k in range(1, t):
            lo, hi = edges[k], edges[k + 1]
            _workers[k - 1].start(lambda k=k, lo=lo, hi=hi: part(k, lo, hi))
        try:
            part(0, 0, edges[1])
        finally:
            errors = [w.finish() for w in _workers[:t - 1]]
    finally:
        _busy.release()
    for e in errors:
        if e is not None:
            raise e


def ahead(items, fn):
    """Yield ``fn(x)`` for each x of ``items``, in order, one item ahead: while the caller
    works on one result, the next is computed on a worker thread (a pipeline of two
    stages on two cores, for an ``fn`` that spends its time in code that releases the GIL:
    OpenCV, the nogil kernels). With one thread (``count()``), or while another thread's
    ``ahead`` runs, every ``fn(x)`` runs here, when its result is asked for. Results do not
    depend on which: ``fn`` must not share state with the caller's work. An exception in
    ``fn(x)`` is raised here where its result would have been yielded; a generator closed
    early waits for the item in flight."""
    if count() <= 1 or not _ahead_busy.acquire(blocking=False):
        for x in items:
            yield fn(x)
        return
    pending = False
    try:
        if not _ahead:
            _ahead.append(_Worker())
        worker, box = _ahead[0], [None]

        def start(x):
            nonlocal pending

            def task():
                box[0] = fn(x)
            worker.start(task)
            pending = True

        def take():
            nonlocal pending
            error = worker.finish()
            pending = False
            if error is not None:
                raise error
            return box[0]

        for x in items:
            if not pending:  # the first item
                start(x)
                continue
            result = take()
            start(x)
            yield result
        if pending:
            yield take()
    finally:
        if pending:
            worker.finish()
        _ahead_busy.release()
