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
from ..likelihoods.silhouette import _capsule_cover, _capsule_outside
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


def initial_state(model: BodyModel, geom: PartGeometry, mask: np.ndarray, points: np.ndarray,
                  yaw_range_deg: float = 35.0) -> np.ndarray:
    """(38,) reference-pose state that best explains the first silhouette.

    Args:
        mask: (H, W) uint8 first silhouette, ideal image. points: (P, 2) its lattice points.
    """
    fp = floor_point_below(geom, mask)
    cam_c = geom.cam.center_world
    if fp is None:
        fp = np.zeros(2)
    toward = cam_c[:2] - fp
    toward /= max(np.linalg.norm(toward), 1e-9)
    side = np.array([-toward[1], toward[0]])
    face = np.arctan2(toward[1], toward[0])  # heading that faces the camera
    cands = []
    for d in np.arange(-0.6, 0.61, 0.05):
        for lat in np.arange(-0.15, 0.151, 0.05):
            for yaw in np.deg2rad(np.arange(-yaw_range_deg, yaw_range_deg + 0.1, 7.0)):
                xy = fp - toward * (d + 0.05) + side * lat
                cands.append(model.reference_state(xy[0], xy[1], face + yaw))
    cands = np.array(cands)
    scores = _body_score(geom, cands, mask, points)
    best = cands[int(np.argmax(scores))]
    # finer pass around the best candidate
    fine = []
    for d in np.arange(-0.05, 0.051, 0.0125):
        for lat in np.arange(-0.03, 0.031, 0.015):
            for yaw in np.deg2rad(np.arange(-6.0, 6.1, 2.0)):
                st = best.copy()
                st[0:2] += -toward * d + side * lat
                st[3] += yaw
                fine.append(st)
    fine = np.array(fine)
    return fine[int(np.argmax(_body_score(geom, fine, mask, points)))]


def _body_score(geom: PartGeometry, states: np.ndarray, mask: np.ndarray,
                points: np.ndarray) -> np.ndarray:
    prims = geom.body_primitives(states)
    out = np.zeros((len(states), 2))
    cov = np.zeros((len(states), points.shape[0]), np.uint8)
    for pr in prims:
        out += _capsule_outside(pr.a, pr.b, pr.ra, pr.rb, pr.round_ends, mask, 2.0)
        _capsule_cover(pr.a, pr.b, pr.ra, pr.rb, pr.round_ends, points, cov)
    precision = 1.0 - out[:, 0] / out[:, 1]
    recall = cov.mean(axis=1) if points.shape[0] else np.ones(len(states))
    return -((1 - precision) ** 2 + (1 - recall) ** 2)
