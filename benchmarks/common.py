"""Shared pieces of the benchmarks: paths, the cache of simulated sessions, child processes
(wall time and peak memory), facts about the machine and the code, markdown tables."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Real motion-capture clips beside the project (absent on a fresh clone).
MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"
BENCH_DIR = ROOT / "out" / "bench"  # git-ignored
SESSIONS_DIR = BENCH_DIR / "sessions"
TMP_DIR = BENCH_DIR / "tmp"
#: What the simulated sessions depend on: a change here re-simulates the cached sessions.
SIM_SOURCES = ("simulate", "body", "session", "capture", "errors.py", "atomic.py", "jit.py")


def _tree_hash(paths, content=Path.read_bytes) -> str:
    """Of the .py files of ``paths`` (folders and files): each one's name and
    ``content(path)`` (bytes; default: the file's bytes)."""
    h = hashlib.sha1()
    for p in paths:
        files = sorted(p.rglob("*.py")) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(ROOT)).encode())
            h.update(content(f))
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def simulator_hash() -> str:
    return _tree_hash(ROOT / "taichitrack" / s for s in SIM_SOURCES)


def current_source_hash() -> str:
    """Of every module of the package: identifies the code measured when it is not committed."""
    return _tree_hash([ROOT / "taichitrack"])[:12]


#: the package's folders that the tracking of a session never imports (the command line,
#: the exporters, the renderings): outside :func:`tracking_hash`
NOT_TRACKING = ("cli", "visualise", "export")


@functools.lru_cache(maxsize=1)
def tracking_hash() -> str:
    """Of the code of the package's modules that can change a tracked session's numbers
    (all but NOT_TRACKING's folders, none of which the rest imports; their comments,
    docstrings and layout left out: ``_code``): an earlier run is reused at the same
    tracking hash (benchmarks/run.py, benchmarks/cache.py), so a change to the command
    line, an exporter or a tracker's docstring does not track every session again."""
    pkg = ROOT / "taichitrack"
    return _tree_hash([p for p in sorted(pkg.iterdir())
                       if p.name not in NOT_TRACKING and (p.is_dir() or p.suffix == ".py")],
                      _code)[:12]


def _code(f: Path) -> bytes:
    """The module ``f``'s syntax tree without its docstrings (of the module, its classes and
    functions) and without line numbers: what Python runs, not how it is written or
    commented. (The tracking code never reads a docstring.)"""
    import ast

    from .reach import without_docstrings

    return ast.dump(without_docstrings(ast.parse(f.read_bytes(), filename=str(f)))).encode()


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """:func:`current_source_hash` when first asked (the start of the run)."""
    return current_source_hash()


# -- simulated sessions -------------------------------------------------------------------------
@dataclass(frozen=True)
class SimSpec:
    """One simulated session: a built-in motion or a BVH clip, default simulator options
    (10 fps, 320x240) except the length and ``options``: (SimOptions field, value) pairs
    (the robustness sweeps; named in the file name)."""

    label: str
    motion: str | None = None
    bvh: str | None = None
    seconds: float | None = None  # None: the motion's own length (a BVH clip: the whole clip)
    seed: int = 0
    options: tuple[tuple[str, float], ...] = ()
    #: the session's images moved by (dx, dy) px, the camera with them (benchmarks/derived.py)
    shift_px: tuple[int, int] = (0, 0)

    @property
    def base(self) -> SimSpec:
        """The simulated session a moved one is made from (itself if not moved)."""
        return dataclasses.replace(self, shift_px=(0, 0))

    @property
    def source(self) -> str:
        return "built-in" if self.bvh is None else "BVH"

    def sim_options(self):
        from taichitrack.simulate.session import SimOptions

        return SimOptions(seconds=self.seconds, **dict(self.options))

    def key(self) -> str:
        d = {"motion": self.motion, "seed": self.seed, "simulator": simulator_hash(),
             "options": dataclasses.asdict(self.sim_options())}
        if self.bvh is not None:
            d["bvh"] = hashlib.sha1(Path(self.bvh).read_bytes()).hexdigest()
        if self.shift_px != (0, 0):  # and the code that moves it
            d["shift_px"] = list(self.shift_px)
            d["derived"] = _tree_hash([ROOT / "benchmarks" / "derived.py"])
        return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]

    @property
    def stem(self) -> str:
        """The file name's readable part: the label, the options that differ from the
        simulator's defaults (one given at its default names the same session as none),
        the length and the seed."""
        from taichitrack.simulate.session import SimOptions

        length = "" if self.seconds is None else f"-{self.seconds:g}s"
        default = SimOptions()
        opts = "".join(f"-{k}{v:g}" for k, v in self.options if getattr(default, k) != v)
        if self.shift_px != (0, 0):
            opts += "-shift{}x{}".format(*self.shift_px)
        return f"{self.label}{opts}{length}-seed{self.seed}"

    @property
    def path(self) -> Path:
        return SESSIONS_DIR / f"{self.stem}-{self.key()}.h5"

    def stale(self) -> list[Path]:
        """Cached versions of this session from another simulator source (or BVH file)."""
        pat = re.compile(re.escape(self.stem) + r"-[0-9a-f]{12}\.h5")
        return [p for p in SESSIONS_DIR.glob(f"{self.stem}-*.h5")
                if pat.fullmatch(p.name) and p != self.path]


def simulate_spec(spec: SimSpec, path) -> dict:
    """Simulate ``spec`` to ``path``, its place in the cache (given by the caller: a worker
    could see another simulator source), atomically; nothing to do when it is there."""
    from taichitrack.simulate.session import simulate_session

    path = Path(path)
    cached = {"path": str(path), "cached": True, "wall_s": 0.0}
    if path.is_file():
        return cached
    with _made_once(path):
        if path.is_file():  # another worker made it meanwhile
            return cached
        t0 = time.perf_counter()
        if spec.shift_px != (0, 0):  # made from the simulated session (simulated if need be)
            from .derived import shift_session

            base = simulate_spec(spec.base, spec.base.path)
            shift_session(base["path"], path, *spec.shift_px)
            info = {**base, "video_frames": session_facts(path)["frames"]}
        else:
            info = simulate_session(path, motion_name=spec.motion, bvh_path=spec.bvh,
                                    seed=spec.seed, options=spec.sim_options(), progress=False)
        for old in spec.stale():
            old.unlink(missing_ok=True)
    return {**info, "path": str(path), "cached": False, "wall_s": time.perf_counter() - t0}


@contextlib.contextmanager
def _made_once(path: Path):
    """While held, no other process makes the session ``path`` (an exclusive lock on a file
    beside it): two workers that need the same session (a moved session's base, which the
    pool may be simulating too) make it once, and the other then finds it (the session
    writer refuses to replace a file that appeared while it wrote)."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / f".{path.name}.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def session_facts(path) -> dict:
    from taichitrack.session import Session

    with Session.open(path) as s:
        return {"frames": int(s.n_video_frames), "duration_s": float(s.duration_s),
                "size": list(s.image_size), "mb": Path(path).stat().st_size / 1e6}


@contextlib.contextmanager
def scratch_copy(path):
    """A throw-away copy of a cached session (``track`` writes its result into the file)."""
    TMP_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=TMP_DIR) as d:
        dst = Path(d) / Path(path).name
        shutil.copyfile(path, dst)
        yield dst


# -- child processes ----------------------------------------------------------------------------
@dataclass
class ChildRun:
    returncode: int
    wall_s: float
    max_rss_mib: float  # ru_maxrss of this one child (os.wait4), MiB
    cpu_s: float
    stderr: str

    def check(self, what: str) -> ChildRun:
        if self.returncode != 0:
            raise RuntimeError(f"{what} failed (exit {self.returncode}): {self.stderr[-2000:]}")
        return self


def cli_env(numba_cache_dir=None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    if numba_cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache_dir)
    return env


def track_cmd(session, particles: int, seed: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "taichitrack.cli", "track", str(session), "--quiet",
            "--particles", str(particles), "--seed", str(seed), *extra]


#: Runs argv[2:] and writes its ru_maxrss (KiB) and CPU seconds to argv[1]. Linux starts a
#: process' peak RSS at the RSS of the process it was forked from, so the command is started
#: from this small launcher (a few MiB), not from the benchmark (hundreds of MiB).
_LAUNCHER = """\
import os, sys
pid = os.posix_spawnp(sys.argv[2], sys.argv[2:], os.environ)
_, status, ru = os.wait4(pid, 0)
with open(sys.argv[1], "w") as fh:
    fh.write(f"{ru.ru_maxrss} {ru.ru_utime + ru.ru_stime}")
sys.exit(os.waitstatus_to_exitcode(status) & 255)
"""


def run_child(cmd, env=None) -> ChildRun:
    """Run ``cmd`` (cwd: the repository) and return its wall time and its own peak RSS."""
    TMP_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile() as err, \
            tempfile.TemporaryDirectory(dir=TMP_DIR, prefix="child-") as d:
        report = Path(d) / "rusage"
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-S", "-c", _LAUNCHER, str(report), *cmd],
                             cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        try:
            p.wait()
        except BaseException:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            raise
        wall = time.perf_counter() - t0
        err.seek(0)
        text = err.read().decode(errors="replace")
        try:
            maxrss_kib, cpu_s = (float(v) for v in report.read_text().split())
        except (OSError, ValueError):  # the launcher itself failed
            maxrss_kib, cpu_s = float("nan"), float("nan")
    return ChildRun(p.returncode, wall, maxrss_kib / 1024.0, cpu_s, text)  # Linux: KiB


# -- other users of the CPUs ---------------------------------------------------------------------
def _busy_s() -> float:
    """CPU seconds the whole machine has been busy (all CPUs, /proc/stat)."""
    with open("/proc/stat") as fh:
        v = [int(x) for x in fh.readline().split()[1:]]
    return (sum(v[:3]) + sum(v[5:8])) / os.sysconf("SC_CLK_TCK")  # all but idle, iowait


def _own_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class CpuWatch:
    """How many CPUs other processes kept busy, on average, while the block ran (this process
    and the children it waited for excluded)."""

    other_cores: float = 0.0

    def __enter__(self) -> CpuWatch:
        self._t, self._busy, self._own = time.perf_counter(), _busy_s(), _own_s()
        return self

    def __exit__(self, *exc) -> None:
        wall = max(time.perf_counter() - self._t, 1e-9)
        other = (_busy_s() - self._busy) - (_own_s() - self._own)
        self.other_cores = max(0.0, other / wall)


def machine_probe(rounds: int = 3) -> float:
    """Seconds a fixed piece of work takes on this machine now, the median of ``rounds``
    (0.07-0.14 s here): a loop of Python arithmetic and NumPy square roots and sums.
    A shared host's other virtual machines can make the same CPUs twice as slow for minutes
    at a time without /proc/stat showing it (no steal time, no other processes: CpuWatch
    sees nothing); a larger probe means a slower machine when it was taken. The median,
    not the least: the speed flips within seconds, and the least would hide a slow spell."""
    import numpy as np

    x = np.arange(200_000, dtype=np.float64)
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        s = 0
        for i in range(1_000_000):
            s += i * i
        for _ in range(50):
            float(np.sqrt(x).sum())
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def wait_for_idle(limit_s: float, threshold: float = 0.25, window_s: float = 3.0,
                  log=print) -> float:
    """Wait (at most ``limit_s``) until other processes use under ``threshold`` CPUs over a
    ``window_s`` window. Returns the last window's load."""
    t0 = time.perf_counter()
    while True:
        with CpuWatch() as w:
            time.sleep(window_s)
        if w.other_cores < threshold or time.perf_counter() - t0 >= limit_s:
            break
        log(f"[speed] waiting for the machine to go idle (other processes: "
            f"{w.other_cores:.2f} CPUs)")
    return w.other_cores


# -- the machine and the code -------------------------------------------------------------------
def machine() -> dict:
    model, logical = "unknown", 0
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                logical += 1
                model = line.split(":", 1)[1].strip()
    mem = 0.0
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem = int(line.split()[1]) / 1024**2
    import cv2
    import numba
    import numpy

    return {"nproc": len(os.sched_getaffinity(0)), "cpu_model": model, "logical_cpus": logical,
            "mem_gib": round(mem, 1), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": numpy.__version__,
            "numba": numba.__version__, "opencv": cv2.__version__}


def _git(*args) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def code_version() -> dict:
    dirty = [ln[3:] for ln in _git("status", "--porcelain", "--", "taichitrack").splitlines()]
    return {"commit": _git("rev-parse", "--short", "HEAD") or "unknown",
            "dirty_files": dirty, "source_hash": source_hash(), "tracking_hash": tracking_hash(),
            "runner_hash": runner_hash()}


@functools.lru_cache(maxsize=1)
def runner_hash() -> str:
    """Of the benchmark's own code that tracks and evaluates a run (the package's is
    :func:`tracking_hash`): the worker tasks whose runs are kept and reused (the accuracy
    section's ``track_task``, the ablation's and the robustness section's wrappers of it)
    with every function, class and plain constant of the benchmarks package they reach
    (benchmarks/reach.py: the accuracy section's configurations and metrics, the
    robustness section's measures of a run). With the tracking hash it says whether an
    earlier run's numbers are this code's (benchmarks/run.py and benchmarks/cache.py reuse
    them only then); the reports' and plots' code is not in it."""
    h = hashlib.sha1()
    for name, text in runner_code().items():
        h.update(f"{name}\n{text}\n".encode())
    return h.hexdigest()[:12]


def runner_code() -> dict[str, str]:
    """{qualified name: code or value}: what :func:`runner_hash` hashes (reach.reached)."""
    from . import ablation, accuracy, reach, robustness

    return reach.reached((accuracy.track_task, ablation.ablation_task,
                          robustness.track_variant, robustness._keep_result),
                         named_by_key=NAMED_BY_KEY)


#: constants the tasks read that their cache keys say instead (reach.reached): the
#: ablation's components, each run keyed by its component's settings (ablation.definition)
NAMED_BY_KEY = ("benchmarks.ablation.BY_KEY",)


def describe_code(v: dict) -> str:
    s = f"`{v['commit']}`"
    if v["dirty_files"]:
        s += (f" plus uncommitted changes to {len(v['dirty_files'])} file(s) under "
              f"taichitrack/ (package source hash `{v['source_hash']}`)")
    return s


def load_average() -> str:
    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


# -- markdown -----------------------------------------------------------------------------------
def md_table(headers, rows, right=None) -> str:
    """A markdown table; columns in ``right`` (default: all but the first) right-aligned; a
    "|" in a cell is escaped (it would end the cell)."""
    right = set(range(1, len(headers)) if right is None else right)
    out = ["| " + " | ".join(headers) + " |",
           "|" + "|".join("---:" if i in right else "---" for i in range(len(headers))) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def num(x, digits: int = 1) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"
