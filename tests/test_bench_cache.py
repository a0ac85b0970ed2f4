"""The benchmark's finished runs are kept across benchmark runs (benchmarks/cache.py): a
benchmark stopped part-way goes on where it stopped, and nothing is tracked twice at the
same sources on the same machine."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import ablation, cache, run  # noqa: E402

CODE = {"tracking_hash": "aaaaaaaaaaaa", "runner_hash": "bbbbbbbbbbbb"}
MACHINE = {"cpu_model": "CPU", "python": "3", "numpy": "2", "numba": "0", "opencv": "5",
           "nproc": 2, "host_cpu": "znver4 +avx2"}
CALLS: list = []


def fake_track(path: str, k: int) -> dict:
    """A worker task: records its call, 'tracks' ``k`` frames."""
    CALLS.append((path, k))
    if k < 0:
        raise ValueError("no such session")
    if k == 0:
        return {"error": "nothing tracked"}
    return {"frames": k, "wall_s": 0.5 * k, "mpjpe_mm": 10.0 + k}


@pytest.fixture
def kept(monkeypatch):
    """fake_track's runs kept; the pool's cache reset after the test."""
    CALLS.clear()
    monkeypatch.setitem(cache.KEPT, cache._name(fake_track), None)
    monkeypatch.setattr(run, "RUNS", None)


def _run(tasks, folder, jobs=1, code=CODE, machine=MACHINE, read=True, stop_after=None):
    """run_tasks on ``tasks`` [(tag, args)] of fake_track with a fresh RunCache on
    ``folder`` (as a new benchmark run has); returns {tag: result handed to on_done}.
    stop_after: raise KeyboardInterrupt once that many results came in (a Ctrl-C)."""
    run.RUNS = cache.RunCache(folder, code, machine, read=read)
    got = {}

    def on_done(tag, out):
        got[tag] = out
        if stop_after is not None and len(got) >= stop_after:
            raise KeyboardInterrupt
        return []

    run.run_tasks(jobs, [(t, fake_track, a) for t, a in tasks], on_done)
    return got


def test_a_finished_run_is_kept_and_not_run_again(tmp_path, kept):
    tasks = [("a", ("/x/s-111111111111.h5", 2)), ("b", ("/x/s-111111111111.h5", 3))]
    first = _run(tasks, tmp_path)
    assert CALLS == [("/x/s-111111111111.h5", 2), ("/x/s-111111111111.h5", 3)]
    assert first["a"] == {"frames": 2, "wall_s": 1.0, "mpjpe_mm": 12.0}
    CALLS.clear()
    again = _run(tasks, tmp_path)  # a new benchmark run: read from the file
    assert CALLS == []
    assert again["a"] == {**first["a"], "cached": True} and run.RUNS.hits == 2
    # the session by its file name: the same session elsewhere is the same run
    assert _run([("c", ("/elsewhere/s-111111111111.h5", 2))], tmp_path)["c"]["cached"]
    assert CALLS == []


def test_a_benchmark_stopped_part_way_goes_on_where_it_stopped(tmp_path, kept):
    tasks = [(k, ("/x/s.h5", k)) for k in (1, 2, 3)]
    with pytest.raises(KeyboardInterrupt):
        _run(tasks, tmp_path, stop_after=2)
    assert CALLS == [("/x/s.h5", 1), ("/x/s.h5", 2)]
    CALLS.clear()
    got = _run(tasks, tmp_path)
    assert CALLS == [("/x/s.h5", 3)]
    assert [got[k].get("cached", False) for k in (1, 2, 3)] == [True, True, False]


def test_a_benchmark_in_worker_processes_keeps_its_runs_too(tmp_path, kept):
    tasks = [(k, ("/x/s.h5", k)) for k in (1, 2, 3)]
    got = _run(tasks, tmp_path, jobs=2)  # the calls are made in the workers
    assert {k: v["frames"] for k, v in got.items()} == {1: 1, 2: 2, 3: 3}
    assert len(cache.RunCache(tmp_path, CODE, MACHINE).runs) == 3
    again = _run(tasks, tmp_path, jobs=2)
    assert all(v["cached"] for v in again.values())  # (the calls were the workers')


def test_a_failed_run_is_tried_again(tmp_path, kept):
    tasks = [("raises", ("/x/s.h5", -1)), ("error", ("/x/s.h5", 0))]
    got = _run(tasks, tmp_path)
    assert isinstance(got["raises"], ValueError) and "error" in got["error"]
    CALLS.clear()
    _run(tasks, tmp_path)
    assert CALLS == [("/x/s.h5", -1), ("/x/s.h5", 0)]


def test_runs_are_kept_per_code_machine_and_session(tmp_path, kept):
    _run([("a", ("/x/s-1.h5", 2))], tmp_path)
    CALLS.clear()
    _run([("a", ("/x/s-1.h5", 2))], tmp_path, code={**CODE, "tracking_hash": "c" * 12})
    _run([("a", ("/x/s-1.h5", 2))], tmp_path, code={**CODE, "runner_hash": "c" * 12})
    _run([("a", ("/x/s-1.h5", 2))], tmp_path, machine={**MACHINE, "cpu_model": "other"})
    _run([("a", ("/x/s-1.h5", 2))], tmp_path, machine={**MACHINE, "host_cpu": "znver3"})
    _run([("a", ("/x/s-2.h5", 2))], tmp_path)  # another session file
    assert len(CALLS) == 5
    CALLS.clear()
    _run([("a", ("/x/s-1.h5", 2))], tmp_path, machine={**MACHINE, "nproc": 16})
    assert CALLS == []  # the number of CPUs does not change a run's numbers


def test_a_line_cut_off_by_a_crash_is_skipped_and_the_last_of_a_key_wins(tmp_path, kept):
    _run([("a", ("/x/s.h5", 2))], tmp_path)
    path = run.RUNS.path
    with open(path, "a") as fh:
        fh.write('{"key": "0123", "result": {"fra')  # killed mid-write
    assert len(cache.RunCache(tmp_path, CODE, MACHINE).runs) == 1
    CALLS.clear()
    got = _run([("a", ("/x/s.h5", 2))], tmp_path, read=False)  # --fresh: tracked again
    assert CALLS == [("/x/s.h5", 2)] and "cached" not in got["a"]
    # the run after the cut-off line is kept on a line of its own, and read back
    assert len(cache.RunCache(tmp_path, CODE, MACHINE).runs) == 1  # the same key again
    _run([("b", ("/x/s.h5", 3))], tmp_path)
    assert len(cache.RunCache(tmp_path, CODE, MACHINE).runs) == 2
    key = json.loads(path.read_text().splitlines()[0])["key"]
    with open(path, "a") as fh:
        fh.write(json.dumps({"key": key, "result": {"frames": 9, "wall_s": 1.0}}) + "\n")
    assert cache.RunCache(tmp_path, CODE, MACHINE).runs[key]["frames"] == 9


def test_tasks_not_kept_are_always_run(tmp_path, kept, monkeypatch):
    monkeypatch.delitem(cache.KEPT, cache._name(fake_track))
    _run([("a", ("/x/s.h5", 2))], tmp_path)
    _run([("a", ("/x/s.h5", 2))], tmp_path)
    assert len(CALLS) == 2 and not run.RUNS.path.exists()


def test_an_ablation_components_settings_are_in_its_key(monkeypatch):
    args = ("/x/s.h5", 500, 0, "coverage")
    k = cache.RunCache.key(ablation.ablation_task, args)
    assert k == cache.RunCache.key(ablation.ablation_task, args)
    assert k != cache.RunCache.key(ablation.ablation_task, ("/x/s.h5", 500, 0, "stance"))
    monkeypatch.setattr(ablation, "definition", lambda key: f"changed {key}")
    assert k != cache.RunCache.key(ablation.ablation_task, args)


def test_a_sections_time_counts_kept_runs_apart():
    runs = [{"frames": 10, "wall_s": 2.0}, {"frames": 5, "wall_s": 4.0, "cached": True},
            {"error": "x"}]
    t = cache.worker_time(runs)
    assert t == {"track_s": 2.0, "frames": 10, "cached": 1, "cached_s": 4.0}
    assert "1 runs (4 s of worker time when tracked) kept" in cache.time_note(t)
    assert cache.time_note(cache.worker_time(runs[:1])) == ""


def test_the_ablation_counts_kept_runs_as_taken_from_earlier_runs():
    from types import SimpleNamespace

    from benchmarks import common

    plan = SimpleNamespace(ablation=("coverage",), seed=0, particles=5, jobs=1)
    spec = common.SimSpec("hands-on-hips", motion="hands-on-hips", seed=0)

    def run_tasks(jobs, first, on_done):
        for tag, _, _args in first:
            on_done(tag, {"frames": 3, "wall_s": 7.0, "mpjpe_mm": 1.0, "cached": True})

    real = common.SimSpec.path
    try:
        common.SimSpec.path = property(lambda self: SimpleNamespace(is_file=lambda: True))
        res = ablation.track(plan, {spec: ["default", "coverage"]}, run_tasks,
                             log=lambda *a: None)
    finally:
        common.SimSpec.path = real
    assert res["reused"] == 2 and res["reused_s"] == 14.0
    assert res["track_s"] == 0 and res["frames"] == 0


def test_a_kept_runs_follow_ups_are_answered_too_and_errors_reach_on_done(tmp_path, kept):
    """on_done's follow-up tasks of a kept run go through the cache in turn, in worker
    processes as in this one; a worker's exception reaches on_done and is not kept."""

    def go(jobs):
        run.RUNS = cache.RunCache(tmp_path, CODE, MACHINE)
        got = {}

        def on_done(tag, out):
            got[tag] = out
            return [("next", fake_track, ("/x/s.h5", 5))] if tag == "first" else []

        run.run_tasks(jobs, [("first", fake_track, ("/x/s.h5", 4)),
                             ("bad", fake_track, ("/x/s.h5", -1))], on_done)
        return got

    got = go(2)
    assert got["next"]["frames"] == 5 and isinstance(got["bad"], ValueError)
    again = go(2)
    assert again["first"]["cached"] and again["next"]["cached"]
    assert isinstance(again["bad"], ValueError)
    assert go(1)["next"]["cached"] and CALLS == [("/x/s.h5", -1)]
