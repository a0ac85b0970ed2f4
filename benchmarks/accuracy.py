"""Accuracy: simulated sessions of every built-in motion and of every BVH clip beside the
project, tracked with the accelerometers and the camera (default method), without the
accelerometers, without the camera, and with the paper's method; the default method with
other particle counts on a subset of them (error against cost); errors against the
simulator's ground truth."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .cache import time_note
from .common import MOCAP, SimSpec, md_table, num

#: The tracker configurations compared (TrackSettings keywords).
CONFIGS = {
    "default": {"method": "default", "use_accel": True},
    "filter": {"method": "default", "use_accel": True, "refine": "off"},
    "no-accel": {"method": "default", "use_accel": False},
    "no-video": {"method": "default", "use_video": False},
    "paper": {"method": "paper", "use_accel": True},
    "refine": {"method": "default", "use_accel": True, "refine": "all"},
    "refine-3": {"method": "default", "use_accel": True, "refine": "all", "starts": 3},
    "fit": {"method": "default", "use_accel": True, "subject_fit": True},
}
#: The default method's other variants (refined otherwise than the default or not at all,
#: the subject file's measurements fitted first), each with a verdict line of its own.
OTHER_REFINING = ("filter", "refine", "refine-3", "fit")
#: Issue 4's target for the suite's mean MPJPE, mm.
SUITE_GOAL_MM = 30.0
#: Particles per part of the error-against-cost sweep (default method; the section's own
#: count, 500, is its default column), and the BVH clips it covers besides every built-in
#: motion (None: every clip; with one Numba thread per worker the whole sweep costs about
#: 260 s of CPU time on the project's machine, some 2 minutes of the section on 2 cores).
SWEEP = (100, 300, 1000, 3000)
SWEEP_CLIPS: tuple[str, ...] | None = None
SWEEP_SEP = "@"  # run key of a sweep run: "default@3000"
#: Further tracker seeds of the default method on every motion (added to the section's
#: seed; run key "default#1"): how much of a motion's error is the filter's luck.
SEEDS = (1, 2, 3)
SEED_SEP = "#"
GOAL_MM = 40.0
#: "Clearly worse": the mean MPJPE without accelerometers at least this many times larger.
CLEARLY_WORSE = 1.2
METRICS = ("mpjpe_mm", "root_relative_mpjpe_mm", "angle_error_deg", "p95_frame_mpjpe_mm")


def bvh_clips() -> list[Path]:
    return sorted(MOCAP.glob("*.bvh")) if MOCAP.is_dir() else []


def specs(motions, clips, seconds, seed) -> list[SimSpec]:
    out = [SimSpec(m, motion=m, seconds=seconds, seed=seed) for m in motions]
    out += [SimSpec(c.stem, bvh=str(c), seconds=seconds, seed=seed) for c in clips]
    return out


def in_sweep(spec: SimSpec, quick: bool) -> bool:
    """Whether the error-against-cost sweep covers ``spec`` (quick runs: every session)."""
    return (quick or spec.source == "built-in" or SWEEP_CLIPS is None
            or spec.label in SWEEP_CLIPS)


def jobs(spec: SimSpec, particles: int, seed: int, sweep=(), seeds=SEEDS) -> list:
    """The worker tasks (tag, function, args) of one session: every configuration at
    ``particles``, the default method at each count of ``sweep`` (run key ``default@N``)
    and with each further tracker seed ``seed + k`` of ``seeds`` (``default#k``); the most
    expensive first."""
    path = str(spec.path)
    out = [(("track", spec, f"default{SWEEP_SEP}{p}"), track_task,
            (path, "default", p, seed)) for p in sorted(set(sweep) - {particles}, reverse=True)]
    out += [(("track", spec, c), track_task, (path, c, particles, seed)) for c in CONFIGS]
    return out + [(("track", spec, f"default{SEED_SEP}{k}"), track_task,
                   (path, "default", particles, seed + k)) for k in seeds]


def one_thread_in_workers() -> bool:
    """In a worker process of the pool, run the kernels on one thread (taichitrack.threads;
    returns whether it did): the workers already fill the cores. Results do not depend on
    the thread count: every kernel's result is that of its serial loop."""
    import multiprocessing

    if multiprocessing.parent_process() is None:
        return False
    from taichitrack import threads

    threads.set_count(1)
    return True


def track_task(path: str, config: str, particles: int, seed: int,
               changes: dict | None = None) -> dict:
    """Track one session with one configuration (TrackSettings ``changes`` on top of it)
    and evaluate it (runs in a worker)."""
    one_thread_in_workers()
    from taichitrack.evaluate import evaluate
    from taichitrack.filter.run import track_session
    from taichitrack.filter.settings import TrackSettings
    from taichitrack.session import Session

    settings = TrackSettings(particles=particles, seed=seed,
                             **{**CONFIGS[config], **(changes or {})})
    with Session.open(path) as s:
        gt = s.ground_truth
        if gt is None:
            raise ValueError(f"{path} has no ground truth")
        t0, c0 = time.perf_counter(), time.process_time()
        res = track_session(s, settings, progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = res.states.shape[0]
    ev = evaluate(res.joints, gt["joints"][:n], res.states, gt["state"][:n])
    return {"frames": n, "wall_s": wall, "cpu_s": cpu, "particles": particles,
            "threads": _threads(),
            "passes_per_frame": float(res.passes.mean()),
            "per_joint_mm": {k: float(v) for k, v in ev["per_joint_mm"].items()},
            **{k: float(ev[k]) for k in METRICS}}


def _threads() -> int:
    from taichitrack import threads

    return threads.count()


# -- summary and report -------------------------------------------------------------------------
def _complete(rows) -> list[dict]:
    return [r for r in rows if all(isinstance(r["runs"].get(c), dict) and "error" not in
                                   r["runs"][c] for c in CONFIGS)]


def _mean(rows, config, metric):
    return float(np.mean([r["runs"][config][metric] for r in rows])) if rows else None


def summarize(rows: list[dict]) -> dict:
    """Means (over motions, unweighted) per group and the two verdicts."""
    ok = _complete(rows)
    groups = {"built-in": [r for r in ok if r["source"] == "built-in"],
              "BVH": [r for r in ok if r["source"] == "BVH"], "all": ok}
    means = {g: {c: {m: _mean(rs, c, m) for m in METRICS} for c in CONFIGS}
             for g, rs in groups.items() if rs}
    out = {"means": means, "n": {g: len(rs) for g, rs in groups.items()},
           "incomplete": [r["label"] for r in rows if r not in ok]}
    if ok:
        d = [r["runs"]["default"]["mpjpe_mm"] for r in ok]
        na = [r["runs"]["no-accel"]["mpjpe_mm"] for r in ok]
        out["goal_pass"] = [r["label"] for r, v in zip(ok, d) if v <= GOAL_MM]
        out["goal_fail"] = [r["label"] for r, v in zip(ok, d) if v > GOAL_MM]
        out["noaccel_worse"] = sum(b > a for a, b in zip(d, na))
        out["ratio"] = {g: m["no-accel"]["mpjpe_mm"] / m["default"]["mpjpe_mm"]
                        for g, m in means.items()}
        out["paper_ratio"] = {g: m["paper"]["mpjpe_mm"] / m["default"]["mpjpe_mm"]
                              for g, m in means.items()}
        out["paper_worse"] = sum(r["runs"]["paper"]["mpjpe_mm"] > v for r, v in zip(ok, d))
        out["novideo_ratio"] = {g: m["no-video"]["mpjpe_mm"] / m["default"]["mpjpe_mm"]
                                for g, m in means.items()}
        nv = [r["runs"]["no-video"]["mpjpe_mm"] for r in ok]
        out["novideo_worse"] = sum(b > a for a, b in zip(d, nv))
        for c in OTHER_REFINING:
            rf = [r["runs"][c]["mpjpe_mm"] for r in ok]
            out[f"{c}_fail"] = [r["label"] for r, v in zip(ok, rf) if v > GOAL_MM]
            out[f"{c}_better"] = sum(b < a for a, b in zip(d, rf))
    return out


def _groups(rows) -> dict:
    out = {"built-in": [r for r in rows if r["source"] == "built-in"],
           "BVH": [r for r in rows if r["source"] == "BVH"], "all": rows}
    return {g: rs for g, rs in out.items() if rs}


def _ok(run) -> bool:
    return isinstance(run, dict) and "error" not in run


def per_joint(rows: list[dict], config: str = "default") -> dict:
    """{group: {joint: mean over motions of the joint's mean error, mm}} of ``config``,
    over the motions whose run has per-joint errors."""
    have = [r for r in rows if _ok(r["runs"].get(config)) and
            "per_joint_mm" in r["runs"][config]]
    return {g: {j: float(np.mean([r["runs"][config]["per_joint_mm"][j] for r in rs]))
                for j in rs[0]["runs"][config]["per_joint_mm"]}
            for g, rs in _groups(have).items()}


def sweep_key(particles: int, base: int) -> str:
    return "default" if particles == base else f"default{SWEEP_SEP}{particles}"


def sweep_summary(rows: list[dict], base: int) -> dict | None:
    """The error-against-cost sweep: the particle counts (``base``'s runs are the default
    column), the motions tracked at every count, and per count the means over them (per
    group) and the cost: frames/s and CPU time per frame over all their frames."""
    counts = sorted({int(k.split(SWEEP_SEP)[1]) for r in rows for k in r["runs"]
                     if k.startswith("default" + SWEEP_SEP)} | {base})
    if len(counts) < 2:
        return None
    keys = {p: sweep_key(p, base) for p in counts}
    full = [r for r in rows if all(_ok(r["runs"].get(k)) for k in keys.values())]
    if not full:
        return {"counts": counts, "motions": [], "by_count": {}}
    by = {}
    for p, k in keys.items():
        runs = [r["runs"][k] for r in full]
        frames = sum(x["frames"] for x in runs)
        wall = sum(x["wall_s"] for x in runs)
        cpu = [x.get("cpu_s") for x in runs]
        by[p] = {"means": {g: {m: float(np.mean([r["runs"][k][m] for r in rs]))
                               for m in METRICS} for g, rs in _groups(full).items()},
                 "frames": frames, "wall_s": wall, "fps": frames / wall,
                 "s_per_frame": wall / frames,
                 "cpu_per_frame": None if None in cpu else sum(cpu) / frames,
                 "passes": float(np.mean([x["passes_per_frame"] for x in runs])),
                 "per_motion": {r["label"]: r["runs"][k]["mpjpe_mm"] for r in full}}
    return {"counts": counts, "motions": [r["label"] for r in full],
            "sources": {r["label"]: r["source"] for r in full}, "by_count": by}


def seeds_summary(rows: list[dict]) -> dict | None:
    """The default method over tracker seeds: the seed offsets (0 is the default column)
    and, for the motions tracked at every one, each motion's MPJPE per seed and their mean,
    and the suite's means per seed and over seeds (per group)."""
    ks = sorted({int(k.split(SEED_SEP)[1]) for r in rows for k in r["runs"]
                 if k.startswith("default" + SEED_SEP)})
    if not ks:
        return None
    keys = {0: "default", **{k: f"default{SEED_SEP}{k}" for k in ks}}
    full = [r for r in rows if all(_ok(r["runs"].get(v)) for v in keys.values())]
    per = {r["label"]: [r["runs"][v]["mpjpe_mm"] for v in keys.values()] for r in full}
    groups = {g: [r["label"] for r in rs] for g, rs in _groups(full).items()}
    return {"seeds": list(keys), "per_motion": per,
            "sources": {r["label"]: r["source"] for r in full}, "groups": groups,
            "group_by_seed": {g: np.mean([per[m] for m in ms], axis=0).tolist()
                              for g, ms in groups.items()}}


def _cell(run, metric):
    if not isinstance(run, dict):
        return "–"
    return "error" if "error" in run else num(run.get(metric))  # absent: an older run


def render(res: dict) -> str:
    rows, summ = res["rows"], res["summary"]
    lines = []
    clips = "every BVH clip in `../shared/mocap` (" + ", ".join(
        r["label"] for r in rows if r["source"] == "BVH") + ")" if res["mocap_found"] else \
        f"no BVH clips: `{res['mocap_dir']}` is absent on this machine, so the real-motion " \
        "clips were skipped"
    length = "each at its own length" if res["seconds"] is None else \
        f"each cut to {res['seconds']:g} s (a shortened run)"
    lines.append(
        f"Simulated sessions (seed {res['seed']}, 10 fps, 320×240, simulator defaults) of "
        f"every built-in motion and {clips}, {length}; tracked with {res['particles']} "
        "particles per part, tracker seed " f"{res['seed']}. Columns: **default** = "
        "`taichitrack track` as it is (`--method default` with the accelerometers and the "
        "camera, the windows the filter fits poorly refined), **filter** = `--no-refine` "
        "(the filter alone), **no-accel** = `--no-accel` (camera only; refined likewise), "
        "**no-video** = `--no-video` (accelerometers only: nothing to refine against), "
        "**paper** = `--method paper` (never refined), **refine** = `--refine` (every "
        "window), **refine-3** = `--refine --starts 3`, **fit** = `--fit-subject` (the "
        "subject file's six hard-to-measure measurements fitted to the recording first). "
        "Errors are over all frames against "
        "the simulator's ground truth; means are over motions (unweighted).")
    lines.append("")
    head = ["motion", "source", "frames", *CONFIGS, "no-accel ÷ default",
            "no-video ÷ default", f"default ≤ {GOAL_MM:.0f} mm"]
    table = []
    for r in rows:
        d = r["runs"].get("default")
        good = _ok(d)

        def ratio(c, d=d, r=r, good=good):
            o = r["runs"].get(c)
            return num(o["mpjpe_mm"] / d["mpjpe_mm"], 2) if good and _ok(o) else "–"

        frames = d["frames"] if good else "–"
        table.append([r["label"], r["source"], frames,
                      *(_cell(r["runs"].get(c), "mpjpe_mm") for c in CONFIGS),
                      ratio("no-accel"), ratio("no-video"),
                      ("yes" if d["mpjpe_mm"] <= GOAL_MM else "no") if good else "–"])
    for g, m in summ["means"].items():
        table.append([f"**mean, {g}** ({summ['n'][g]})", "", "",
                      *(f"**{num(m[c]['mpjpe_mm'])}**" for c in CONFIGS),
                      f"**{num(summ['ratio'][g], 2)}**",
                      f"**{num(summ['novideo_ratio'][g], 2)}**",
                      "yes" if m["default"]["mpjpe_mm"] <= GOAL_MM else "no"])
    lines += ["MPJPE (mm, 15 joints, world frame):", "",
              md_table(head, table, set(range(2, len(head) - 1))), ""]
    head = ["motion", *(f"root-rel. {c}" for c in CONFIGS), *(f"angle {c}" for c in CONFIGS),
            "p95 frame MPJPE default", "passes per frame default"]
    table = [[r["label"], *(_cell(r["runs"].get(c), "root_relative_mpjpe_mm") for c in CONFIGS),
              *(_cell(r["runs"].get(c), "angle_error_deg") for c in CONFIGS),
              _cell(r["runs"].get("default"), "p95_frame_mpjpe_mm"),
              _cell(r["runs"].get("default"), "passes_per_frame")] for r in rows]
    for g, m in summ["means"].items():
        table.append([f"**mean, {g}** ({summ['n'][g]})",
                      *(f"**{num(m[c]['root_relative_mpjpe_mm'])}**" for c in CONFIGS),
                      *(f"**{num(m[c]['angle_error_deg'])}**" for c in CONFIGS),
                      f"**{num(m['default']['p95_frame_mpjpe_mm'])}**", ""])
    lines += ["Root-relative MPJPE (mm, pelvis subtracted), mean absolute joint-angle error "
              "(deg, torso and limb angles), the 95th percentile of the per-frame MPJPE "
              "(mm) and the default method's mean passes over a frame (a frame whose torso "
              f"fits poorly is passed over again, at most {_most_passes()} times in all):",
              "", md_table(head, table), ""]
    lines += _verdicts(summ)
    lines += _seed_lines(res)
    lines += _per_joint_lines(rows)
    lines += _sweep_lines(res)
    errors = [(r["label"], c, run["error"]) for r in rows for c, run in r["runs"].items()
              if isinstance(run, dict) and "error" in run]
    if r_err := [r for r in rows if r.get("sim_error")]:
        errors += [(r["label"], "simulate", r["sim_error"]) for r in r_err]
    if errors:
        lines += ["", "Failures:", ""]
        lines += [f"- {lab} ({what}): `{msg}`" for lab, what, msg in errors]
    sim = f"simulation {res['sim_s']:.0f} s" if res["sim_s"] else "sessions cached"
    threads = sorted({run["threads"] for r in rows for run in r["runs"].values()
                      if _ok(run) and "threads" in run})
    thr = (f", Numba on {' or '.join(map(str, threads))} thread(s) per worker" if threads
           else "")
    lines += ["", f"Section time {res['wall_s']:.0f} s with {res['jobs']} worker process(es)"
              f"{thr} ({sim}, tracking {res['track_s']:.0f} s of worker time, "
              f"{res['frames']} frames tracked in all{time_note(res)}). Tracking speed is "
              "not measured here (workers run side by side; the sweep's frames/s compare "
              "the particle counts "
              "with each other); see Speed for the tracker alone."]
    return "\n".join(lines)


def _most_passes() -> int:
    from taichitrack.filter.settings import TrackSettings

    return TrackSettings(**CONFIGS["default"]).n_passes


def _verdicts(summ) -> list[str]:
    means = summ["means"]
    if "all" not in means:
        return [f"No motion was tracked in all {len(CONFIGS)} configurations: no verdict."]
    shown = [g for g in means if g != "all"] + (["all"] if len(means) > 2 else [])
    parts = [f"{g} {num(means[g]['default']['mpjpe_mm'])} mm "
             f"({'holds' if means[g]['default']['mpjpe_mm'] <= GOAL_MM else 'does not hold'})"
             for g in shown]
    n = summ["n"]["all"]
    fail = summ["goal_fail"]
    per = f"holds on {len(summ['goal_pass'])} of {n} motions" + \
        (f" (not on {', '.join(fail)})" if fail else "")
    suite = means["all"]["default"]["mpjpe_mm"]
    out = [f"- **MPJPE ≤ {GOAL_MM:.0f} mm** (default method with accelerometers): mean over "
           + "; ".join(parts) + f"; per motion it {per}. Suite goal ≤ {SUITE_GOAL_MM:.0f} mm "
           + ("holds" if suite <= SUITE_GOAL_MM else "does not hold") + "."]
    r = summ["ratio"]
    clearly = r["all"] >= CLEARLY_WORSE
    groups = ", ".join(f"{g} {r[g]:.2f}" for g in shown if g != "all")
    out.append(f"- **No accelerometers clearly worse?** {'Yes' if clearly else 'No'}: mean "
               f"MPJPE ratio no-accel ÷ default = {r['all']:.2f} ({groups}; criterion "
               f"≥ {CLEARLY_WORSE:.2f}); no-accel is worse on {summ['noaccel_worse']} of "
               f"{n} motions.")
    v = summ["novideo_ratio"]
    out.append(f"- **No video** (accelerometers only) vs default: mean MPJPE "
               f"{num(means['all']['no-video']['mpjpe_mm'])} mm, ratio no-video ÷ default = "
               f"{v['all']:.2f} (" + ", ".join(f"{g} {v[g]:.2f}" for g in shown if g != "all")
               + f"); no-video is worse on {summ['novideo_worse']} of {n} motions. Root-"
               f"relative MPJPE {num(means['all']['no-video']['root_relative_mpjpe_mm'])} "
               f"mm against {num(means['all']['default']['root_relative_mpjpe_mm'])}: the "
               "accelerometers (gravity term only in the default method) give the "
               "segments' tilt, not where the body is, which only the camera observes.")
    p = summ["paper_ratio"]
    out.append(f"- **Paper's method** vs default: mean MPJPE ratio paper ÷ default = "
               f"{p['all']:.2f} (" + ", ".join(f"{g} {p[g]:.2f}" for g in shown if g != "all")
               + f"); the default is better on {summ['paper_worse']} of {n} motions.")
    what = {"filter": "`--no-refine` (the filter alone: the default until 2026-12-22; the "
                      "default now refines the windows it fits poorly)",
            "refine": "`--refine` (the default method, then the trajectory refined against "
                      "the whole recording)",
            "refine-3": "`--refine --starts 3` (three filter runs refined, window by window "
                        "the best fit kept)",
            "fit": "`--fit-subject` (the subject file's measurements fitted to the "
                   "recording first)"}
    for c in OTHER_REFINING:
        rf, suite = summ[f"{c}_fail"], means["all"][c]["mpjpe_mm"]
        out.append(f"- **{what[c]}**: mean MPJPE " + "; ".join(
                       f"{g} {num(means[g][c]['mpjpe_mm'])} mm" for g in shown)
                   + f" (suite goal ≤ {SUITE_GOAL_MM:.0f} mm "
                   + ("holds" if suite <= SUITE_GOAL_MM else "does not hold")
                   + f"); ≤ {GOAL_MM:.0f} mm on {n - len(rf)} of {n} motions"
                   + (f" (not on {', '.join(rf)})" if rf else "")
                   + f"; better than the default method on {summ[f'{c}_better']} of {n}.")
    if summ["incomplete"]:
        out.append(f"- Left out of the means (a configuration failed): "
                   f"{', '.join(summ['incomplete'])}.")
    return out


# -- tracker seeds ----------------------------------------------------------------------------
def _seed_lines(res) -> list[str]:
    sd = seeds_summary(res["rows"])
    if sd is None:
        return []
    if not sd["per_motion"]:
        return ["", "Tracker seeds: no motion was tracked at every seed."]
    seeds = [res["seed"] + k for k in sd["seeds"]]

    def row(label, source, v, cell):
        mean = float(np.mean(v))
        return [label, source, *(cell(num(x)) for x in v), f"**{num(mean)}**",
                num(float(np.std(v))), "yes" if mean <= GOAL_MM else "no"]

    table = [row(m, sd["sources"][m], v, str) for m, v in sd["per_motion"].items()]
    table += [row(f"**mean, {g}** ({len(sd['groups'][g])})", "", v, lambda t: f"**{t}**")
              for g, v in sd["group_by_seed"].items()]
    over = [m for m, v in sd["per_motion"].items() if np.mean(v) > GOAL_MM]
    suite = float(np.mean(sd["group_by_seed"]["all"])) if "all" in sd["group_by_seed"] \
        else None
    lines = ["", f"**Tracker seeds**: the default method on the same sessions with tracker "
             f"seeds {', '.join(map(str, seeds))} (seed {seeds[0]} is the default column "
             "above): the filter's random draws alone change a motion's error by this much "
             "(*sd*: the standard deviation over the seeds). A change to the method is "
             "judged on the mean over seeds; one seed's difference within a motion's sd is "
             "luck.", "",
             md_table(["motion", "source", *(f"seed {s}" for s in seeds), "mean", "sd",
                       f"mean ≤ {GOAL_MM:.0f} mm"], table,
                      set(range(2, len(seeds) + 4))), ""]
    if suite is not None:
        lines.append(f"Over the {len(seeds)} seeds the suite's mean MPJPE is {num(suite)} mm "
                     f"(goal ≤ {SUITE_GOAL_MM:.0f} mm "
                     + ("holds" if suite <= SUITE_GOAL_MM else "does not hold") + "); "
                     f"per motion the mean is ≤ {GOAL_MM:.0f} mm on "
                     f"{len(sd['per_motion']) - len(over)} of {len(sd['per_motion'])}"
                     + (f" (not on {', '.join(over)})" if over else "") + ".")
    return lines


# -- per joint --------------------------------------------------------------------------------
#: joints by where they are on the body (where the errors concentrate)
JOINT_GROUPS = {
    "torso (pelvis, neck, head)": ("pelvis", "neck", "head"),
    "shoulders": ("l_shoulder", "r_shoulder"), "elbows": ("l_elbow", "r_elbow"),
    "wrists": ("l_wrist", "r_wrist"), "hips": ("l_hip", "r_hip"),
    "knees": ("l_knee", "r_knee"), "ankles": ("l_ankle", "r_ankle"),
}


def _per_joint_lines(rows) -> list[str]:
    pj = per_joint(rows)
    if not pj:
        return []
    groups = list(pj)
    joints = list(pj[groups[0]])
    have = [r for r in rows if _ok(r["runs"].get("default"))
            and "per_joint_mm" in r["runs"]["default"]]

    def worst(j):
        r = max(have, key=lambda r: r["runs"]["default"]["per_joint_mm"][j])
        return f"{r['label']} ({num(r['runs']['default']['per_joint_mm'][j])})"

    table = [[f"`{j}`", *(num(pj[g][j]) for g in groups), worst(j)] for j in joints]
    grp = []
    for name, js in JOINT_GROUPS.items():
        grp.append([f"*{name}*", *(num(np.mean([pj[g][j] for j in js])) for g in groups), ""])
    n = {g: len(rs) for g, rs in _groups(have).items()}
    lines = ["", "Per-joint error, default method (mm, mean over motions of each joint's mean "
             "error over the frames; *worst motion* is the motion with the joint's largest "
             "error), and the joints grouped from the pelvis out:", "",
             md_table(["joint", *(f"{g} ({n[g]})" for g in groups), "worst motion (mm)"],
                      table + grp, set(range(1, len(groups) + 1))), ""]
    g = "all" if "all" in pj else groups[0]
    order = sorted(joints, key=lambda j: -pj[g][j])

    def mean(name, grp=g):
        return float(np.mean([pj[grp][j] for j in JOINT_GROUPS[name]]))

    core = mean("torso (pelvis, neck, head)")
    per = "; ".join(f"{grp}: wrists {num(mean('wrists', grp))} mm, ankles "
                    f"{num(mean('ankles', grp))}, torso "
                    f"{num(mean('torso (pelvis, neck, head)', grp))}" for grp in groups)
    lines.append(f"Where the errors concentrate ({g}): the largest are "
                 + ", ".join(f"`{j}` {num(pj[g][j])} mm" for j in order[:3])
                 + f", the smallest `{order[-1]}` {num(pj[g][order[-1]])} mm; the wrists "
                 f"average {mean('wrists') / core:.1f} times the torso's joints, the ankles "
                 f"{mean('ankles') / core:.1f} times ({per}).")
    return lines


# -- error against cost -----------------------------------------------------------------------
def _sweep_lines(res) -> list[str]:
    sw = sweep_summary(res["rows"], res["particles"])
    if sw is None:
        return []
    counts, by = sw["counts"], sw["by_count"]
    if not by:
        return ["", "Error against cost: no motion was tracked at every particle count."]
    groups = list(by[counts[0]]["means"])
    n = {g: sum(1 for m in sw["motions"] if g == "all" or sw["sources"][m] == g)
         for g in groups}
    table = []
    for p in counts:
        b = by[p]
        table.append([f"**{p}**" if p == res["particles"] else p,
                      *(num(b["means"][g]["mpjpe_mm"]) for g in groups),
                      num(b["means"]["all"]["root_relative_mpjpe_mm"]),
                      num(b["means"]["all"]["angle_error_deg"]), num(b["passes"], 2),
                      num(b["fps"], 1), num(1000 * b["s_per_frame"], 1),
                      num(None if b["cpu_per_frame"] is None else 1000 * b["cpu_per_frame"],
                          1)])
    every = len(sw["motions"]) == len(res["rows"])
    which = f"all {len(sw['motions'])} motions above" if every else \
        f"{len(sw['motions'])} of the motions: " + ", ".join(sw["motions"])
    lines = [
        "", f"**Error against cost**: the default method at {', '.join(map(str, counts))} "
        f"particles per part (the {res['particles']} row is the default column above) on "
        f"{which}. MPJPE and the other errors are means over these motions; frames/s and "
        f"ms/frame are over all their frames, wall time in the worker processes "
        f"({res['jobs']} side by side, one Numba thread each; the whole `track_session` "
        "call, background model and initialisation included; anything else running on "
        "the machine slows them), *CPU ms/frame* the worker's processor time per frame "
        "(the plot's cost: other processes do not change it; Speed times the tracker "
        "alone on both cores):", "",
        md_table(["particles per part", *(f"MPJPE {g} ({n[g]})" for g in groups),
                  "root-rel. all", "angle all (deg)", "passes per frame", "frames/s",
                  "ms/frame", "CPU ms/frame"], table), ""]
    if res.get("plots", {}).get("cost"):
        lines += [f"![MPJPE against CPU time per frame, by particle count]"
                  f"({res['plots']['cost']})", ""]
    table = [[m, sw["sources"][m], *(num(by[p]["per_motion"][m]) for p in counts)]
             for m in sw["motions"]]
    lines += ["MPJPE per motion (mm) by particles per part:", "",
              md_table(["motion", "source", *map(str, counts)], table,
                       set(range(2, len(counts) + 2))), ""]
    lo, hi = by[counts[0]], by[counts[-1]]
    cost = "cpu_per_frame" if lo["cpu_per_frame"] and hi["cpu_per_frame"] else "s_per_frame"
    best = min(counts, key=lambda p: by[p]["means"]["all"]["mpjpe_mm"])
    lines.append(f"From {counts[0]} to {counts[-1]} particles per part the mean MPJPE goes "
                 f"from {num(lo['means']['all']['mpjpe_mm'])} to "
                 f"{num(hi['means']['all']['mpjpe_mm'])} mm at "
                 f"{hi[cost] / lo[cost]:.1f} times the "
                 f"{'CPU ' if cost == 'cpu_per_frame' else ''}time per frame; the lowest "
                 f"mean is at {best} ({num(by[best]['means']['all']['mpjpe_mm'])} mm).")
    return lines


def plots(res: dict, report) -> dict:
    """The error-against-cost PNG beside ``report``; {"cost": relative link} (empty when
    the sweep has no complete motion)."""
    from . import plots as P

    sw = sweep_summary(res["rows"], res["particles"])
    if not sw or not sw["by_count"]:
        return {}
    counts, by = sw["counts"], sw["by_count"]
    fig, ax = P.figure(7.5, 4.2)
    cpu = all(by[p]["cpu_per_frame"] for p in counts)  # robust to other processes
    x = [1000 * by[p]["cpu_per_frame" if cpu else "s_per_frame"] for p in counts]
    colours = {"built-in": P.BLUE, "BVH": P.ORANGE, "all": P.GREY}
    for g in by[counts[0]]["means"]:
        y = [by[p]["means"][g]["mpjpe_mm"] for p in counts]
        k = sum(1 for m in sw["motions"] if g == "all" or sw["sources"][m] == g)
        ax.plot(x, y, marker="o", color=colours.get(g, P.GREEN), label=f"mean, {g} ({k})",
                linestyle="--" if g == "all" else "-")
        if g == "all":
            for xi, yi, p in zip(x, y, counts):
                ax.annotate(f"{p}", (xi, yi), textcoords="offset points", xytext=(4, 4),
                            fontsize=8)
    ax.axhline(GOAL_MM, color=P.RED, linewidth=0.8, linestyle=":")
    ax.text(0.01, GOAL_MM, f" {GOAL_MM:.0f} mm goal", transform=ax.get_yaxis_transform(),
            fontsize=8, color=P.RED, va="bottom")
    ax.set_xscale("log")
    ax.set_xticks(x, [f"{v:.3g}" for v in x])  # the measured points, not powers of ten
    ax.set_xticks([], minor=True)
    P.style(ax, "MPJPE against cost, default method (points: particles per part)",
            f"{'CPU ' if cpu else ''}ms per frame (one thread, log scale)" if cpu else
            "ms per frame (worker wall time, log scale)", "MPJPE (mm)")
    ax.legend(fontsize=8, frameon=False)
    png = P.save(fig, P.plot_dir(report) / "accuracy-cost.png")
    return {"cost": P.link(report, png)}
