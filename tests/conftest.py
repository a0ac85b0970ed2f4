import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def framed(tmp_path_factory):
    """A 3 s hands-on-hips session framed whole, and a copy of it with the subject 45 px
    lower (the feet out of the picture; the camera still calibrated:
    benchmarks.derived.shift_session)."""
    from clitools import simulated

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from benchmarks.derived import shift_session

    d = tmp_path_factory.mktemp("framed")
    whole, cut = simulated(d / "whole.h5", 3, 2), d / "feet-cut.h5"
    shift_session(whole, cut, 0, 45)
    return whole, cut
