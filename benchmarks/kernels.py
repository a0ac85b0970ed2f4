"""Numba kernels against their NumPy oracles (tests/naive.py), and the bare likelihood
kernels as the ceiling the tracker is compared with.

Everything runs on inputs recorded from the tracker itself: ``track_session`` tracks the
first frames of the speed session while the kernels' bindings in the modules that call them
are wrapped (benchmark code only; taichitrack/ is not changed), and every call made during a
window of frames is kept with copies of its arguments. Then:

* the kernels and their oracles are timed on the calls of one recorded frame;
* the silhouette and accelerometer likelihood kernels (``_span_score``/
  ``_span_score_threads``, ``_accel_loglik_limbs``) are replayed on every
  call of the window, nothing else: the time the tracker would take per frame if it did
  nothing but evaluate its likelihoods;
* a separate, uninstrumented run of the same frames (same seed: the same computation) times
  ``Tracker.step`` and the tracker's likelihood methods per frame.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import time
from types import SimpleNamespace

import numpy as np

from .common import ROOT, md_table, num

#: frames recorded and compared (after the first frame's initialisation settles)
WINDOW = (20, 40)
#: the likelihood kernels: replayed alone, they are the ceiling
LIKELIHOOD = ("_span_score", "_span_score_threads", "_accel_loglik_limbs")
#: the tracker's methods that evaluate the likelihood terms (the kernels and their wrappers)
LIKELIHOOD_METHODS = ("_silhouette", "_acc", "_accel_limbs")
#: the filter's stages in the order of a pass (``Tracker.timing``'s names), and the time
#: outside them (each pass's set-up, the forward kinematics of the estimates)
STAGES = ("torso", "upper arms and thighs", "forearms and shanks")
OUTSIDE = "outside the stages"
#: ceiling target: the tracker within this factor of the bare likelihood kernels
TARGET = 3.0
#: seconds of oracle time per kernel (slow oracles run on a sample of the hypotheses)
ORACLE_BUDGET_S = 1.5


def _naive():
    """tests/naive.py, imported by path (tests/ is not a package)."""
    spec = importlib.util.spec_from_file_location("_bench_naive", ROOT / "tests" / "naive.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# -- oracles: (kernel args) -> (oracle function, its args) ------------------------------------
def _span_args(args):
    """The oracle's argument list for a call of either span kernel (the mask for its row
    sums, the claims as cells; the scratch, which the oracle has no use for, left out)."""
    from taichitrack.likelihoods.silhouette import unpack_cells

    a, b, ra, rb, rnd, prefix, row_step, claims, claim_of, cover, shift, _scratch, out = \
        args[:13]
    mask = np.diff(prefix, axis=1).astype(np.uint8)
    wc = -(-mask.shape[1] // (1 << shift))  # cells a row
    return (a, b, ra, rb, rnd, mask, row_step, unpack_cells(claims, wc), claim_of, cover, shift,
            out, *args[13:14])  # the censor flag


def _span_subset(args, idx, threads: bool):
    """The call restricted to hypotheses ``idx`` (the serial kernel's argument list)."""
    a, b, ra, rb, rnd, prefix, row_step, claims, claim_of, cover, shift, cells, out = args[:13]
    rows = args[-1]
    if threads:
        cells, rows = cells[0], rows[0]
    return (np.ascontiguousarray(a[:, idx]), np.ascontiguousarray(b[:, idx]),
            np.ascontiguousarray(ra[:, idx]), np.ascontiguousarray(rb[:, idx]), rnd, prefix,
            row_step, claims, np.ascontiguousarray(claim_of[idx]), cover, shift,
            np.zeros_like(cells), np.zeros((len(idx), 3)), args[13],
            np.zeros((0, 1, 1), np.uint64), np.zeros_like(rows))


def _oracles(nv):
    """kernel name -> (prep(args) -> (fn, oargs), hypotheses(args) or None)."""

    def loop_limbs(fn_one):
        def run(*a):
            return [fn_one(k, *a) for k in range(4)]
        return run

    def upper(k, R_base, o_base, sides, consts, signs, x):
        R = nv.chain_rotations(R_base, consts, signs[k], x[k, :, :3])
        o = nv.limb_origins(o_base, R_base, sides[k], x[k, :, 3:5])
        return R, o, nv.segment_ends(o, R, x[k, :, 5])

    def lower(k, R_upper, lower_base, consts, signs, o_lower, lengths, q):
        R = nv.chain_rotations(R_upper[k] @ lower_base, consts, signs[k], q[k])
        o = np.tile(o_lower[k], (q.shape[1], 1))
        return R, o, nv.segment_ends(o, R, np.full(q.shape[1], lengths[k]))

    def accel_limbs(R, o, parts, mp, mR, hist, inv_dt2, f, sat, sv, valid, inv_2var, dyn):
        return [nv.accel_loglik(R[k], o[k], mp[s], mR[s], hist[0, s], hist[1, s], inv_dt2,
                                f[s], sat[s], sv[s], inv_2var[s], dyn) if valid[s] else 0.0
                for k, s in enumerate(parts)]

    def segments(x, R0, uc, lb, lc, signs, ll, tl, *_out):
        model = SimpleNamespace(R0=R0, upper_consts=uc, lower_base=lb, lower_consts=lc,
                                lower_length=ll, m=SimpleNamespace(torso_length=tl))
        return nv.segments(model, x)

    def sole(R_shank, ankle, sole_c, R, t, K, _out):
        n = ankle.shape[0]
        seg_R, seg_end = np.zeros((n, 9, 3, 3)), np.zeros((n, 9, 3))
        seg_R[:, 7:9], seg_end[:, 7:9] = R_shank, ankle
        return (seg_R, seg_end, sole_c, R, t, K)

    def resample_groups(logw, u0):
        return [nv.systematic_resample(logw[k], u0[k]) for k in range(logw.shape[0])]

    def limb(limb, R_lo, o_up, o_lo, end_lo, dims, R, t, K, a, b, ra, rb, p0, with_upper, i0):
        return nv.limb_shapes(limb, R_lo, o_up, o_lo, end_lo, dims, R, t, K, with_upper)

    def claimable(fg_bits, cell_bits, lo, hi, centres, cx, cy, r2, _out):
        from taichitrack.likelihoods.silhouette import unpack_cells

        wc = centres.shape[1]
        cells = unpack_cells(cell_bits, wc).astype(np.int16)
        return (unpack_cells(fg_bits, wc), cells, cells.sum(axis=0), lo, hi, centres, cx, cy,
                r2)

    def n_span(args):
        return args[2].shape[1]

    return {
        "_span_score": (lambda a: (nv.span_score, _span_args(a)), n_span),
        "_span_score_threads": (lambda a: (nv.span_score, _span_args(a)), n_span),
        "_accel_loglik_limbs": (lambda a: (accel_limbs, a[:13]), None),
        "_torso_rotations": (lambda a: (nv.torso_rotations, a[:1]), None),
        "_upper_frames_limbs": (lambda a: (loop_limbs(upper), a[:6]), None),
        "_lower_frames_limbs": (lambda a: (loop_limbs(lower), a[:7]), None),
        "_carry_lower": (lambda a: (nv.carry_lower, a[:4]), None),
        "_carry": (lambda a: (nv.carry, a[:5]), None),
        "_segments": (lambda a: (segments, a), None),
        "_project": (lambda a: (nv.project, a[:4]), None),
        "_torso_into": (lambda a: (nv.torso_shapes, a[:7]), None),
        "_limb_into": (lambda a: (limb, a), None),
        "_body_into": (lambda a: (nv.body_shapes, a[:8]), None),
        "_capsules_into": (lambda a: (nv.capsule, a[:6]), None),
        "_soles": (lambda a: (nv.soles, sole(*a)), None),
        "_claimable_cells": (lambda a: (nv.claimable_cells, claimable(*a)), None),
        "_systematic_resample_groups": (lambda a: (resample_groups, a[:2]), None),
        "_reflect_into": (lambda a: (nv.reflect_into, a), None),
        "_row_prefix": (lambda a: (nv.row_prefix, a[:1]), None),
        "_column_edges": (lambda a: (nv.column_edges, a[:1]), None),
        "_edge_misfits": (lambda a: (nv.edge_misfits, a[:10]), None),
    }


#: where the tracker looks each kernel up (module, name): the bindings wrapped
BINDINGS = (
    ("taichitrack.likelihoods.silhouette", "_span_score"),
    ("taichitrack.likelihoods.silhouette", "_span_score_threads"),
    ("taichitrack.likelihoods.silhouette", "_row_prefix"),
    ("taichitrack.filter.tracker", "_accel_loglik_limbs"),
    ("taichitrack.filter.tracker", "_claimable_cells"),
    ("taichitrack.filter.particles", "_systematic_resample_groups"),
    ("taichitrack.filter.particles", "_reflect_into"),
    ("taichitrack.filter.geometry", "_torso_rotations"),
    ("taichitrack.filter.geometry", "_upper_frames_limbs"),
    ("taichitrack.filter.geometry", "_lower_frames_limbs"),
    ("taichitrack.filter.geometry", "_carry_lower"),
    ("taichitrack.filter.geometry", "_project"),
    ("taichitrack.likelihoods.shapes", "_torso_into"),
    ("taichitrack.likelihoods.shapes", "_limb_into"),
    ("taichitrack.likelihoods.shapes", "_body_into"),
    ("taichitrack.likelihoods.shapes", "_carry"),
    ("taichitrack.likelihoods.shapes", "_capsules_into"),
    ("taichitrack.likelihoods.shapes", "_soles"),
    ("taichitrack.likelihoods.extent", "_column_edges"),
    ("taichitrack.likelihoods.extent", "_edge_misfits"),
    ("taichitrack.body.model", "_segments"),
)


def kernel(name: str):
    """The kernel ``name`` as the tracker calls it (its binding in BINDINGS' module)."""
    return getattr(importlib.import_module(next(m for m, n in BINDINGS if n == name)), name)


def _copy(x):
    """A copy of one kernel argument of the same Numba type (dtype, layout)."""
    if not isinstance(x, np.ndarray):
        return x
    if x.flags.c_contiguous:
        return x.copy(order="C")
    if x.flags.f_contiguous:
        return x.copy(order="F")
    big = np.empty(x.shape + (2,), x.dtype)  # non-contiguous, as the original
    view = big[..., 0]
    view[...] = x
    return view


def _copies(args):
    return tuple(_copy(a) for a in args)


class _Recorder:
    """Counts the tracker's frames (calls of ``Tracker.step`` from track_session, not from
    ``settle``) and keeps the kernel calls of the frames in ``window``."""

    def __init__(self, window, record: bool):
        self.window, self.record = window, record
        self.frame = 0
        self.calls = []           # (frame, kernel, args, seconds)
        self.step_s = {}          # frame -> seconds in Tracker.step
        self.method_s = {}        # frame -> seconds in the likelihood methods
        self.frame_end = {}       # frame -> perf_counter at the end of its step
        self.inside = False       # a recorded call is running
        #: the filter stage running (Tracker.timing's names; OUTSIDE between stages), the
        #: stage of each recorded call (beside ``calls``), and each stage's seconds in the
        #: window (``Tracker._tick``'s)
        self.stage, self.next_stage = OUTSIDE, 0
        self.stage_of = []
        self.stage_s = {}

    def active(self) -> bool:
        return self.window[0] <= self.frame < self.window[1]


@contextlib.contextmanager
def _instrumented(rec: _Recorder):
    from taichitrack.filter.tracker import Tracker

    saved = []

    def patch(owner, name, new):
        saved.append((owner, name, getattr(owner, name)))
        setattr(owner, name, new)

    try:
        step = Tracker.step

        def timed_step(self, obs, *a, **kw):
            if a or kw:  # settle(): the first frame's initialisation
                return step(self, obs, *a, **kw)
            t0 = time.perf_counter()
            out = step(self, obs)
            t1 = time.perf_counter()
            if rec.active():
                rec.step_s[rec.frame] = t1 - t0
            rec.frame_end[rec.frame] = t1
            rec.frame += 1
            return out

        patch(Tracker, "step", timed_step)
        _stages(rec, patch)
        if rec.record:
            # the frames' observations on the tracker's own thread: the recorder keeps one
            # call at a time and files it under the frame being tracked
            patch(importlib.import_module("taichitrack.threads"), "ahead", _serial)
            for mod_name, name in BINDINGS:
                mod = importlib.import_module(mod_name)
                patch(mod, name, _recording(rec, name, getattr(mod, name)))
        else:
            for name in LIKELIHOOD_METHODS:
                patch(Tracker, name, _method_timer(rec, getattr(Tracker, name)))
        yield rec
    finally:
        for owner, name, old in reversed(saved):
            setattr(owner, name, old)


def _stages(rec, patch) -> None:
    """Follow the filter's stages: each pass (``Tracker._pass``) runs them in the order of
    STAGES, each starting with its transition (``propagate``) and ending with its timer
    (``Tracker._tick``), whose seconds are summed over the window's frames."""
    import taichitrack.filter.tracker as tr

    one_pass, prop, tick = tr.Tracker._pass, tr.propagate, tr.Tracker._tick

    def in_pass(self, *a, **kw):
        rec.stage, rec.next_stage = OUTSIDE, 0
        try:
            return one_pass(self, *a, **kw)
        finally:
            rec.stage = OUTSIDE

    def propagate(*a, **kw):
        rec.stage = STAGES[rec.next_stage]
        rec.next_stage += 1
        return prop(*a, **kw)

    def timed(self, stage, since):
        now = tick(self, stage, since)
        if rec.active():
            rec.stage_s[stage] = rec.stage_s.get(stage, 0.0) + now - since
        rec.stage = OUTSIDE
        return now

    patch(tr.Tracker, "_pass", in_pass)
    patch(tr, "propagate", propagate)
    patch(tr.Tracker, "_tick", timed)


def _serial(items, fn):
    """``threads.ahead`` without the worker thread: each item when asked for."""
    for x in items:
        yield fn(x)


#: the span scorer's calls that keep each slot's covered cells (``SilhouetteScorer.cells``,
#: for the coverage's claims), filed apart: they are not the likelihood's
SLOT_CELLS = "_span_score (slot cells)"


def _recording(rec, name, fn):
    """``fn`` recording its calls, but not those it makes itself (``_span_score_threads``
    runs ``_span_score`` on slices of its batch, on two threads): each kernel call once."""
    def wrapper(*args):
        if not rec.active() or rec.inside:
            return fn(*args)
        kept = _copies(args)
        label = SLOT_CELLS if name == "_span_score" and args[14].shape[0] else name
        rec.inside = True
        try:
            t0 = time.perf_counter()
            out = fn(*args)
            rec.calls.append((rec.frame, label, kept, time.perf_counter() - t0))
            rec.stage_of.append(rec.stage)
        finally:
            rec.inside = False
        return out
    return wrapper


def _method_timer(rec, fn):
    def wrapper(*args, **kw):
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        if rec.active():
            rec.method_s[rec.frame] = rec.method_s.get(rec.frame, 0.0) + \
                time.perf_counter() - t0
        return out
    return wrapper


def _track(path, particles, seed, window, record: bool) -> _Recorder:
    from taichitrack.filter.run import track_session
    from taichitrack.filter.settings import TrackSettings
    from taichitrack.session import Session

    rec = _Recorder(window, record)
    with Session.open(path) as s, _instrumented(rec):
        track_session(s, TrackSettings(particles=particles, seed=seed), progress=False,
                      max_frames=window[1])
    return rec


def _best(fn, args, min_s: float, max_reps: int) -> float:
    """Least seconds of ``fn`` over fresh copies of ``args`` (the first call excluded when
    more than one is made: it may compile)."""
    times = []
    total = 0.0
    while len(times) < max_reps and (total < min_s or len(times) < 2):
        a = _copies(args)
        t0 = time.perf_counter()
        fn(*a)
        dt = time.perf_counter() - t0
        times.append(dt)
        total += dt
    return min(times[1:] if len(times) > 1 else times)


def _replay(calls, reps: int) -> float:
    """Least total seconds, over ``reps`` passes, of the recorded calls run back to back on
    copies of their arguments (copying excluded)."""
    import taichitrack.filter.tracker as tr
    import taichitrack.likelihoods.silhouette as sil

    fns = {"_span_score": sil._span_score, "_span_score_threads": sil._span_score_threads,
           "_accel_loglik_limbs": tr._accel_loglik_limbs}
    best = np.inf
    for _ in range(reps):
        total = 0.0
        for _frame, name, args, _dt in calls:
            a = _copies(args)
            t0 = time.perf_counter()
            fns[name](*a)
            total += time.perf_counter() - t0
        best = min(best, total)
    return best


def _hypotheses(name, args) -> int | None:
    """Hypotheses (particles) in one call, where the kernel has such an axis."""
    shapes = {"_span_score": lambda a: a[2].shape[1],
              "_span_score_threads": lambda a: a[2].shape[1],
              "_accel_loglik_limbs": lambda a: a[1].shape[0] * a[1].shape[1],
              "_torso_rotations": lambda a: a[0].shape[0],
              "_upper_frames_limbs": lambda a: a[5].shape[0] * a[5].shape[1],
              "_lower_frames_limbs": lambda a: a[6].shape[0] * a[6].shape[1],
              "_carry_lower": lambda a: a[1].shape[0] * a[1].shape[1],
              "_carry": lambda a: a[1].shape[0],
              "_segments": lambda a: a[0].shape[0],
              "_torso_into": lambda a: a[1].shape[0],
              "_limb_into": lambda a: a[3].shape[0],
              "_body_into": lambda a: a[1].shape[0],
              "_capsules_into": lambda a: a[0].shape[0],
              "_soles": lambda a: a[1].shape[0],
              "_systematic_resample_groups": lambda a: a[0].size,
              "_reflect_into": lambda a: a[0].shape[0],
              "_edge_misfits": lambda a: a[1].shape[0]}
    f = shapes.get(name)
    return None if f is None else int(f(args))


def _compare(name, calls, oracles, budget_s: float, log) -> dict:
    """Numba against the oracle on the recorded calls ``calls`` (one frame's) of a kernel."""
    import taichitrack.likelihoods.silhouette as sil

    fn = kernel("_span_score" if name == SLOT_CELLS else name)
    numba_s = sum(_best(fn, args, 0.05, 200) for args in calls)
    row = {"kernel": name, "calls": len(calls), "numba_s": numba_s / len(calls),
           "hypotheses": sorted({_hypotheses(name, a) for a in calls} - {None})}
    if name not in oracles:
        return row
    prep, n_of = oracles[name]
    spent, oracle_s, sampled = 0.0, 0.0, []
    for args in calls:
        if n_of is None:  # a whole call
            ofn, oargs = prep(args)
            t = _best(ofn, oargs, 0.0, 1)
            oracle_s += t
            spent += t
            continue
        # a slow oracle (Python loops per hypothesis): a sample of the hypotheses, the same
        # for the serial kernel, scaled to the whole call
        threads = name.endswith("_threads")
        n = n_of(args)
        k = min(n, 8)
        idx = np.linspace(0, n - 1, k).astype(np.int64)
        sub = _span_subset(args, idx, threads)
        t0 = time.perf_counter()
        ofn, oargs = oracles["_span_score"][0](sub)
        t_k = _best(ofn, oargs, 0.0, 1)
        spent += time.perf_counter() - t0
        left = budget_s / len(calls) - t_k
        if left > t_k and k < n:  # more hypotheses while the budget lasts
            k = int(min(n, k * (1 + left / t_k)))
            idx = np.linspace(0, n - 1, k).astype(np.int64)
            sub = _span_subset(args, idx, threads)
            ofn, oargs = oracles["_span_score"][0](sub)
            t_k = _best(ofn, oargs, 0.0, 1)
            spent += t_k
        serial_k = _best(sil._span_score, sub, 0.02, 50)
        sampled.append((k, n, t_k, serial_k))
        oracle_s += t_k * n / k
    row.update(oracle_s=oracle_s / len(calls), ratio=oracle_s / numba_s,
               oracle_wall_s=spent)
    if sampled:
        row["sampled"] = [{"k": k, "n": n} for k, n, _, _ in sampled]
        # the serial kernel on the same samples: a check on the extrapolation
        row["sample_ratio"] = sum(t for *_, t, _s in sampled) / sum(s for *_, s in sampled)
    log(f"[kernels] {name}: {1e6 * row['numba_s']:.1f} us/call Numba, "
        f"{1e6 * row['oracle_s']:.0f} us/call oracle, ratio {row['ratio']:.0f}")
    return row


def measure(path, particles: int, seed: int, window=WINDOW, log=print) -> dict:
    """Kernels against oracles and the likelihood ceiling on the speed session."""
    from taichitrack.session import Session

    t_start = time.perf_counter()
    with Session.open(path) as s:
        n_frames = int(s.n_video_frames)
    w0, w1 = window
    if w1 > n_frames:  # a short session: the last frames
        w0, w1 = max(1, n_frames - (w1 - w0)), n_frames
    window = (w0, w1)
    # the tracker, uninstrumented but for timers on step() and its likelihood methods
    plain = _track(path, particles, seed, window, record=False)
    rec = _track(path, particles, seed, window, record=True)
    frames = w1 - w0
    step_s = sum(plain.step_s.values())
    method_s = sum(plain.method_s.get(f, 0.0) for f in range(w0, w1))
    e2e_s = plain.frame_end[w1 - 1] - plain.frame_end[w0 - 1]
    like = [c for c in rec.calls if c[1] in LIKELIHOOD]
    bare_s = _replay(like, reps=3)
    in_tracker = {}
    for _f, name, _a, dt in rec.calls:
        d = in_tracker.setdefault(name, {"s": 0.0, "calls": 0})
        d["s"] += dt
        d["calls"] += 1
    log(f"[kernels] frames {w0}-{w1 - 1} at {particles} particles: Tracker.step "
        f"{1e3 * step_s / frames:.2f} ms/frame, likelihood methods "
        f"{1e3 * method_s / frames:.2f}, bare likelihood kernels {1e3 * bare_s / frames:.2f}")
    # kernel against oracle: the calls of the window's middle frame
    nv = _naive()
    oracles = _oracles(nv)
    mid = (w0 + w1) // 2
    rows = []
    for name in sorted(in_tracker, key=lambda k: -in_tracker[k]["s"]):
        calls = [a for f, n, a, _ in rec.calls if n == name and f == mid]
        if not calls:
            calls = [next(a for _f, n, a, _ in rec.calls if n == name)]
        row = _compare(name, calls, oracles, ORACLE_BUDGET_S, log)
        row.update(tracker_s=in_tracker[name]["s"] / frames,
                   tracker_calls=in_tracker[name]["calls"] / frames)
        rows.append(row)
    from . import parts

    by_part = parts.measure(rec.calls, rec.stage_of, plain.stage_s, frames)
    return {"particles": particles, "window": list(window), "frames": frames,
            "parts": by_part, "mid_frame": mid, "step_s": step_s / frames, "likelihood_methods_s":
            method_s / frames, "end_to_end_s": e2e_s / frames, "bare_s": bare_s / frames,
            "bare_calls": len(like) / frames, "rows": rows,
            "wall_s": time.perf_counter() - t_start}


# -- the report ------------------------------------------------------------------------------
def _us(s) -> str:
    return "–" if s is None else f"{1e6 * s:,.1f}" if s < 1e-3 else f"{1e6 * s:,.0f}"


def _sample(samp) -> str:
    if not samp:
        return "no oracle"
    k = sorted(s["k"] for s in samp)
    n = sorted(s["n"] for s in samp)
    return f"sample: {_range([k[0], k[-1]] if k[0] != k[-1] else k)} of " \
        f"{_range([n[0], n[-1]] if n[0] != n[-1] else n)} hypotheses per call"


def _range(values) -> str:
    if not values:
        return "–"
    return str(values[0]) if len(values) == 1 else f"{values[0]}–{values[-1]}"


def ceiling_verdict(bare: float, like: float, step: float, e2e: float) -> str:
    """The likelihood ceiling against issue 4's target, in both of its readings: the
    tracker's likelihood time (its likelihood methods) and, stricter, its whole filter,
    each within TARGET times the bare likelihood kernels' time ``bare`` or not (all s per
    frame; e2e: end to end)."""
    def judged(t):
        return f"{num(t / bare, 2)}×, {'within' if t <= TARGET * bare else 'not within'}"

    return (f"Issue 4 asks for the tracker's likelihood time within {TARGET:g}× the bare "
            f"kernel's: the tracker's likelihood methods take {judged(like)} the target; "
            f"read more strictly, its whole filter (every kernel and the Python between "
            f"them) takes {judged(step)} it (end to end {num(e2e / bare, 2)}×).")


def render(res: dict) -> str:
    p, w = res["particles"], res["window"]
    frames = res["frames"]
    bare, step = res["bare_s"], res["step_s"]
    like, e2e = res["likelihood_methods_s"], res["end_to_end_s"]
    lines = [
        "### Kernels", "",
        f"On inputs recorded from the tracker itself: `track_session` on the same session, "
        f"{p} particles per part, with every kernel call of frames {w[0]}–{w[1] - 1} "
        f"({frames} frames) kept (argument copies; the bindings the tracker calls are "
        "wrapped by the benchmark, taichitrack/ is unchanged). *In the tracker*: time inside "
        "each kernel per frame in that run. *Numba* and *oracle*: least time per call on the "
        f"recorded calls of frame {res['mid_frame']}, the oracle being the kernel's plain "
        "NumPy twin in `tests/naive.py` (fresh argument copies per call, copying not "
        "timed). The silhouette oracle loops in Python over every hypothesis and image row: "
        "it is timed on an evenly spaced sample of each call's hypotheses and scaled to the "
        "whole call (*sample* gives how many).", "",
    ]
    table = []
    for r in res["rows"]:
        ratio = r.get("ratio")
        samp = r.get("sampled")
        table.append([
            f"`{r['kernel']}`", num(r["tracker_calls"], 1), _range(r["hypotheses"]),
            num(1e3 * r["tracker_s"], 3), _us(r["numba_s"]), _us(r.get("oracle_s")),
            "–" if ratio is None else f"{ratio:,.0f}" if ratio >= 10 else f"{ratio:.1f}",
            "whole call" if "oracle_s" in r and not samp else _sample(samp)])
    lines += [md_table(["kernel", "calls per frame", "hypotheses per call",
                        "in the tracker (ms/frame)", "Numba (µs/call)", "oracle (µs/call)",
                        "oracle ÷ Numba", "oracle run on"], table, {1, 2, 3, 4, 5, 6}), ""]
    span = [r for r in res["rows"] if "sample_ratio" in r]
    if span:
        lines += ["On the sampled hypotheses themselves the serial `_span_score` is "
                  + ", ".join(f"{r['sample_ratio']:,.0f} times as fast as the oracle "
                              f"(the `{r['kernel']}` calls' samples)" for r in span)
                  + "; the table's ratio is the kernel as the tracker calls it, on whole "
                  "batches.", ""]
    lines += [
        "**Likelihood ceiling.** The silhouette and accelerometer likelihood kernels "
        "(`_span_score`/`_span_score_threads`, `_accel_loglik_limbs`) "
        f"replayed alone on every recorded call of the {frames} frames "
        f"({num(res['bare_calls'], 1)} calls per frame; best of 3 replays), against a "
        "second run of the same frames without the recording (same seed, the same "
        "computation) that times `Tracker.step`, the tracker's likelihood methods "
        f"(`Tracker.{'`, `Tracker.'.join(LIKELIHOOD_METHODS)}`: the kernels with their "
        "inputs' preparation and the terms' arithmetic) and the frames end to end "
        "(the filter and the wait for each frame's observations, made one frame ahead on "
        "a worker thread; the recorded run made them on the tracker's thread):", "",
        md_table(["what, per frame", "ms/frame", "frames/s", "× bare kernels"], [
            ["bare likelihood kernels (the ceiling)", num(1e3 * bare, 2), num(1 / bare, 0),
             "1.00"],
            ["the tracker's likelihood methods", num(1e3 * like, 2), num(1 / like, 0),
             num(like / bare, 2)],
            ["the tracker's filter (`Tracker.step`, all parts)", num(1e3 * step, 2),
             num(1 / step, 0), f"**{num(step / bare, 2)}**"],
            ["end to end (filter, waiting for the observations)", num(1e3 * e2e, 2),
             num(1 / e2e, 0), num(e2e / bare, 2)]]), "",
        ceiling_verdict(bare, like, step, e2e), "",
    ]
    if res.get("parts"):
        from . import parts

        lines += parts.render(res["parts"], p, w)
    lines.append(f"Kernel measurements {res['wall_s']:.0f} s.")
    return "\n".join(lines)

