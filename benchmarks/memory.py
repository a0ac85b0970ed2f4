"""Peak memory: ru_maxrss of a child process tracking a short and a long simulated Tai-Chi
session (warm Numba cache), one child at a time.

Two kinds of child: the ``taichitrack track`` command (whole sessions; it stores the result
in a throw-away copy of the session) and ``benchmarks.track_child`` (``track_session`` on the
first N frames, nothing stored, so that the session file is not touched)."""

from __future__ import annotations

import sys

from .common import cli_env, md_table, num, run_child, scratch_copy, track_cmd

CLI = "`taichitrack track`"
CHILD = "`track_session`"
IMPORTS = "imports"
IMPORT_CODE = "import taichitrack.cli, taichitrack.filter.run, taichitrack.session"
#: target: the long session's peak within this factor of the short one's, both tracked whole
TARGET = 1.2


def _child_cmd(session, particles: int, seed: int, max_frames: int) -> list[str]:
    return [sys.executable, "-m", "benchmarks.track_child", str(session), "--particles",
            str(particles), "--seed", str(seed), "--max-frames", str(max_frames)]


def _run(kind: str, sess: dict, max_frames, particles, seed, env):
    if kind == IMPORTS:
        return run_child([sys.executable, "-c", IMPORT_CODE], env).check("imports")
    if kind == CLI:
        with scratch_copy(sess["path"]) as copy:
            return run_child(track_cmd(copy, particles, seed), env).check("taichitrack track")
    return run_child(_child_cmd(sess["path"], particles, seed, max_frames), env) \
        .check("benchmarks.track_child")


def measure(short: dict, long: dict, max_frames: int, full: bool, particles: int, seed: int,
            log=print) -> dict:
    """``short``/``long``: {"path", "facts", "seconds"}."""
    env = cli_env()
    plan = [(None, CHILD, short, 3),  # warm-up: fills the Numba cache if it is cold
            ("imports only", IMPORTS, short, 0),
            ("baseline", CHILD, short, 3),
            ("whole session", CLI, short, None),
            (f"first {max_frames} frames", CHILD, short, max_frames),
            (f"first {max_frames} frames", CHILD, long, max_frames)]
    if full:
        plan.append(("whole session", CLI, long, None))
    rows = []
    for what, kind, sess, limit in plan:
        r = _run(kind, sess, limit, particles, seed, env)
        if what is None:
            continue
        n = sess["facts"]["frames"]
        tracked = n if limit is None else min(n, limit)
        if kind == IMPORTS:
            n = tracked = "–"
        rows.append({"run": what, "kind": kind, "seconds": sess["seconds"],
                     "session_frames": n, "tracked": tracked, "file_mb": sess["facts"]["mb"],
                     "max_rss_mib": r.max_rss_mib, "wall_s": r.wall_s})
        log(f"[memory] {sess['seconds']:g} s session, {what} ({kind.strip('`')}): peak RSS "
            f"{r.max_rss_mib:.1f} MiB, {tracked} frames in {r.wall_s:.1f} s")
    return {"rows": rows, "full": full, "max_frames": max_frames, "particles": particles,
            "sim_s": {short["seconds"]: short.get("sim_s"), long["seconds"]: long.get("sim_s")}}


def _length(seconds: float) -> str:
    return f"{seconds / 60:g} min" if seconds >= 60 else f"{seconds:g} s"


def render(res: dict) -> str:
    rows = res["rows"]
    table = [["–", r["run"], "`python -c 'import …'`", "–", "–", "–",
              num(r["max_rss_mib"]), num(r["wall_s"])] if r["kind"] == IMPORTS else
             [_length(r["seconds"]), r["run"], r["kind"], r["session_frames"], r["tracked"],
              num(r["file_mb"]), f"**{num(r['max_rss_mib'])}**", num(r["wall_s"])]
             for r in rows]
    rows = [r for r in rows if r["kind"] != IMPORTS]
    long = max(r["seconds"] for r in rows)
    short = min(r["seconds"] for r in rows)
    p = res["particles"]
    lines = [
        "Peak resident memory (`ru_maxrss` of the child process, read with `os.wait4` by a "
        "10 MiB launcher that starts it: Linux starts a process' peak at the RSS of the "
        f"process it was forked from) of one child at a time, {p} particles, warm Numba "
        "cache, on a simulated `tai-chi` "
        "session (the motion time-stretched to the session's length; 10 fps, 320×240 JPEG). "
        f"{CLI} = `python -m taichitrack.cli track SESSION --quiet --particles {p}` on a "
        "fresh copy of the session (it stores its result there); "
        f"{CHILD} = `python -m benchmarks.track_child SESSION --max-frames N`, the library "
        "call on the first N frames, nothing stored. "
        f"*imports only* = `python -c '{IMPORT_CODE}'`; the baseline "
        "tracks 3 frames: interpreter, imports, compiled kernels, the open session and the "
        "background model.", "",
        md_table(["session", "run", "by", "frames in session", "frames tracked", "file (MB)",
                  "peak RSS (MiB)", "wall (s)"], table, {3, 4, 5, 6, 7}), ""]
    same = [r for r in rows if r["kind"] == CHILD and r["tracked"] == res["max_frames"]]
    if len(same) == 2 and same[0]["seconds"] != same[1]["seconds"]:
        d = same[1]["max_rss_mib"] - same[0]["max_rss_mib"]
        lines.append(f"Same {res['max_frames']} frames tracked, {_length(long)} instead of "
                     f"{_length(short)} session: {d:+.1f} MiB peak.")
    peaks = [r["max_rss_mib"] for r in rows]
    if max(peaks) - min(peaks) < 2.0:
        lines.append("The peak is the same within 2 MiB in every tracking run: it is reached "
                     "by the time 3 frames are tracked (start-up: imports, compiled kernels, "
                     "background model); more frames or a longer session do not raise it.")
    if res["full"]:
        a = next(r for r in rows if r["kind"] == CLI and r["seconds"] == short)
        b = next(r for r in rows if r["kind"] == CLI and r["seconds"] == long)
        per = (b["max_rss_mib"] - a["max_rss_mib"]) / max(1, b["tracked"] - a["tracked"])
        ratio = b["max_rss_mib"] / a["max_rss_mib"]
        verdict = "within" if ratio <= TARGET else "**over**"
        lines.append(f"Both sessions tracked whole by {CLI}: the {_length(long)} one's peak "
                     f"is **{ratio:.3f}×** the {_length(short)} one's "
                     f"({b['max_rss_mib'] - a['max_rss_mib']:+.1f} MiB, "
                     f"{1024 * per:.2f} KiB per extra frame), {verdict} the {TARGET:g}× "
                     "target.")
    else:
        lines.append(f"The {_length(long)} session was tracked for its first "
                     f"{res['max_frames']} frames only; the whole-session run was **not** "
                     "measured (the benchmark ran with `--no-full` or `--quick`).")
    sims = ", ".join(f"{_length(s)} {'cached' if not t else f'{t:.0f} s'}"
                     for s, t in res["sim_s"].items())
    lines += ["", f"Section time {res['wall_s']:.0f} s (simulating the sessions, done "
              f"beforehand and cached in `out/bench/sessions/`: {sims})."]
    return "\n".join(lines)
