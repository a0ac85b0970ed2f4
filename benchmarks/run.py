"""taichitrack benchmarks: accuracy, ablation, robustness, speed and peak memory; prints the
numbers and writes docs/benchmarks.md (``make bench``).

    .venv/bin/python benchmarks/run.py                  # everything (about 140 min on 2 cores)
    .venv/bin/python benchmarks/run.py --no-full        # memory: 600 frames of the 10-min session
    .venv/bin/python benchmarks/run.py --quick          # smoke test (3-7 min)
    .venv/bin/python benchmarks/run.py --only speed     # one section; the others are kept

Simulated sessions are cached in out/bench/sessions/ (git-ignored), keyed by their
parameters and the simulator's source; ``--fresh`` simulates them again. Accuracy (and
the ablation and robustness, on its sessions and on worse conditions) runs in ``--jobs``
worker processes; speed and memory always run alone, one measurement at a time. The
numbers go to out/bench/results.json too (a report written elsewhere with ``--out``: to
its name with the suffix .json), each section's from the run that measured it last.

Every tracking run that ends is kept in out/bench/runs/ (benchmarks/cache.py) at once: a
benchmark stopped part-way goes on where it stopped, and at the same sources on the same
machine no run is tracked twice (``--fresh`` tracks them again). Speed and memory are
measured again every time.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import shlex
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/run.py` puts only benchmarks/ there
    sys.path.insert(0, str(ROOT))

SECTIONS = ("accuracy", "ablation", "speed", "memory", "robustness")
TITLES = {"accuracy": "Accuracy", "ablation": "Ablation", "speed": "Speed", "memory": "Memory",
          "robustness": "Robustness"}
QUICK_MOTIONS = ("hands-on-hips", "tai-chi")


@dataclass
class Plan:
    sections: tuple[str, ...]
    particles: int
    seed: int
    jobs: int
    full: bool
    quick: bool
    repeats: int
    motions: tuple[str, ...] = ()
    clips: list = field(default_factory=list)
    seconds: float | None = None       # accuracy and speed sessions; None = own length
    sweep: tuple[int, ...] = (100, 300, 1000, 3000)
    acc_sweep: tuple[int, ...] = ()  # accuracy: error against cost (accuracy.SWEEP)
    acc_seeds: tuple[int, ...] = ()  # accuracy: further tracker seeds (accuracy.SEEDS)
    mem_seconds: tuple[float, float] = (60.0, 600.0)
    mem_max_frames: int = 600
    idle_wait_s: float = 60.0
    robust_motions: tuple[str, ...] = ()   # robustness: base motions and variant keys
    robust_variants: tuple[str, ...] = ()
    ablation: tuple[str, ...] = ()  # ablation: the components taken out (ablation.COMPONENTS)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="a subset: 2 built-in motions and 1 BVH clip, 8 s sessions, one "
                         "particle count in the sweep, 20 s / 60 s memory sessions")
    ap.add_argument("--only", metavar="SECTION[,SECTION]",
                    help=f"run only these sections ({', '.join(SECTIONS)}); the report keeps "
                         "the other sections from the existing file")
    ap.add_argument("--particles", type=int, default=500,
                    help="particles per part for accuracy, memory and the headline speed "
                         "(default 500)")
    ap.add_argument("--sweep", default=None,
                    help="particle counts for the speed sweep (default 100,300,1000,3000)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="speed runs per particle count, best kept (default 2; --quick 1)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes for the accuracy section (default: up to 2)")
    ap.add_argument("--full", action=argparse.BooleanOptionalAction, default=None,
                    help="memory: also track the whole 10-minute session (6001 frames; about "
                         "1.5 min at 75 frames/s); the default, except with --quick")
    ap.add_argument("--idle-wait", type=float, default=60.0, metavar="SECONDS",
                    help="before the speed section, wait up to this long for other processes "
                         "to leave the CPUs idle (default 60; 0: do not wait)")
    ap.add_argument("--seed", type=int, default=0, help="simulator and tracker seed (default 0)")
    ap.add_argument("--fresh", action="store_true",
                    help="simulate the cached sessions again, and track again the runs "
                         "kept from earlier benchmark runs at the same sources "
                         "(out/bench/runs/) and the ablation's an earlier results.json holds")
    ap.add_argument("--out", type=Path, default=None,
                    help="report to write (default docs/benchmarks.md; --quick: "
                         "out/bench/benchmarks-quick.md); elsewhere, its numbers go "
                         "beside it (.json) instead of out/bench/results.json")
    args = ap.parse_args(argv)
    if args.only:
        args.only = tuple(s.strip() for s in args.only.split(",") if s.strip())
        bad = [s for s in args.only if s not in SECTIONS]
        if bad or not args.only:
            ap.error(f"--only takes {', '.join(SECTIONS)}; got {', '.join(bad) or 'nothing'}")
    if args.particles < 2 or args.jobs < 1 or (args.repeats is not None and args.repeats < 1):
        ap.error("--particles must be at least 2, --jobs and --repeats at least 1")
    if args.sweep is not None:
        try:
            args.sweep = tuple(int(v) for v in args.sweep.split(",") if v.strip())
        except ValueError:
            ap.error(f"--sweep takes comma-separated integers, got {args.sweep!r}")
    return args


def make_plan(args) -> Plan:
    from benchmarks import ablation, robustness
    from benchmarks.accuracy import SEEDS, SWEEP, bvh_clips
    from taichitrack.simulate.motions import BUILTIN

    p = Plan(sections=args.only or SECTIONS, particles=args.particles, seed=args.seed,
             jobs=args.jobs, full=not args.quick if args.full is None else args.full,
             quick=args.quick, repeats=args.repeats or 2,
             motions=tuple(BUILTIN), clips=bvh_clips(), idle_wait_s=args.idle_wait,
             acc_sweep=SWEEP, acc_seeds=SEEDS)
    p.robust_motions, p.robust_variants = robustness.selection(args.quick)
    p.ablation = ablation.selection(args.quick)
    if args.quick:
        p.motions, p.clips, p.seconds = QUICK_MOTIONS, p.clips[:1], 8.0
        p.sweep, p.repeats = (100,), args.repeats or 1
        p.acc_sweep, p.acc_seeds = (100, 1000), (1,)
        p.mem_seconds, p.mem_max_frames = (20.0, 60.0), 200
    if args.sweep is not None:
        p.sweep = args.sweep
    return p


# -- the worker pool ----------------------------------------------------------------------------
#: the runs kept across benchmark runs (benchmarks/cache.py), set by ``main``; None: none
RUNS = None


def run_tasks(jobs: int, first: list, on_done) -> None:
    """Run tasks (tag, fn, args) in this process (jobs 1) or in ``jobs`` spawned workers,
    in order. ``on_done(tag, result_or_exception)`` returns follow-up tasks. A task whose
    result ``RUNS`` keeps is not run: its kept result is handed to ``on_done`` at once;
    every other finished result is kept there as it comes in."""

    def start(tasks) -> list:
        """The tasks to run: those kept answered here (and their follow-ups in turn)."""
        todo, queue = [], list(tasks)
        while queue:
            tag, fn, fargs = queue.pop(0)
            kept = RUNS.get(fn, fargs) if RUNS is not None else None
            if kept is None:
                todo.append((tag, fn, fargs))
            else:
                queue.extend(on_done(tag, kept))
        return todo

    def done(task, out) -> list:
        if RUNS is not None and not isinstance(out, BaseException):
            RUNS.put(task[1], task[2], out)
        return start(on_done(task[0], out))

    if jobs == 1:
        queue = start(first)
        while queue:
            task = queue.pop(0)
            try:
                out = task[1](*task[2])
            except Exception as exc:  # reported in its row; the other runs go on
                out = exc
            queue.extend(done(task, out))
        return
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as ex:
        pending = {ex.submit(fn, *fargs): (tag, fn, fargs) for tag, fn, fargs in start(first)}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                task = pending.pop(fut)
                exc = fut.exception()
                for t in done(task, exc if exc is not None else fut.result()):
                    pending[ex.submit(t[1], *t[2])] = t


def simulate_and_track(plan: Plan, acc_specs: list, other_specs: list, log) -> dict:
    """Simulate every session needed (cached ones are skipped) and track the accuracy
    sessions in all configurations, in the pool. Returns per-spec outcomes."""
    from benchmarks.accuracy import in_sweep, jobs
    from benchmarks.cache import kept
    from benchmarks.common import simulate_spec

    specs = list(dict.fromkeys(acc_specs + other_specs))  # unique, in order
    acc = set(acc_specs)
    sims, tracks = {}, {s: {} for s in acc_specs}

    def track_jobs(spec):  # every configuration, and the particle sweep where in_sweep says
        sweep = plan.acc_sweep if in_sweep(spec, plan.quick) else ()
        return jobs(spec, plan.particles, plan.seed, sweep, plan.acc_seeds) \
            if spec in acc else []

    def on_done(tag, out):
        kind, spec = tag[0], tag[1]
        if kind == "sim":
            if isinstance(out, Exception):
                sims[spec] = {"error": f"{type(out).__name__}: {out}"}
                log(f"[simulate] {spec.stem}: FAILED {sims[spec]['error']}")
                return []
            sims[spec] = out
            log(f"[simulate] {spec.stem}: {out.get('video_frames', '?')} frames in "
                f"{out['wall_s']:.1f} s")
            return track_jobs(spec)
        config = tag[2]
        if isinstance(out, Exception):
            tracks[spec][config] = {"error": f"{type(out).__name__}: {out}"}
            log(f"[accuracy] {spec.label} {config}: FAILED {tracks[spec][config]['error']}")
        else:
            tracks[spec][config] = out
            log(f"[accuracy] {spec.label:<28s} {config:<8s} MPJPE {out['mpjpe_mm']:6.1f} mm, "
                f"root-rel {out['root_relative_mpjpe_mm']:5.1f} mm, angle "
                f"{out['angle_error_deg']:5.1f} deg ({out['frames']} frames, "
                f"{out['wall_s']:.1f} s{kept(out)})")
        return []

    first = []
    todo = []
    for s in specs:
        if s.path.is_file():
            sims[s] = {"path": str(s.path), "cached": True, "wall_s": 0.0}
            first += track_jobs(s)
        else:
            todo.append(s)
    # longest simulations first: they overlap with the rest
    todo.sort(key=lambda s: -(s.seconds or 25.0))
    first = [(("sim", s), simulate_spec, (s, s.path)) for s in todo] + first
    if todo:
        log(f"[simulate] {len(todo)} session(s) to simulate into {todo[0].path.parent}")
    run_tasks(plan.jobs, first, on_done)
    return {"sims": sims, "tracks": tracks}


# -- sections ------------------------------------------------------------------------------------
def accuracy_result(plan, acc_specs, outcome, wall_s) -> dict:
    from benchmarks.accuracy import summarize
    from benchmarks.cache import worker_time
    from benchmarks.common import MOCAP

    rows = []
    for s in acc_specs:
        sim = outcome["sims"].get(s, {})
        rows.append({"label": s.label, "source": s.source, "session": s.key(),
                     "runs": outcome["tracks"][s], "sim_error": sim.get("error")})
    return {"rows": rows, "summary": summarize(rows), "seed": plan.seed,
            "particles": plan.particles, "seconds": plan.seconds, "jobs": plan.jobs,
            "mocap_found": bool(plan.clips), "mocap_dir": str(MOCAP), "wall_s": wall_s,
            "sim_s": sum(outcome["sims"].get(s, {}).get("wall_s", 0.0) for s in acc_specs),
            **worker_time(r for row in rows for r in row["runs"].values())}


def speed_result(plan, spec, log) -> dict:
    from benchmarks import kernels, speed
    from benchmarks.common import session_facts

    t0 = time.perf_counter()
    res = speed.measure(spec.path, plan.particles, plan.sweep, plan.repeats, plan.seed,
                        idle_wait_s=plan.idle_wait_s, log=log)
    res["first_run"] = speed.first_run(spec.path, plan.particles, plan.seed, log)
    res["kernels"] = kernels.measure(spec.path, plan.particles, plan.seed, log=log)
    res.update(session=session_facts(spec.path), seed=plan.seed,
               wall_s=time.perf_counter() - t0)
    return res


def memory_result(plan, specs, outcome, log) -> dict:
    from benchmarks import memory
    from benchmarks.common import session_facts

    t0 = time.perf_counter()
    short, long = ({"path": s.path, "facts": session_facts(s.path), "seconds": s.seconds,
                    "sim_s": outcome["sims"][s]["wall_s"]} for s in specs)
    res = memory.measure(short, long, plan.mem_max_frames, plan.full, plan.particles,
                         plan.seed, log)
    res["wall_s"] = time.perf_counter() - t0
    return res


def robustness_result(plan, specs, report: Path, log) -> dict:
    """The robustness sweeps in the worker pool (``run_tasks``) and their plot, a PNG in
    the folder beside the report."""
    from benchmarks import plots, robustness

    res = robustness.measure(plan, specs, run_tasks, log)
    png = robustness.plot(res, plots.plot_dir(report) / "robustness.png")
    res["plot"] = plots.link(report, png)
    log(f"[robustness] wrote {png}")
    return res


def ablation_result(plan, specs, accuracy, robust, report: Path, log, earlier=None) -> dict:
    """The ablation in the worker pool (``run_tasks``), judged against the spread over
    seeds of ``accuracy`` and ``robust`` (accuracy and robustness sections' results at
    these sources, or None), the changes not shown to help taken out at the accuracy
    section's further seeds (benchmarks/ablation_seeds.py), and its plot, a PNG in the
    folder beside the report. ``earlier``: an earlier ablation result at these sources,
    whose runs are not tracked again."""
    from benchmarks import ablation, ablation_seeds, plots

    known = {**ablation.earlier_runs(plan, specs, earlier),
             **ablation.known_baselines(plan, specs, accuracy, robust)}
    res = ablation.measure(plan, specs, run_tasks, log, known)
    cond_sd = (robust or {}).get("summary", {}).get("seed_sd_mm")
    sd = ablation.seed_sd(accuracy)
    res["summary"] = ablation.summarize(res, sd, cond_sd)
    keys, seeds = ablation_seeds.undecided(res["summary"]), ablation_seeds.offsets(accuracy)
    if keys and seeds:
        log(f"[ablation] not clearly helping at seed {plan.seed}: {', '.join(keys)}; taken out "
            f"at seeds {', '.join(str(plan.seed + k) for k in seeds)} as well")
        res["seeds"] = ablation_seeds.measure(plan, specs, keys, seeds, run_tasks, log, known)
        res["seeds"]["summary"] = ablation_seeds.summarize(res, sd, cond_sd)
        res["wall_s"] += res["seeds"]["wall_s"]
    png = ablation.plot(res, plots.plot_dir(report) / "ablation.png")
    res["plot"] = plots.link(report, png)
    log(f"[ablation] wrote {png}")
    return res


def previous_results(path: Path, code: dict) -> dict:
    """The sections of an earlier results.json measured at the same sources as ``code``
    (``common.code_version``: the package's modules that tracking imports and the
    benchmark's own tracking code, both; for a section judged against another's numbers,
    and kept beside this run's); {} if none."""
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    was = old.get("meta", {}).get("code", {})
    if any(was.get(k) != code[k] for k in ("tracking_hash", "runner_hash")):
        return {}
    return {k: v for k, v in old.items() if k in SECTIONS}


def results_path(report: Path) -> Path:
    """Where the numbers of the report ``report`` go: out/bench/results.json for
    docs/benchmarks.md, results-quick.json for --quick's default report, else beside the
    report with the suffix .json (a report written elsewhere leaves those alone)."""
    from benchmarks.common import BENCH_DIR

    report = report.resolve()
    if report == (ROOT / "docs" / "benchmarks.md").resolve():
        return BENCH_DIR / "results.json"
    if report == (BENCH_DIR / "benchmarks-quick.md").resolve():
        return BENCH_DIR / "results-quick.json"
    return report.with_suffix(".json")


# -- the report ----------------------------------------------------------------------------------
def _marker(name: str, end: bool = False) -> str:
    return f"<!-- {'/' if end else ''}section:{name} -->"


def old_sections(path: Path) -> dict:
    if not path.is_file():
        return {}
    text = path.read_text()
    out = {}
    for name in SECTIONS:
        m = re.search(re.escape(_marker(name)) + r"\n(.*?)" + re.escape(_marker(name, True)),
                      text, re.DOTALL)
        if m:
            out[name] = m.group(1)
    return out


def section_block(name: str, body: str, meta: dict) -> str:
    from benchmarks.common import describe_code

    return (f"## {TITLES[name]}\n\n_Measured {meta['date']} at commit "
            f"{describe_code(meta['code'])} by `{meta['command']}`._\n\n{body}\n")


def write_report(path: Path, blocks: dict, meta: dict, timings: dict) -> None:
    from benchmarks.common import describe_code

    m = meta["machine"]
    old = old_sections(path)
    ran = ", ".join(f"{k} {v:.0f} s" for k, v in timings.items())
    lines = [
        "# Benchmarks", "",
        "Generated by `benchmarks/run.py` (`make bench`); do not edit by hand. Every section "
        "says when, at which commit and by which command it was measured (`--only` "
        "re-measures one section and keeps the others). Every tracking run is kept in "
        "out/bench/runs/ as it ends (`benchmarks/cache.py`): a run stopped part-way goes on "
        "where it stopped, and at the same sources on the same machine a run is not "
        "tracked twice (each section's time line says how many it took from there).", "",
        f"- Date: {meta['date']}",
        f"- Machine: nproc {m['nproc']}, CPU {m['cpu_model']} ({m['logical_cpus']} logical "
        f"CPUs in /proc/cpuinfo), {m['mem_gib']} GiB RAM; {m['platform']}",
        f"- Software: Python {m['python']}, NumPy {m['numpy']}, Numba {m['numba']}, "
        f"OpenCV {m['opencv']}",
        f"- Code: commit {describe_code(meta['code'])}",
        f"- Command: `{meta['command']}`",
        f"- This run: {ran}",
    ]
    if meta.get("source_hash_end", meta["code"]["source_hash"]) != meta["code"]["source_hash"]:
        lines.append(f"- **Note:** the package's source changed while this ran (hash "
                     f"`{meta['code']['source_hash']}` at the start, `{meta['source_hash_end']}` "
                     "at the end): its sections may have measured different code.")
    lines.append("")
    for name in SECTIONS:
        lines.append(_marker(name))
        if name in blocks:
            lines.append(blocks[name])
        elif name in old:
            lines.append(old[name].rstrip("\n") + "\n")
        else:
            lines.append(f"## {TITLES[name]}\n\nNot measured yet (run `benchmarks/run.py "
                         f"--only {name}`).\n")
        lines += [_marker(name, True), ""]
    from taichitrack.atomic import atomic_text

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_text(path) as fh:
        fh.write("\n".join(lines).rstrip("\n") + "\n")


def command_line(argv) -> str:
    exe = Path(sys.executable)
    exe_s = str(exe.relative_to(ROOT)) if exe.is_relative_to(ROOT) else exe.name
    script = Path(sys.argv[0]).resolve()
    script_s = str(script.relative_to(ROOT)) if script.is_relative_to(ROOT) else sys.argv[0]
    return shlex.join([exe_s, script_s, *argv])


def main(argv=None) -> int:
    from benchmarks import ablation, accuracy, memory, robustness, speed
    from benchmarks.cache import RunCache
    from benchmarks.common import (
        BENCH_DIR,
        SimSpec,
        code_version,
        current_source_hash,
        machine,
        minutes,
    )

    args = parse_args(argv)
    plan = make_plan(args)
    out_path = args.out or (BENCH_DIR / "benchmarks-quick.md" if plan.quick
                            else ROOT / "docs" / "benchmarks.md")
    if not out_path.is_absolute():
        out_path = Path.cwd() / out_path
    BENCH_DIR.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    meta = {"date": _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
            "machine": machine(), "code": code_version(),
            "command": command_line(sys.argv[1:] if argv is None else argv)}

    def log(msg):
        print(f"{time.perf_counter() - t_all:7.1f}s {msg}", flush=True)

    global RUNS
    RUNS = RunCache(BENCH_DIR / "runs", meta["code"], meta["machine"], read=not args.fresh)
    log(f"runs kept from earlier benchmark runs at these sources: {len(RUNS.runs)} "
        f"({RUNS.path.relative_to(ROOT) if RUNS.path.is_relative_to(ROOT) else RUNS.path}"
        f"{'; --fresh: not used' if args.fresh else ''})")
    log(f"sections: {', '.join(plan.sections)}; particles {plan.particles}; jobs {plan.jobs}; "
        f"report -> {out_path}")
    acc_specs = accuracy.specs(plan.motions, plan.clips, plan.seconds, plan.seed) \
        if "accuracy" in plan.sections else []
    speed_spec = SimSpec("tai-chi", motion="tai-chi", seconds=plan.seconds, seed=plan.seed)
    mem_specs = [SimSpec("tai-chi", motion="tai-chi", seconds=s, seed=plan.seed)
                 for s in plan.mem_seconds]
    others = ([speed_spec] if "speed" in plan.sections else []) + \
        (mem_specs if "memory" in plan.sections else [])
    if "accuracy" in plan.sections and not plan.clips:
        log(f"[accuracy] no BVH clips: {accuracy.MOCAP} is absent; skipping them")
    rob_specs = robustness.specs(plan) if "robustness" in plan.sections else []
    if args.fresh:
        for s in set(acc_specs + others + rob_specs):
            s.path.unlink(missing_ok=True)

    t0 = time.perf_counter()
    outcome = simulate_and_track(plan, acc_specs, others, log)
    pool_s = time.perf_counter() - t0
    timings, blocks, results = {}, {}, {"meta": meta, "plan": repr(plan)}
    failed = [s.stem for s in others if "error" in outcome["sims"].get(s, {"error": 1})]
    if failed:
        raise SystemExit(f"simulation failed for {', '.join(failed)}: "
                         + "; ".join(outcome["sims"].get(s, {}).get("error", "?")
                                     for s in others if s.stem in failed))
    if "accuracy" in plan.sections:
        res = accuracy_result(plan, acc_specs, outcome, pool_s)
        results["accuracy"] = res
        res["plots"] = accuracy.plots(res, out_path)
        blocks["accuracy"] = section_block("accuracy", accuracy.render(res), meta)
        timings["simulation + accuracy"] = pool_s
    elif others:
        timings["simulation"] = pool_s
    numbers = results_path(out_path)
    earlier = previous_results(numbers, meta["code"])
    if "robustness" in plan.sections:  # in the pool, before the sections that run alone
        res = robustness_result(plan, rob_specs, out_path, log)
        results["robustness"] = res
        blocks["robustness"] = section_block("robustness", robustness.render(res), meta)
        timings["robustness"] = res["wall_s"]
    if "ablation" in plan.sections:  # in the pool: the accuracy section's sessions, and the
        # robustness section's (after it: judged against both sections' seeds)
        specs = acc_specs or accuracy.specs(plan.motions, plan.clips, plan.seconds, plan.seed)
        res = ablation_result(plan, specs, results.get("accuracy", earlier.get("accuracy")),
                              results.get("robustness", earlier.get("robustness")), out_path,
                              log, None if args.fresh else earlier.get("ablation"))
        results["ablation"] = res
        blocks["ablation"] = section_block("ablation", ablation.render(res), meta)
        timings["ablation"] = res["wall_s"]
    if "speed" in plan.sections:
        log("[speed] running alone, serially")
        res = speed_result(plan, speed_spec, log)
        results["speed"] = res
        res["plots"] = speed.plots(res, out_path)
        blocks["speed"] = section_block("speed", speed.render(res), meta)
        timings["speed"] = res["wall_s"]
    if "memory" in plan.sections:
        res = memory_result(plan, mem_specs, outcome, log)
        results["memory"] = res
        blocks["memory"] = section_block("memory", memory.render(res), meta)
        timings["memory"] = res["wall_s"]
    timings["total"] = time.perf_counter() - t_all
    meta["source_hash_end"] = current_source_hash()
    write_report(out_path, blocks, meta, timings)
    from taichitrack.atomic import atomic_text

    with atomic_text(numbers) as fh:
        json.dump({**earlier, **results}, fh, indent=1, default=str)
    for name in SECTIONS:
        if name in blocks:
            print(f"\n{blocks[name]}")
    log("times: " + ", ".join(f"{k} {minutes(v)}" for k, v in timings.items()))
    log(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
