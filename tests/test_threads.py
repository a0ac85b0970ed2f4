"""taichitrack.threads: every item in exactly one slice, slices side by side, errors
raised to the caller."""

import threading

import numpy as np
import pytest

from taichitrack import threads


def _slices(n, weights=None, count=3, **kw):
    got = []
    with threads.using(count):
        threads.split(n, lambda k, lo, hi: got.append((k, lo, hi)), weights=weights, **kw)
    return sorted(got)


@pytest.mark.parametrize("weights", [None, "uniform", "skewed", "signed", "zero"])
@pytest.mark.parametrize("count", [1, 2, 3, 7])
def test_every_item_is_in_exactly_one_slice(weights, count):
    rng = np.random.default_rng(count)
    n = 101
    w = {None: None, "uniform": np.ones(n), "skewed": np.r_[np.ones(50), 3 * np.ones(51)],
         "signed": rng.normal(size=n), "zero": np.zeros(n)}[weights]
    got = _slices(n, w, count)
    assert [k for k, _, _ in got] == list(range(len(got)))
    assert len(got) == min(count, n)
    covered = np.concatenate([np.arange(lo, hi) for _, lo, hi in got])
    np.testing.assert_array_equal(covered, np.arange(n))


def test_weights_balance_the_slices():
    w = np.r_[np.ones(500), 2 * np.ones(500)]  # the second half costs twice as much
    (_, lo0, hi0), (_, lo1, hi1) = _slices(1000, w, 2)
    assert abs(w[lo0:hi0].sum() - w[lo1:hi1].sum()) <= 4
    assert hi0 in (624, 625)  # 500 light items and 125 heavy ones: half of 1500


def test_slices_are_few_enough_to_be_worth_it():
    assert len(_slices(10, count=4, least=4)) == 2
    assert len(_slices(10, count=4, most=3)) == 3
    assert _slices(3, count=4, least=4) == [(0, 0, 3)]


def test_slices_run_on_other_threads_at_once():
    seen, barrier = set(), threading.Barrier(2, timeout=10)

    def part(k, lo, hi):
        seen.add(threading.get_ident())
        barrier.wait()  # both slices at once, or this times out

    with threads.using(2):
        threads.split(2, part)
    assert len(seen) == 2


def test_an_error_in_a_slice_reaches_the_caller_after_every_slice():
    done = []

    def part(k, lo, hi):
        if k == 1:
            raise ValueError("slice 1 failed")
        done.append(k)

    with threads.using(3), pytest.raises(ValueError, match="slice 1 failed"):
        threads.split(3, part)
    assert sorted(done) == [0, 2]
    with threads.using(2):  # the workers are still there for the next split
        assert len(_slices(4, count=2)) == 2


def test_thread_counts_are_checked():
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="whole number of threads"):
            threads.set_count(bad)


def test_a_split_while_another_runs_stays_on_its_own_thread():
    """A split called while one is in flight (here from inside a slice) does not wait for
    the workers the first one holds: it runs whole on the thread that called it."""
    inner = {}

    def part(k, lo, hi):
        got = []
        threads.split(6, lambda *a: got.append((threading.get_ident(), *a)))
        inner[k] = (threading.get_ident(), got)

    with threads.using(2):
        threads.split(2, part)
    assert sorted(inner) == [0, 1]
    for ident, got in inner.values():
        assert got == [(ident, 0, 0, 6)]  # one call, all items, on the slice's own thread


def test_ahead_yields_every_result_in_order_one_item_ahead():
    started = [threading.Event() for _ in range(5)]
    ran_on = set()

    def fn(x):
        started[x].set()
        ran_on.add(threading.get_ident())
        return x * x

    got = []
    with threads.using(2):
        for k, y in enumerate(threads.ahead(range(5), fn)):
            got.append(y)
            if k < 4:  # item k + 1 is on its way while item k is used
                assert started[k + 1].wait(10)
    assert got == [0, 1, 4, 9, 16]
    assert ran_on and threading.get_ident() not in ran_on


def test_ahead_on_one_thread_makes_each_item_when_asked_for():
    order = []
    with threads.using(1):
        for y in threads.ahead(range(3), lambda x: order.append(("made", x)) or x):
            order.append(("used", y))
    assert order == [("made", 0), ("used", 0), ("made", 1), ("used", 1), ("made", 2),
                     ("used", 2)]
    assert list(threads.ahead([], lambda x: x)) == []


def test_an_error_in_ahead_is_raised_where_its_result_was_due():
    def fn(x):
        if x == 2:
            raise KeyError(x)
        return x

    got = []
    with threads.using(2), pytest.raises(KeyError):
        for y in threads.ahead(range(5), fn):
            got.append(y)
    assert got == [0, 1]


def test_ahead_closed_early_waits_for_the_item_in_flight_and_frees_its_worker():
    started, release = threading.Event(), threading.Event()
    finished = []

    def fn(x):
        if x == 1:
            started.set()
            release.wait(10)
        finished.append(x)
        return x

    with threads.using(2):
        gen = threads.ahead(range(3), fn)
        assert next(gen) == 0
        assert started.wait(10)
        threading.Timer(0.05, release.set).start()
        gen.close()  # returns once item 1, in flight, is done
        assert finished == [0, 1]
        again = []  # the worker is free again: a new ahead makes its items ahead too
        assert list(threads.ahead(range(3), lambda x: again.append(threading.get_ident())
                                  or x)) == [0, 1, 2]
        assert threading.get_ident() not in again


def test_ahead_inside_another_ahead_runs_on_its_own_thread():
    with threads.using(2):
        outer = threads.ahead(range(2), lambda x: x)
        assert next(outer) == 0
        inner = []
        assert list(threads.ahead(range(2), lambda x: inner.append(threading.get_ident())
                                  or x)) == [0, 1]
        assert inner == [threading.get_ident()] * 2
        assert list(outer) == [1]
