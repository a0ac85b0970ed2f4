"""The cold-start helper (filter.warmup): after it, tracking loads its kernels from the cache
instead of compiling them, whatever else it compiles."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from clitools import ok

from taichitrack.filter import warmup

ROOT = Path(__file__).resolve().parents[1]

#: prepended to a fresh process's code: ``_compiled`` collects the module of every function
#: Numba compiles there (taichitrack's kernels, or Numba's own overloads: an allocation or a
#: builtin that a kernel asks for, compiled on every cold start: taichitrack.jit)
_LISTEN = r"""
from numba.core import event
_compiled = []
class _Listener(event.Listener):
    def on_start(self, e):
        pass
    def on_end(self, e):
        _compiled.append(e.data["dispatcher"].py_func.__module__)
event.register("numba:compile", _Listener())
"""
#: the helper's process as ``python -m taichitrack.filter.warmup`` runs it, then what it
#: compiled
_HELPER = _LISTEN + r"""
import json, runpy
runpy.run_module("taichitrack.filter.warmup", run_name="__main__")
print(json.dumps({"compiled": _compiled}))
"""

#: run in a fresh process on the cold cache the helper filled: track a few frames and
#: report, for the LATE kernels, whether Numba compiled or loaded them, and which kernels
#: have more than one compiled version
_PROBE = r"""
import json, sys
from taichitrack.filter import warmup
was_cold = warmup.cold()
helper = warmup.start()
from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.session import Session
with Session.open(sys.argv[1]) as s:
    track_session(s, TrackSettings(particles=20), progress=False, max_frames=4)
late = {f"{m}.{k}": d.stats for (m, k), d in zip(warmup.LATE, warmup._dispatchers())}
from numba.core.registry import CPUDispatcher
twice = [f"{n}.{k}" for n, mod in list(sys.modules.items()) if n.startswith("taichitrack")
         for k, d in vars(mod).items()
         if isinstance(d, CPUDispatcher) and d.__module__ == n and len(d.signatures) > 1]
print(json.dumps({
    "was_cold": was_cold, "helper": helper is not None, "twice": twice,
    "late_misses": {k: sum(v.cache_misses.values()) for k, v in late.items()},
    "late_hits": {k: sum(v.cache_hits.values()) for k, v in late.items()},
}))
"""


def _env(cache: Path) -> dict:
    return {**os.environ, "NUMBA_CACHE_DIR": str(cache),
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def _python(code: str, cache: Path, *args) -> subprocess.CompletedProcess:
    """``python -c code args`` in a fresh process on the Numba cache ``cache``."""
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], env=_env(cache),
                          capture_output=True, text=True, timeout=600)


def test_tracking_after_the_helper_loads_the_late_kernels(tmp_path):
    session = tmp_path / "s.h5"
    ok("simulate", "--motion", "hands-on-hips", "--seconds", 3, "--seed", 2, "-o", session,
       "--quiet")
    cache = tmp_path / "numba-cache"  # empty: a fresh install
    probe = _python("from taichitrack.filter import warmup; print(warmup.cold())", cache)
    assert probe.stdout.split() == ["True"], probe.stderr  # cold: the tracker would start one
    helper = _python(_HELPER, cache)
    assert helper.returncode == 0, helper.stderr
    compiled = json.loads(helper.stdout.strip().splitlines()[-1])["compiled"]
    assert compiled and all(m.startswith("taichitrack.") for m in compiled), compiled
    # the kernels the tracker compiles first are left to it (the helper declares the eager
    # ones it calls, compiled at the tracker's import, only when it gets there: here, alone,
    # it compiles them; in the helper nothing compiles at import)
    for kernel in ("shapes._torso_into", "kernels._segments", "background._gain",
                   "background._segment_pixels"):
        assert not list(cache.glob(f"**/{kernel}-*.nbi")), kernel
    probe = _python(_PROBE, cache, session)
    assert probe.returncode == 0, probe.stderr
    got = json.loads(probe.stdout.strip().splitlines()[-1])
    assert not got["was_cold"] and not got["helper"]  # warm: no second helper
    assert got["late_misses"] == {k: 0 for k in got["late_misses"]}  # none compiled again
    assert all(v > 0 for v in got["late_hits"].values())  # and every one used
    # every kernel has one compiled version: none is compiled again for another layout or
    # a literal argument (a cold start's time)
    assert got["twice"] == []


def test_stop_ends_a_running_helper_removes_its_folder_and_ignores_none(tmp_path):
    warmup.stop(None)
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    folder = tmp_path / "claims"
    folder.mkdir()
    warmup.stop(warmup.Helper(p, str(folder)))
    assert p.poll() is not None and not folder.exists()


#: in a fresh process on an empty cache: the helper and the tracker side by side, as
#: ``taichitrack track`` runs them; who made each step, and what the tracker compiled
_BOTH = _LISTEN + r"""
import json, os, sys
from taichitrack.filter import warmup
helper = warmup.start()
from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.session import Session
with Session.open(sys.argv[1]) as s:
    track_session(s, TrackSettings(particles=20), progress=False, max_frames=4,
                  helper=helper)
helper.process.wait(timeout=300)
claims = {f[:-6]: int(open(os.path.join(helper.folder, f)).read())
          for f in os.listdir(helper.folder) if f.endswith(".claim")}
misses = {k: sum(d.stats.cache_misses.values())
          for (_, k), d in zip(warmup.LATE, warmup._dispatchers())}
print(json.dumps({"tracker": os.getpid(), "helper": helper.process.pid, "claims": claims,
                  "misses": misses, "compiled": _compiled}))
warmup.stop(helper)
"""


def test_the_tracker_and_the_helper_compile_no_step_twice(tmp_path):
    """Side by side on a cold cache, every step is made by one of the two processes, and
    the tracker compiles no kernel of a first-frame step the helper made (it loads them),
    except _row_prefix, which its first frame's observations compile before they meet.
    (The last step, the refinement's, the helper makes while the tracker tracks; these 4
    frames may reach the refinement first.)"""
    session = tmp_path / "s.h5"
    ok("simulate", "--motion", "hands-on-hips", "--seconds", 3, "--seed", 2, "-o", session,
       "--quiet")
    r = _python(_BOTH, tmp_path / "cache", session)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    # the tracker's process compiles taichitrack's kernels and nothing of Numba's own
    assert got["compiled"] and all(m.startswith("taichitrack.") for m in got["compiled"]), \
        got["compiled"]
    names = [name for name, _ in warmup.steps(2)]
    assert sorted(got["claims"]) == sorted(names)
    assert set(got["claims"].values()) <= {got["tracker"], got["helper"]}
    assert got["claims"][names[-1]] == got["helper"]  # the refinement's: the helper's
    step = None
    for _, kernel in warmup.LATE:
        step = kernel if kernel in names else step
        if step == names[-1]:
            break
        by = got["claims"][step]
        if by == got["tracker"]:
            assert got["misses"][kernel] > 0, kernel  # compiled in the tracker
        elif kernel != "_row_prefix":
            assert got["misses"][kernel] == 0, kernel  # loaded from the helper's


def test_the_steps_follow_lates_order_from_its_first_kernel():
    names = [name for name, _ in warmup.steps(2)]
    kernels = [k for _, k in warmup.LATE]
    assert names[0] == kernels[0]
    assert names == [k for k in kernels if k in names]  # in LATE's order


def _fake_steps(calls):
    return lambda n=8: [(name, lambda name=name: calls.append(name)) for name in "abcde"]


def _helper_on(folder: str, step: str) -> warmup.Helper:
    """A helper (its process asleep) that has claimed ``step`` and makes it in 0.3 s."""
    import threading

    assert warmup.claim(folder, step)
    threading.Timer(0.3, lambda: warmup.make(folder, step, lambda: None)).start()
    return warmup.Helper(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]),
                         folder)


def test_catch_up_makes_the_free_steps_from_the_last_back_and_waits_for_the_helpers(
        tmp_path, monkeypatch):
    import time

    calls = []
    monkeypatch.setattr(warmup, "steps", _fake_steps(calls))
    folder = str(tmp_path)
    assert warmup.claim(folder, "a") and not warmup.claim(folder, "a")  # the helper's
    warmup.make(folder, "a", lambda: None)
    helper = _helper_on(folder, "c")
    try:
        t0 = time.monotonic()
        helper.catch_up()
        waited = time.monotonic() - t0
    finally:
        warmup.stop(helper)
    # e (the refinement's) is the helper's; d, then b, made here; c waited for, a done
    assert calls == ["d", "b"] and waited >= 0.25


def test_catch_up_stops_waiting_when_the_helper_is_gone(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(warmup, "steps", _fake_steps(calls))
    folder = str(tmp_path)
    assert warmup.claim(folder, "b")  # claimed, never made: the helper died on it
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    warmup.Helper(p, folder).catch_up()
    assert calls == ["d", "c", "a"]


def test_the_early_steps_are_taken_before_the_start_and_not_again(tmp_path, monkeypatch):
    """The start's search needs an EARLY step's kernels before the first frame: the tracker
    makes it then unless the helper has claimed it (it waits for that one instead), and
    catch_up leaves it alone."""
    import time

    calls = []
    monkeypatch.setattr(warmup, "steps", _fake_steps(calls))
    monkeypatch.setattr(warmup, "EARLY", ("b", "c"))
    helper = _helper_on(str(tmp_path), "c")
    try:
        t0 = time.monotonic()
        helper.take_early()
        waited = time.monotonic() - t0
        assert calls == ["b"] and waited >= 0.25
        helper.catch_up()
    finally:
        warmup.stop(helper)
    assert calls == ["b", "d", "a"]  # e (the refinement's) is the helper's


def test_the_helper_skips_what_the_tracker_claimed_and_marks_what_it_made(tmp_path,
                                                                           monkeypatch):
    calls = []
    monkeypatch.setattr(warmup, "steps", _fake_steps(calls))
    folder = str(tmp_path)
    assert warmup.claim(folder, "d")
    warmup.warm(folder)
    assert calls == ["a", "b", "c", "e"]
    assert sorted(p.name for p in tmp_path.glob("*.done")) == [
        "a.done", "b.done", "c.done", "e.done"]


def test_a_failed_step_is_marked_done_and_raises(tmp_path):
    def boom():
        raise RuntimeError("no")

    assert warmup.claim(str(tmp_path), "x")
    try:
        warmup.make(str(tmp_path), "x", boom)
    except RuntimeError:
        pass
    else:
        raise AssertionError("make swallowed the error")
    assert (tmp_path / "x.done").exists()


def test_the_cold_check_compiles_nothing(tmp_path):
    """On an empty cache ``cold`` says so without compiling a kernel (it decides whether to
    start the helper, which would otherwise wait for those compiles)."""
    code = ("from numba.core import event\n"
            "n = []\n"
            "class L(event.Listener):\n"
            "    def on_start(self, e): n.append(e)\n"
            "    def on_end(self, e): pass\n"
            "event.register('numba:compile', L())\n"
            "from taichitrack.filter import warmup\n"
            "print(warmup.cold(), len(n))")
    out = _python(code, tmp_path / "cache")
    assert out.stdout.split() == ["True", "0"], out.stderr


def test_declared_compiles_the_declared_signatures_alone(tmp_path):
    """In the helper (lazy eager kernels), ``declared`` compiles an eager kernel for its
    declared signature, and a later call with other array layouts uses that one."""
    code = ("import os, numpy as np\n"
            "from taichitrack.jit import LAZY_ENV, declared\n"
            "os.environ[LAZY_ENV] = '1'\n"
            "from taichitrack.body import kernels as k\n"
            "assert k._chain_rotations.signatures == []\n"
            "declared(k._chain_rotations)\n"
            "k._chain_rotations(np.eye(3), np.zeros((2, 3, 3)), np.ones(2), np.zeros((5, 2)),\n"
            "                   np.zeros((5, 3, 3)), np.zeros((2, 3, 3)))\n"
            "print(len(k._chain_rotations.signatures), k._chain_rotations.signatures[0][0].layout)")
    r = _python(code, tmp_path / "cache")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["1", "A"]


def test_the_helper_scores_defined_bodies(monkeypatch):
    """Every body the helper scores has defined values: its stand-ins are filled in, not
    left as Shapes.empty made them (uninitialised memory once sent the span scorer over
    billions of rows: the helper ran for minutes). Here Shapes.empty fills NaN, and the
    refinement's residuals see what the helper passes them."""
    from taichitrack.filter import geometry
    from taichitrack.refine.residuals import Residuals

    empty, seen = geometry.Shapes.empty, []

    def nan_empty(cls, round_ends, n):
        out = empty(round_ends, n)
        for v in (out.a, out.b, out.ra, out.rb):
            v[...] = np.nan
        return out

    def record(self, *args):
        seen.append(args[-2])
        return np.zeros(1)

    monkeypatch.setattr(geometry.Shapes, "empty", classmethod(nan_empty))
    monkeypatch.setattr(Residuals, "_silhouette", record)
    warmup.warm()
    assert len(seen) == 1
    for shapes in seen:
        for v in (shapes.a, shapes.b, shapes.ra, shapes.rb):
            assert np.isfinite(v).all()
