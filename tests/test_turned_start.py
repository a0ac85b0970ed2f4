"""The default refines every window of a subject who starts turned from the camera
(``TrackSettings.refine_turned_deg``): the filter alone breaks there (docs/method.md)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from taichitrack.filter import run as filter_run
from taichitrack.filter.run import track_session, turn_from_camera
from taichitrack.filter.settings import TrackSettings
from taichitrack.refine.run import Refined
from taichitrack.session import Session
from taichitrack.simulate.session import SimOptions, simulate_session

FRAMES = 8


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """Two 3 s simulated sessions of the same motion: facing the camera and turned 35°."""
    folder = tmp_path_factory.mktemp("turned")
    out = {}
    for yaw in (0.0, 35.0):
        out[yaw] = folder / f"yaw{yaw:g}.h5"
        simulate_session(out[yaw], motion_name="hands-on-hips", seed=0,
                         options=SimOptions(seconds=3.0, yaw_deg=yaw), progress=False)
    return out


@pytest.fixture
def refinements(monkeypatch):
    """Each refinement the tracker asks for, as its poorly_fit_only, a stand-in for it
    keeping the filter's trajectory (the refinement itself is tests/test_refine.py's)."""
    asked = []

    def stand_in(session, starts, *args, poorly_fit_only, **kwargs):
        asked.append(poorly_fit_only)
        n = starts[0].shape[0]
        return Refined(starts[0], np.zeros(n, np.int64), np.ones(n, bool))

    monkeypatch.setattr(filter_run, "_refine", stand_in)
    return asked


def _track(path, **changes):
    with Session.open(path) as s:
        return track_session(s, TrackSettings(particles=30, seed=0, **changes), progress=False,
                             max_frames=FRAMES)


def test_turn_from_camera_is_the_heading_off_facing_it():
    cam = np.array([0.0, -3.0, 1.5])
    state = np.zeros(38)
    state[3] = -np.pi / 2  # heading along -y, towards the camera
    assert turn_from_camera(state, cam) == pytest.approx(0.0, abs=1e-9)
    state[3] = -np.pi / 2 + np.radians(30)
    assert turn_from_camera(state, cam) == pytest.approx(30.0)
    state[3] += 2 * np.pi  # the same heading, a turn later
    assert turn_from_camera(state, cam) == pytest.approx(30.0)
    state[3] = np.pi / 2  # the back to the camera
    assert abs(turn_from_camera(state, cam)) == pytest.approx(180.0)
    state[:2] = [3.0, -3.0]  # beside the camera: facing it is heading along -x
    state[3] = np.pi - np.radians(20)
    assert turn_from_camera(state, cam) == pytest.approx(-20.0)


def test_a_subject_who_starts_turned_is_refined_everywhere(sessions, refinements):
    res = _track(sessions[35.0])
    assert 25.0 <= abs(res.start_turn_deg) <= 45.0
    assert refinements == [False]  # every window
    assert res.settings.refine == "all" and res.refined_frames == FRAMES


def test_a_subject_who_faces_the_camera_keeps_the_default(sessions, refinements):
    res = _track(sessions[0.0])
    assert abs(res.start_turn_deg) < 15.0
    assert refinements == [True]  # the poorly fit windows alone
    assert res.settings.refine is None


def test_the_rule_follows_its_threshold_and_gives_way_to_what_is_asked(sessions,
                                                                       refinements):
    turned = sessions[35.0]
    res = _track(turned, refine_turned_deg=180.0)  # the rule off
    assert refinements == [True] and res.settings.refine is None
    _track(turned, refine="poor")
    _track(turned, refine="off")
    _track(turned, method="paper")  # never refined, as published
    assert refinements == [True, True]
    res = _track(sessions[0.0], refine_turned_deg=0.0)  # every start is turned by >= 0
    assert refinements == [True, True, False] and res.settings.refine == "all"


def test_the_turned_start_is_reported(sessions, refinements, tmp_path):
    """``taichitrack track`` says why it refined every window."""
    from clitools import ok

    path = tmp_path / "turned.h5"
    path.write_bytes(sessions[35.0].read_bytes())
    out = ok("track", str(path), "--particles", "30", "--max-frames", str(FRAMES),
             stdout_empty=True)
    assert "every window refined: the subject stood turned" in out.stderr


def test_settings_refuse_a_negative_threshold():
    with pytest.raises(ValueError, match="refine_turned_deg"):
        replace(TrackSettings(), refine_turned_deg=-1.0)


def test_the_windows_after_the_start_follow_the_settings():
    """The rule itself, without tracking: only the method's own "poor" turns to "all"."""
    s = TrackSettings()
    assert s.refine_windows_after_start(24.9) == "poor"
    assert s.refine_windows_after_start(-25.0) == "all"
    assert TrackSettings(refine="poor").refine_windows_after_start(40.0) == "poor"
    assert TrackSettings(refine="off").refine_windows_after_start(40.0) == "off"
    assert TrackSettings(method="paper").refine_windows_after_start(40.0) == "off"
    assert TrackSettings(use_video=False).refine_windows_after_start(40.0) == "off"
