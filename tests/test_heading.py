"""A subject who does not quite face the camera (CONVENTIONS.md: within about 30 degrees at
the start): the start's heading comes from the silhouette, and the tracker keeps it.

The session: ``simulate --motion circling --seconds 8 --yaw-deg 30 --seed 0``, tracked with
the default method at 200 particles, seed 0. Measured (heading error on the first frame /
its mean over the session, degrees): with a facing-the-camera prior in the start's search
(sd 15 degrees) and mirror headings at no cost, 31.5 / 27.8 (seed 1: 29.5 / 25.4); without
the prior, with the settling iterations mirroring none and a big mirror jump paying up to
3.5 nats on a frame's first pass, 0.6 / 9.7 (seed 1: 4.3 / 8.1).
"""

from __future__ import annotations

import numpy as np
import pytest

from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.session import Session
from taichitrack.simulate.session import SimOptions, simulate_session

YAW_DEG = 30.0


@pytest.fixture(scope="module")
def heading_error(tmp_path_factory) -> np.ndarray:
    path = tmp_path_factory.mktemp("turned") / "circling-30.h5"
    simulate_session(path, "circling", seed=0,
                     options=SimOptions(yaw_deg=YAW_DEG, seconds=8.0), progress=False)
    with Session.open(path) as s:
        truth = s.ground_truth["state"]
        res = track_session(s, TrackSettings(particles=200, seed=0), progress=False)
    d = (res.states[:, 3] - truth[: res.states.shape[0], 3] + np.pi) % (2 * np.pi) - np.pi
    return np.degrees(np.abs(d))


def test_a_turned_subjects_heading_is_found_at_the_start(heading_error):
    assert heading_error[0] < 10.0


def test_a_turned_subjects_heading_is_kept(heading_error):
    assert heading_error.mean() < 15.0
