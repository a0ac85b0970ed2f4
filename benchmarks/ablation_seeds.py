"""The ablation's follow-up over tracker seeds: the changes one seed leaves undecided.

At one tracker seed a small change is luck as much as method: the ablation calls it
"within the noise". Removing a change needs more than that, and keeping one should rest on
more, so each change that does not clearly help on the suite (within the noise, or
hurting) nor under a condition of its own (``ablation.CONDITIONS``) is also taken out at
the accuracy section's further tracker seeds (``default#k``: its runs are the baselines
here). Over n seeds the mean of the suite's per-seed differences is judged against the
spread of a difference between two n-seed means: CLEAR_SD * sqrt(2) * sd / sqrt(n), sd
the suite mean's standard deviation over the seeds.
"""

from __future__ import annotations

import time

import numpy as np

from .ablation import BASELINE, BY_KEY, CLEAR_SD, _ok, _verdict, run_key, time_line, track
from .common import SimSpec, md_table, num


def undecided(summ: dict) -> list[str]:
    """The components of an ablation summary (``ablation.summarize``) that do not clearly
    help on the suite (within the noise, or hurting) and do not clearly help under a
    condition of their own: those one seed leaves to be kept or taken out."""
    shown = {r["key"] for r in summ.get("conditions", []) if r["verdict"] == "helps"}
    return [k for k, c in summ["components"].items()
            if c["verdict"] != "helps" and k not in shown]


def offsets(accuracy: dict | None) -> tuple[int, ...]:
    """The accuracy section's further tracker seeds (offsets k of its ``default#k`` runs)."""
    from .accuracy import seeds_summary

    sd = seeds_summary(accuracy["rows"]) if accuracy else None
    return tuple(sd["seeds"][1:]) if sd else ()


def measure(plan, specs: list[SimSpec], keys, seeds, run_tasks, log=print,
            known=None) -> dict:
    """Track ``specs`` with each component of ``keys`` taken out, and with the default
    method, at every further seed offset of ``seeds`` (run keys ``key#k``), but for the
    runs ``known`` gives (the accuracy section's ``default#k``, earlier runs at these
    sources: ``ablation.known_baselines``, ``ablation.earlier_runs``)."""
    t0 = time.perf_counter()
    names = [run_key(k, o) for o in seeds for k in (BASELINE, *keys)]
    done = track(plan, {s: list(names) for s in specs}, run_tasks, log, known,
                 name="ablation seeds")
    rows = [{"label": s.label, "source": s.source, "session": s.key(),
             "runs": {k: done["runs"].get((s, k), {"error": "not run"}) for k in names}}
            for s in specs]
    return {"components": list(keys), "offsets": list(seeds), "rows": rows,
            "reused": done["reused"], "reused_s": done["reused_s"],
            "wall_s": time.perf_counter() - t0, "track_s": done["track_s"],
            "frames": done["frames"]}


def summarize(res: dict, sd: float | None) -> dict:
    """Per component of the follow-up ``res["seeds"]`` (beside the ablation's rows at the
    plan's seed, offset 0): over the motions with every run at every seed, the suite's
    mean change without it at each seed, their mean, the seeds at which it is higher, and
    the verdict against the bar of a difference between two means over that many seeds."""
    fu = res["seeds"]
    seeds = [0, *fu["offsets"]]
    rows = {r["label"]: dict(r["runs"]) for r in res["rows"]}
    for r in fu["rows"]:
        rows.setdefault(r["label"], {}).update(r["runs"])
    bar = CLEAR_SD * np.sqrt(2.0) * sd / np.sqrt(len(seeds)) if sd else None
    out = {}
    for k in fu["components"]:
        names = [(run_key(BASELINE, o), run_key(k, o)) for o in seeds]
        full = [m for m, runs in rows.items() if all(_ok(runs.get(n)) for p in names for n in p)]
        deltas = [float(np.mean([rows[m][w]["mpjpe_mm"] - rows[m][b]["mpjpe_mm"]
                                 for m in full])) if full else None for b, w in names]
        mean = float(np.mean(deltas)) if full else None
        default = float(np.mean([rows[m][b]["mpjpe_mm"] for m in full for b, _ in names])) \
            if full else None
        out[k] = {"deltas_mm": deltas, "delta_mm": mean, "default_mm": default,
                  "without_mm": None if mean is None else default + mean,
                  "higher_at": sum(d > 0 for d in deltas) if full else 0,
                  "motions": len(full), "verdict": _verdict(mean, bar)}
    return {"seeds": seeds, "components": out, "bar_mm": bar, "sd_mm": sd}


def render(res: dict) -> list[str]:
    """The follow-up's paragraph and table (lines), or none without a follow-up."""
    fu = res.get("seeds")
    if not fu or not fu.get("components"):
        return []
    summ = fu["summary"]
    seeds = summ["seeds"]
    base = res["seed"]
    text = (f"**Over tracker seeds.** The changes that do not clearly help on the suite "
            f"nor under a condition of their own "
            f"({', '.join(fu['components'])}) are also taken out at the accuracy section's "
            f"further tracker seeds ({', '.join(str(base + o) for o in fu['offsets'])}; its "
            f"default runs there are the baselines), on the same sessions. *Δ over seeds*: "
            f"the mean of the suite's per-seed Δ")
    if summ["bar_mm"] is not None:
        text += (f"; a difference between two means over {len(seeds)} seeds has a standard "
                 f"deviation of √2 × {num(summ['sd_mm'], 2)} / √{len(seeds)} mm, so a "
                 f"change *helps* or *hurts* beyond ±{num(summ['bar_mm'], 1)} mm")
    table = []
    for k in fu["components"]:
        s = summ["components"][k]
        cells = ["–" if d is None else f"{d:+.2f}" for d in s["deltas_mm"]]
        verdict = s["verdict"] if s["verdict"] == "within the noise" else f"**{s['verdict']}**"
        table.append([BY_KEY[k].name, num(s["default_mm"], 2), num(s["without_mm"], 2),
                      *cells, "–" if s["delta_mm"] is None else f"{s['delta_mm']:+.2f}",
                      f"{s['higher_at']} of {len(seeds)}", verdict])
    head = ["change taken out", "default (mean over seeds)", "without it",
            *(f"Δ seed {base + o}" for o in seeds), "Δ over seeds", "higher at", "verdict"]
    lines = [text + " (MPJPE, mm, means over motions):", "",
             md_table(head, table, right=range(1, len(head) - 1)), ""]
    lines.append(time_line("Follow-up time", {**fu, "jobs": res["jobs"]}))
    return lines + [""]


def in_short(res: dict) -> str:
    """The follow-up's verdicts for the ablation's "In short" ("" without one)."""
    fu = res.get("seeds")
    if not fu or not fu.get("components"):
        return ""
    summ = fu["summary"]
    seeds = ", ".join(str(res["seed"] + o) for o in summ["seeds"])

    def delta(k):
        d = summ["components"][k]["delta_mm"]
        return "–" if d is None else f"{d:+.2f}"

    return f"; over tracker seeds {seeds}: " + ", ".join(
        f"{k} {summ['components'][k]['verdict']} ({delta(k)} mm)" for k in fu["components"])
