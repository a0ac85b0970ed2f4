"""Finished tracking runs, kept across benchmark runs (out/bench/runs/, git-ignored).

A full ``make bench`` tracks for hours. Every run that ends is appended here at once, so a
benchmark stopped part-way (Ctrl-C, a lost terminal, a crash, a machine that goes away)
goes on where it stopped when started again, and a section run again at the same sources
(``--only robustness``) tracks nothing twice. ``--fresh`` tracks everything again (and
keeps the new runs).

A run is kept under the key of its task: the worker function and its arguments, the
session by its file name (``SimSpec.path`` names the session's parameters and the
simulator's source), and what the function does with them that its arguments do not say
(an ablation component's settings: ``ablation.definition``). It is found only on the code
and machine it ran on: one file per tracking hash and runner hash (common.tracking_hash,
common.runner_hash), CPU model, the CPU LLVM compiles for and versions of Python,
NumPy, Numba and OpenCV. The same
sources track the same numbers bit for bit there (every kernel's result is its serial
loop's, whatever the thread count: taichitrack.threads). A run that failed is not kept:
it is tried again.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

#: the machine's facts (common.machine) a run's numbers may depend on; with them the CPU
#: that Numba compiles for (``host_cpu``)
MACHINE_KEYS = ("cpu_model", "python", "numpy", "numba", "opencv")
#: marks a run taken from the cache in the results (not tracked by this run)
CACHED = "cached"


def host_cpu() -> str:
    """The CPU name and features LLVM compiles the kernels for on this machine: two
    virtual machines that show the same model name may offer other instructions."""
    from llvmlite import binding

    return f"{binding.get_host_cpu_name()} {binding.get_host_cpu_features().flatten()}"


def _ablation_definition(args) -> str:
    from .ablation import definition

    return definition(args[3])


#: the worker functions whose runs are kept ("module.qualname"), each with what it does
#: that its arguments do not say (or None)
KEPT = {"benchmarks.accuracy.track_task": None,
        "benchmarks.ablation.ablation_task": _ablation_definition,
        "benchmarks.robustness.track_variant": None}


def _name(fn) -> str:
    return f"{fn.__module__}.{fn.__qualname__}"


class RunCache:
    """The runs kept for one code version and machine, in ``folder``.

    Args:
        folder: where the files are (one JSON line per run). code: common.code_version()
            (its tracking_hash and runner_hash). machine: common.machine().
        read: take runs from the file (False: ``--fresh``; new runs are still written).
    """

    def __init__(self, folder: Path, code: dict, machine: dict, read: bool = True):
        ident = {"tracking_hash": code["tracking_hash"], "runner_hash": code["runner_hash"],
                 **{k: machine.get(k) for k in MACHINE_KEYS},
                 "host_cpu": machine.get("host_cpu") or host_cpu()}
        tag = hashlib.sha1(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
        self.path = Path(folder) / f"runs-{code['tracking_hash']}-{tag}.jsonl"
        self.ident = ident
        self.hits = 0
        self.runs = self._load() if read else {}

    def _load(self) -> dict:
        """{key: result} of the file's lines, the last one of a key winning; a line cut off
        by a crash mid-write (the last) or otherwise unreadable is skipped."""
        out = {}
        try:
            text = self.path.read_text()
        except OSError:
            return out
        for line in text.splitlines():
            try:
                d = json.loads(line)
                out[d["key"]] = d["result"]
            except (ValueError, KeyError, TypeError):
                continue
        return out

    @staticmethod
    def key(fn, args) -> str | None:
        """The run's key, or None for a task not kept (KEPT)."""
        name = _name(fn)
        if name not in KEPT:
            return None
        extra = KEPT[name]
        parts = [Path(a).name if isinstance(a, str) and a.endswith(".h5") else a for a in args]
        text = json.dumps({"fn": name, "args": parts,
                           "extra": extra(args) if extra else None}, default=repr)
        return hashlib.sha1(text.encode()).hexdigest()

    def get(self, fn, args) -> dict | None:
        """The kept result of this task (a copy, marked CACHED), or None."""
        k = self.key(fn, args)
        if k is None or k not in self.runs:
            return None
        self.hits += 1
        return {**self.runs[k], CACHED: True}

    def put(self, fn, args, result) -> None:
        """Keep a finished task's result: one line appended and flushed to disk, so that
        whatever ran before a crash is kept. Failed runs (exceptions, ``{"error": ...}``)
        and tasks not kept are not."""
        k = self.key(fn, args)
        if k is None or not isinstance(result, dict) or "error" in result:
            return
        clean = {n: v for n, v in result.items() if n != CACHED}
        self.runs[k] = clean
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps({"key": k, "fn": _name(fn), "result": clean}, default=str)
        with open(self.path, "ab") as fh:
            if fh.tell() > 0 and not self._ends_with_newline():  # a line cut off by a crash
                line = "\n" + line
            fh.write((line + "\n").encode())
            fh.flush()
            os.fsync(fh.fileno())

    def _ends_with_newline(self) -> bool:
        with open(self.path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"


def worker_time(runs) -> dict:
    """Of a section's finished runs (dicts; failures are left out): track_s and frames of
    those tracked now, cached and cached_s (the runs taken from the cache and the worker
    time they took when tracked)."""
    ok = [r for r in runs if isinstance(r, dict) and "error" not in r]
    now = [r for r in ok if not r.get(CACHED)]
    kept = [r for r in ok if r.get(CACHED)]
    return {"track_s": sum(r["wall_s"] for r in now), "frames": sum(r["frames"] for r in now),
            "cached": len(kept), "cached_s": sum(r["wall_s"] for r in kept)}


def kept(run: dict) -> str:
    """", kept" for a run taken from the cache (the progress log's lines), else ""."""
    return ", kept" if run.get(CACHED) else ""


def time_note(res: dict) -> str:
    """"; N runs (S s of worker time when tracked) taken from earlier benchmark runs at
    these sources" for a section's result with cached runs, else ""."""
    if not res.get("cached"):
        return ""
    return (f"; {res['cached']} runs ({res.get('cached_s', 0.0):.0f} s of worker time when "
            "tracked) kept from earlier benchmark runs at these sources (benchmarks/cache.py)")
