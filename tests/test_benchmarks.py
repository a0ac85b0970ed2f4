"""The benchmarks keep up with the code they measure: a smoke run of the kernel section on
the tracker's own calls (``make bench`` is not part of the tests; this catches a kernel whose
signature changed under the benchmark's argument adapters)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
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
    # each body part's filter: the nine, every stage shared out whole over its filters
    stages = res["parts"]["stages"]
    assert sum(len(st["parts"]) for st in stages.values()) == 9
    for st in stages.values():
        assert st["total_s"] > 0 and st["kernels_s"] > 0
        assert sum(v["total_s"] for v in st["parts"].values()) == \
            pytest.approx(st["total_s"])
        assert all(v["kernels_s"] > 0 for v in st["parts"].values())
    assert sum(st["total_s"] for st in stages.values()) <= res["step_s"]


def test_a_limb_stage_is_shared_out_over_its_filters(monkeypatch):
    parts, kernels = _bench("parts"), _bench("kernels")
    up, low = kernels.STAGES[1], kernels.STAGES[2]
    x = np.zeros((4, 3, 2))
    calls, stage_of = [], []

    def call(name, args, secs, stage):
        calls.append((20, name, args, secs))
        stage_of.append(stage)

    call("_segments", (), 0.5, kernels.OUTSIDE)
    call("_body_into", (), 2.0, "torso")
    for k in range(4):  # the reflection into each limb's limits, in limb order
        call("_reflect_into", (x[k],), 0.1 * (k + 1), up)
    call("_limb_into", (np.int64(2),), 0.3, up)  # the left thigh's shapes
    call("_systematic_resample_groups", (np.zeros((4, 3)), np.zeros(4), None, None), 1.0,
         up)
    call("_reflect_into", (x[0],), 0.2, low)  # a new stage counts from limb 0 again
    monkeypatch.setattr(parts, "_shares", lambda name, args: np.array([0.1, 0.2, 0.3, 0.4]))
    res = parts.measure(calls, stage_of, {"torso": 4.0, up: 4.0, low: 1.0}, frames=2)
    assert res["outside_kernels_s"] == pytest.approx(0.25)
    torso = res["stages"]["torso"]
    assert torso["parts"]["torso"] == pytest.approx({"kernels_s": 1.0, "total_s": 2.0})
    got = {p: v["kernels_s"] for p, v in res["stages"][up]["parts"].items()}
    assert got == pytest.approx({"left upper arm": 0.1 / 2 + 0.05, "right upper arm": 0.2 / 2
                                 + 0.1, "left thigh": (0.3 + 0.3) / 2 + 0.15,
                                 "right thigh": 0.4 / 2 + 0.2})
    rest = (4.0 - sum(got.values()) * 2) / 2 / 4  # the stage's other work, evenly, a frame
    assert res["stages"][up]["parts"]["right thigh"]["total_s"] == \
        pytest.approx(got["right thigh"] + rest)
    assert res["stages"][low]["parts"]["left forearm"]["kernels_s"] == pytest.approx(0.1)
    # the unrecorded run's stage shorter than the recorded run's kernels (timing noise):
    # still shared out whole, in proportion to each filter's kernels
    short = parts.measure(calls, stage_of, {"torso": 1.0, up: 0.5, low: 1.0}, frames=2)
    for stage in ("torso", up):
        st = short["stages"][stage]
        assert sum(v["total_s"] for v in st["parts"].values()) == pytest.approx(st["total_s"])
    sp = short["stages"][up]["parts"]
    assert sp["right thigh"]["total_s"] / sp["left upper arm"]["total_s"] == \
        pytest.approx(got["right thigh"] / got["left upper arm"])
    assert short["stages"]["torso"]["parts"]["torso"]["total_s"] == pytest.approx(0.5)
    text = "\n".join(parts.render(res, 500, (20, 22)))
    assert "| left thigh | upper arms and thighs | 450.000 |" in text
    assert "| **all nine** |" in text


def test_a_batched_call_is_cut_into_each_limbs_slice():
    parts = _bench("parts")
    n = 5
    args = (np.eye(3), np.zeros(3), np.arange(4.0), np.zeros((3, 3, 3)), np.ones((4, 3)),
            np.zeros((4, n, 6)), np.zeros((4, n, 3, 3)), np.zeros((4, n, 3)),
            np.zeros((4, n, 3)), np.zeros((3, 3, 3)))
    assert parts._batched("_upper_frames_limbs", args)
    one = parts._limb_args("_upper_frames_limbs", args, 2)
    assert one[2].tolist() == [2.0] and one[5].shape == (1, n, 6)
    assert one[0] is args[0] and one[3] is args[3]  # shared by the limbs: whole
    logw = np.random.default_rng(0).standard_normal((4, 50))
    shares = parts._shares("_systematic_resample_groups",
                           (logw, np.full(4, 0.5), np.zeros((4, 50), np.int64), np.zeros(50)))
    assert shares.shape == (4,) and np.all(shares > 0) and shares.sum() == pytest.approx(1)
    assert not parts._batched("_span_score", (None, None, np.zeros((2, 3))))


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
    monkeypatch.setitem(rb.BY_KEY, "all", rb.Variant("all", "shadow", "×1, --refine",
                                                     extra=True, track=(("refine", "all"),)))
    plan = SimpleNamespace(robust_variants=("baseline", "lamp", "all"),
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

    lines = []
    res = rb.measure(plan, rb.specs(plan), run_tasks, log=lines.append)
    assert sorted(tracked) == [(), (("refine", "all"),), (("shadow_threshold", 0.5),)]
    by_key = {r["key"]: r["runs"]["tai-chi"]["mpjpe_mm"] for r in res["rows"]}
    assert by_key == {"baseline": 10.0, "lamp": 20.0, "all": 20.0}
    assert any(" refine=all MPJPE" in ln for ln in lines)  # a setting that is no number


def test_an_option_at_the_simulators_default_names_the_baselines_session():
    """A robustness row that gives a simulator option at its default value tracks the
    baseline's sessions, not a copy of them under another name (SimSpec.stem)."""
    from taichitrack.simulate.session import SimOptions

    common, rb = _bench("common"), _bench("robustness")
    default = SimOptions().measurement_error
    base = common.SimSpec("tai-chi", motion="tai-chi")
    same = common.SimSpec("tai-chi", motion="tai-chi",
                          options=(("measurement_error", default),))
    other = common.SimSpec("tai-chi", motion="tai-chi", options=(("measurement_error", 0.2),))
    assert same.path == base.path and other.path != base.path
    assert "measurement_error0.2" in other.path.name
    spec = {v.key: v for v in rb.VARIANTS}
    assert dict(spec["meas-5-sd"].options) == {"measurement_error": default}
    assert spec["meas-5-sd"].track and not spec["baseline"].track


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
    assert ("Tracked otherwise: ×2, `--shadow-threshold 0.55` 23.0 mm, "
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


#: what each ablation component's ``off`` must turn to the paper's choice: a property of
#: TrackSettings (a callable: a value the settings give)
_ABLATED = {
    "refine": "refine_windows", "smoothing": "smoothing", "mean": "estimator",
    "coverage": "use_coverage", "lookahead": "use_lookahead", "extent": "use_extent",
    "stance": "use_stance", "censor": "use_censor", "passes": "n_passes", "mirror": "mirror",
    "mirror-cost": "mirror_jump_cost", "drift": "drift", "gravity": "use_dynamics",
    "robust-accel": "robust_accel", "mounting": "calibrate_mounting",
    "shadow": lambda s: (s.choose_shadow_threshold, s.background().dark_threshold),
    "feet": "fit_foot",
}


def test_each_ablation_component_takes_out_one_change_to_the_papers_choice():
    """With a component's ``off`` the default method makes the paper's choice in what that
    component names, and only there: every other property stays the default's."""
    from taichitrack.filter.settings import TrackSettings

    ab = _bench("ablation")
    assert set(_ABLATED) == set(ab.BY_KEY)

    def value(s, prop):
        return prop(s) if callable(prop) else getattr(s, prop)

    default, paper = TrackSettings(), TrackSettings(method="paper")
    for c in ab.COMPONENTS:
        changes = {k: (0.05 if v == ab.FILE_RADIUS else v) for k, v in c.off}
        off = TrackSettings(**changes)
        for key, prop in _ABLATED.items():
            if key == c.key:
                assert value(off, prop) == value(paper, prop) != value(default, prop), key
            else:
                assert value(off, prop) == value(default, prop), (c.key, key)


def test_the_ablation_is_judged_against_the_seeds_spread():
    ab = _bench("ablation")
    res = {"components": ["coverage", "passes", "drift"], "particles": 5, "seed": 0,
           "jobs": 1, "wall_s": 1.0, "track_s": 1.0, "frames": 10, "rows": [
               {"label": "a", "source": "built-in", "runs": {
                   "default": {"mpjpe_mm": 20.0}, "coverage": {"mpjpe_mm": 30.0},
                   "passes": {"mpjpe_mm": 21.0}, "drift": {"mpjpe_mm": 10.0}}},
               {"label": "b", "source": "BVH", "runs": {
                   "default": {"mpjpe_mm": 40.0}, "coverage": {"mpjpe_mm": 44.0},
                   "passes": {"mpjpe_mm": 39.0}, "drift": {"mpjpe_mm": 36.0}}},
               {"label": "c", "source": "BVH", "runs": {  # one run failed: left out
                   "default": {"mpjpe_mm": 40.0}, "coverage": {"error": "x"},
                   "passes": {"mpjpe_mm": 1.0}, "drift": {"mpjpe_mm": 1.0}}}]}
    for m in ab.METRICS[1:]:
        for r in res["rows"]:
            for run in r["runs"].values():
                run.setdefault(m, 1.0)
    summ = ab.summarize(res, 1.0)  # a difference's bar: 2 sqrt(2) = 2.83 mm
    c = summ["components"]
    assert summ["motions"] == ["a", "b"]
    assert c["coverage"] == {"delta_mm": 7.0, "worse_on": 2, "verdict": "helps"}
    assert c["passes"] == {"delta_mm": 0.0, "worse_on": 1, "verdict": "within the noise"}
    assert c["drift"] == {"delta_mm": -7.0, "worse_on": 0, "verdict": "hurts"}
    assert ab.summarize(res, None)["components"]["passes"]["verdict"] == "within the noise"
    assert ab.summarize(res, None)["components"]["drift"]["verdict"] == "hurts"
    text = ab.render({**res, "summary": summ})
    assert "| none (the default method) | – | 20.0 | 40.0 | 30.0 | – | – | – |" in text
    assert "| eq 16 alone | 30.0 | 44.0 | 37.0 | +7.0 | 2 of 2 | **helps** |" in text
    assert "(±2.8 mm)" in text and "on the suite 1 of 3 changes clearly help" in text
    assert "; 1 hurts: drift -7.0 mm (worse on 0 of 2 without it)" in text
    assert "; 1 within the noise: passes +0.0 mm (worse on 1 of 2 without it)." in text


def test_the_results_of_earlier_runs_are_kept_only_at_the_same_sources(tmp_path):
    import json

    run = _bench("run")
    path = tmp_path / "results.json"
    code = {"source_hash": "s", "tracking_hash": "abc", "runner_hash": "123", "commit": "x"}
    assert run.previous_results(path, code) == {}
    path.write_text(json.dumps({"meta": {"code": {"tracking_hash": "abc", "runner_hash": "123",
                                                  "source_hash": "other"}},
                                "accuracy": {"rows": []}, "plan": "x"}))
    # the command line or an exporter changed (the package's source hash): still the same
    assert run.previous_results(path, code) == {"accuracy": {"rows": []}}
    assert run.previous_results(path, {**code, "tracking_hash": "def"}) == {}
    # the benchmark's own tracking code changed (accuracy.track_task and its wrappers)
    assert run.previous_results(path, {**code, "runner_hash": "456"}) == {}
    path.write_text(json.dumps({"meta": {"code": {"source_hash": "abc"}}, "plan": "x"}))
    assert run.previous_results(path, code) == {}  # from before these hashes
    path.write_text("{not json")
    assert run.previous_results(path, code) == {}


def test_the_runner_hash_covers_the_benchmarks_tracking_code(monkeypatch):
    common, accuracy = _bench("common"), _bench("accuracy")
    before = common.runner_hash()
    assert len(before) == 12 and common.code_version()["runner_hash"] == before
    common.runner_hash.cache_clear()
    monkeypatch.setitem(accuracy.CONFIGS, "default", {**accuracy.CONFIGS["default"],
                                                      "particles": 1})
    changed = common.runner_hash()
    common.runner_hash.cache_clear()  # monkeypatch restores CONFIGS; the next call sees it
    assert changed != before


def test_the_tracking_hash_leaves_out_what_tracking_never_imports(tmp_path, monkeypatch):
    import re

    common = _bench("common")
    pkg = ROOT / "taichitrack"
    names = "|".join(common.NOT_TRACKING)
    imports = re.compile(rf"^\s*(from\s+(\.+|taichitrack\.)({names})\b|import\s+"
                         rf"taichitrack\.({names})\b|from\s+(\.+|taichitrack)\s+import\s+"
                         rf"[^\n]*\b({names})\b)", re.M)
    for f in pkg.rglob("*.py"):
        if f.relative_to(pkg).parts[0] not in common.NOT_TRACKING:
            assert not imports.search(f.read_text()), f  # else its folder is tracking's
    tree = tmp_path / "taichitrack"
    for rel in ("filter/run.py", "cli/track.py", "errors.py"):
        (tree / rel).parent.mkdir(parents=True, exist_ok=True)
        (tree / rel).write_text("x = 1\n")
    monkeypatch.setattr(common, "ROOT", tmp_path)

    def digest():
        common.tracking_hash.cache_clear()
        return common.tracking_hash()

    try:
        before = digest()
        (tree / "cli" / "track.py").write_text("x = 2\n")
        assert digest() == before
        (tree / "filter" / "run.py").write_text("x = 2\n")
        assert digest() != before
        changed = digest()
        (tree / "errors.py").write_text("x = 2\n")
        assert digest() != changed
        # what Python runs counts, not how it is written: comments, docstrings, layout
        changed = digest()
        (tree / "filter" / "run.py").write_text(
            '"""The module."""\n\n\n# a comment\nx = (\n    2)\n\n\ndef f(a):\n'
            '    """Doc."""\n    return a\n')
        with_f = digest()
        assert with_f != changed  # a function more
        (tree / "filter" / "run.py").write_text("x = 2\ndef f(a):\n    return a  # same\n")
        assert digest() == with_f
        (tree / "filter" / "run.py").write_text("x = 2\ndef f(a):\n    return a + 0\n")
        assert digest() != with_f
        (tree / "filter" / "run.py").write_text("x = 2\ndef f(a):\n    'a'\n    return a\n")
        assert digest() == with_f  # a docstring in single quotes is a docstring
    finally:
        monkeypatch.undo()
        common.tracking_hash.cache_clear()


def test_a_report_written_elsewhere_keeps_its_numbers_beside_it(tmp_path):
    run, common = _bench("run"), _bench("common")
    assert run.results_path(run.ROOT / "docs" / "benchmarks.md") == \
        common.BENCH_DIR / "results.json"
    assert run.results_path(run.ROOT / "docs" / ".." / "docs" / "benchmarks.md") == \
        common.BENCH_DIR / "results.json"
    assert run.results_path(common.BENCH_DIR / "benchmarks-quick.md") == \
        common.BENCH_DIR / "results-quick.json"
    assert run.results_path(tmp_path / "speed.md") == (tmp_path / "speed.json").resolve()
    plan = run.make_plan(run.parse_args([]))
    assert plan.ablation == tuple(_bench("ablation").BY_KEY)
    assert run.make_plan(run.parse_args(["--quick"])).ablation == \
        _bench("ablation").QUICK_COMPONENTS


def test_the_ablation_takes_some_changes_out_under_the_conditions_they_were_made_for():
    """A component with a CONDITIONS entry is also tracked, with and without it, on the
    robustness section's sessions of that condition, and judged there on its own."""
    ab, rb = _bench("ablation"), _bench("robustness")
    plan = SimpleNamespace(ablation=("coverage", "mounting"), seed=0, particles=5, jobs=1)
    assert set(ab.condition_specs(plan)) == {"mount-10"}
    tracked = []

    def run_tasks(jobs, first, on_done):
        for tag, _, _ in first:
            if tag[0] == "sim":
                for t2, _, _ in on_done(tag, {"wall_s": 0.0}):
                    tracked.append((t2[1].label, t2[1].options, t2[2]))
                    worse = t2[2] == "mounting" and t2[1].options != ()
                    on_done(t2, {"frames": 3, "wall_s": 0.1, "mpjpe_mm": 30.0 if worse
                                 else 20.0, "root_relative_mpjpe_mm": 1.0,
                                 "angle_error_deg": 1.0})
            else:
                tracked.append((tag[1].label, tag[1].options, tag[2]))
                on_done(tag, {"frames": 3, "wall_s": 0.1, "mpjpe_mm": 20.0,
                              "root_relative_mpjpe_mm": 1.0, "angle_error_deg": 1.0})

    common = _bench("common")
    spec = common.SimSpec("hands-on-hips", motion="hands-on-hips", seed=0)
    real = common.SimSpec.path
    try:  # every session counts as not yet simulated: its "sim" task first
        common.SimSpec.path = property(lambda self: SimpleNamespace(is_file=lambda: False))
        res = ab.measure(plan, [spec], run_tasks, log=lambda *a: None)
    finally:
        common.SimSpec.path = real
    mount = rb.BY_KEY["mount-10"].options
    assert sorted(k for label, opts, k in tracked if opts == ()) == [
        "coverage", "default", "mounting"]
    assert sorted((label, k) for label, opts, k in tracked if opts == mount) == sorted(
        (m, k) for m in rb.BASE_MOTIONS for k in ("default", "mounting"))
    summ = ab.summarize(res, None, 1.0)
    (row,) = summ["conditions"]
    assert row["key"] == "mounting" and row["delta_mm"] == 10.0 and row["verdict"] == "helps"
    assert row["worse_on"] == len(rb.BASE_MOTIONS)
    text = ab.render({**res, "summary": summ})
    assert "| the sensors' tilts from the reference hold | mounting 10° | 20.0 | 30.0 | +10.0 |" \
        in text
    assert "under the conditions they were made for: mounting helps (+10.0 mm)." in text


def test_md_table_escapes_a_pipe_in_a_cell():
    from benchmarks.common import md_table

    table = md_table(["name", "x"], [["sigma grown with | |f| - g |", 1]])
    assert table.splitlines()[2] == "| sigma grown with \\| \\|f\\| - g \\| | 1 |"
    assert all(line.replace("\\|", "").count("|") == 3 for line in table.splitlines())


def test_the_ablation_takes_the_defaults_runs_the_other_sections_made():
    """The default method's runs the accuracy and robustness sections made at the same
    particles and seed are not tracked again: the rows carry them, and only the runs
    tracked here count in the section's tracking time."""
    ab, rb = _bench("ablation"), _bench("robustness")
    common = _bench("common")
    plan = SimpleNamespace(ablation=("coverage", "mounting"), seed=0, particles=5, jobs=1)
    suite = common.SimSpec("hands-on-hips", motion="hands-on-hips", seed=0)
    mount = ab.condition_specs(plan)["mount-10"]

    def run(mm):
        return {"frames": 3, "wall_s": 100.0, "mpjpe_mm": mm, "root_relative_mpjpe_mm": 1.0,
                "angle_error_deg": 1.0}

    accuracy = {"particles": 5, "seed": 0, "rows": [
        {"label": "hands-on-hips", "session": suite.key(), "runs": {"default": run(11.0)}}]}
    robust = {"particles": 5, "seed": 0, "rows": [
        {"key": "mount-10", "runs": {m: run(12.0) for m in rb.BASE_MOTIONS},
         "sessions": {s.label: s.key() for s in mount}},
        {"key": "baseline", "runs": {m: run(99.0) for m in rb.BASE_MOTIONS}}]}
    known = ab.known_baselines(plan, [suite], accuracy, robust)
    assert known == {(suite, "default"): run(11.0), **{(s, "default"): run(12.0) for s in mount}}
    # the same labels on other sessions (another length; other options): none taken
    moved = {**accuracy, "rows": [{**accuracy["rows"][0], "session": "0" * 12}]}
    assert ab.known_baselines(plan, [suite], moved, None) == {}
    other = {**robust, "rows": [{**robust["rows"][0], "sessions": {mount[0].label: "1" * 12}}]}
    assert ab.known_baselines(plan, [suite], None, other) == {}
    assert ab.known_baselines(plan, [suite], {**accuracy, "particles": 6}, None) == {}
    assert ab.known_baselines(plan, [suite], None, {**robust, "seed": 1}) == {}
    tracked = []

    def run_tasks(jobs, first, on_done):
        for tag, _, _ in first:
            assert tag[0] == "track"
            tracked.append((tag[1], tag[2]))
            on_done(tag, {**run(20.0), "wall_s": 1.0})

    real = common.SimSpec.path
    try:  # every session counts as simulated
        common.SimSpec.path = property(lambda self: SimpleNamespace(is_file=lambda: True))
        res = ab.measure(plan, [suite], run_tasks, log=lambda *a: None, known=known)
    finally:
        common.SimSpec.path = real
    assert sorted(k for s, k in tracked if s == suite) == ["coverage", "mounting"]
    assert sorted(k for s, k in tracked if s != suite) == ["mounting"] * len(mount)
    assert res["rows"][0]["runs"]["default"]["mpjpe_mm"] == 11.0
    assert {r["default"]["mpjpe_mm"] for r in res["conditions"][0]["runs"].values()} == {12.0}
    assert res["reused"] == 1 + len(mount) and res["track_s"] == len(tracked) * 1.0


def _fake_run(mm):
    return {"frames": 3, "wall_s": 1.0, "mpjpe_mm": mm, "root_relative_mpjpe_mm": 1.0,
            "angle_error_deg": 1.0}


def test_an_ablation_run_at_the_same_sources_is_not_tracked_again():
    """``earlier_runs``: an earlier ablation's runs at the plan's particles and seed, on the
    same session and with the component defined as now; another session under the same
    label, another particle count or a changed definition: none."""
    ab = _bench("ablation")
    common = _bench("common")
    plan = SimpleNamespace(ablation=("coverage", "mounting"), seed=0, particles=5, jobs=1)
    suite = common.SimSpec("hands-on-hips", motion="hands-on-hips", seed=0)
    mount = ab.condition_specs(plan)["mount-10"]
    defs = {k: ab.definition(k) for k in ("default", "coverage", "mounting")}
    other = common.SimSpec("hands-on-hips", motion="hands-on-hips", seconds=8.0, seed=0)
    earlier = {"particles": 5, "seed": 0, "definitions": defs, "rows": [
        {"label": "hands-on-hips", "session": suite.key(),
         "runs": {"default": _fake_run(10.0), "coverage": _fake_run(30.0),
                  "mounting": {"error": "x"}}},
        {"label": "not-in-the-suite", "session": "0" * 12,
         "runs": {"default": _fake_run(1.0)}}],
        "conditions": [{"variant": "mount-10",
                        "sessions": {mount[0].label: mount[0].key(),
                                     mount[1].label: "1" * 12},  # another session now
                        "runs": {mount[0].label: {"default": _fake_run(12.0),
                                                  "mounting": _fake_run(40.0)},
                                 mount[1].label: {"default": _fake_run(13.0)}}}],
        "seeds": {"rows": [{"label": "hands-on-hips", "session": suite.key(), "runs": {
            "coverage#1": _fake_run(31.0), "default#1": _fake_run(11.0)}}]}}
    got = ab.earlier_runs(plan, [suite], earlier)
    assert got == {(suite, "default"): _fake_run(10.0), (suite, "coverage"): _fake_run(30.0),
                   (mount[0], "default"): _fake_run(12.0),
                   (mount[0], "mounting"): _fake_run(40.0),
                   (suite, "coverage#1"): _fake_run(31.0), (suite, "default#1"): _fake_run(11.0)}
    # the same label on another session (here a shorter one): not the same run
    short = {**earlier, "rows": [{**earlier["rows"][0], "session": other.key()}],
             "conditions": [], "seeds": None}
    assert ab.earlier_runs(plan, [suite], short) == {}
    assert ab.earlier_runs(plan, [other], short) == {(other, "default"): _fake_run(10.0),
                                                     (other, "coverage"): _fake_run(30.0)}
    assert ab.earlier_runs(plan, [suite], {**earlier, "particles": 6}) == {}
    assert ab.earlier_runs(plan, [suite], {**earlier, "definitions": {}}) == {}
    changed = {**earlier, "definitions": {**defs, "coverage": "(other)"}}
    assert (suite, "coverage") not in ab.earlier_runs(plan, [suite], changed)
    assert (suite, "default") in ab.earlier_runs(plan, [suite], changed)
    tracked = []

    def run_tasks(jobs, first, on_done):
        for tag, _, _args in first:
            tracked.append((tag[1], tag[2]))
            on_done(tag, _fake_run(20.0))

    real = common.SimSpec.path
    try:
        common.SimSpec.path = property(lambda self: SimpleNamespace(is_file=lambda: True))
        res = ab.measure(plan, [suite], run_tasks, log=lambda *a: None, known=got)
    finally:
        common.SimSpec.path = real
    assert sorted(k for spec, k in tracked if spec == suite) == ["mounting"]
    assert sorted(k for spec, k in tracked if spec == mount[0]) == []
    assert sorted(k for spec, k in tracked if spec in mount[1:]) == ["default", "default",
                                                                    "mounting", "mounting"]
    assert res["reused"] == 4
    assert res["rows"][0]["runs"]["coverage"]["mpjpe_mm"] == 30.0
    assert res["definitions"] == defs and res["rows"][0]["session"] == suite.key()
    assert res["conditions"][0]["sessions"] == {s.label: s.key() for s in mount}


def test_the_changes_one_seed_leaves_undecided_are_taken_out_at_further_seeds(tmp_path,
                                                                             monkeypatch):
    """The follow-up tracks each undecided component (and the default where the accuracy
    section has no run) at the further seeds, and judges the mean of the per-seed
    differences against the bar of a difference between two means over that many seeds."""
    ab, fu = _bench("ablation"), _bench("ablation_seeds")
    common = _bench("common")
    summ = {"components": {"coverage": {"verdict": "helps"},
                           "drift": {"verdict": "within the noise"},
                           "smoothing": {"verdict": "hurts"},
                           "mounting": {"verdict": "within the noise"},
                           "mirror": {"verdict": "within the noise"},
                           "feet": {"verdict": "hurts"}},
            "conditions": [{"key": "mounting", "verdict": "helps"},
                           {"key": "mirror", "verdict": "within the noise"},
                           {"key": "feet", "verdict": "hurts"}]}
    assert fu.undecided(summ) == ["drift", "smoothing", "mirror", "feet"]
    specs = [common.SimSpec(lab, motion="circling", seed=10) for lab in "ab"]
    accuracy = {"particles": 5, "seed": 0, "rows": [
        {"label": s.label, "source": "built-in", "session": s.key(), "runs": {
            "default": _fake_run(20.0), "default#1": _fake_run(21.0),
            **({"default#2": _fake_run(19.0)} if s.label == "a" else {})}} for s in specs]}
    assert fu.offsets(accuracy) == (1, 2) and fu.offsets(None) == ()
    plan = SimpleNamespace(ablation=("drift", "smoothing"), seed=10, particles=5, jobs=1)
    accuracy["seed"] = 10
    known = ab.known_baselines(plan, specs, accuracy, None)
    assert (specs[1], "default#2") not in known  # the accuracy section lacks it: tracked
    tracked = []
    worse = {"drift": 0.5, "smoothing": 3.0}

    def run_tasks(jobs, first, on_done):
        for tag, fn, args in first:
            assert fn is ab.ablation_task
            tracked.append((tag[1].label, tag[2], args[2], args[3]))
            key, _, k = tag[2].partition("#")
            base = {"1": 21.0, "2": 19.0}[k]
            on_done(tag, _fake_run(base + worse.get(key, 0.0)))

    real = common.SimSpec.path
    try:
        common.SimSpec.path = property(lambda self: SimpleNamespace(is_file=lambda: True))
        seeds = fu.measure(plan, specs, ["drift", "smoothing"], (1, 2), run_tasks,
                           log=lambda *a: None, known=known)
    finally:
        common.SimSpec.path = real
    assert sorted(t for t in tracked if t[1].startswith("default")) == [
        ("b", "default#2", 12, "default")]
    assert sorted(t for t in tracked if t[0] == "a") == [
        ("a", "drift#1", 11, "drift"), ("a", "drift#2", 12, "drift"),
        ("a", "smoothing#1", 11, "smoothing"), ("a", "smoothing#2", 12, "smoothing")]
    assert seeds["reused"] == 3 and seeds["track_s"] == len(tracked)
    rows = [{"label": lab, "source": "built-in", "runs": {
        "default": _fake_run(20.0), "drift": _fake_run(20.0 + worse["drift"]),
        "smoothing": _fake_run(20.0 + worse["smoothing"])}} for lab in "ab"]
    res = {"components": ["drift", "smoothing"], "rows": rows, "seed": 10, "particles": 5,
           "jobs": 1, "seeds": seeds, "wall_s": 1.0, "track_s": 1.0, "frames": 3}
    s = fu.summarize(res, 1.0)  # bar: 2 sqrt(2) / sqrt(3) = 1.63 mm
    assert s["seeds"] == [0, 1, 2] and abs(s["bar_mm"] - 2 * np.sqrt(2 / 3)) < 1e-12
    d, m = s["components"]["drift"], s["components"]["smoothing"]
    assert d["deltas_mm"] == [0.5, 0.5, 0.5] and d["verdict"] == "within the noise"
    assert m["delta_mm"] == 3.0 and m["higher_at"] == 3 and m["verdict"] == "helps"
    assert m["default_mm"] == 20.0 and m["without_mm"] == 23.0 and m["motions"] == 2
    res["seeds"]["summary"] = s
    text = "\n".join(fu.render(res))
    assert "further tracker seeds (11, 12;" in text and "beyond ±1.6 mm" in text
    assert "| batch smoothing (sigma 2 frames) | 20.00 | 23.00 | +3.00 | +3.00 | +3.00 | " \
        "+3.00 | 3 of 3 | **helps** |" in text
    assert fu.in_short(res) == ("; over tracker seeds 10, 11, 12: drift within the noise "
                                "(+0.50 mm), smoothing helps (+3.00 mm)")
    assert fu.render({"seed": 0}) == [] and fu.in_short({"seed": 0}) == ""
    res["summary"] = ab.summarize(res, 1.0)
    assert "over tracker seeds 10, 11, 12: drift" in ab.render(res)
    assert ab.plot(res, tmp_path / "ablation.png").stat().st_size > 0
    # what the plot draws: the bars at seed 0, coloured by verdict; the follow-up's means
    # over seeds as diamonds with their noise dashed; the one seed's noise as a band
    plots, drawn = _bench("plots"), {}
    monkeypatch.setattr(plots, "save", lambda fig, path: drawn.setdefault("ax", fig.axes[0]))
    ax = ab.plot(res, tmp_path / "unused.png")
    bars = {t.get_text(): b for t, b in zip(ax.get_xticklabels(), ax.patches)}
    assert {k: b.get_height() for k, b in bars.items()} == pytest.approx(worse)
    assert bars["smoothing"].get_facecolor()[:3] == pytest.approx((0.122, 0.467, 0.706),
                                                                  abs=1e-3)  # blue: helps
    assert bars["drift"].get_facecolor()[:3] == pytest.approx((0.498,) * 3, abs=1e-3)  # grey
    marks = [ln for ln in ax.lines if ln.get_marker() == "D"]
    assert len(marks) == 1 and list(marks[0].get_ydata()) == pytest.approx([0.5, 3.0])
    dashed = sorted(ln.get_ydata()[0] for ln in ax.lines if ln.get_linestyle() == "--")
    assert dashed == pytest.approx([-s["bar_mm"], s["bar_mm"]])
    band = res["summary"]["bar_mm"]
    assert band == pytest.approx(2 * np.sqrt(2))
    spans = [p for p in ax.patches if p not in bars.values()]
    assert len(spans) == 1
    assert (spans[0].get_y(), spans[0].get_height()) == pytest.approx((-band, 2 * band))


def test_an_undecided_change_with_a_condition_is_taken_out_there_at_further_seeds_too():
    """The follow-up also takes such a change out on its condition's sessions at the
    further seeds (the default tracked there too: no other section has those runs), and
    judges it against the robustness spread's bar for that many seeds."""
    ab, fu = _bench("ablation"), _bench("ablation_seeds")
    common = _bench("common")
    plan = SimpleNamespace(ablation=("censor",), seed=0, particles=5, jobs=1)
    cspecs = ab.condition_specs(plan)[ab.CONDITIONS["censor"]]
    suite = [common.SimSpec("a", motion="circling", seed=0)]
    tracked = []

    def run_tasks(jobs, first, on_done):
        for tag, _, args in first:
            tracked.append((tag[1].label, tag[2], args[2]))
            on_done(tag, _fake_run(21.0 if tag[2].startswith("censor") else 20.0))

    real = common.SimSpec.path
    try:
        common.SimSpec.path = property(lambda self: SimpleNamespace(is_file=lambda: True))
        seeds = fu.measure(plan, suite, ["censor"], (1, 2), run_tasks, log=lambda *a: None)
    finally:
        common.SimSpec.path = real
    on_cond = sorted(t for t in tracked if t[0] != "a")
    assert on_cond == sorted((s.label, k, seed) for s in cspecs
                             for k, seed in (("default#1", 1), ("censor#1", 1),
                                             ("default#2", 2), ("censor#2", 2)))
    assert [c["key"] for c in seeds["conditions"]] == ["censor"]
    first = [{"variant": ab.CONDITIONS["censor"], "runs": {
        s.label: {"default": _fake_run(20.0), "censor": _fake_run(22.0)} for s in cspecs}}]
    res = {"components": ["censor"], "seed": 0, "jobs": 1, "conditions": first,
           "rows": [{"label": "a", "source": "built-in",
                     "runs": {"default": _fake_run(20.0), "censor": _fake_run(20.0)}}],
           "seeds": seeds}
    summ = fu.summarize(res, 1.0, 1.0)
    c = summ["conditions"]["censor"]
    assert c["deltas_mm"] == [2.0, 1.0, 1.0] and c["motions"] == len(cspecs)
    assert abs(summ["condition_bar_mm"] - 2 * np.sqrt(2 / 3)) < 1e-12
    assert c["verdict"] == "within the noise" and c["higher_at"] == 3
    res["seeds"]["summary"] = summ
    text = "\n".join(fu.render(res))
    assert "| the image's border censors the silhouette | framing right 100 px | 20.00 | " \
        "21.33 | +2.00 | +1.00 | +1.00 | +1.33 | 3 of 3 | within the noise |" in text
    assert fu.in_short(res).endswith("; under their conditions over those seeds: censor "
                                     "within the noise (+1.33 mm)")
    summ = fu.summarize(res, 1.0)  # no robustness spread: judged by the sign alone
    assert summ["conditions"]["censor"]["verdict"] == _bench("ablation")._verdict(4 / 3, None)


def test_the_speed_rows_perform_the_motion_faster_with_the_hold_kept():
    """fast-x2 and fast-x3: the built-in motion time-scaled (the reference hold kept) to
    1/2 and 1/3 of its action's default length; other rows keep the motion's own length."""
    from taichitrack.body.model import BodyModel
    from taichitrack.simulate.motions import HOLD_S, builtin_motion
    from taichitrack.simulate.session import true_subject

    rb = _bench("robustness")
    model = BodyModel(true_subject(np.random.default_rng(0)))
    own = builtin_motion("tai-chi", model).duration
    for key, speed in (("fast-x2", 2.0), ("fast-x3", 3.0)):
        spec = rb.spec_of(rb.BY_KEY[key], "tai-chi", 0)
        assert abs(spec.seconds - (HOLD_S + (own - HOLD_S) / speed)) < 0.01
        # the same sessions again with every window refined (track --refine)
        again = rb.BY_KEY[f"{key}-refine"]
        assert rb.spec_of(again, "tai-chi", 0) == spec and again.extra
        assert dict(again.track) == {"refine": "all"}
        assert spec.sim_options().seconds == spec.seconds
    assert rb.spec_of(rb.BY_KEY["yaw-30"], "tai-chi", 0).seconds is None
    assert rb.spec_of(rb.BY_KEY["fast-x2"], "circling", 0).stem != \
        rb.spec_of(rb.BY_KEY["baseline"], "circling", 0).stem


def test_the_likelihood_ceiling_is_judged_in_both_readings_of_the_target():
    kernels = _bench("kernels")
    text = kernels.ceiling_verdict(1.0, 1.31, 3.21, 3.23)
    assert "likelihood methods take 1.31×, within the target" in text
    assert "whole filter (every kernel and the Python between them) takes 3.21×, not " \
           "within it (end to end 3.23×)" in text
    assert "takes 2.72×, within it" in kernels.ceiling_verdict(1.0, 1.11, 2.72, 2.74)
    assert "take 3.50×, not within the target" in kernels.ceiling_verdict(1.0, 3.5, 4.0, 4.1)
