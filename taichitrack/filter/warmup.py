"""Compile the tracker's late kernels in a second process on a cold start.

Numba compiles each kernel the first time it is called, one after another, on one core: a
first ``taichitrack track`` after an install spends about 20 s compiling before it tracks.
With a cold cache, ``start`` launches ``python -m taichitrack.filter.warmup``, which calls
the kernels the tracker needs last (the limbs' stages: their kinematics, shapes,
accelerometer terms and resampling) on the other core while the tracker compiles what it
needs first. Numba looks in its cache before it compiles, so the tracker loads what the
helper has finished and compiles the rest itself; the results do not depend on the helper
(a helper that fails or lags only costs time).

The calls use the tracker's own methods (PartGeometry, Tracker._accel_limbs) on a default
subject, so the argument types are the tracker's; tests/test_warmup.py checks that none of
these kernels is compiled again when a session is tracked after the helper."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

#: (module, kernel) the helper compiles, the most costly first: the kernels of the limbs'
#: stages, about 40 % of the tracker's compile time, all first needed after the rest (the
#: tracker compiles any the helper has not finished when it gets there), then the
#: silhouette residuals with which the refinement judges the filter's fit at the end
LATE = (
    ("taichitrack.body.kernels", "_upper_frames_limbs"),
    ("taichitrack.body.kernels", "_lower_frames_limbs"),
    ("taichitrack.body.kernels", "_carry_lower"),
    ("taichitrack.likelihoods.shapes", "_limbs_into"),
    ("taichitrack.filter.particles", "_systematic_resample"),
    ("taichitrack.likelihoods.silhouette", "_project"),
    ("taichitrack.likelihoods.accel", "_accel_loglik_limbs"),
    ("taichitrack.filter.particles", "_systematic_resample_groups"),
    ("taichitrack.likelihoods.shapes", "_capsules_into"),
    ("taichitrack.refine.residuals", "_outside_distance"),
    ("taichitrack.refine.residuals", "_cover_distance"),
)


#: LATE kernels in modules that declare no ``eager`` kernel (taichitrack.jit), the ones
#: ``cold`` looks at: importing such a module compiles nothing, where importing one with
#: eager kernels compiles them on a cold cache (5 s in all), before the helper could start.
#: An install or an update rewrites every source file, so these go cold with the rest;
#: after an edit elsewhere alone the tracker compiles the rest itself (only slower)
PROBES = (
    ("taichitrack.filter.particles", "_systematic_resample"),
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


def start() -> subprocess.Popen | None:
    """The helper process when the cache is cold (None when warm); stop it with ``stop``."""
    if not sys.executable or not cold():
        return None
    try:
        return subprocess.Popen([sys.executable, "-m", __name__], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:  # no process to spare: the tracker compiles everything itself
        return None


def stop(helper: subprocess.Popen | None) -> None:
    """End the helper if it is still compiling (Numba writes each cache file whole, by
    rename, so an interrupted helper leaves no partial entry)."""
    if helper is not None and helper.poll() is None:
        helper.terminate()
        helper.wait()


def warm(n: int = 8) -> None:
    """Call every LATE kernel once, in LATE's order, as the tracker does, on n
    hypotheses per limb of a default subject; nothing the tracker needs earlier is called
    (the tracker compiles that itself meanwhile)."""
    from types import SimpleNamespace

    from ..body.model import BodyModel
    from ..body.subject import Measurements, Subject
    from ..likelihoods.accel import G
    from ..simulate.session import default_camera
    from .geometry import PartGeometry
    from .particles import _systematic_resample, _systematic_resample_groups
    from .settings import TrackSettings
    from .tracker import _UPPER, FrameInput, Tracker

    model = BodyModel(Subject(Measurements()))
    geom = PartGeometry(model, default_camera())
    tracker = Tracker(model, geom, TrackSettings(particles=n), 0.1)
    tracker.hist = np.zeros((2, 9, 3))  # the sensors' last positions (Tracker.start)
    rng = np.random.default_rng(0)
    p_upper = np.zeros((4, n, 6))
    p_upper[:, :, 3:] = model.default_params().reshape(4, 1, 3)
    p_lower = np.zeros((4, n, 2))
    pose = SimpleNamespace(seg_R=np.repeat(np.eye(3)[None], 9, axis=0))
    f = np.zeros((9, 3))
    f[:, 2] = G
    obs = FrameInput(None, None, f, np.zeros((9, 3), np.int8), np.zeros((9, 3)),
                     np.ones(9, bool))
    Rt, ot = np.eye(3), np.array([0.0, 0.0, 1.0])
    # in LATE's order
    R, o, end = geom.upper_frames(Rt, ot, p_upper)
    geom.lower_frames(np.ascontiguousarray(R[:, 0]), np.ascontiguousarray(end[:, 0]), p_lower)
    Rl, el = geom.carried_lower(R, end, pose)
    geom.limbs_shapes(Rl, o, end, el)
    _systematic_resample(rng.normal(size=n), float(rng.random()))
    geom.project(o[:, 0])
    tracker._accel_limbs(_UPPER, R, o, obs, False)
    _systematic_resample_groups(rng.normal(size=(4, n)), rng.random(4))
    geom.limbs_upper_capsules(o, end)
    _silhouette_residuals(model, geom)


def _silhouette_residuals(model, geom) -> None:
    """The refinement's silhouette residuals (refine.run.fitted_well) of one body's shapes
    against a blank frame: the distance kernels, without the body's shapes (the tracker
    compiles those first; here they would compile again, for the helper's argument types)."""
    from ..likelihoods.extent import SilhouetteExtent
    from ..likelihoods.shapes import ROUND_BODY
    from ..refine.observations import FrameObs
    from ..refine.residuals import Residuals
    from ..refine.settings import RefineSettings
    from .geometry import Shapes

    mask = np.zeros((geom.cam.height, geom.cam.width), np.uint8)
    obs = FrameObs(mask.astype(np.float32), np.zeros((1, 2)), SilhouetteExtent(mask))
    shapes = Shapes.empty(ROUND_BODY, 1)
    for v in (shapes.a, shapes.b, shapes.ra, shapes.rb):
        v[...] = 1.0
    Residuals(model, geom, RefineSettings(), 0.1)._silhouette(obs, shapes, 4.0)


if __name__ == "__main__":
    from ..jit import LAZY_ENV

    os.environ[LAZY_ENV] = "1"  # before any kernel's module is imported
    if hasattr(os, "nice"):
        os.nice(5)  # speculative work: never at the expense of the tracker
    warm()
