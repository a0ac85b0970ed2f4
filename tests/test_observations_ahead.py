"""track_session makes each frame's observations one frame ahead on a worker thread
(threads.ahead): the same results as on one thread, and a frame that fails frees it."""

import numpy as np
import pytest
from clitools import ok

from taichitrack import threads
from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.likelihoods import silhouette
from taichitrack.session import Session


@pytest.fixture(scope="module")
def session_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("ahead") / "s.h5"
    ok("simulate", "--motion", "hands-on-hips", "--seconds", 3, "--seed", 3, "-o", path,
       "--quiet")
    return path


def _track(path, **kw):
    with Session.open(path) as s:
        return track_session(s, TrackSettings(particles=20, refine="off"), progress=False,
                             max_frames=10, **kw)


def test_the_observations_made_ahead_give_the_same_results(session_path):
    with threads.using(1):
        one = _track(session_path)
    with threads.using(2):
        two = _track(session_path)
    np.testing.assert_array_equal(one.states, two.states)
    np.testing.assert_array_equal(one.confidence, two.confidence)
    for res in (one, two):  # the work itself, and the tracker's wait for it
        assert res.timings["decode"] > 0 and res.timings["silhouette"] > 0
        assert 0 <= res.timings["observations"]


@pytest.mark.parametrize("where", ["observations", "filter"])
def test_a_frame_that_fails_frees_the_worker(session_path, monkeypatch, where):
    """Frame 3 fails in its observations (on the worker) or in the filter (while the
    worker makes frame 4's)."""
    from taichitrack.filter.tracker import Tracker

    owner, name = ((silhouette.SilhouetteScorer, "__init__") if where == "observations"
                   else (Tracker, "step"))
    real, calls = getattr(owner, name), []

    def failing(self, *args, **kw):
        calls.append(not kw)  # the settling steps of frame 0 pass keywords: not counted
        if sum(calls) == 4 and not kw:
            raise OSError("frame 3 failed")
        return real(self, *args, **kw)

    monkeypatch.setattr(owner, name, failing)
    with threads.using(2), pytest.raises(OSError, match="frame 3") as failed:
        _track(session_path)
    # while the error (and its traceback, which holds the tracking's frames) lives on, as
    # in a caller that reports it: the worker is free, the next tracking works ahead again
    assert failed.traceback and not threads._ahead_busy.locked()
