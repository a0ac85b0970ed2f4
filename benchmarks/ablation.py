"""Ablation: taichitrack's method with one of its changes to the paper's method taken out at
a time (that one back to the paper's choice, every other kept), on the accuracy section's
sessions: what each change adds now, with all the others in place. The method was built
one change at a time, each kept when it measured better then (docs/method.md); changes
interact, and this shows, in one run, whether each still pays."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .accuracy import SEED_SEP, seeds_summary, track_task
from .cache import CACHED, kept
from .common import SimSpec, md_table, num


@dataclass(frozen=True)
class Component:
    """One of taichitrack's changes: ``off`` are the TrackSettings changes that take it
    out ((field, value) pairs; the value FILE_RADIUS stands for the session's subject
    file's foot radius)."""

    key: str
    name: str
    paper: str
    off: tuple


#: stands for the session's subject file's foot radius (``Component.off``)
FILE_RADIUS = "file"

COMPONENTS = (
    Component("refine", "refinement of the poorly fit windows", "none",
              (("refine", "off"),)),
    Component("smoothing", "batch smoothing (sigma 2 frames)", "none",
              (("smooth_frames", 0.0),)),
    Component("mean", "weighted-mean estimate", "the MAP particle (eq 18)",
              (("estimate", "map"),)),
    Component("coverage", "coverage term (silhouette left unexplained)", "eq 16 alone",
              (("coverage", False),)),
    Component("lookahead", "look-ahead (the limbs carried in the torso's stage, the lower "
              "segments in the upper's)", "each part alone", (("lookahead", False),)),
    Component("extent", "the head's and the feet's edges", "none", (("extent", False),)),
    Component("stance", "stance prior (the lower foot on the floor)", "none",
              (("stance", False),)),
    Component("censor", "the image's border censors the silhouette", "the border ends it",
              (("censor_border", False),)),
    Component("passes", "further passes over a poorly fit frame (at most 5)", "one pass",
              (("passes", 1),)),
    Component("mirror", "mirrored headings (10 % of the torso's hypotheses a pass)",
              "none", (("mirror_share", 0.0),)),
    Component("mirror-cost", "a mirror jump's cost (3.5 nats)", "free jumps",
              (("mirror_cost", 0.0),)),
    Component("drift", "the torso's drift (0.7 of the last frame's motion)",
              "a random walk", (("torso_drift", 0.0),)),
    Component("gravity", "gravity-only accelerometer term (eq 15)",
              "with the body-motion term (eq 14)", (("accel_dynamics", True),)),
    Component("robust-accel", "sigma_accel grown with | |f| - g |", "a fixed sigma",
              (("accel_robust", 0.0),)),
    Component("mounting", "the sensors' tilts from the reference hold", "the nominal "
              "mounting", (("mount_calibration", False),)),
    Component("shadow", "the shadow threshold chosen per session", "0.55 (the background "
              "model's)", (("shadow_threshold", 0.55),)),
    Component("feet", "the feet's radius fitted at the start", "the subject file's",
              (("foot_radius_m", FILE_RADIUS),)),
)
BY_KEY = {c.key: c for c in COMPONENTS}
#: the condition (a robustness Variant key) each of these changes was made for, where the
#: suite's sessions do not show it: the change is also taken out there, on the robustness
#: section's base motions (the suite's subject faces the camera, its sensors sit as the
#: tracker assumes, the default scene's shadow keeps the fixed threshold, and only the
#: CMU walk leaves the image)
CONDITIONS = {"mounting": "mount-10", "shadow": "shadow-x2", "feet": "yaw-30",
              "mirror": "yaw-30", "mirror-cost": "yaw-30", "censor": "edge-100"}
QUICK_COMPONENTS = ("coverage", "passes")
BASELINE = "default"
#: "Clearly": a change in the suite's mean MPJPE beyond this many standard deviations of a
#: difference between two runs (sqrt(2) times the suite mean's sd over tracker seeds)
CLEAR_SD = 2.0
METRICS = ("mpjpe_mm", "root_relative_mpjpe_mm", "angle_error_deg")


def selection(quick: bool) -> tuple[str, ...]:
    return QUICK_COMPONENTS if quick else tuple(BY_KEY)


def ablation_task(path: str, particles: int, seed: int, key: str) -> dict:
    """``track_task`` of the default method with component ``key`` taken out (BASELINE:
    none), in a worker."""
    changes = {}
    if key != BASELINE:
        changes = dict(BY_KEY[key].off)
        if changes.get("foot_radius_m") == FILE_RADIUS:
            from taichitrack.session import Session

            with Session.open(path) as s:
                changes["foot_radius_m"] = float(s.subject.shape.foot_radius)
    return track_task(path, "default", particles, seed, changes)


def run_key(key: str, offset: int = 0) -> str:
    """A run's key in a row's runs: the component (or BASELINE) at the plan's tracker seed,
    ``key#k`` at the seed ``k`` further (the accuracy section's ``default#k``)."""
    return key if offset == 0 else f"{key}{SEED_SEP}{offset}"


def _parse(key: str) -> tuple[str, int]:
    name, _, k = key.partition(SEED_SEP)
    return name, int(k or 0)


def definition(key: str) -> str:
    """What a run of component ``key`` (or BASELINE) tracks with: the default configuration
    and the component's changes, as text (kept with the results: an earlier run is reused
    only where its definition is the same)."""
    from .accuracy import CONFIGS

    return repr((sorted(CONFIGS["default"].items()), () if key == BASELINE else
                 BY_KEY[key].off))


def condition_specs(plan) -> dict:
    """{robustness Variant key: its sessions of the base motions} for the CONDITIONS of the
    components of ``plan.ablation``."""
    from . import robustness

    variants = dict.fromkeys(CONDITIONS[k] for k in plan.ablation if k in CONDITIONS)
    return {v: [robustness.spec_of(robustness.BY_KEY[v], m, plan.seed)
                for m in robustness.BASE_MOTIONS] for v in variants}


def _same(plan, res) -> bool:
    return bool(res) and res.get("particles") == plan.particles and \
        res.get("seed") == plan.seed


def known_baselines(plan, specs: list[SimSpec], accuracy: dict | None,
                    robust: dict | None) -> dict:
    """{(SimSpec, run key): run} of the default method that the accuracy section (on
    ``specs``: at the plan's seed and at its further seeds, ``default#k``) and the
    robustness section (on the CONDITIONS' sessions) already tracked at the plan's
    particles and seed, on the same sessions (``SimSpec.key``): their results (at these
    sources, or None), so that the ablation does not track them again. The same function
    tracked them (``track_task``)."""
    from . import robustness

    out = {}
    if _same(plan, accuracy):
        rows = {r["label"]: r for r in accuracy["rows"]}
        for s in specs:
            row = rows.get(s.label, {})
            if row.get("session") == s.key():
                out.update({(s, k): r for k, r in row["runs"].items()
                            if _parse(k)[0] == BASELINE and _ok(r)})
    if _same(plan, robust):
        rows = {r["key"]: r for r in robust["rows"]}
        for v, cspecs in condition_specs(plan).items():
            if v in rows and not robustness.BY_KEY[v].track:
                row = rows[v]
                out.update({(s, BASELINE): row["runs"][s.label] for s in cspecs
                            if _ok(row["runs"].get(s.label))
                            and row.get("sessions", {}).get(s.label) == s.key()})
    return out


def earlier_runs(plan, specs: list[SimSpec], earlier: dict | None) -> dict:
    """{(SimSpec, run key): run} of an earlier ablation result at these sources (or None)
    with the plan's particles and seed: its suite rows on ``specs``, its condition sessions
    and its runs over further seeds (``seeds``), errors left out, each on the same session
    (``SimSpec.key``: its motion, options, length, seed and the simulator's source) and
    component definition as now. The same sources track the same numbers, bit for bit:
    ``--only ablation`` tracks only what is missing."""
    if not _same(plan, earlier):
        return {}
    defs = earlier.get("definitions", {})

    def same(k, run):
        name = _parse(k)[0]
        return _ok(run) and (name == BASELINE or name in BY_KEY) and \
            defs.get(name) == definition(name)

    by_key = {s.key(): s for s in specs}
    for cspecs in condition_specs(plan).values():
        by_key.update({s.key(): s for s in cspecs})
    found = [(r.get("session"), r["runs"]) for r in earlier.get("rows", []) +
             (earlier.get("seeds") or {}).get("rows", [])]
    found += [(c.get("sessions", {}).get(label), runs) for c in earlier.get("conditions", [])
              for label, runs in c["runs"].items()]
    return {(by_key[session], k): v for session, runs in found if session in by_key
            for k, v in runs.items() if same(k, v)}


def track(plan, tasks: dict, run_tasks, log=print, known=None, name="ablation") -> dict:
    """Track ``tasks`` {SimSpec: [run key]} (simulating the sessions not cached) in
    ``run_tasks`` (benchmarks/run.py's pool), but for the runs ``known`` {(SimSpec, run
    key): run} gives. Returns {"runs": {(SimSpec, run key): run or {"error"}}, "reused":
    the known runs used, "track_s", "frames": the tracked runs' worker time and frames}."""
    from .common import simulate_spec

    runs = {(s, k): r for (s, k), r in (known or {}).items() if k in tasks.get(s, ())}
    reused = set(runs)
    todo = {s: [k for k in ks if (s, k) not in runs] for s, ks in tasks.items()}

    def jobs(spec):
        return [(("track", spec, k), ablation_task,
                 (str(spec.path), plan.particles, plan.seed + _parse(k)[1], _parse(k)[0]))
                for k in todo[spec]]

    def on_done(tag, out):
        kind, spec, key = tag
        if isinstance(out, Exception):
            err = {"error": f"{type(out).__name__}: {out}"}
            log(f"[{name}] {spec.stem} {key}: FAILED {err['error']}")
            if kind == "sim":
                runs.update({(spec, k): err for k in todo[spec]})
            else:
                runs[spec, key] = err
            return []
        if kind == "sim":
            return jobs(spec)
        runs[spec, key] = out
        log(f"[{name}] {spec.stem:<40s} {key:<14s} MPJPE {out['mpjpe_mm']:6.1f} mm "
            f"({out['frames']} frames, {out['wall_s']:.1f} s{kept(out)})")
        return []

    first = [(("sim", s, None), simulate_spec, (s, s.path)) for s in tasks
             if todo[s] and not s.path.is_file()]
    first += [j for s in tasks if s.path.is_file() for j in jobs(s)]
    log(f"[{name}] {len(tasks)} sessions, {sum(map(len, tasks.values()))} runs, "
        f"{plan.jobs} worker(s); {len(reused)} runs taken from earlier sections at these "
        "sources")
    run_tasks(plan.jobs, first, on_done)
    reused |= {t for t, r in runs.items() if r.get(CACHED)}  # kept by benchmarks/cache.py
    ok = [r for tag, r in runs.items() if "error" not in r and tag not in reused]
    return {"runs": runs, "reused": len(reused), "track_s": sum(r["wall_s"] for r in ok),
            "frames": sum(r["frames"] for r in ok),
            "reused_s": sum(runs[t].get("wall_s", 0.0) for t in reused)}


def time_line(what: str, res: dict) -> str:
    """``what`` took res["wall_s"]: the runs tracked here and those taken from other
    sections and earlier runs (with the worker time they took then)."""
    text = (f"{what} {res['wall_s']:.0f} s with {res['jobs']} worker process(es): "
            f"{res['track_s']:.0f} s of worker time tracking {res['frames']} frames")
    if res.get("reused"):
        text += (f"; {res['reused']} runs ({res.get('reused_s', 0.0):.0f} s of worker time "
                 "when they were tracked) taken from the accuracy and robustness sections "
                 "and earlier runs at these sources")
    return text + "."


def measure(plan, specs: list[SimSpec], run_tasks, log=print, known=None) -> dict:
    """Track every session of ``specs`` (the accuracy section's; simulated here when not
    cached) with the default method and with each of ``plan.ablation`` taken out, and the
    robustness section's sessions of each component's condition (CONDITIONS) with the
    default and without the component, in ``run_tasks`` (benchmarks/run.py's pool);
    ``known``: {(SimSpec, run key): run} already tracked (:func:`known_baselines`,
    :func:`earlier_runs`). Returns the rows for :func:`render`."""
    t0 = time.perf_counter()
    keys = (BASELINE, *plan.ablation)
    tasks = {s: list(keys) for s in specs}
    conditions = condition_specs(plan)
    for v, cspecs in conditions.items():
        for s in cspecs:
            tasks.setdefault(s, [BASELINE])
            tasks[s] += [k for k in plan.ablation if CONDITIONS.get(k) == v]
    done = track(plan, tasks, run_tasks, log, known)
    runs = done["runs"]

    def outcome(s, k):
        return runs.get((s, k), {"error": "not run"})

    rows = [{"label": s.label, "source": s.source, "session": s.key(),
             "runs": {k: outcome(s, k) for k in keys}} for s in specs]
    cond = [{"variant": v, "sessions": {s.label: s.key() for s in cspecs},
             "runs": {s.label: {k: outcome(s, k) for k in tasks[s]} for s in cspecs}}
            for v, cspecs in conditions.items()]
    return {"rows": rows, "conditions": cond, "components": list(plan.ablation),
            "definitions": {k: definition(k) for k in keys},
            "particles": plan.particles, "seed": plan.seed, "jobs": plan.jobs,
            "reused": done["reused"], "reused_s": done["reused_s"],
            "wall_s": time.perf_counter() - t0, "track_s": done["track_s"],
            "frames": done["frames"]}


def seed_sd(accuracy: dict | None) -> float | None:
    """The standard deviation over tracker seeds of the suite's mean MPJPE (all motions),
    from an accuracy section's result, or None (no section, or no further seeds)."""
    sd = seeds_summary(accuracy["rows"]) if accuracy else None
    if not sd or len(sd["seeds"]) < 2 or "all" not in sd["group_by_seed"]:
        return None
    return float(np.std(sd["group_by_seed"]["all"], ddof=1))


def _ok(run) -> bool:
    return isinstance(run, dict) and "error" not in run


def _verdict(delta, bar) -> str:
    if delta is None:
        return "–"
    if bar is None:
        return "helps" if delta > 0 else "hurts" if delta < 0 else "within the noise"
    return "helps" if delta > bar else "hurts" if delta < -bar else "within the noise"


def summarize(res: dict, sd: float | None, condition_sd: float | None = None) -> dict:
    """Per component, over the motions every setting tracked: the means per group (built-in,
    BVH, all), the suite's mean's change against the default (positive: worse without the
    change), the motions worse without it, and a verdict: "helps" or "hurts" when the
    change is beyond CLEAR_SD standard deviations of a difference (with ``sd``, the suite
    mean's sd over seeds), else "within the noise" (no sd: by the sign alone)."""
    keys = (BASELINE, *res["components"])
    full = [r for r in res["rows"] if all(_ok(r["runs"].get(k)) for k in keys)]
    groups = {"built-in": [r for r in full if r["source"] == "built-in"],
              "BVH": [r for r in full if r["source"] == "BVH"], "all": full}
    means = {k: {g: {m: (float(np.mean([r["runs"][k][m] for r in rs])) if rs else None)
                     for m in METRICS} for g, rs in groups.items()} for k in keys}
    bar = CLEAR_SD * np.sqrt(2.0) * sd if sd else None
    out = {}
    base = means[BASELINE]["all"]["mpjpe_mm"]
    for k in res["components"]:
        mean = means[k]["all"]["mpjpe_mm"]
        delta = None if mean is None or base is None else mean - base
        worse = sum(r["runs"][k]["mpjpe_mm"] > r["runs"][BASELINE]["mpjpe_mm"] for r in full)
        out[k] = {"delta_mm": delta, "worse_on": worse, "verdict": _verdict(delta, bar)}
    cbar = CLEAR_SD * np.sqrt(2.0) * condition_sd if condition_sd else None
    cond = []
    for c in res.get("conditions", []):
        for k in (k for k in res["components"] if CONDITIONS.get(k) == c["variant"]):
            ms = [m for m, r in c["runs"].items() if _ok(r.get(BASELINE)) and _ok(r.get(k))]
            d0 = float(np.mean([c["runs"][m][BASELINE]["mpjpe_mm"] for m in ms])) if ms \
                else None
            d1 = float(np.mean([c["runs"][m][k]["mpjpe_mm"] for m in ms])) if ms else None
            delta = None if d1 is None else d1 - d0
            cond.append({"key": k, "variant": c["variant"], "motions": ms, "default_mm": d0,
                         "without_mm": d1, "delta_mm": delta, "verdict": _verdict(delta, cbar),
                         "worse_on": sum(c["runs"][m][k]["mpjpe_mm"]
                                         > c["runs"][m][BASELINE]["mpjpe_mm"] for m in ms)})
    return {"means": means, "components": out, "motions": [r["label"] for r in full],
            "sd_mm": sd, "bar_mm": bar, "conditions": cond, "condition_sd_mm": condition_sd,
            "condition_bar_mm": cbar}


def render(res: dict) -> str:
    summ = res["summary"]
    means, comps, motions = summ["means"], summ["components"], summ["motions"]
    n = len(motions)
    lines = [
        f"The accuracy section's sessions ({n} motions, seed {res['seed']}), tracked with "
        f"the default method ({res['particles']} particles per part, tracker seed "
        f"{res['seed']}) and again with one of taichitrack's changes to the paper's method "
        "taken out at a time, that one back to the paper's choice (*paper*) and every other "
        "kept. *Δ all*: the suite's mean MPJPE without the change less the default's "
        "(positive: the change helps); *worse on*: the motions whose MPJPE is higher "
        "without it.", ""]
    if summ["bar_mm"] is not None:
        lines += [f"One seed's run is luck as much as method: over tracker seeds the suite's "
                  f"mean MPJPE has a standard deviation of {num(summ['sd_mm'], 2)} mm (the "
                  f"accuracy section's tracker seeds), so a difference between two runs has "
                  f"one of {num(np.sqrt(2.0) * summ['sd_mm'], 2)} mm; a change *helps* or "
                  f"*hurts* when its Δ is beyond {CLEAR_SD:g} of those "
                  f"(±{num(summ['bar_mm'], 1)} mm), else it is *within the noise*.", ""]
    else:
        lines += ["No accuracy section at these sources gave the seeds' spread: the "
                  "verdicts go by the sign of Δ alone.", ""]
    if res.get("plot"):
        lines += [f"![Change in the suite's mean MPJPE with each change taken out]"
                  f"({res['plot']})", ""]

    def cells(k):
        return [num(means[k][g]["mpjpe_mm"]) for g in ("built-in", "BVH", "all")]

    table = [["none (the default method)", "–", *cells(BASELINE), "–", "–", "–"]]
    for k in res["components"]:
        c, s = BY_KEY[k], comps[k]
        d = s["delta_mm"]
        table.append([c.name, c.paper, *cells(k), "–" if d is None else f"{d:+.1f}",
                      f"{s['worse_on']} of {n}", f"**{s['verdict']}**"
                      if s["verdict"] != "within the noise" else s["verdict"]])
    lines += ["MPJPE (mm, means over motions):", "",
              md_table(["change taken out", "paper", "built-in", "BVH", "all", "Δ all",
                        "worse on", "verdict"], table, right=range(2, 7)), ""]
    from . import ablation_seeds

    lines += [_in_short(res, summ, n), ""]
    lines += _condition_lines(summ)
    lines += ablation_seeds.render(res)
    per = [[r["label"], *(num(r["runs"][k]["mpjpe_mm"]) if _ok(r["runs"].get(k)) else "–"
                          for k in (BASELINE, *res["components"]))] for r in res["rows"]]
    lines += ["Per motion, MPJPE (mm) with each change taken out:", "",
              md_table(["motion", "default", *res["components"]], per,
                       right=range(1, 2 + len(res["components"]))), ""]
    lines.append(time_line("Section time", res))
    return "\n".join(lines)


def _in_short(res: dict, summ: dict, n: int) -> str:
    """One paragraph: how many changes clearly help on the suite, the others by key with
    their Δ, and the verdicts under the conditions (CONDITIONS)."""
    comps = summ["components"]
    keys = [k for k in res["components"] if comps[k]["delta_mm"] is not None]
    text = (f"**In short**: on the suite {sum(comps[k]['verdict'] == 'helps' for k in keys)}"
            f" of {len(res['components'])} changes clearly help")
    for verdict in ("hurts", "within the noise"):
        some = [f"{k} {comps[k]['delta_mm']:+.1f} mm (worse on {comps[k]['worse_on']} of {n}"
                " without it)" for k in keys if comps[k]["verdict"] == verdict]
        if some:
            text += f"; {len(some)} {verdict}: " + ", ".join(some)
    cond = [r for r in summ.get("conditions") or [] if r["delta_mm"] is not None]
    if cond:
        text += "; under the conditions they were made for: " + ", ".join(
            f"{r['key']} {r['verdict']} ({r['delta_mm']:+.1f} mm)" for r in cond)
    from . import ablation_seeds

    return text + ablation_seeds.in_short(res) + "."


def _condition_lines(summ: dict) -> list[str]:
    """The table of the changes taken out under the conditions they were made for."""
    from . import robustness

    rows = summ.get("conditions") or []
    if not rows:
        return []
    motions = sorted({m for r in rows for m in r["motions"]})
    text = ("Some changes were made for conditions the suite does not have (its subject faces "
            "the camera, its sensors sit as the tracker assumes, the default scene's shadow "
            "keeps the fixed threshold, and only the CMU walk leaves the image); they are "
            "also taken out under those, on the "
            f"robustness section's sessions of {', '.join(motions)} (MPJPE, mm, means over "
            "them)")
    if summ["condition_bar_mm"] is not None:
        text += (f"; there the baseline's mean has a standard deviation of "
                 f"{num(summ['condition_sd_mm'], 2)} mm over seeds (the robustness section's), "
                 f"so a change *helps* or *hurts* beyond ±{num(summ['condition_bar_mm'], 1)} mm")
    table = [[BY_KEY[r["key"]].name, robustness.BY_KEY[r["variant"]].label,
              num(r["default_mm"]), num(r["without_mm"]),
              "–" if r["delta_mm"] is None else f"{r['delta_mm']:+.1f}",
              f"{r['worse_on']} of {len(r['motions'])}",
              f"**{r['verdict']}**" if r["verdict"] in ("helps", "hurts") else r["verdict"]]
             for r in rows]
    return [text + ":", "", md_table(["change taken out", "condition", "default",
                                      "without it", "Δ", "worse on", "verdict"], table,
                                     right=range(2, 6)), ""]


def plot(res: dict, path):
    """Bars: Δ of the suite's mean MPJPE with each change taken out (blue: helps, red:
    hurts, grey: within the noise), the noise band in grey. Bars past the top of the axis
    (a change without which the track is lost) carry their value."""
    from . import plots

    summ = res["summary"]
    keys = [k for k in res["components"] if summ["components"][k]["delta_mm"] is not None]
    fig, ax = plots.figure(max(6.0, 0.45 * len(keys) + 2.0), 4.2)
    x = np.arange(len(keys))
    vals = [summ["components"][k]["delta_mm"] for k in keys]
    band = summ["bar_mm"] or 0.0
    top = max(5.0, 4.0 * band, min(max(vals, default=0.0) * 1.1, 25.0))
    bottom = min(-2.0 * band - 1.0, min(vals, default=0.0) * 1.1)
    colour = {"helps": plots.BLUE, "hurts": plots.RED}
    ax.bar(x, np.minimum(vals, top), width=0.7, zorder=2,
           color=[colour.get(summ["components"][k]["verdict"], plots.GREY) for k in keys])
    for i, v in enumerate(vals):
        if v > top:
            ax.text(i, top * 0.97, f"+{v:.0f}", ha="center", va="top", fontsize=7,
                    color="white", rotation=90, zorder=4)
    fu = (res.get("seeds") or {}).get("summary")
    if fu:  # the follow-up's mean over seeds, where it ran
        more = [(i, fu["components"][k]["delta_mm"]) for i, k in enumerate(keys)
                if fu["components"].get(k, {}).get("delta_mm") is not None]
        if more:
            seeds = ", ".join(str(res["seed"] + o) for o in fu["seeds"])
            ax.plot([i for i, _ in more], [d for _, d in more], "D", color="black", ms=4,
                    zorder=3, label=f"mean over seeds {seeds}")
            if fu["bar_mm"]:
                for y in (-fu["bar_mm"], fu["bar_mm"]):
                    ax.axhline(y, color="black", lw=0.6, ls="--", zorder=1,
                               label=None if y < 0 else "the noise over seeds")
    if band:
        ax.axhspan(-band, band, color=plots.GREY, alpha=0.2, lw=0, zorder=1,
                   label="the noise at one seed")
    if band or fu:
        ax.legend(fontsize=8, frameon=False, loc="upper right")
    ax.axhline(0.0, color="black", lw=0.8, zorder=1)
    ax.set_xticks(x, keys, rotation=60, ha="right", fontsize=8)
    ax.set_ylim(bottom, top)
    plots.style(ax, ylabel="Δ mean MPJPE without it (mm)")
    ax.set_title(f"Ablation: the suite's mean MPJPE with one change out, less the "
                 f"default's {num(summ['means'][BASELINE]['all']['mpjpe_mm'])} mm",
                 fontsize=9, loc="left")
    return plots.save(fig, path)

