"""Accuracy: simulated sessions of every built-in motion and of every BVH clip beside the
project, tracked with the accelerometers (default method), without them, and with the
paper's method; errors against the simulator's ground truth."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .common import MOCAP, SimSpec, md_table, num

#: The three tracker configurations compared (TrackSettings keywords).
CONFIGS = {
    "default": {"method": "default", "use_accel": True},
    "no-accel": {"method": "default", "use_accel": False},
    "paper": {"method": "paper", "use_accel": True},
}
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


def track_task(path: str, config: str, particles: int, seed: int) -> dict:
    """Track one session with one configuration and evaluate it (runs in a worker)."""
    from taichitrack.evaluate import evaluate
    from taichitrack.filter.run import track_session
    from taichitrack.filter.settings import TrackSettings
    from taichitrack.session import Session

    settings = TrackSettings(particles=particles, seed=seed, **CONFIGS[config])
    with Session.open(path) as s:
        gt = s.ground_truth
        if gt is None:
            raise ValueError(f"{path} has no ground truth")
        t0 = time.perf_counter()
        res = track_session(s, settings, progress=False)
        wall = time.perf_counter() - t0
    n = res.states.shape[0]
    ev = evaluate(res.joints, gt["joints"][:n], res.states, gt["state"][:n])
    return {"frames": n, "wall_s": wall, "passes_per_frame": float(res.passes.mean()),
            **{k: float(ev[k]) for k in METRICS}}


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
    return out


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
        "`--method default` with the accelerometers, **no-accel** = `--no-accel`, "
        "**paper** = `--method paper`. Errors are over all frames against the simulator's "
        "ground truth; means are over motions (unweighted).")
    lines.append("")
    head = ["motion", "source", "frames", "default", "no-accel", "paper",
            "no-accel ÷ default", f"default ≤ {GOAL_MM:.0f} mm"]
    table = []
    for r in rows:
        d, na = r["runs"].get("default"), r["runs"].get("no-accel")
        good = isinstance(d, dict) and "error" not in d
        ratio = num(na["mpjpe_mm"] / d["mpjpe_mm"], 2) if good and isinstance(na, dict) \
            and "error" not in na else "–"
        frames = d["frames"] if good else "–"
        table.append([r["label"], r["source"], frames,
                      *(_cell(r["runs"].get(c), "mpjpe_mm") for c in CONFIGS), ratio,
                      ("yes" if d["mpjpe_mm"] <= GOAL_MM else "no") if good else "–"])
    for g, m in summ["means"].items():
        table.append([f"**mean, {g}** ({summ['n'][g]})", "", "",
                      *(f"**{num(m[c]['mpjpe_mm'])}**" for c in CONFIGS),
                      f"**{num(summ['ratio'][g], 2)}**",
                      "yes" if m["default"]["mpjpe_mm"] <= GOAL_MM else "no"])
    lines += ["MPJPE (mm, 15 joints, world frame):", "", md_table(head, table, {2, 3, 4, 5, 6}),
              ""]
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
    errors = [(r["label"], c, run["error"]) for r in rows for c, run in r["runs"].items()
              if isinstance(run, dict) and "error" in run]
    if r_err := [r for r in rows if r.get("sim_error")]:
        errors += [(r["label"], "simulate", r["sim_error"]) for r in r_err]
    if errors:
        lines += ["", "Failures:", ""]
        lines += [f"- {lab} ({what}): `{msg}`" for lab, what, msg in errors]
    sim = f"simulation {res['sim_s']:.0f} s" if res["sim_s"] else "sessions cached"
    lines += ["", f"Section time {res['wall_s']:.0f} s with {res['jobs']} worker process(es) "
              f"({sim}, tracking {res['track_s']:.0f} s of worker time, {res['frames']} frames "
              "tracked in all). Tracking speed is not measured here (workers run side by "
              "side); see Speed."]
    return "\n".join(lines)


def _most_passes() -> int:
    from taichitrack.filter.settings import TrackSettings

    return TrackSettings(**CONFIGS["default"]).n_passes


def _verdicts(summ) -> list[str]:
    means = summ["means"]
    if "all" not in means:
        return ["No motion was tracked in all three configurations: no verdict."]
    shown = [g for g in means if g != "all"] + (["all"] if len(means) > 2 else [])
    parts = [f"{g} {num(means[g]['default']['mpjpe_mm'])} mm "
             f"({'holds' if means[g]['default']['mpjpe_mm'] <= GOAL_MM else 'does not hold'})"
             for g in shown]
    n = summ["n"]["all"]
    fail = summ["goal_fail"]
    per = f"holds on {len(summ['goal_pass'])} of {n} motions" + \
        (f" (not on {', '.join(fail)})" if fail else "")
    out = [f"- **MPJPE ≤ {GOAL_MM:.0f} mm** (default method with accelerometers): mean over "
           + "; ".join(parts) + f"; per motion it {per}."]
    r = summ["ratio"]
    clearly = r["all"] >= CLEARLY_WORSE
    groups = ", ".join(f"{g} {r[g]:.2f}" for g in shown if g != "all")
    out.append(f"- **No accelerometers clearly worse?** {'Yes' if clearly else 'No'}: mean "
               f"MPJPE ratio no-accel ÷ default = {r['all']:.2f} ({groups}; criterion "
               f"≥ {CLEARLY_WORSE:.2f}); no-accel is worse on {summ['noaccel_worse']} of "
               f"{n} motions.")
    p = summ["paper_ratio"]
    out.append(f"- **Paper's method** vs default: mean MPJPE ratio paper ÷ default = "
               f"{p['all']:.2f} (" + ", ".join(f"{g} {p[g]:.2f}" for g in shown if g != "all")
               + ").")
    if summ["incomplete"]:
        out.append(f"- Left out of the means (a configuration failed): "
                   f"{', '.join(summ['incomplete'])}.")
    return out
