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

from .ablation import (
    BASELINE,
    BY_KEY,
    CLEAR_SD,
    CONDITIONS,
    _ok,
    _verdict,
    condition_specs,
    run_key,
    time_line,
    track,
)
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
    tasks = {s: list(names) for s in specs}
    # and the components with a condition of their own on its sessions (CONDITIONS)
    cspecs = condition_specs(plan)
    conds = {k: CONDITIONS[k] for k in keys if CONDITIONS.get(k) in cspecs}
    cnames = {k: [run_key(n, o) for o in seeds for n in (BASELINE, k)] for k in conds}
    for k, v in conds.items():
        for s in cspecs[v]:
            tasks.setdefault(s, [])
            tasks[s] += [n for n in cnames[k] if n not in tasks[s]]
    done = track(plan, tasks, run_tasks, log, known, name="ablation seeds")

    def outcome(s, k):
        return done["runs"].get((s, k), {"error": "not run"})

    rows = [{"label": s.label, "source": s.source, "session": s.key(),
             "runs": {k: outcome(s, k) for k in names}} for s in specs]
    cond = [{"key": k, "variant": v, "sessions": {s.label: s.key() for s in cspecs[v]},
             "runs": {s.label: {n: outcome(s, n) for n in cnames[k]} for s in cspecs[v]}}
            for k, v in conds.items()]
    return {"components": list(keys), "offsets": list(seeds), "rows": rows,
            "conditions": cond, "reused": done["reused"], "reused_s": done["reused_s"],
            "wall_s": time.perf_counter() - t0, "track_s": done["track_s"],
            "frames": done["frames"]}


def _over_seeds(rows: dict, k: str, seeds, bar) -> dict:
    """Component ``k`` over ``rows`` {motion: {run key: run}} at the seed offsets ``seeds``:
    over the motions with every run at every seed, the mean change without it at each
    seed, their mean, the seeds at which it is higher, and the verdict against ``bar``."""
    names = [(run_key(BASELINE, o), run_key(k, o)) for o in seeds]
    full = [m for m, runs in rows.items() if all(_ok(runs.get(n)) for p in names for n in p)]
    deltas = [float(np.mean([rows[m][w]["mpjpe_mm"] - rows[m][b]["mpjpe_mm"]
                             for m in full])) if full else None for b, w in names]
    mean = float(np.mean(deltas)) if full else None
    default = float(np.mean([rows[m][b]["mpjpe_mm"] for m in full for b, _ in names])) \
        if full else None
    return {"deltas_mm": deltas, "delta_mm": mean, "default_mm": default,
            "without_mm": None if mean is None else default + mean,
            "higher_at": sum(d > 0 for d in deltas) if full else 0,
            "motions": len(full), "verdict": _verdict(mean, bar)}


def summarize(res: dict, sd: float | None, condition_sd: float | None = None) -> dict:
    """Per component of the follow-up ``res["seeds"]`` (beside the ablation's rows at the
    plan's seed, offset 0), on the suite (``_over_seeds``, judged against the bar of a
    difference between two means over that many seeds, from ``sd``) and, for those with
    a condition of their own, on its sessions (against the bar from ``condition_sd``, the
    robustness section's spread)."""
    fu = res["seeds"]
    seeds = [0, *fu["offsets"]]
    rows = {r["label"]: dict(r["runs"]) for r in res["rows"]}
    for r in fu["rows"]:
        rows.setdefault(r["label"], {}).update(r["runs"])
    root_n = np.sqrt(len(seeds))
    bar = CLEAR_SD * np.sqrt(2.0) * sd / root_n if sd else None
    out = {k: _over_seeds(rows, k, seeds, bar) for k in fu["components"]}
    cbar = CLEAR_SD * np.sqrt(2.0) * condition_sd / root_n if condition_sd else None
    first = {c["variant"]: c["runs"] for c in res.get("conditions", [])}
    cond = {}
    for c in fu.get("conditions", []):
        crows = {m: {**first.get(c["variant"], {}).get(m, {}), **runs}
                 for m, runs in c["runs"].items()}
        cond[c["key"]] = {"variant": c["variant"],
                          **_over_seeds(crows, c["key"], seeds, cbar)}
    return {"seeds": seeds, "components": out, "bar_mm": bar, "sd_mm": sd,
            "conditions": cond, "condition_bar_mm": cbar, "condition_sd_mm": condition_sd}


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
    table = [[BY_KEY[k].name, *_cells(summ["components"][k], len(seeds))]
             for k in fu["components"]]
    head = ["change taken out", *_heads(base, seeds)]
    lines = [text + " (MPJPE, mm, means over motions):", "",
             md_table(head, table, right=range(1, len(head) - 1)), ""]
    lines += _condition_lines(summ, base)
    lines.append(time_line("Follow-up time", {**fu, "jobs": res["jobs"]}))
    return lines + [""]


def _signed(d) -> str:
    return "–" if d is None else f"{d:+.2f}"


def _cells(c: dict, n_seeds: int) -> list[str]:
    """A table row's cells of one ``_over_seeds`` result, after the row's labels."""
    verdict = c["verdict"] if c["verdict"] == "within the noise" else f"**{c['verdict']}**"
    return [num(c["default_mm"], 2), num(c["without_mm"], 2), *map(_signed, c["deltas_mm"]),
            _signed(c["delta_mm"]), f"{c['higher_at']} of {n_seeds}", verdict]


def _heads(base: int, seeds) -> list[str]:
    return ["default (mean over seeds)", "without it", *(f"Δ seed {base + o}" for o in seeds),
            "Δ over seeds", "higher at", "verdict"]


def _condition_lines(summ: dict, base: int) -> list[str]:
    """The follow-up's table under the components' own conditions (lines), or none."""
    from . import robustness

    cond = summ.get("conditions") or {}
    if not cond:
        return []
    seeds = summ["seeds"]
    text = ("Those with a condition of their own are taken out under it at the same seeds "
            "too (the robustness section's sessions of it; the default's runs at those "
            "seeds tracked here)")
    if summ.get("condition_bar_mm") is not None:
        text += (f"; from the baseline's spread over seeds there "
                 f"({num(summ['condition_sd_mm'], 2)} mm), a change *helps* or *hurts* "
                 f"beyond ±{num(summ['condition_bar_mm'], 1)} mm")
    table = [[BY_KEY[k].name, robustness.BY_KEY[c["variant"]].label, *_cells(c, len(seeds))]
             for k, c in cond.items()]
    head = ["change taken out", "condition", *_heads(base, seeds)]
    return [text + " (MPJPE, mm, means over the condition's motions):", "",
            md_table(head, table, right=range(2, len(head) - 1)), ""]


def in_short(res: dict) -> str:
    """The follow-up's verdicts for the ablation's "In short" ("" without one)."""
    fu = res.get("seeds")
    if not fu or not fu.get("components"):
        return ""
    summ = fu["summary"]
    seeds = ", ".join(str(res["seed"] + o) for o in summ["seeds"])

    def said(found: dict) -> str:
        return ", ".join(f"{k} {c['verdict']} ({_signed(c['delta_mm'])} mm)"
                         for k, c in found.items())

    text = f"; over tracker seeds {seeds}: " + said(
        {k: summ["components"][k] for k in fu["components"]})
    if summ.get("conditions"):
        text += "; under their conditions over those seeds: " + said(summ["conditions"])
    return text
