"""Speed: end-to-end frames per second of ``track_session`` on the Tai-Chi session after a
JIT warm-up, its stages, a particle-count sweep, and the first run of the ``track`` command
with a cold and with a warm Numba cache. Run alone and serially (nothing else of the
benchmark runs meanwhile)."""

from __future__ import annotations

import os
import tempfile
import time

from .common import (
    TMP_DIR,
    CpuWatch,
    cli_env,
    load_average,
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


def _timed(session, particles: int, seed: int, max_frames=None) -> dict:
    from taichitrack.filter.run import track_session
    from taichitrack.filter.settings import TrackSettings

    with CpuWatch() as cpu:
        t0 = time.perf_counter()
        res = track_session(session, TrackSettings(particles=particles, seed=seed),
                            progress=False, max_frames=max_frames)
        wall = time.perf_counter() - t0
    n = int(res.states.shape[0])
    return {"particles": particles, "frames": n, "wall_s": wall, "fps": n / wall,
            "other_cpus": cpu.other_cores,
            "timings": {k: float(v) for k, v in res.timings.items()}}


def measure(path, particles: int, sweep, repeats: int, seed: int, idle_wait_s: float = 60.0,
            log=print) -> dict:
    """In this process: warm-up, then the best of ``repeats`` runs per particle count."""
    from taichitrack.session import Session

    out = {"load_before": load_average(), "repeats": repeats, "particles": particles,
           "warmup_frames": WARMUP_FRAMES,
           "idle_before": wait_for_idle(idle_wait_s, log=log) if idle_wait_s > 0 else None}
    counts = [particles] + sorted(set(sweep) - {particles})
    runs = {}
    with Session.open(path) as s:
        t0 = time.perf_counter()
        _timed(s, particles, seed, max_frames=WARMUP_FRAMES)
        out["warmup_s"] = time.perf_counter() - t0
        for p in counts:
            tries = [_timed(s, p, seed) for _ in range(repeats)]
            for _ in range(EXTRA_TRIES):  # disturbed by other processes: try again
                if min(tries, key=lambda r: r["wall_s"])["other_cpus"] <= BUSY:
                    break
                wait_for_idle(min(idle_wait_s, 20.0), log=log)
                tries.append(_timed(s, p, seed))
            best = min(tries, key=lambda r: r["wall_s"])
            best["all_wall_s"] = [r["wall_s"] for r in tries]
            runs[p] = best
            log(f"[speed] {p} particles: {best['fps']:.1f} frames/s "
                f"({best['frames']} frames in {best['wall_s']:.2f} s, best of {len(tries)}; "
                f"other processes {best['other_cpus']:.2f} CPUs)")
    out["runs"] = [runs[p] for p in sorted(runs)]
    out["headline"] = runs[particles]
    return out


def first_run(path, particles: int, seed: int, log=print) -> dict:
    """Wall time of a fresh ``taichitrack track`` process: empty Numba cache, then warm."""
    TMP_DIR.mkdir(parents=True, exist_ok=True)
    out = {}
    with tempfile.TemporaryDirectory(dir=TMP_DIR, prefix="numba-cache-") as cache:
        env = cli_env(numba_cache_dir=cache)
        for name in ("cold", "warm"):
            with scratch_copy(path) as copy, CpuWatch() as cpu:
                r = run_child(track_cmd(copy, particles, seed), env).check(f"track ({name})")
            out[name] = {"wall_s": r.wall_s, "max_rss_mib": r.max_rss_mib,
                         "other_cpus": cpu.other_cores}
            log(f"[speed] CLI track, {name} Numba cache: {r.wall_s:.1f} s (other processes "
                f"{cpu.other_cores:.2f} CPUs)")
    return out


def render(res: dict) -> str:
    h, facts = res["headline"], res["session"]
    idle = res.get("idle_before")
    idle_s = "" if idle is None else f", other processes {idle:.2f} CPUs busy just before it"
    fr = res.get("first_run") or {}
    others = [r["other_cpus"] for r in res["runs"]] + [r["other_cpus"] for r in fr.values()]
    lines = [
        f"Session: `tai-chi`, seed {res['seed']}, {facts['frames']} frames "
        f"({facts['duration_s']:.1f} s at 10 fps, {facts['size'][0]}×{facts['size'][1]}). "
        f"In-process `track_session` (default method, accelerometers and video), after a "
        f"{res['warmup_frames']}-frame JIT warm-up; each number is the best of "
        f"{res['repeats']} run(s) (up to {EXTRA_TRIES} more when other processes kept more "
        f"than {BUSY} CPUs busy). The section runs alone and serially, nothing else of the "
        f"benchmark beside it (load average before it: {res['load_before']}{idle_s}). "
        "*Other CPUs* is how many CPUs other processes on the machine kept busy, on average, "
        "during the measurement (from /proc/stat).",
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
        f"Stages at {res['particles']} particles (`TrackResult.timings`; `init` is the first "
        "frame's initial-pose search, `other` the rest of the wall time: background model, "
        "accelerometer resampling, joints):",
        "",
    ]
    rows = []
    # "filter: <stage>" keys split the "filter" time; they are not added again
    other = h["wall_s"] - sum(v for k, v in h["timings"].items() if ":" not in k)
    for k, v in [*h["timings"].items(), ("other", other)]:
        rows.append([k, num(v, 2), num(1000 * v / h["frames"], 2),
                     f"{100 * v / h['wall_s']:.0f} %"])
    rows.append(["**total**", num(h["wall_s"], 2), num(1000 * h["wall_s"] / h["frames"], 2),
                 "100 %"])
    lines += [md_table(["stage", "time (s)", "ms/frame", "share"], rows), ""]
    rows = [[r["particles"], r["frames"], num(r["wall_s"], 2), num(r["fps"], 1),
             num(1000 * r["wall_s"] / r["frames"], 1), num(r["other_cpus"], 2)]
            for r in res["runs"]]
    lines += ["Particle count:", "",
              md_table(["particles per part", "frames", "wall (s)", "frames/s", "ms/frame",
                        "other CPUs"], rows), ""]
    if fr:
        c, w = fr["cold"], fr["warm"]
        lines += [
            f"First run: `python -m taichitrack.cli track SESSION --quiet --particles "
            f"{res['particles']}` on the same session in a fresh process, with "
            "`NUMBA_CACHE_DIR` set to an empty temporary folder (cold: every kernel "
            "compiled) and then to the same, now filled, folder (warm). Wall time includes "
            "interpreter start, imports, tracking and writing the result.", "",
            md_table(["run", "wall (s)", "other CPUs"],
                     [["cold Numba cache", num(c["wall_s"]), num(c["other_cpus"], 2)],
                      ["warm Numba cache", num(w["wall_s"]), num(w["other_cpus"], 2)],
                      ["compile overhead (cold − warm)", num(c["wall_s"] - w["wall_s"]), ""]]),
            ""]
    lines.append(f"Section time {res['wall_s']:.0f} s.")
    return "\n".join(lines)
