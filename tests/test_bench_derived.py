"""Sessions made from simulated ones for the robustness section (benchmarks/derived.py):
the subject framed off-centre, the camera still calibrated."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from clitools import ok

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import common, derived, robustness  # noqa: E402


def test_an_image_moves_and_its_uncovered_strips_repeat_the_edge():
    img = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    out = derived.shift_image(img, 2, -1)
    assert out.shape == img.shape and out.flags.c_contiguous
    assert np.array_equal(out[0:3, 2:], img[1:4, :3])  # moved right 2, up 1
    assert np.array_equal(out[:3, 0], img[1:, 0]) and np.array_equal(out[:3, 1], img[1:, 0])
    assert np.array_equal(out[3], out[2])  # the bottom row repeats the last one kept
    assert np.array_equal(derived.shift_image(img, 0, 0), img)
    with pytest.raises(ValueError, match="within the 5x4 image"):
        derived.shift_image(img, 5, 0)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("derived") / "s.h5"
    ok("simulate", "--motion", "circling", "--seconds", 3, "--seed", 3, "-o", path, "--quiet")
    return path


def test_a_moved_session_keeps_its_camera_calibrated(session, tmp_path):
    from taichitrack.session import Session

    dst = tmp_path / "moved.h5"
    derived.shift_session(session, dst, 40, 10)
    with Session.open(session) as a, Session.open(dst) as b:
        ka, kb = a.camera.K, b.camera.K
        assert kb[0, 2] == ka[0, 2] + 40 and kb[1, 2] == ka[1, 2] + 10
        assert np.array_equal(np.delete(kb.ravel(), [2, 5]), np.delete(ka.ravel(), [2, 5]))
        assert np.array_equal(a.camera.dist, b.camera.dist)
        # the subject's joints project 40 px right and 10 px down of where they did
        j = a.ground_truth["joints"][5]
        assert np.allclose(b.camera.project(j), a.camera.project(j) + [40, 10])
        assert b.n_video_frames == a.n_video_frames
        assert b.n_background_frames == a.n_background_frames
        for fa, fb in [(a.video_frame(7), b.video_frame(7)),
                       (next(iter(a.background_frames())), next(iter(b.background_frames())))]:
            # the image moved (one more JPEG round: within a few levels), the strips edges
            diff = np.abs(fb[10:, 40:].astype(int) - fa[:-10, :-40].astype(int))
            assert diff.mean() < 3.0
            assert np.abs(fb[:, :40].astype(int) - fb[:, 40:41].astype(int)).mean() < 3.0
        assert np.array_equal(a.accel_counts, b.accel_counts)
        assert np.array_equal(a.ground_truth["state"], b.ground_truth["state"])
        assert np.array_equal(a.video_times, b.video_times)


def test_a_session_that_cannot_be_moved_leaves_nothing_behind(session, tmp_path):
    dst = tmp_path / "moved.h5"
    with pytest.raises(ValueError, match="within the"):
        derived.shift_session(session, dst, 400, 0)
    assert list(tmp_path.iterdir()) == []


def test_a_moved_sessions_spec_is_its_own_and_made_from_the_simulated_one(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "SESSIONS_DIR", tmp_path)
    spec = robustness.spec_of(robustness.BY_KEY["feet-40"], "circling", 0)
    assert spec.shift_px == (0, 40) and "-shift0x40-" in spec.path.name
    assert spec.base == robustness.spec_of(robustness.BY_KEY["baseline"], "circling", 0)
    assert spec.key() != spec.base.key() and spec.base.base == spec.base
    short = common.SimSpec("circling", motion="circling", seconds=3.0, seed=3,
                           shift_px=(-30, 0))
    out = common.simulate_spec(short, short.path)
    assert not out["cached"] and short.path.is_file() and short.base.path.is_file()
    assert out["video_frames"] == common.session_facts(short.base.path)["frames"] == 31
    with h5py.File(short.path) as f, h5py.File(short.base.path) as g:
        assert f["camera/camera_matrix"][0, 2] == g["camera/camera_matrix"][0, 2] - 30
    assert common.simulate_spec(short, short.path)["cached"]


def _make(spec):
    return common.simulate_spec(spec, spec.path)["path"]


def test_workers_that_need_the_same_session_make_it_once(tmp_path, monkeypatch):
    """A moved session and its base simulated side by side (the pool schedules both): the
    base is simulated once, both calls succeed, nothing else is left in the folder."""
    import multiprocessing

    monkeypatch.setattr(common, "SESSIONS_DIR", tmp_path)
    base = common.SimSpec("circling", motion="circling", seconds=3.0, seed=5)
    moved = [common.SimSpec("circling", motion="circling", seconds=3.0, seed=5,
                            shift_px=(0, d)) for d in (10, 20)]
    with multiprocessing.get_context("fork").Pool(3) as pool:
        paths = pool.map(_make, [base, *moved])
    assert paths == [str(s.path) for s in (base, *moved)]
    assert sorted(p.name for p in tmp_path.glob("*.h5")) == sorted(
        s.path.name for s in (base, *moved))
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".h5" and p.name.startswith(".")]


def test_a_moved_sessions_key_changes_with_the_code_that_moves_it(tmp_path, monkeypatch):
    spec = robustness.spec_of(robustness.BY_KEY["feet-40"], "circling", 0)
    base_key = spec.base.key()
    (tmp_path / "benchmarks").mkdir()
    moved = tmp_path / "benchmarks" / "derived.py"
    moved.write_text("x = 1\n")
    monkeypatch.setattr(common, "ROOT", tmp_path)
    before = spec.key()
    moved.write_text("x = 2\n")
    assert spec.key() != before and spec.base.key() == base_key
