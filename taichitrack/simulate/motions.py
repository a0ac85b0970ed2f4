"""Built-in test motions: the paper's five simple actions and the Tai-Chi sequence.

Every motion is a :class:`~taichitrack.simulate.motion.Motion` built from keyframes. It
starts in the reference pose (standing, arms hanging, palms facing the thighs) and holds it
for :data:`HOLD_S` seconds, then performs its action with human timing, and ends back in
the reference pose. Keyframes are written in the body frame (degrees, metres) and placed
in the world at floor position (x, y) facing ``yaw``; subject parameters (state indices
26-37) are those of ``model.reference_state()``.

Between keyframes the motion uses :class:`Motion`'s quintic Hermite segments, but with
*monotone* key velocities (zero where a coordinate has an extremum or a hold, Catmull-Rom
limited to twice the smaller neighbouring secant elsewhere), so no coordinate overshoots a
keyframe: a joint at its limit (straight elbow, straight knee) never leaves the limits, and
holds are exact. Keyframe angles are clipped to the model's joint limits.

In "tai-chi" the feet stay planted: at every keyframe the hip abduction, hip flexion and
knee flexion of both legs are solved (:func:`plant_feet`) so that the ankles stay where they
are in the reference pose while the pelvis shifts, sinks and turns; :func:`foot_drift`
measures how far they move in between.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..body.model import TORSO_LIMITS, BodyModel
from ..body.state import JOINTS, limb_angles
from .motion import Motion

#: Seconds every built-in motion holds the reference pose at its start.
HOLD_S = 1.5

BUILTIN = ("hands-on-hips", "check-watch", "circling", "arms-folded", "extension", "tai-chi")

_ANKLES = (JOINTS.index("l_ankle"), JOINTS.index("r_ankle"))
_Z = (0.0, 0.0, 0.0, 0.0, 0.0)


class Key(NamedTuple):
    """One keyframe in the body frame.

    ``left``/``right``: arm angles in degrees (shoulder abduction, flexion, rotation, elbow
    flexion, supination); ``pelvis``: (forward, left, up) offset of the pelvis from the
    reference, metres; ``torso``: (yaw, pitch, roll) relative to the reference, degrees;
    ``hip_turn``: fraction of the torso yaw taken by the hips' internal/external rotation
    (the rest turns the knees with the torso) when the feet are planted.
    """

    t: float
    left: tuple = _Z
    right: tuple = _Z
    pelvis: tuple = (0.0, 0.0, 0.0)
    torso: tuple = (0.0, 0.0, 0.0)
    hip_turn: float = 0.7


# -- helpers -------------------------------------------------------------------------------
def clip_to_limits(model: BodyModel, state: np.ndarray) -> np.ndarray:
    """A copy of a (38,) state with joint angles and torso pitch/roll clipped to the limits."""
    st = np.array(state, dtype=np.float64)
    for limb in range(4):
        sl = limb_angles(limb)
        st[sl] = np.clip(st[sl], model.limits[limb, :, 0], model.limits[limb, :, 1])
    st[4:6] = np.clip(st[4:6], TORSO_LIMITS[:, 0], TORSO_LIMITS[:, 1])
    return st


def limit_violation(model: BodyModel, states: np.ndarray) -> float:
    """Largest amount (radians) by which any angle of (N, 38) states exceeds its limit."""
    states = np.atleast_2d(states)
    lo = np.concatenate([model.limits[:, :, 0].ravel(), TORSO_LIMITS[:, 0]])
    hi = np.concatenate([model.limits[:, :, 1].ravel(), TORSO_LIMITS[:, 1]])
    q = np.concatenate([states[:, 6:26], states[:, 4:6]], axis=1)
    return float(max(np.max(lo - q), np.max(q - hi), 0.0))


def ankle_positions(model: BodyModel, state: np.ndarray) -> np.ndarray:
    """(2, 3) left and right ankle positions of a (38,) state, metres, world."""
    return model.forward(state).joints[list(_ANKLES)]


def plant_feet(model: BodyModel, state: np.ndarray, ankles: np.ndarray,
               iterations: int = 30, tol: float = 1e-7) -> np.ndarray:
    """Solve both legs' hip abduction, hip flexion and knee flexion of a (38,) state so
    that the ankles reach ``ankles`` (2, 3) m (Newton steps, numerical Jacobian); hip and
    knee rotations are kept. Returns the new state (clipped to the joint limits)."""
    st = np.array(state, dtype=np.float64)
    cols = np.array([[16, 17, 19], [21, 22, 24]])  # per leg: abduction, flexion, knee
    st[cols[:, 2]] = np.maximum(st[cols[:, 2]], np.radians(25.0))  # bent-knee branch
    eps = 1e-6
    for _ in range(iterations):
        r = ankle_positions(model, st) - ankles
        if np.max(np.abs(r)) < tol:
            break
        jac = np.zeros((2, 3, 3))
        for k in range(3):
            sp = st.copy()
            sp[cols[:, k]] += eps
            jac[:, :, k] = (ankle_positions(model, sp) - ankles - r) / eps
        for leg in range(2):
            step = np.linalg.solve(jac[leg], -r[leg])
            st[cols[leg]] += np.clip(step, -0.2, 0.2)
        st = clip_to_limits(model, st)
    return st


def foot_drift(model: BodyModel, motion: Motion, times=None) -> float:
    """Largest distance (m) either ankle moves from where it is at t = 0 (over ``times``;
    default every 20 ms of the motion)."""
    if times is None:
        times = np.arange(0.0, motion.duration + 1e-9, 0.02)
    states = motion.states(times)
    a0 = ankle_positions(model, states[0])
    return float(max(np.max(np.linalg.norm(ankle_positions(model, s) - a0, axis=1))
                     for s in states))


def monotone_velocities(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(K, D) key velocities for quintic Hermite segments that never overshoot the keys:
    Catmull-Rom, set to 0 at extrema/holds and limited to twice the smaller neighbouring
    secant slope (which keeps each segment with zero end accelerations monotone)."""
    d = np.diff(x, axis=0) / np.diff(t)[:, None]
    v = np.zeros_like(x)
    if len(t) > 2:
        cr = (x[2:] - x[:-2]) / (t[2:] - t[:-2])[:, None]
        dl, dr = d[:-1], d[1:]
        bound = 2.0 * np.minimum(np.abs(dl), np.abs(dr))
        v[1:-1] = np.where(dl * dr > 0, np.sign(cr) * np.minimum(np.abs(cr), bound), 0.0)
    return v


# -- keyframes of the built-in motions -----------------------------------------------------
def _hands_on_hips() -> list[Key]:
    """Hands on the hips: both hands move to the iliac crests, elbows out to the sides,
    hold for 3.3 s, back down. 9.5 s."""
    hips = (32, -10, 80, 77, 0)
    return [Key(3.2, hips, hips), Key(6.5, hips, hips), Key(8.3), Key(9.5)]


def _check_watch() -> list[Key]:
    """Checking the watch: the left forearm comes up across the front of the chest, wrist
    pronated (back of the wrist up, towards the eyes), a small turn of the wrist while
    reading, then down again; the right arm stays down. 9 s."""
    up = (8, 34, 45, 92, -60)
    read = (8, 38, 45, 95, -70)
    return [Key(3.2, up), Key(4.2, read), Key(5.8, read), Key(7.5), Key(9.0)]


def _circling(turns: int = 2, step: float = 0.4) -> list[Key]:
    """Circling: both arms, nearly straight, swing out sideways and make ``turns`` big
    circles about the lateral axis (down-side, forward, overhead-side, backward; shoulder
    abduction 30-150 deg, flexion -45..45 deg), 8 keys per circle ``step`` s apart (slower
    on the first and last two, easing in and out), then come down. 2 circles: 11.5 s."""
    n = 8 * turns
    steps = np.full(n, step)
    steps[[0, -1]] *= 1.6
    steps[[1, -2]] *= 1.3
    t = 2.5
    keys = [Key(t, (30, 0, 0, 5, 0), (30, 0, 0, 5, 0))]
    for i in range(1, n + 1):
        th = np.pi + 2 * np.pi * i / 8  # pi: bottom of the circle; then forward, up, back
        q = (90 + 60 * np.cos(th), -45 * np.sin(th), 0, 5, 0)
        t += steps[i - 1]
        keys.append(Key(t, q, q))
    return keys + [Key(t + 1.2), Key(t + 1.9)]


def _arms_folded() -> list[Key]:
    """Hands folded across the chest: the left forearm goes across first, close to the
    chest, the right one over and in front of it (wrists past the midline), hold, unfold in
    the reverse order. 10.5 s."""
    fl = (-5, 30, 79, 92, 20)
    fr = (-7, 28, 68, 64, 0)
    return [Key(3.0, fl), Key(4.3, fl, fr), Key(7.0, fl, fr), Key(8.3, fl), Key(9.6),
            Key(10.5)]


def _extension() -> list[Key]:
    """Extension: both straight arms stretch forward to horizontal, continue overhead,
    come down in front to the sides, then rise sideways to horizontal (palms down) and
    come down. 11.5 s."""
    fwd, up, side = (0, 90, 0, 0, 0), (0, 165, 0, 0, 0), (90, 0, 0, 0, 0)
    return [Key(3.0, fwd, fwd), Key(3.6, fwd, fwd), Key(5.0, up, up), Key(5.7, up, up),
            Key(7.3), Key(8.8, side, side), Key(9.4, side, side), Key(10.9), Key(11.5)]


def _tai_chi() -> list[Key]:
    """Grasp the Sparrow's Tail: ward off, roll back, press, push (24 s).

    Sink (knees bend, pelvis drops 4-6 cm) and hold the ball (right hand on top, weight to
    the right); ward off: weight forward-left, left forearm rounded across the chest at
    shoulder height, palm in, right hand down by the hip; roll back: both hands reach
    forward, palms turning (left down, right up), then the waist turns 35 deg to the right
    while the weight shifts back-right and the hands are drawn down and back; press: the
    waist turns back, the right palm comes onto the left wrist (forearms crossing in front
    of the chest) and both press forward with the weight; push: hands separate, sit back
    drawing them to the chest, then shift forward pushing both palms out at chest height;
    finally stand up and lower the arms. The feet stay planted throughout.
    """
    low = -0.03
    float_ = (10, 35, 10, 30, 0)
    ball_r, ball_l = (10, 45, 50, 90, -60), (5, 15, 40, 80, 80)
    ward_l, ward_r = (13, 49, 58, 84, 50), (12, 10, 30, 30, -60)
    reach_l, reach_r = (10, 55, 50, 60, -70), (5, 40, 50, 70, 80)
    rb_l, rb_r = (7, 36, 65, 70, -40), (25, 0, 20, 50, 60)
    lift_r = (0, 20, 60, 70, -40)
    press_l, press_r = (-2, 49, 63, 62, 50), (-6, 30, 56, 65, -80)
    draw, push = (15, 6, 20, 107, -80), (14, 57, 23, 44, -70)
    down = (5, 15, 10, 20, -40)
    return [
        Key(3.0, float_, float_, (0.0, 0.0, -0.025)),
        Key(4.4, ball_l, ball_r, (-0.02, -0.06, low), (-10, 0, 0)),
        Key(6.4, ward_l, ward_r, (0.07, 0.04, low), (5, 0, 0)),
        Key(7.2, ward_l, ward_r, (0.075, 0.04, low), (5, 0, 0)),
        Key(8.6, reach_l, reach_r, (0.06, 0.03, low), (10, 0, 0)),
        Key(11.0, rb_l, rb_r, (-0.07, -0.05, low - 0.01), (-35, 0, 0)),
        Key(12.0, rb_l, lift_r, (-0.06, -0.04, low - 0.01), (-22, 0, 0)),
        Key(13.8, press_l, press_r, (0.07, 0.0, low), (0, 2, 0)),
        Key(14.6, press_l, press_r, (0.08, 0.0, low), (0, 2, 0)),
        Key(16.0, draw, draw, (-0.06, 0.0, low), (0, 0, 0)),
        Key(16.8, draw, draw, (-0.065, 0.0, low - 0.005), (0, 0, 0)),
        Key(18.8, push, push, (0.08, 0.0, -0.045), (0, 3, 0)),
        Key(19.6, push, push, (0.085, 0.0, -0.045), (0, 3, 0)),
        Key(21.5, down, down, (0.0, 0.0, -0.03)),
        Key(23.0),
        Key(24.0),
    ]


_SPECS = {"hands-on-hips": (_hands_on_hips, False), "check-watch": (_check_watch, False),
          "circling": (_circling, False), "arms-folded": (_arms_folded, False),
          "extension": (_extension, False), "tai-chi": (_tai_chi, True)}

#: Interval (s, default timing) in which each motion holds its main posture (circling:
#: in which the arms go round).
HOLD_WINDOWS = {"hands-on-hips": (3.2, 6.5), "check-watch": (4.2, 5.8),
                "circling": (2.5, 9.62), "arms-folded": (4.3, 7.0), "extension": (5.0, 5.7),
                "tai-chi": (13.8, 14.6)}


def keyframes(name: str, model: BodyModel, x=0.0, y=0.0, yaw=0.0):
    """Times (K,) s and states (K, 38) of a built-in motion's keyframes (default timing)."""
    if name not in _SPECS:
        raise ValueError(f"unknown motion {name!r}; expected one of: {', '.join(BUILTIN)}")
    make, planted = _SPECS[name]
    ref = model.reference_state(x, y, yaw)
    feet = ankle_positions(model, ref)
    keys = [Key(0.0), Key(HOLD_S)] + make()
    c, s = np.cos(yaw), np.sin(yaw)
    out = []
    for k in keys:
        st = ref.copy()
        st[6:11] = np.radians(k.left)
        st[11:16] = np.radians(k.right)
        dx, dy, dz = k.pelvis
        st[0:3] += (c * dx - s * dy, s * dx + c * dy, dz)
        st[3:6] += np.radians(k.torso)
        if planted:
            turn = np.radians(k.torso[0])
            # keep the knees over the feet: the hips rotate against the torso's yaw
            st[[18, 23]] = (k.hip_turn * turn, -k.hip_turn * turn)
            st[[20, 25]] = (0.5 * (1 - k.hip_turn) * turn, -0.5 * (1 - k.hip_turn) * turn)
            if np.any(st[0:6] != ref[0:6]):
                st = plant_feet(model, st, feet)
        out.append(clip_to_limits(model, st))
    t, x_keys = np.array([k.t for k in keys]), np.array(out)
    if planted:
        t, x_keys = _refine_planted(model, t, x_keys, feet)
    return t, x_keys


def _monotone_motion(t, x_keys, name="") -> Motion:
    motion = Motion.from_keyframes(t, x_keys, name)
    # Replace the Catmull-Rom key velocities by monotone ones (no overshoot of the keys);
    # the pelvis' floor coordinates in the frame the subject faces at t = 0, so that the
    # path does not depend on where the subject stands.
    c, s = np.cos(x_keys[0, 3]), np.sin(x_keys[0, 3])
    rot = np.array([[c, -s], [s, c]])
    local = x_keys.copy()
    local[:, 0:2] = (x_keys[:, 0:2] - x_keys[0, 0:2]) @ rot
    v = monotone_velocities(motion.t, local)
    v[:, 0:2] = v[:, 0:2] @ rot.T
    if getattr(motion, "_v", None) is None or motion._v.shape != v.shape:
        raise RuntimeError("Motion internals changed: cannot set monotone key velocities")
    motion._v = v
    return motion


def _refine_planted(model, t, x_keys, feet, tol=0.01, rounds=4):
    """Insert keys (legs re-planted) in the middle of every segment where an ankle drifts
    more than ``tol`` m between the keys, until none does (or after ``rounds``)."""
    for _ in range(rounds):
        motion = _monotone_motion(t, x_keys)
        new_t = []
        for t0, t1 in zip(t[:-1], t[1:], strict=True):
            probe = motion.states(t0 + (t1 - t0) * np.array([0.25, 0.5, 0.75]))
            if max(np.max(np.linalg.norm(ankle_positions(model, s) - feet, axis=1))
                   for s in probe) > tol:
                new_t.append(0.5 * (t0 + t1))
        if not new_t:
            break
        mid = motion.states(np.array(new_t))
        mid[:, 26:] = x_keys[0, 26:]  # subject parameters exactly as in the reference
        new_x = [plant_feet(model, s, feet) for s in mid]
        order = np.argsort(np.concatenate([t, new_t]))
        t = np.concatenate([t, new_t])[order]
        x_keys = np.concatenate([x_keys, new_x])[order]
    return t, x_keys


def builtin_motion(name: str, model: BodyModel, seconds: float | None = None, x=0.0, y=0.0,
                   yaw=0.0) -> Motion:
    """The built-in motion ``name`` (one of :data:`BUILTIN`) for ``model``'s subject,
    standing at floor position (x, y) m facing ``yaw`` rad.

    ``seconds``: total duration. The reference hold keeps its :data:`HOLD_S` s and the rest
    of the keyframes is time-scaled (uniformly) to fill the remaining time, so the action
    is performed faster or slower; must exceed ``HOLD_S + 1``. Default durations: 9.5 s
    (hands-on-hips), 9 s (check-watch), 11.5 s (circling), 10.5 s (arms-folded), 11.5 s
    (extension), 24 s (tai-chi).
    """
    t, x_keys = keyframes(name, model, x, y, yaw)
    if seconds is not None:
        if not np.isfinite(seconds) or seconds <= HOLD_S + 1.0:
            raise ValueError(f"seconds must exceed {HOLD_S + 1.0} s, got {seconds!r}")
        scale = (seconds - HOLD_S) / (t[-1] - HOLD_S)
        t = np.where(t > HOLD_S, HOLD_S + (t - HOLD_S) * scale, t)
    return _monotone_motion(t, x_keys, name)
