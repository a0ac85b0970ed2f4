"""Each body part's filter: the speed section's stage times split over the nine filters.

The four limbs' filters of a stage run side by side, one batch of 4 x N hypotheses through
each kernel (filter.tracker), so the tracker's own timers see a stage, not a filter. Here
the kernel calls recorded by benchmarks.kernels (frames of the speed session, each call
with the stage it ran in) are shared out over the limbs: a call made for one limb (its
shapes, its claimable cells, the reflection of its particles into its limits) goes to that
limb; a batched call's time in the tracker goes to the limbs in the proportion of the same
kernel's time on each limb's slice of the batch (timed here, serially, on copies); the
rest of a stage (its NumPy and Python work on the whole batch, the calls for the stage's
estimate) is split evenly. The torso's stage is the torso's filter.
"""

from __future__ import annotations

import numpy as np

from .common import md_table, num

#: the filters of each limb stage, limb 0-3 (filter.tracker: arms, then legs; left first)
LIMB_PARTS = {"upper arms and thighs": ("left upper arm", "right upper arm", "left thigh",
                                        "right thigh"),
              "forearms and shanks": ("left forearm", "right forearm", "left shank",
                                      "right shank")}
#: batched kernels whose arguments at these positions lead with the limb axis (4, ...)
BY_LIMB = {"_upper_frames_limbs": (2, 4, 5, 6, 7, 8),
           "_lower_frames_limbs": (0, 3, 4, 5, 6, 7, 8, 9),
           "_carry_lower": (0, 1, 2, 3, 4, 5),
           "_accel_loglik_limbs": (0, 1, 2, 13),
           "_systematic_resample_groups": (0, 1, 2)}
#: kernels called once per limb, in limb order, in a limb stage
IN_ORDER = ("_reflect_into", "_claimable_cells")
SPAN = ("_span_score", "_span_score_threads")


def _limb_args(name, args, k):
    """The arguments of the batched call restricted to limb k (serial kernel's list)."""
    from .kernels import _span_subset

    if name in SPAN:
        n = args[2].shape[1] // 4
        return _span_subset(args, np.arange(k * n, (k + 1) * n), name.endswith("_threads"))
    out = list(args)
    for i in BY_LIMB[name]:
        out[i] = np.ascontiguousarray(args[i][k:k + 1])
    return tuple(out)


def _batched(name, args) -> bool:
    if name in SPAN:
        return args[2].shape[1] % 4 == 0 and args[2].shape[1] >= 4
    return name in BY_LIMB and args[BY_LIMB[name][0]].shape[0] == 4


def _shares(name, args) -> np.ndarray:
    """(4,) each limb's share of a batched call: its slice's least time, serially."""
    from .kernels import _best, kernel

    fn = kernel("_span_score" if name in SPAN else name)  # the slices: the serial kernel
    t = np.array([_best(fn, _limb_args(name, args, k), 0.0, 3) for k in range(4)])
    return t / t.sum()


def measure(calls, stage_of, stage_s: dict, frames: int) -> dict:
    """Per filter, ms/frame: its kernels and its share of its stage's other work.

    Args:
        calls: benchmarks.kernels' recorded calls (frame, kernel, args, seconds in the
            tracker); stage_of: the stage of each (kernels.STAGES or kernels.OUTSIDE).
        stage_s: {stage: seconds} of an unrecorded run of the same frames (Tracker._tick).
        frames: the frames recorded.
    """
    from .kernels import OUTSIDE, SLOT_CELLS, STAGES

    kernel_s = {p: 0.0 for ps in LIMB_PARTS.values() for p in ps}
    in_stage = dict.fromkeys(STAGES, 0.0)
    outside = 0.0
    order, last = {}, None
    for (_f, name, args, secs), stage in zip(calls, stage_of):
        if stage != last:  # a stage begins: its per-limb calls count from limb 0 again
            order, last = {}, stage
        if stage == OUTSIDE:
            outside += secs
            continue
        in_stage[stage] += secs
        if stage not in LIMB_PARTS:
            continue
        parts = LIMB_PARTS[stage]
        if name == "_limb_into":
            kernel_s[parts[int(args[0])]] += secs
        elif name in IN_ORDER:
            k = order.get(name, 0)
            order[name] = k + 1
            kernel_s[parts[k % 4]] += secs
        elif name != SLOT_CELLS and _batched(name, args):
            for p, share in zip(parts, _shares(name, args)):
                kernel_s[p] += secs * share
    out = {"frames": frames, "outside_kernels_s": outside / frames, "stages": {}}
    for stage in STAGES:
        total = stage_s.get(stage, 0.0) / frames
        kern = in_stage[stage] / frames
        parts = LIMB_PARTS.get(stage, ("torso",))
        mine = {p: kernel_s[p] / frames for p in parts} if stage in LIMB_PARTS else \
            {"torso": kern}
        out["stages"][stage] = {"total_s": total, "kernels_s": kern,
                                "parts": {p: {"kernels_s": mine[p], "total_s": t}
                                          for p, t in _shared_out(total, mine).items()}}
    return out


def _shared_out(total: float, mine: dict) -> dict:
    """A stage's time ``total`` shared out whole over its filters: to each its kernels'
    time ``mine[p]`` and an even share of the rest; where the kernels' time (of the
    recorded run) is more than the stage's (of the unrecorded one: the two runs' timing
    noise), in proportion to its kernels'."""
    got = sum(mine.values())
    if got > total and got > 0:
        return {p: total * v / got for p, v in mine.items()}
    return {p: v + (total - got) / len(mine) for p, v in mine.items()}


def render(res: dict, particles: int, window) -> list[str]:
    """The per-filter table (lines)."""
    rows = []
    for stage, st in res["stages"].items():
        for p, v in st["parts"].items():
            rows.append([p, stage, num(1e3 * v["kernels_s"], 3), num(1e3 * v["total_s"], 3),
                         f"{100 * v['total_s'] / st['total_s']:.0f} %"
                         if st["total_s"] else "–"])
    every = [v for st in res["stages"].values() for v in st["parts"].values()]
    rows.append(["**all nine**", "", num(1e3 * sum(v["kernels_s"] for v in every), 3),
                 f"**{num(1e3 * sum(v['total_s'] for v in every), 3)}**", ""])
    return [
        f"**Each body part's filter** (frames {window[0]}–{window[1] - 1}, {particles} "
        "particles per part). The four limbs' filters of a stage run side by side, one "
        "batch through each kernel, so the tracker's timers see stages; here each stage is "
        "shared out over its filters (`benchmarks/parts.py`): *its kernels* is the time of "
        "the kernel calls made for the filter alone (its shapes, its claimable cells, the "
        "reflection of its particles into its limits) and its part of each batched call "
        "(the call's time in the tracker, in the proportion of the kernel's time on each "
        "limb's slice of the batch, timed again serially); *with its share* adds an even "
        "share of the rest of its stage (NumPy and Python on the whole batch, the stage's "
        "estimate), the stage's time taken from the unrecorded run. The torso's stage is "
        "the torso's filter, its whole time its own. *Share of its stage*: of the stage's "
        "time.", "",
        md_table(["filter", "stage", "its kernels (ms/frame)", "with its share (ms/frame)",
                  "share of its stage"], rows, right={2, 3, 4}), "",
        f"Kernels outside the stages (each pass's set-up, the estimates' forward "
        f"kinematics): {num(1e3 * res['outside_kernels_s'], 3)} ms/frame.", ""]
