"""Automatic initialisation from the reference pose at the start of the session.

The subject stands in the reference pose facing the camera (within about 30 degrees) for
the first second: the joint angles are zero and the subject parameters come from the
subject file, so only the floor position (x, y) and the heading remain. They are found by a
grid search that matches the whole reference-pose body against the first silhouette (both
ways: model pixels outside the silhouette and silhouette pixels the model misses), then
refined by running the part filters on the first frame.
"""

from __future__ import annotations

import numpy as np

from ..body.model import BodyModel
from ..likelihoods.accel import G
from ..likelihoods.silhouette import SilhouetteScorer
from .geometry import PartGeometry


def floor_point_below(geom: PartGeometry, mask: np.ndarray) -> np.ndarray | None:
    """Where the bottom centre of the silhouette meets the floor z=0: (2,) x, y metres."""
    ys, xs = np.nonzero(mask)
    if ys.size < 20:
        return None
    v = np.percentile(ys, 99.5)
    u = np.median(xs[ys > np.percentile(ys, 90)])
    cam = geom.cam
    ray_c = np.linalg.inv(cam.K) @ np.array([u, v, 1.0])
    ray_w = cam.R.T @ ray_c
    c = cam.center_world
    if ray_w[2] >= -1e-6:
        return None
    s = -c[2] / ray_w[2]
    return (c + s * ray_w)[:2]


def initial_state(model: BodyModel, geom: PartGeometry, scorer: SilhouetteScorer,
                  sigma_sil: float = 0.15, sigma_cov: float = 0.15,
                  yaw_range_deg: float = 35.0) -> np.ndarray:
    """(38,) reference-pose state that best explains the first silhouette (the scorer's),
    weighing the two silhouette terms as the tracker does (sigma_sil, sigma_cov)."""
    w = (1.0 / sigma_sil**2, 1.0 / sigma_cov**2)
    mask = scorer.mask
    fp = floor_point_below(geom, mask)
    cam_c = geom.cam.center_world
    if fp is None:
        fp = np.zeros(2)
    toward = cam_c[:2] - fp
    toward /= max(np.linalg.norm(toward), 1e-9)
    side = np.array([-toward[1], toward[0]])
    face = np.arctan2(toward[1], toward[0])  # heading that faces the camera
    # The silhouette's lowest point is the front of the feet on the floor, which fixes the
    # depth far better than the body's apparent size does (one pixel row ~ 3 cm there).
    toe = model.subject.shape.foot_length
    fp = fp - toward * toe
    cands = []
    for d in np.arange(-0.12, 0.121, 0.03):
        for lat in np.arange(-0.1, 0.101, 0.025):
            for yaw in np.deg2rad(np.arange(-yaw_range_deg, yaw_range_deg + 0.1, 5.0)):
                xy = fp - toward * d + side * lat
                cands.append(model.reference_state(xy[0], xy[1], face + yaw))
    cands = np.array(cands)

    def prior(states):
        """Log-prior x 2 (the score's units): standing where the feet meet the floor (sd
        4 cm along the line of sight). No prior on the heading within the searched range:
        one of facing the camera (sd 15 degrees) held a subject turned by 20 degrees at
        about 0, and the tracker kept the error (docs/method.md)."""
        dd = (states[:, 0:2] - fp) @ toward
        return -((dd / 0.04) ** 2)

    best = cands[int(np.argmax(_body_score(geom, cands, scorer, w) + prior(cands)))]
    fine = []  # finer pass around the best candidate
    for d in np.arange(-0.03, 0.031, 0.01):
        for lat in np.arange(-0.03, 0.031, 0.015):
            for yaw in np.deg2rad(np.arange(-6.0, 6.1, 2.0)):
                st = best.copy()
                st[0:2] += -toward * d + side * lat
                st[3] += yaw
                fine.append(st)
    fine = np.array(fine)
    best = fine[int(np.argmax(_body_score(geom, fine, scorer, w) + prior(fine)))]
    return refine_subject(model, geom, scorer, best, w)


#: subject parameters refined from the reference pose, one at a time (both sides at
#: once): state indices of the left and right copies and the search range (x the value)
_REFINE = (((34, 37), "thigh_length"), ((28, 31), "upper_arm_length"),
           ((26, 29), "shoulder_offset_y"), ((32, 35), "hip_offset_y"))


def refine_subject(model: BodyModel, geom: PartGeometry, scorer: SilhouetteScorer,
                   state: np.ndarray, w=(1.0, 1.0), rel: float = 0.12) -> np.ndarray:
    """The hard-to-measure subject parameters from the reference pose (the paper's
    parameters l0,x, l0,y and the upper segments' lengths): one-dimensional searches of
    +-``rel`` around the subject file's values, with the pelvis kept on the legs."""
    st = state.copy()
    for idx, _name in _REFINE:
        cands = []
        for f in np.linspace(1 - rel, 1 + rel, 13):
            c = st.copy()
            c[list(idx)] *= f
            if idx == (34, 37):  # longer thighs lift the pelvis
                c[2] = st[2] + (c[34] - st[34])
            cands.append(c)
        cands = np.array(cands)
        st = cands[int(np.argmax(_body_score(geom, cands, scorer, w)))]
    return st


#: the feet's radius is searched over these multiples of the subject file's value
FOOT_FACTORS = np.linspace(0.75, 1.5, 13)


def fit_foot_radius(geom: PartGeometry, scorer: SilhouetteScorer, state: np.ndarray,
                    base: float, sigma_sil: float = 0.15, sigma_cov: float = 0.15) -> float:
    """The feet's silhouette radius (m) that best explains the first silhouette with the
    body in ``state`` (the start's (38,) reference-pose state): ``base`` (the subject
    file's ``foot_radius``, m) times the best of FOOT_FACTORS, scored as
    ``initial_state`` scores (sigma_sil, sigma_cov); of radii that score alike, the
    nearest the file's.

    A shoe is taller than the subject file's foot, and where the subject stands turned its
    side shows: a foot too thin leaves a strip of the silhouette unexplained along each
    shoe, which the coverage term would have the body come nearer the camera to cover
    (docs/method.md). Leaves ``geom`` with the radius it found."""
    w = (1.0 / sigma_sil**2, 1.0 / sigma_cov**2)
    scores = []
    for f in FOOT_FACTORS:
        geom.set_foot_radius(base * f)
        scores.append(_body_score(geom, state[None], scorer, w)[0])
    # of those that score best alike (whole pixels and cells), the nearest the file's
    best = np.flatnonzero(np.asarray(scores) == max(scores))
    radius = float(base * FOOT_FACTORS[best[np.argmin(np.abs(FOOT_FACTORS[best] - 1.0))]])
    geom.set_foot_radius(radius)
    return radius


def calibrate_mounting(mount_R: np.ndarray, f: np.ndarray, valid: np.ndarray,
                       sat: np.ndarray) -> np.ndarray:
    """Sensor-to-segment calibration from the reference pose.

    In the reference pose every segment's frame has its z axis straight up (CONVENTIONS.md),
    so each sensor at rest reads +g along its segment's z. Each sensor is turned by the
    smallest rotation that makes the mean of its readings over the hold point that way:
    a sensor strapped on a few degrees off is corrected in its two tilts (a turn about
    the vertical cannot be seen, and is left as it is).

    Args:
        mount_R: (9, 3, 3) float64, each sensor's axes in its segment's frame (columns).
        f: (K, 9, 3) float64 readings during the hold, m/s^2, sensor frames.
        valid: (K, 9) bool readings present; sat: (K, 9, 3) int8 saturation flags.
    Returns:
        (9, 3, 3) float64, the corrected mounting (a sensor with fewer than 3 usable
        readings, or reading far from 1 g, keeps its own).
    """
    out = np.array(mount_R, dtype=np.float64, copy=True)
    for s in range(out.shape[0]):
        ok = valid[:, s] & ~(sat[:, s] != 0).any(axis=-1)
        if ok.sum() < 3:
            continue
        mean = f[ok, s].mean(axis=0)
        g = np.linalg.norm(mean)
        if not 0.8 * G < g < 1.2 * G:  # the subject was not holding still
            continue
        out[s] = out[s] @ _rotation_between(out[s].T @ _UP, mean / g).T
    return out


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking unit vector a (3,) onto unit vector b (3,)."""
    v = np.cross(a, b)
    s, c = float(np.linalg.norm(v)), float(a @ b)
    if s < 1e-12:
        return np.eye(3)
    k = v / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    ang = np.arctan2(s, c)
    return np.eye(3) + np.sin(ang) * K + (1.0 - np.cos(ang)) * (K @ K)


_UP = np.array([0.0, 0.0, 1.0])


def _body_score(geom: PartGeometry, states: np.ndarray, scorer: SilhouetteScorer,
                w=(1.0, 1.0)):
    """Both-ways silhouette agreement of whole-body hypotheses (higher is better)."""
    out = scorer.score(geom.body_shapes(states), scorer.fg_bits[None])
    precision = 1.0 - out[:, 0] / out[:, 1]
    recall = out[:, 2] / max(int(scorer.fg.sum()), 1)
    return -(w[0] * (1 - precision) ** 2 + w[1] * (1 - recall) ** 2)
