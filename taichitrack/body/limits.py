"""Joint limits on the pose, not on one of its two sets of angles.

A shoulder's or hip's three revolute joints (abduction q1, flexion q2, rotation q3; the
CPC chain of body.model) reach every rotation of the upper segment twice: (q1, q2, q3)
and (q1 + pi, pi - q2, q3 + pi) give the same segment frame, so the same limb, elbow or
knee and forearm or shank included, and the same sensor readings. The limits of
body.model.ARM_LIMITS are a box in these angles, and near two of its corners both sets
of one pose lie in it: an arm hanging with abduction near 170 degrees and flexion near
150 (the second set) is the same arm as abduction near -10, flexion near 30 (the first).
An arm swung up fast and brought down again can come back in the second set, where the
box pins it at its corner (rotation -90) while the same pose in the first set would move
on freely. Here:

- ``nearer_limits`` lets a step out of the box cross into the other set of the same pose
  when that set is nearer the limits *and* nearer neutral (smaller |flexion|). The other
  way, from the first set into the second, stays closed: crossing there would let a
  hanging arm twist past +-90 degrees, which the box forbids in the first set
  (measured: the walk's filter went from 94 to 106 mm with the crossing open both ways);
- ``aligned`` and ``nearest_set`` compare poses, not angles (the filter's weighted mean,
  the refinement's prior), and ``unwrapped`` keeps a trajectory in one set while it is
  smoothed.

The legs' box holds one set only (hip rotation +-45 degrees): nothing changes for them.
"""

from __future__ import annotations

import numpy as np

from .state import limb_angles

#: first state index of each limb's five angles (left arm, right arm, left leg, right leg)
LIMB_ANGLES = tuple(limb_angles(li).start for li in range(4))
#: (4, 3) state indices of each limb's shoulder or hip angles
_TRIPLES = np.array([[o, o + 1, o + 2] for o in LIMB_ANGLES])


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped into [-pi, pi)."""
    return (x + np.pi) % (2 * np.pi) - np.pi


def other_triple(q: np.ndarray) -> np.ndarray:
    """(..., 3) rad -> (..., 3) rad: the other (abduction, flexion, rotation) of the same
    upper-segment rotation, each wrapped into [-pi, pi)."""
    return np.stack([_wrap(q[..., 0] + np.pi), _wrap(np.pi - q[..., 1]),
                     _wrap(q[..., 2] + np.pi)], axis=-1)


def _sum3(x: np.ndarray) -> np.ndarray:
    """(..., 3) -> (...,) the sum over the last axis, as x.sum(-1) adds (the same numbers),
    without a reduction's overhead (it costs more than the additions on a short axis)."""
    return x[..., 0] + x[..., 1] + x[..., 2]


def _excess(q: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """(..., 3) angles, lim (..., 3, 2) -> (...,) summed distance outside the limits, rad."""
    return _sum3(np.maximum(lim[..., 0] - q, 0) + np.maximum(q - lim[..., 1], 0))


def nearer_limits(q: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """(..., 3) shoulder or hip angles (rad) -> the same poses, each in its other set where
    that set lies nearer the limits lim (3, 2) rad (or (..., 3, 2), broadcast to q's) and has
    the smaller |flexion| (the way out of the second set's corner, see above), otherwise
    its own. No clipping. Returns a new array.

    Only a pose outside the limits can have its other set nearer them, so the other set
    is computed for those alone (few of a filter's steps: the same result, 0.3 ms less
    per step of the four limbs' 500 hypotheses)."""
    q = np.asarray(q, dtype=np.float64)
    ex = _excess(q, lim)
    res = q.copy()
    out = ex > 0
    if out.any():
        qo = q[out]
        alt = other_triple(qo)
        swap = ((_excess(alt, np.broadcast_to(lim, q.shape + (2,))[out]) < ex[out])
                & (np.abs(alt[:, 1]) < np.abs(qo[:, 1])))
        res[out] = np.where(swap[:, None], alt, qo)
    return res


#: squared distance (rad^2) within which a pose's own set is always the nearer: the two
#: sets of a pose differ by pi or more in abduction and in rotation (other_triple), so
#: |alt - q| >= pi sqrt(2), and alt is the nearer to ref only if |q - ref| > pi / sqrt(2),
#: that is |q - ref|^2 > pi^2 / 2 (4.93); 4 leaves room for rounding
_OWN_SET_NEARER = 4.0


def aligned(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(..., 3) shoulder or hip angles (rad) -> the same poses, each in whichever of its two
    sets is nearer ref (broadcast to q's shape; squared distance in rad), so that they
    can be averaged. Returns a new array; the other set is computed only for the poses far
    enough from ref that it can be the nearer (``_OWN_SET_NEARER``)."""
    q = np.asarray(q, dtype=np.float64)
    ref = np.broadcast_to(ref, q.shape)
    d = q - ref
    d_own = _sum3(d * d)
    res = q.copy()
    far = d_own > _OWN_SET_NEARER
    if far.any():
        qf, rf = q[far], ref[far]
        alt = other_triple(qf)
        swap = _sum3((alt - rf) ** 2) < d_own[far]
        res[far] = np.where(swap[:, None], alt, qf)
    return res


def within_limits(states: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """A copy of states (..., 38) with every joint angle inside its limits (4, 5, 2) rad.

    Each limb's first three angles go through ``nearer_limits`` (the same pose exactly
    when the other set is inside), then every angle is clipped; a set inside the limits
    is kept as it is."""
    X = np.array(states, dtype=np.float64, copy=True)
    X[..., _TRIPLES] = nearer_limits(X[..., _TRIPLES], limits[:, :3])
    for li, o in enumerate(LIMB_ANGLES):
        X[..., o:o + 5] = np.clip(X[..., o:o + 5], limits[li, :, 0], limits[li, :, 1])
    return X


def nearest_set(states: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """centre (38,) repeated for states (N, 38), or one centre per state (N, 38), with each
    limb's first three angles in the set nearer that state's (squared distance in rad):
    (N, 38). A prior around ``centre`` then measures how far the pose moved, not how far
    its angles did."""
    C = np.array(np.broadcast_to(centre, states.shape), dtype=np.float64)
    c = C[:, _TRIPLES]  # (N, 4, 3)
    alt = other_triple(c)
    q = states[:, _TRIPLES]
    swap = ((alt - q) ** 2).sum(-1) < ((c - q) ** 2).sum(-1)  # (N, 4)
    if swap.any():
        C[:, _TRIPLES] = np.where(swap[..., None], alt, c)
    return C


def unwrapped(states: np.ndarray) -> np.ndarray:
    """A trajectory (T, 38) with each limb's shoulder or hip angles, frame after frame, in
    the set nearer the previous frame's (the same poses), so that they can be smoothed
    over time; ``within_limits`` brings them back."""
    X = np.array(states, dtype=np.float64, copy=True)
    for t in range(1, X.shape[0]):
        X[t, _TRIPLES] = aligned(X[t, _TRIPLES], X[t - 1, _TRIPLES])
    return X
