"""Speed: end-to-end frames per second of ``track_session`` on the Tai-Chi session after a
JIT warm-up, its stages, a particle-count sweep, and the first run of the ``track`` command
with a cold and with a warm Numba cache. Run alone and serially (nothing else of the
benchmark runs meanwhile)."""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from .common import (
    TMP_DIR,
    CpuWatch,
    cli_env,
    load_average,
    machine_probe,
    md_table,
    num,
    run_child,
    scratch_copy,
    track_cmd,
    wait_for_idle,
)

WARMUP_FRAMES = 10
BUSY = 0.25  # other processes' CPUs above which a measurement counts as disturbed
EXTRA_TRIES = 2
#: rounds of the first run, cold and warm (one of each varies by a second or more)
FIRST_RUNS = 3


def _timed(session, particles: int, seed: int, max_frames=None):
    """One ``track_session`` run: its summary and the TrackResult."""
    from taichitrack.filter.run import track_session
    from taichitrack.filter.settings import TrackSettings

    with CpuWatch() as cpu:
        t0 = time.perf_counter()
        res = track_session(session, TrackSettings(particles=particles, seed=seed),
                            progress=False, max_frames=max_frames)
        wall = time.perf_counter() - t0
    n = int(res.states.shape[0])
    return {"particles": particles, "frames": n, "wall_s": wall, "fps": n / wall,
            "other_cpus": cpu.other_cores, "refined_frames": res.refined_frames,
            "timings": {k: float(v) for k, v in res.timings.items()}}, res


def _write_s(path, res, repeats: int) -> float:
    """Least seconds ``write_tracking`` (what ``taichitrack track`` does at the end) takes
    to store ``res`` in a throw-away copy of the session (copying it not timed)."""
    from taichitrack.session import write_tracking

    best = float("inf")
    for _ in range(repeats):
        with scratch_copy(path) as copy:
            t0 = time.perf_counter()
            write_tracking(copy, res.states, res.joints, res.confidence,
                           res.settings.to_dict(), res.elapsed_s)
            best = min(best, time.perf_counter() - t0)
    return best


def measure(path, particles: int, sweep, repeats: int, seed: int, idle_wait_s: float = 60.0,
            log=print) -> dict:
    """In this process: warm-up, then the best of ``repeats`` runs per particle count."""
    from taichitrack.session import Session

    out = {"load_before": load_average(), "repeats": repeats, "particles": particles,
           "warmup_frames": WARMUP_FRAMES,
           "idle_before": wait_for_idle(idle_wait_s, log=log) if idle_wait_s > 0 else None}
    counts = [particles] + sorted(set(sweep) - {particles})
    out["probe_before"] = machine_probe()
    runs = {}
    with Session.open(path) as s:
        t0 = time.perf_counter()
        _timed(s, particles, seed, max_frames=WARMUP_FRAMES)
        out["warmup_s"] = time.perf_counter() - t0
        for p in counts:
            tries = []
            for _ in range(repeats):
                summary, res = _timed(s, p, seed)
                tries.append(summary)
            for _ in range(EXTRA_TRIES):  # disturbed by other processes: try again
                if min(tries, key=lambda r: r["wall_s"])["other_cpus"] <= BUSY:
                    break
                wait_for_idle(min(idle_wait_s, 20.0), log=log)
                tries.append(_timed(s, p, seed)[0])
            best = min(tries, key=lambda r: r["wall_s"])
            best["all_wall_s"] = [r["wall_s"] for r in tries]
            best["write_s"] = _write_s(path, res, repeats)
            runs[p] = best
            log(f"[speed] {p} particles: {best['fps']:.1f} frames/s "
                f"({best['frames']} frames in {best['wall_s']:.2f} s, best of {len(tries)}; "
                f"other processes {best['other_cpus']:.2f} CPUs)")
    out["probe_after"] = machine_probe()
    out["runs"] = [runs[p] for p in sorted(runs)]
    out["headline"] = runs[particles]
    return out


def first_run(path, particles: int, seed: int, log=print, rounds: int = FIRST_RUNS) -> dict:
    """Wall time of a fresh ``taichitrack track`` process, ``rounds`` times: with an empty
    Numba cache (a folder of its own each round), then warm (the same folder, now
    filled), each after a machine probe (common.machine_probe)."""
    TMP_DIR.mkdir(parents=True, exist_ok=True)
    out = {"cold": [], "warm": []}
    for k in range(rounds):
        with tempfile.TemporaryDirectory(dir=TMP_DIR, prefix="numba-cache-") as cache:
            env = cli_env(numba_cache_dir=cache)
            for name in ("cold", "warm"):
                probe = machine_probe()
                with scratch_copy(path) as copy, CpuWatch() as cpu:
                    r = run_child(track_cmd(copy, particles, seed), env).check(
                        f"track ({name})")
                out[name].append({"wall_s": r.wall_s, "max_rss_mib": r.max_rss_mib,
                                  "other_cpus": cpu.other_cores, "probe_s": probe})
                log(f"[speed] CLI track, {name} Numba cache ({k + 1}/{rounds}): "
                    f"{r.wall_s:.1f} s (other processes {cpu.other_cores:.2f} CPUs, "
                    f"probe {1000 * probe:.0f} ms)")
    return out


def render(res: dict) -> str:
    h, facts = res["headline"], res["session"]
    idle = res.get("idle_before")
    idle_s = "" if idle is None else f", other processes {idle:.2f} CPUs busy just before it"
    fr = res.get("first_run") or {}
    others = [r["other_cpus"] for r in res["runs"]] + [r["other_cpus"] for rs in fr.values()
                                                       for r in rs]
    lines = [
        f"Session: `tai-chi`, seed {res['seed']}, {facts['frames']} frames "
        f"({facts['duration_s']:.1f} s at 10 fps, {facts['size'][0]}×{facts['size'][1]}). "
        f"In-process `track_session` (default method, accelerometers and video), after a "
        f"{res['warmup_frames']}-frame JIT warm-up; each number is the best of "
        f"{res['repeats']} run(s) (up to {EXTRA_TRIES} more when other processes kept more "
        f"than {BUSY} CPUs busy). The section runs alone and serially, nothing else of the "
        f"benchmark beside it (load average before it: {res['load_before']}{idle_s}). "
        "*Other CPUs* is how many CPUs other processes on the machine kept busy, on average, "
        "during the measurement (from /proc/stat). *Probe* is `common.machine_probe`, the "
        "same fixed work (Python arithmetic, NumPy) timed before each measurement: the host's "
        "other virtual machines can slow these CPUs down by half for minutes at a time, which "
        "/proc/stat does not show; a larger probe, a slower machine."
        + (f" Probe before the in-process runs {1000 * res['probe_before']:.0f} ms, after "
           f"them {1000 * res['probe_after']:.0f} ms." if "probe_before" in res else ""),
        "",
    ]
    if max(others) > BUSY:
        lines += [f"**Warning:** other processes used up to {max(others):.2f} of the "
                  f"{os.cpu_count()} CPUs during these measurements; the times are pessimistic.",
                  ""]
    lines += [
        f"**End to end at {res['particles']} particles: {h['fps']:.1f} frames/s** "
        f"({h['frames']} frames in {h['wall_s']:.2f} s, "
        f"{1000 * h['wall_s'] / h['frames']:.1f} ms/frame).",
        "",
    ]
    lines += _stage_table(res)
    if res.get("plots", {}).get("stages"):
        lines += [f"![Seconds per frame by stage against the particle count]"
                  f"({res['plots']['stages']})", ""]
    rows = [[r["particles"], r["frames"], num(r["wall_s"], 2), num(r["fps"], 1),
             num(1000 * r["wall_s"] / r["frames"], 1), num(r["other_cpus"], 2)]
            for r in res["runs"]]
    lines += ["Particle count:", "",
              md_table(["particles per part", "frames", "wall (s)", "frames/s", "ms/frame",
                        "other CPUs"], rows), ""]
    if fr:
        lines += _first_run_lines(fr, res["particles"])
    if res.get("kernels"):
        from .kernels import render as kernels_render

        lines += [kernels_render(res["kernels"]), ""]
    lines.append(f"Section time {res['wall_s']:.0f} s.")
    return "\n".join(lines)


def _first_run_lines(fr: dict, particles: int) -> list:
    """The first run's paragraph and table: every round's wall time, their median, and the
    probe before each."""
    def med(rs):
        return float(np.median([r["wall_s"] for r in rs]))

    rows = [[f"{name} Numba cache", " / ".join(num(r["wall_s"]) for r in fr[name]),
             num(med(fr[name])), " / ".join(f"{1000 * r['probe_s']:.0f}" for r in fr[name]),
             num(max(r["other_cpus"] for r in fr[name]), 2)] for name in ("cold", "warm")]
    rows.append(["compile overhead (cold − warm, medians)", "",
                 num(med(fr["cold"]) - med(fr["warm"])), "", ""])
    return [
        f"First run: `python -m taichitrack.cli track SESSION --quiet --particles "
        f"{particles}` on the same session in a fresh process, {len(fr['cold'])} rounds, "
        "each with `NUMBA_CACHE_DIR` set to an empty temporary folder of its own (cold: every "
        "kernel compiled) and then to the same, now filled, folder (warm). Wall time "
        "includes interpreter start, imports, tracking and writing the result.", "",
        md_table(["run", "wall, each round (s)", "median (s)", "probe before each (ms)",
                  "other CPUs (most)"], rows), ""]


# -- stages -----------------------------------------------------------------------------------
#: (label, seconds of a run): track_session's own timers (TrackResult.timings:
#: "observations", "filter", "init", and Tracker.timing's per-stage "filter: ..." sums,
#: which include the first frame's settling iterations), the rest of the wall time, and
#: write_tracking timed by the benchmark; they add up to the wall time
STAGES = (
    ("waiting for the frame's observations", lambda r, t: t["observations"]),
    ("torso filter", lambda r, t: t["filter: torso"]),
    ("upper arms and thighs filters", lambda r, t: t["filter: upper arms and thighs"]),
    ("forearms and shanks filters", lambda r, t: t["filter: forearms and shanks"]),
    ("other filter work", lambda r, t: t["filter"] + t["init"] - t["filter: torso"]
     - t["filter: upper arms and thighs"] - t["filter: forearms and shanks"]),
    ("refinement (judging the fit; refining where it is poor)",
     lambda r, t: t.get("refine", 0.0)),
    ("setup and the rest", lambda r, t: r["wall_s"] - t["observations"] - t["filter"]
     - t["init"] - t.get("refine", 0.0)),
    ("writing results", lambda r, t: r["write_s"]),
)
#: the observations' own work, on a worker thread one frame ahead of the filters
#: (threads.ahead): beside the stages above, not in their total
ALONGSIDE = (
    ("decoding (JPEG), on the worker thread", lambda r, t: t["decode"]),
    ("silhouettes (background, mask, scorer), on the worker thread",
     lambda r, t: t["silhouette"]),
)


def stages(run: dict, which=STAGES) -> dict:
    """Seconds per frame of each of ``which`` (STAGES or ALONGSIDE) in one run (summary of
    ``_timed``)."""
    n = run["frames"]
    return {label: f(run, run["timings"]) / n for label, f in which}


def _stage_table(res: dict) -> list[str]:
    runs = [r for r in res["runs"] if "write_s" in r]
    if not runs:
        return []
    head = res["headline"]
    cols = [stages(r) for r in runs]
    h = stages(head)
    total_h = sum(h.values())
    rows = [[label, *(num(1000 * c[label], 2) for c in cols),
             f"{100 * h[label] / total_h:.0f} %"] for label, _ in STAGES]
    totals = [sum(c.values()) for c in cols]
    rows.append(["**total**", *(f"**{num(1000 * t, 2)}**" for t in totals), "100 %"])
    rows.append(["frames/s with writing", *(num(1 / t, 1) for t in totals), ""])
    side = [stages(r, ALONGSIDE) for r in runs]
    rows += [[f"*{label}*", *(num(1000 * c[label], 2) for c in side), ""]
             for label, _ in ALONGSIDE]
    p = res["particles"]
    return [
        "Stages, milliseconds per frame, against the particle count per part (the same "
        "best runs as the particle-count table below). Each frame's observations (decoding "
        "the JPEG; the silhouette: background subtraction, undistortion, dilated and "
        "eroded masks, the scorer's row sums and the extent's column edges) are made on a "
        "worker thread one frame ahead of the filters (`threads.ahead`): *waiting for the "
        "frame's observations* is how long the filters waited for them, and the last two "
        "rows, in italics and not in the total, are the worker's own time on them. They "
        "and the filters are `track_session`'s own "
        "timers (`TrackResult.timings`; each group of filters is `Tracker.timing`, summed "
        "over all passes over a frame and including the first frame's settling "
        "iterations); *other filter work* is the rest of the filter's and the first "
        "frame's initialisation time (each pass's set-up and mirror headings, forward "
        "kinematics of the estimates, the initial-pose search); *refinement* is the "
        "default's check of the filter's fit, window by window (every third frame's "
        "silhouette residuals), and the refinement of the windows it fits poorly (frames "
        "refined at each count: " + ", ".join(str(r.get("refined_frames", "?")) for r in runs)
        + "); *setup and the rest* the "
        "rest of the wall time (background model fit, accelerometer resampling, smoothing, "
        "joints); *writing results* is `write_tracking`, what `taichitrack track` does "
        "last, timed by the benchmark on a throw-away copy of the session (best of as many "
        f"writes as runs). The last column is each stage's share at {p} particles.", "",
        md_table(["stage", *(f"{r['particles']}" for r in runs), f"share at {p}"], rows), ""]


def plots(res: dict, report) -> dict:
    """The stacked-bar PNG of the stages beside ``report``; {"stages": relative link}."""
    from . import plots as P

    runs = [r for r in res["runs"] if "write_s" in r]
    if not runs:
        return {}
    fig, ax = P.figure(9.0, 4.2)
    x = np.arange(len(runs))
    bottom = np.zeros(len(runs))
    colours = ["#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#7f7f7f",
               "#d62728"]
    for (label, _), colour in zip(STAGES, colours):
        v = np.array([1000 * stages(r)[label] for r in runs])
        ax.bar(x, v, 0.6, bottom=bottom, label=label, color=colour)
        bottom += v
    for xi, t in zip(x, bottom):
        ax.annotate(f"{1000 / t:.0f} frames/s", (xi, t), textcoords="offset points",
                    xytext=(0, 3), ha="center", fontsize=8)
    ax.set_xticks(x, [str(r["particles"]) for r in runs])
    P.style(ax, f"Tracking time per frame by stage (session tai-chi, {runs[0]['frames']} "
            "frames)", "particles per part", "ms per frame")
    handles, labels = ax.get_legend_handles_labels()  # top of the stack first
    ax.legend(handles[::-1], labels[::-1], fontsize=8, frameon=False, loc="upper left",
              bbox_to_anchor=(1.0, 1.0))
    png = P.save(fig, P.plot_dir(report) / "speed-stages.png")
    return {"stages": P.link(report, png)}
