"""The benchmarks keep up with the code they measure: a smoke run of the kernel section on
the tracker's own calls (``make bench`` is not part of the tests; this catches a kernel whose
signature changed under the benchmark's argument adapters)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from clitools import ok

ROOT = Path(__file__).resolve().parents[1]


def test_kernel_section_replays_the_trackers_calls(tmp_path):
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from benchmarks import kernels

    path = tmp_path / "s.h5"
    ok("simulate", "--motion", "circling", "--seconds", 3, "--seed", 4, "-o", path, "--quiet")
    res = kernels.measure(path, 40, 0, window=(5, 8), log=lambda *a: None)
    rows = {r["kernel"]: r for r in res["rows"]}
    for name in ("_span_score_threads", "_span_score", "_accel_loglik_limbs"):
        if name in rows:
            assert rows[name]["oracle_s"] > 0 and rows[name]["ratio"] > 0, rows[name]
    assert any(n.startswith("_span_score") for n in rows)
    assert res["bare_s"] > 0 and res["step_s"] > 0


def _bench(name):
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import importlib
    return importlib.import_module(f"benchmarks.{name}")


def test_memory_tracks_the_long_session_whole_unless_told_not_to():
    run = _bench("run")
    assert run.make_plan(run.parse_args([])).full
    assert not run.make_plan(run.parse_args(["--no-full"])).full
    assert not run.make_plan(run.parse_args(["--quick"])).full
    assert run.make_plan(run.parse_args(["--quick", "--full"])).full


def _mem_rows(short_mib, long_mib):
    row = {"kind": _bench("memory").CLI, "run": "whole session", "file_mb": 1.0,
           "wall_s": 1.0}
    return [dict(row, seconds=60.0, session_frames=601, tracked=601, max_rss_mib=short_mib),
            dict(row, seconds=600.0, session_frames=6001, tracked=6001, max_rss_mib=long_mib)]


def test_memory_report_judges_the_long_session_against_the_target():
    memory = _bench("memory")
    base = {"full": True, "max_frames": 600, "particles": 500, "sim_s": {}, "wall_s": 1.0}
    flat = memory.render(dict(base, rows=_mem_rows(200.0, 210.0)))
    assert "**1.050×**" in flat and "within the 1.2× target" in flat
    grown = memory.render(dict(base, rows=_mem_rows(200.0, 250.0)))
    assert "**1.250×**" in grown and "**over** the 1.2× target" in grown


def test_accuracy_tracks_the_default_at_further_seeds_and_reports_their_spread():
    acc = _bench("accuracy")
    spec = SimpleNamespace(path="s.h5")
    keys = [tag[2] for tag, _, _ in acc.jobs(spec, 500, 7, sweep=(100,), seeds=(1, 2))]
    assert {"default#1", "default#2", "default@100", *acc.CONFIGS} == set(keys)
    seeds = {tag[2]: args[3] for tag, _, args in acc.jobs(spec, 500, 7, seeds=(1, 2))}
    assert seeds["default#1"] == 8 and seeds["default#2"] == 9 and seeds["default"] == 7

    def row(label, source, errors):
        runs = {"default": {"mpjpe_mm": errors[0]}}
        runs.update({f"default#{k}": {"mpjpe_mm": e} for k, e in enumerate(errors[1:], 1)})
        return {"label": label, "source": source, "runs": runs}

    rows = [row("a", "built-in", [20.0, 22.0, 24.0]), row("b", "BVH", [50.0, 30.0, 31.0]),
            row("c", "BVH", [10.0, 12.0])]  # c lacks seed 2: left out
    sd = acc.seeds_summary(rows)
    assert sd["seeds"] == [0, 1, 2] and set(sd["per_motion"]) == {"a", "b"}
    np.testing.assert_allclose(sd["group_by_seed"]["all"], [35.0, 26.0, 27.5])
    text = "\n".join(acc._seed_lines({"rows": rows, "seed": 0}))
    assert "| b | BVH | 50.0 | 30.0 | 31.0 | **37.0** |" in text
    assert "| **mean, all** (2) |  | **35.0** | **26.0** | **27.5** | **29.5** |" in text
    assert "suite's mean MPJPE is 29.5 mm (goal ≤ 30 mm holds)" in text
    assert "≤ 40 mm on 2 of 2" in text


def test_the_plan_takes_the_accuracy_sections_sweep_and_seeds():
    run, acc = _bench("run"), _bench("accuracy")
    plan = run.make_plan(run.parse_args([]))
    assert plan.acc_sweep == acc.SWEEP and plan.acc_seeds == acc.SEEDS
    quick = run.make_plan(run.parse_args(["--quick"]))
    assert quick.acc_seeds == (1,) and quick.acc_sweep == (100, 1000)


def test_robustness_tracks_a_session_once_per_tracker_setting(monkeypatch):
    """A variant that changes the tracker's settings (``Variant.track``) on the baseline's
    sessions gets runs of its own, and the baseline keeps its own."""
    rb = _bench("robustness")
    monkeypatch.setitem(rb.BY_KEY, "lamp", rb.Variant("lamp", "shadow", "×1, 0.5", extra=True,
                                                      track=(("shadow_threshold", 0.5),)))
    plan = SimpleNamespace(robust_variants=("baseline", "lamp"),
                           robust_motions=("tai-chi",), seed=0, particles=5, jobs=1,
                           quick=True)
    tracked = []

    def fake_track(path, particles, seed, track):
        tracked.append(track)
        return {"frames": 3, "wall_s": 0.1, "mpjpe_mm": 10.0 + 10.0 * len(track),
                "root_relative_mpjpe_mm": 1.0, "angle_error_deg": 1.0,
                **{k: 0.0 for k in rb.FACTS}}

    def run_tasks(jobs, first, on_done):
        queue = list(first)
        while queue:
            tag, fn, args = queue.pop(0)
            out = ({"wall_s": 0.0, "video_frames": 3} if tag[0] == "sim" else
                   fake_track(*args))
            queue += on_done(tag, out) or []

    res = rb.measure(plan, rb.specs(plan), run_tasks, log=lambda *a: None)
    assert sorted(tracked) == [(), (("shadow_threshold", 0.5),)]
    by_key = {r["key"]: r["runs"]["tai-chi"]["mpjpe_mm"] for r in res["rows"]}
    assert by_key == {"baseline": 10.0, "lamp": 20.0}


def test_robustness_tells_an_options_rows_apart_from_the_levels():
    """The sentence on a group judges its levels with the default method alone; the rows
    of an option of ``track`` follow, each with its own verdict."""
    rb = _bench("robustness")

    def run(mm):
        return {"tai-chi": {"mpjpe_mm": mm, "root_relative_mpjpe_mm": mm,
                            "angle_error_deg": 1.0, **{k: 0.0 for k in rb.FACTS}}}

    rows = [{"key": "baseline", "runs": run(20.0)}, {"key": "shadow-x2", "runs": run(33.0)},
            {"key": "shadow-x2-fixed", "runs": run(23.0)},
            {"key": "shadow-x4-fixed", "runs": run(70.0)}]
    text = " ".join(rb.where_it_breaks({"rows": rows, "summary": rb.summarize(rows)}))
    assert "breaks at ×2 (on average: 33.0 mm" in text and "holds again" not in text
    assert ("With an option of `taichitrack track`: ×2, `--shadow-threshold 0.55` 23.0 mm, "
            "1.15× the baseline (holds); ×4, `--shadow-threshold 0.55` 70.0 mm, 3.50× the "
            "baseline (breaks).") in text


def test_machine_probe_gives_seconds():
    common = _bench("common")
    a, b = common.machine_probe(rounds=1), common.machine_probe(rounds=2)
    assert 0 < a < 30 and 0 < b < 30


def test_first_run_table_gives_every_round_and_the_medians():
    speed = _bench("speed")
    fr = {name: [{"wall_s": w, "max_rss_mib": 1.0, "other_cpus": c, "probe_s": p}
                 for w, c, p in rows]
          for name, rows in (("cold", [(9.5, 0.0, 0.07), (12.0, 0.1, 0.12), (10.0, 0.0, 0.08)]),
                             ("warm", [(2.9, 0.0, 0.07), (3.0, 0.0, 0.07), (3.5, 0.3, 0.11)]))}
    text = "\n".join(speed._first_run_lines(fr, 500))
    assert "3 rounds" in text
    assert "| cold Numba cache | 9.5 / 12.0 / 10.0 | 10.0 | 70 / 120 / 80 | 0.10 |" in text
    assert "| warm Numba cache | 2.9 / 3.0 / 3.5 | 3.0 | 70 / 70 / 110 | 0.30 |" in text
    assert "| compile overhead (cold − warm, medians) |  | 7.0 |  |  |" in text
