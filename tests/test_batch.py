"""`track` and `evaluate` over several session files in one command: each file as alone,
a bad one reported and skipped, nothing written to it, the exit code the first failure's."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from clitools import error_line, invoke, ok, simulated, tracked_copy, usage_error

PARTICLES = "40"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def state(path: Path) -> np.ndarray:
    with h5py.File(path, "r") as f:
        return f["tracking/state"][()]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A simulated 3 s session, untracked (never modified: copy it)."""
    return simulated(tmp_path_factory.mktemp("batch") / "recorded.h5", 3, 5)


@pytest.fixture(scope="module")
def alone(recorded, tmp_path_factory) -> Path:
    """The session tracked by itself (seed 2)."""
    return tracked_copy(recorded, tmp_path_factory.mktemp("alone") / "alone.h5", PARTICLES, 2)


def copies(src: Path, folder: Path, *names: str) -> list[Path]:
    out = []
    for name in names:
        shutil.copy(src, folder / name)
        out.append(folder / name)
    return out


def test_several_sessions_are_each_tracked_as_alone(recorded, alone, tmp_path):
    a, b = copies(recorded, tmp_path, "a.h5", "b.h5")
    result = ok("track", a, b, "--particles", PARTICLES, "--seed", 2, stdout_empty=True)
    for k, p in enumerate((a, b), 1):
        np.testing.assert_array_equal(state(p), state(alone))
        assert f"[{k}/2] {p}" in result.stderr and f"-> {p}" in result.stderr


def test_a_bad_session_among_several_is_reported_and_the_others_tracked(recorded, alone,
                                                                        tmp_path):
    a, b = copies(recorded, tmp_path, "a.h5", "b.h5")
    bad = tmp_path / "bad.h5"
    bad.write_text("not a session\n")
    before = sha256(bad)
    result = invoke("track", a, bad, b, "--particles", PARTICLES, "--seed", 2, "--quiet")
    assert result.exit_code == 2 and result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert lines == [f"taichitrack: error: {bad}: not an HDF5 file (a session file is HDF5)",
                     f"taichitrack: tracked 2 of 3 session files; not tracked: {bad}"]
    assert sha256(bad) == before
    for p in (a, b):
        np.testing.assert_array_equal(state(p), state(alone))


def test_a_session_named_twice_is_a_usage_error_and_nothing_is_tracked(recorded, tmp_path):
    (a,) = copies(recorded, tmp_path, "a.h5")
    before = sha256(a)
    usage_error(invoke("track", a, tmp_path / "." / "a.h5", "--quiet"), "named twice")
    usage_error(invoke("evaluate", a, a), "named twice")
    assert sha256(a) == before


def test_an_interrupted_batch_keeps_what_it_tracked(recorded, alone, tmp_path, monkeypatch):
    from taichitrack.filter import run

    a, b, c = copies(recorded, tmp_path, "a.h5", "b.h5", "c.h5")
    before = sha256(b)
    real, calls = run.track_session, []

    def track_session(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(run, "track_session", track_session)
    result = invoke("track", a, b, c, "--particles", PARTICLES, "--seed", 2, "--quiet")
    assert result.exit_code == 130
    assert result.stderr.strip() == (f"taichitrack: interrupted at {b}: nothing was written "
                                     "to it or to the files after it; the one before it "
                                     "was tracked")
    np.testing.assert_array_equal(state(a), state(alone))
    assert sha256(b) == before
    assert json.loads(ok("info", c, "--json").stdout)["tracked"] is False


def test_several_sessions_are_evaluated_in_one_table(alone, recorded, tmp_path):
    a, b = copies(alone, tmp_path, "a.h5", "b.h5")
    one = json.loads(ok("evaluate", a, "--json").stdout)
    assert one.pop("session") == str(a)  # one file: the same shape as several
    text = ok("evaluate", a, b).stdout.splitlines()
    assert text[0].split() == ["session", "frames", "MPJPE", "mm", "root-rel.", "mm", "p95",
                               "frame", "mm", "angle", "deg"]
    want = [f"{one['frames']}", f"{one['mpjpe_mm']:.1f}",
            f"{one['root_relative_mpjpe_mm']:.1f}", f"{one['p95_frame_mpjpe_mm']:.1f}",
            f"{one['angle_error_deg']:.1f}"]
    assert text[1].split() == [str(a), *want] and text[2].split() == [str(b), *want]
    assert text[3].split() == ["mean", "of", "2", *want[1:]]
    lines = ok("evaluate", a, b, "--json").stdout.splitlines()
    assert [json.loads(x) for x in lines] == [{"session": str(a), **one},
                                              {"session": str(b), **one}]


def test_evaluate_goes_on_past_a_session_it_cannot_evaluate(alone, recorded, tmp_path):
    a, untracked = copies(alone, tmp_path, "a.h5"), tmp_path / "untracked.h5"
    shutil.copy(recorded, untracked)
    result = invoke("evaluate", untracked, *a, "--json")
    assert result.exit_code == 2
    assert [json.loads(x)["session"] for x in result.stdout.splitlines()] == [str(a[0])]
    assert result.stderr.splitlines() == [
        f"taichitrack: error: {untracked}: not tracked yet (run: taichitrack track "
        f"{untracked})",
        f"taichitrack: evaluated 1 of 2 session files; not evaluated: {untracked}"]


def test_track_finds_a_file_it_cannot_store_into_before_the_work(recorded, tmp_path,
                                                                monkeypatch):
    from taichitrack.filter import run
    from taichitrack.session import results

    a, b = copies(recorded, tmp_path, "a.h5", "b.h5")
    before = sha256(a)
    real, tracked = run.track_session, []

    def track_session(session, *args, **kwargs):
        tracked.append(str(session.path))
        return real(session, *args, **kwargs)

    monkeypatch.setattr(run, "track_session", track_session)
    monkeypatch.setattr(results, "_writable", lambda p: Path(p).name != "a.h5")
    result = invoke("track", a, b, "--particles", PARTICLES, "--quiet")
    assert result.exit_code == 3
    assert result.stderr.splitlines()[0] == (
        f"taichitrack: error: {a}: cannot be written (no permission, or a read-only file "
        "system); the tracking results are stored in the session file: track a copy in a "
        "writable folder")
    assert sha256(a) == before and tracked == [str(b)]


def test_running_out_of_memory_is_one_line(recorded, tmp_path, monkeypatch):
    from taichitrack.filter import run

    def greedy(*args, **kwargs):
        raise MemoryError("Unable to allocate 4.47 GiB for an array with shape (100000000, "
                          "6) and data type float64")

    monkeypatch.setattr(run, "track_session", greedy)
    (a,) = copies(recorded, tmp_path, "a.h5")
    before = sha256(a)
    error_line(invoke("track", a, "--quiet"), "out of memory: Unable to allocate 4.47 GiB",
               code=1)
    assert sha256(a) == before


def test_info_says_what_was_tracked(recorded, tmp_path):
    (a,) = copies(recorded, tmp_path, "a.h5")
    ok("track", a, "--particles", PARTICLES, "--seed", 7, "--max-frames", 5, "--no-refine",
       "--quiet")
    info = json.loads(ok("info", a, "--json").stdout)
    assert info["tracked"] is True and info["tracking_frames"] == 5
    assert info["tracking_refined_frames"] == 0  # --no-refine
    assert json.loads(ok("evaluate", a, "--json").stdout)["refined_frames"] == 0
    assert (info["tracking_method"], info["tracking_particles"], info["tracking_seed"]) == \
        ("default", int(PARTICLES), 7)
    assert "tracking_frames" not in json.loads(ok("info", recorded, "--json").stdout)
