"""Compile the tracker's late kernels in a second process on a cold start.

Numba compiles each kernel the first time it is called, one after another, on one core: a
first ``taichitrack track`` after an install spends about 14 s compiling before it tracks.
With a cold cache, ``start`` launches ``python -m taichitrack.filter.warmup``, which calls
the kernels the tracker needs on its first frame (the torso's and the limbs' stages: their
kinematics, shapes, claimable cells, accelerometer terms and resampling), the last first,
on the other core while the tracker compiles what it needs before (its eager kernels, the
background model, the forward kinematics). Numba looks in its cache before it compiles,
so the tracker loads what the helper has finished and compiles the rest itself; the
results do not depend on the helper (a helper that fails or lags only costs time).

The two meet without compiling a kernel twice: the helper's calls are steps that each
process claims before it makes them (a file created exclusively in a folder of their
own). Just before its first frame the tracker takes the steps the helper has not claimed,
from the last back (``Helper.catch_up``), and waits for the one the helper is on instead
of compiling it again; the helper skips what the tracker has claimed. The start's search
needs one of them earlier (EARLY): the tracker takes or waits for it then
(``Helper.take_early``), so a helper slowed down by a busy machine does not compile it
beside the tracker.

The calls use the tracker's own methods (PartGeometry, Tracker) on a default subject, so
the argument types are the tracker's; tests/test_warmup.py checks that none of these
kernels is compiled again when a session is tracked after the helper."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

#: (module, kernel) the helper compiles, in its order. The tracker, from its start, compiles
#: in the order it first calls them: its eager kernels at import, the background model,
#: the forward kinematics, the torso's shapes, then all of these at once, on the first
#: frame (the mask's row sums first, the lower segments last). The helper starts from the
#: last of them and works back, so that the two meet in the middle (``steps``, each made by
#: one process or the other: ``Helper.catch_up``); last, the silhouette residuals with
#: which the refinement judges the filter's fit at the end.
LATE = (
    ("taichitrack.likelihoods.silhouette", "_project"),
    ("taichitrack.body.kernels", "_lower_frames_limbs"),
    ("taichitrack.likelihoods.shapes", "_capsules_into"),
    ("taichitrack.likelihoods.shapes", "_limb_into"),
    ("taichitrack.body.kernels", "_carry_lower"),
    ("taichitrack.body.kernels", "_upper_frames_limbs"),
    ("taichitrack.filter.particles", "_systematic_resample_groups"),
    ("taichitrack.likelihoods.silhouette", "_claimable_cells"),
    ("taichitrack.likelihoods.shapes", "_soles"),
    ("taichitrack.likelihoods.extent", "_edge_misfits"),
    ("taichitrack.likelihoods.shapes", "_carry"),
    ("taichitrack.likelihoods.accel", "_accel_loglik_limbs"),
    ("taichitrack.filter.particles", "_reflect_into"),
    ("taichitrack.likelihoods.silhouette", "_row_prefix"),
    ("taichitrack.refine.residuals", "_outside_distance"),
    ("taichitrack.refine.residuals", "_cover_distance"),
)


#: the steps whose kernels the tracker calls before its first frame's filters: the start's
#: search scores whole bodies (filter.init), the limbs' shapes among them
EARLY = ("_limb_into",)

#: LATE kernels in modules that declare no ``eager`` kernel (taichitrack.jit), the ones
#: ``cold`` looks at: importing such a module compiles nothing, where importing one with
#: eager kernels compiles them on a cold cache (5 s in all), before the helper could start.
#: An install or an update rewrites every source file, so these go cold with the rest;
#: after an edit elsewhere alone the tracker compiles the rest itself (only slower)
PROBES = (
    ("taichitrack.filter.particles", "_systematic_resample_groups"),
    ("taichitrack.likelihoods.accel", "_accel_loglik_limbs"),
)


def _dispatchers(kernels=LATE) -> list:
    import importlib

    return [getattr(importlib.import_module(m), k) for m, k in kernels]


def cold() -> bool:
    """Whether any of the PROBES kernels has no code in Numba's cache for its current
    source and this CPU (Numba's own index: missing, stale after an edit, or from another
    CPU). Compiles nothing."""
    try:
        for d in _dispatchers(PROBES):
            magic = d.targetctx.codegen().magic_tuple()
            if not any(key[1] == magic for key in d._cache._cache_file._load_index()):
                return True
        return False
    except Exception:  # a Numba without these internals: no helper, nothing else changes
        return False


class Helper:
    """The helper process (``start``) and the folder in which it and the tracker claim the
    steps (``steps``): a step is made by whichever process first creates its claim file,
    and a done file follows it (also when it failed)."""

    #: the longest the tracker waits for a step the helper is on, s (a step compiles in
    #: 2 s at most; a stuck helper costs no more than this)
    WAIT_S = 30.0

    def __init__(self, process: subprocess.Popen, folder: str):
        self.process = process
        self.folder = folder
        self._steps = None

    def take_early(self) -> None:
        """In the tracker, before the first frame's start is searched: the EARLY steps,
        each made here unless the helper has claimed it, else waited for."""
        for name, call in self._all():
            if name in EARLY:
                self._take(name, call)

    def catch_up(self) -> None:
        """In the tracker, just before its first frame: the first frame's steps (all but
        the refinement's last) from the last back, each made here unless the helper has
        claimed it, waiting for the one the helper is on (then Numba loads what the
        helper made from its cache)."""
        for name, call in reversed(self._all()[:-1]):
            if name not in EARLY:
                self._take(name, call)

    def _all(self) -> list:
        if self._steps is None:
            self._steps = steps()
        return self._steps

    def _take(self, name: str, call) -> None:
        if claim(self.folder, name):
            make(self.folder, name, call)
        else:
            self._wait(name)

    def _wait(self, name: str) -> None:
        until = time.monotonic() + self.WAIT_S
        done = os.path.join(self.folder, name + ".done")
        while (not os.path.exists(done) and self.process.poll() is None
               and time.monotonic() < until):
            time.sleep(0.002)


def claim(folder: str, name: str) -> bool:
    """Whether this process has claimed step ``name`` now (False: another had); the claim
    file holds the claimant's process id."""
    try:
        fd = os.open(os.path.join(folder, name + ".claim"),
                     os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    return True


def make(folder: str, name: str, call) -> None:
    """Make a claimed step, then say so (a failed one too: nobody waits for it)."""
    try:
        call()
    finally:
        with open(os.path.join(folder, name + ".done"), "w"):
            pass


def start() -> Helper | None:
    """The helper process when the cache is cold (None when warm); stop it with ``stop``."""
    if not sys.executable or not cold():
        return None
    folder = None
    try:
        folder = tempfile.mkdtemp(prefix="taichitrack-warmup-")
        process = subprocess.Popen([sys.executable, "-m", __name__, folder],
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
    except OSError:  # no folder or process to spare: the tracker compiles everything
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
        return None
    return Helper(process, folder)


def stop(helper: Helper | None) -> None:
    """End the helper if it is still compiling (Numba writes each cache file whole, by
    rename, so an interrupted helper leaves no partial entry) and remove its folder."""
    if helper is None:
        return
    if helper.process.poll() is None:
        helper.process.terminate()
        helper.process.wait()
    shutil.rmtree(helper.folder, ignore_errors=True)


def warm(folder: str | None = None, n: int = 8) -> None:
    """The helper's work: every step in order; with a claims ``folder``, those not claimed
    by the tracker."""
    for name, call in steps(n):
        if folder is None:
            call()
        elif claim(folder, name):
            make(folder, name, call)


def steps(n: int = 8) -> list:
    """(name, call) pairs, in LATE's order: each call compiles (or loads from the cache)
    the LATE kernel it is named after and those listed after it up to the next step's, as
    the tracker calls them (its methods, the same argument types), on n hypotheses per
    filter of a default subject and a blank frame; nothing the tracker compiles first is
    called. The last step is the refinement's, which the tracker needs at the end."""
    from types import SimpleNamespace

    from ..body import kernels
    from ..body.model import BodyModel
    from ..body.subject import Measurements, Subject
    from ..jit import declared
    from ..likelihoods import silhouette
    from ..likelihoods.accel import G
    from ..likelihoods.extent import extent_loglik
    from ..likelihoods.shapes import ROUND_BODY
    from ..simulate.session import default_camera
    from .geometry import PartGeometry
    from .particles import propagate, resample
    from .settings import TrackSettings
    from .tracker import _UPPER, FrameInput, Tracker

    cam = default_camera()
    model = BodyModel(Subject(Measurements()))
    geom = PartGeometry(model, cam)
    tracker = Tracker(model, geom, TrackSettings(particles=n), 0.1)
    tracker.hist = np.zeros((2, 9, 3))  # the sensors' last positions (Tracker.start)
    rng = np.random.default_rng(0)
    eye9 = np.repeat(np.eye(3)[None], 9, axis=0)
    pose = SimpleNamespace(seg_R=eye9, seg_o=np.zeros((9, 3)), seg_end=np.zeros((9, 3)))
    R4, o4 = eye9[:4, None].repeat(n, axis=1), np.zeros((4, n, 3))  # the limbs' hypotheses
    mask = np.zeros((cam.height, cam.width), np.uint8)
    cell = 4  # the tracker's (SilhouetteObserver)
    fg = np.zeros((-(-cam.height // cell), -(-cam.width // cell)), np.uint8)
    f = np.zeros((9, 3))
    f[:, 2] = G
    fg_bits = silhouette.claim_bits(fg[None])[0]
    obs = FrameInput(SimpleNamespace(fg_bits=fg_bits), np.zeros(fg.shape + (2,)), f,
                     np.zeros((9, 3), np.int8), np.zeros((9, 3)), np.ones(9, bool))
    seg_R, seg_end = eye9[None].repeat(n, axis=0), np.zeros((n, 9, 3))

    def lower_frames():
        declared(kernels._chain_rotations, kernels._mul3)  # compiled by the tracker first
        geom.lower_frames(eye9[:4].copy(), np.zeros((4, 3)), np.zeros((4, n, 2)))

    def upper_frames():
        p_upper = np.zeros((4, n, 6))
        p_upper[:, :, 3:] = model.default_params().reshape(4, 1, 3)
        geom.upper_frames(np.eye(3), np.array([0.0, 0.0, 1.0]), p_upper)

    def claims():
        cells = np.zeros((len(ROUND_BODY),) + fg_bits.shape, np.uint64)
        tracker._claims(obs, SimpleNamespace(cells=cells), [(0, 3)])

    def extent():
        # an empty frame's edges (likelihoods.extent.SilhouetteExtent, whose kernel the
        # tracker compiles with its first frame's observations)
        empty = SimpleNamespace(col_top=np.full(cam.width, cam.height + 0.5),
                                col_bottom=np.full(cam.width, -0.5), height=cam.height)
        extent_loglik(empty, np.zeros((n, 2)), np.ones(n), geom.soles(seg_R, seg_end), 4.0,
                      8.0)

    return [
        ("_project", lambda: geom.project(np.zeros((4, 3)))),
        ("_lower_frames_limbs", lower_frames),
        ("_capsules_into", lambda: geom.limbs_upper_capsules(o4, o4 + 0.3)),
        ("_limb_into", lambda: geom.limbs_shapes(R4, o4, o4 + 0.3, o4 + 0.6)),
        ("_carry_lower", lambda: geom.carried_lower(R4, o4, pose)),
        ("_upper_frames_limbs", upper_frames),
        ("_systematic_resample_groups", lambda: resample(rng.normal(size=(4, n)),
                                                         rng.random(4))),
        ("_claimable_cells", claims),
        ("_soles", extent),
        ("_carry", lambda: geom.carried_body(R4[0], o4[0], pose)),
        ("_accel_loglik_limbs", lambda: tracker._accel_limbs(_UPPER, R4, o4, obs, False)),
        ("_reflect_into", lambda: propagate(np.zeros((n, 6)), np.ones(6), *tracker.lim_torso,
                                            rng)),
        ("_row_prefix", lambda: silhouette.row_prefix(mask)),
        ("_outside_distance", lambda: _silhouette_residuals(model, geom)),
    ]


def _silhouette_residuals(model, geom) -> None:
    """The refinement's silhouette residuals (refine.run.fitted_well) of one body's shapes
    against a blank frame: the distance kernels, without the body's shapes (the tracker
    compiles those first; here they would compile again, for the helper's argument types)."""
    from ..likelihoods.extent import SilhouetteExtent
    from ..refine.observations import FrameObs
    from ..refine.residuals import Residuals
    from ..refine.settings import RefineSettings

    mask = np.zeros((geom.cam.height, geom.cam.width), np.uint8)
    obs = FrameObs(mask.astype(np.float32), np.zeros((1, 2)), SilhouetteExtent(mask))
    Residuals(model, geom, RefineSettings(), 0.1)._silhouette(obs, _one_body(), 4.0)


def _one_body():
    """One body's 15 slots, every end at pixel (1, 1), every half-width 1 px: defined
    values (uninitialised ones, wild numbers, once sent the span scorer over billions of
    rows)."""
    from ..likelihoods.shapes import ROUND_BODY
    from .geometry import Shapes

    shapes = Shapes.empty(ROUND_BODY, 1)
    for v in (shapes.a, shapes.b, shapes.ra, shapes.rb):
        v[...] = 1.0
    return shapes


if __name__ == "__main__":
    from ..jit import LAZY_ENV

    os.environ[LAZY_ENV] = "1"  # before any kernel's module is imported
    if hasattr(os, "nice"):
        os.nice(5)  # speculative work: never at the expense of the tracker
    warm(sys.argv[1] if len(sys.argv) > 1 else None)
