"""The built-in motions (taichitrack.simulate.motions)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from taichitrack.body.model import BodyModel, rotation_zyx
from taichitrack.body.state import JOINTS
from taichitrack.body.subject import Subject
from taichitrack.simulate.motion import Motion
from taichitrack.simulate.motions import (
    BUILTIN,
    HOLD_S,
    HOLD_WINDOWS,
    ankle_positions,
    builtin_motion,
    clip_to_limits,
    foot_drift,
    limit_violation,
    monotone_velocities,
    plant_feet,
)

MODEL = BodyModel(Subject())
DT = 0.01
J = {n: i for i, n in enumerate(JOINTS)}


@cache
def _motion(name: str) -> Motion:
    return builtin_motion(name, MODEL)


@cache
def _dense(name: str):
    mo = _motion(name)
    t = np.arange(0.0, mo.duration + 1e-9, DT)
    x = mo.states(t)
    return t, x, MODEL.joints(x)


def _body(state, p):
    """World point p -> body frame at the pelvis of ``state``."""
    return rotation_zyx(*state[3:6]).T @ (np.asarray(p) - state[0:3])


def _hold_state(name, frac=0.5):
    t0, t1 = HOLD_WINDOWS[name]
    return _motion(name).states([t0 + frac * (t1 - t0)])[0]


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ValueError) as exc:
        builtin_motion("moonwalk", MODEL)
    for name in BUILTIN:
        assert name in str(exc.value)


@pytest.mark.parametrize("name", BUILTIN)
def test_starts_and_holds_the_reference_pose(name):
    mo = _motion(name)
    ref = MODEL.reference_state()
    x = mo.states([0.0, 0.5, 1.0, HOLD_S])
    assert np.max(np.abs(x - ref)) < 1e-9
    assert mo.name == name


@pytest.mark.parametrize("name", BUILTIN)
def test_durations(name):
    d = _motion(name).duration
    if name == "tai-chi":
        assert 20.0 <= d <= 25.0
    else:
        assert 8.0 <= d <= 12.0
    # it actually moves after the hold and ends back in the reference pose
    x = _dense(name)[1]
    assert np.max(np.abs(x - x[0])) > np.radians(20)
    assert np.max(np.abs(x[-1] - x[0])) < 1e-9


@pytest.mark.parametrize("name", BUILTIN)
def test_within_joint_limits_and_parameters_unchanged(name):
    _, x, _ = _dense(name)
    assert np.all(np.isfinite(x))
    assert limit_violation(MODEL, x) < 1e-9
    ref = MODEL.reference_state()
    keys = _motion(name).x
    assert np.array_equal(keys[:, 26:], np.broadcast_to(ref[26:], (len(keys), 12)))
    assert np.max(np.abs(x[:, 26:] - ref[26:])) < 1e-12


@pytest.mark.parametrize("name", BUILTIN)
def test_smooth_joint_accelerations(name):
    _, _, joints = _dense(name)
    assert np.all(np.isfinite(joints))
    acc = np.diff(joints, 2, axis=0) / DT**2
    assert np.max(np.linalg.norm(acc, axis=2)) < 20.0
    jerk_free = np.diff(joints, 3, axis=0) / DT**3  # finite: no jumps in acceleration
    assert np.max(np.linalg.norm(jerk_free, axis=2)) < 500.0


@pytest.mark.parametrize("name", BUILTIN[:-1])
def test_simple_actions_keep_the_feet_and_pelvis_still(name):
    _, x, joints = _dense(name)
    keys = _motion(name).x
    assert np.array_equal(keys[:, 0:6], keys[:1, 0:6].repeat(len(keys), axis=0))
    assert np.max(np.abs(x[:, 0:6] - x[0, 0:6])) < 1e-12
    ankles = joints[:, [J["l_ankle"], J["r_ankle"]]]
    assert np.max(np.abs(ankles - ankles[0])) < 1e-9


def test_tai_chi_feet_stay_planted():
    mo = _motion("tai-chi")
    assert foot_drift(MODEL, mo, np.arange(0.0, mo.duration, DT)) < 0.06
    _, _, joints = _dense("tai-chi")
    ankles = joints[:, [J["l_ankle"], J["r_ankle"]]]
    assert np.max(np.linalg.norm(ankles - ankles[0], axis=2)) < 0.06


def test_tai_chi_weight_shifts_turns_and_knees():
    _, x, _ = _dense("tai-chi")
    ref = MODEL.reference_state()
    assert np.degrees(np.ptp(x[:, 3])) >= 25.0
    assert np.degrees(np.max(np.abs(x[:, 3]))) <= 40.0
    assert 0.05 <= np.ptp(x[:, 0]) <= 0.2  # forward / back
    assert 0.05 <= np.ptp(x[:, 1]) <= 0.2  # sideways
    drop = ref[2] - np.min(x[:, 2])
    assert 0.02 <= drop <= 0.08
    knees = np.degrees(x[:, [19, 24]])
    assert 20.0 <= knees.max() <= 40.0
    assert np.all(knees[(_dense("tai-chi")[0] > 5) & (_dense("tai-chi")[0] < 20)] > 15.0)


def test_tai_chi_press_crosses_the_forearms_and_push_goes_forward():
    st = _hold_state("tai-chi")
    P = MODEL.forward(st).joints
    lw, rw = _body(st, P[J["l_wrist"]]), _body(st, P[J["r_wrist"]])
    le, re = _body(st, P[J["l_elbow"]]), _body(st, P[J["r_elbow"]])
    assert lw[1] < rw[1] and le[1] > 0 > re[1]  # crossed in front of the chest
    assert min(lw[0], rw[0]) > 0.25
    push = _motion("tai-chi").states([19.2])[0]
    Q = MODEL.forward(push).joints
    for j in ("l_wrist", "r_wrist"):
        w = _body(push, Q[J[j]])
        assert w[0] > 0.4 and 0.15 < w[2] < 0.5


def test_hands_on_hips():
    st = _hold_state("hands-on-hips")
    P = MODEL.forward(st).joints
    for side in "lr":
        w, h = P[J[f"{side}_wrist"]], P[J[f"{side}_hip"]]
        assert np.linalg.norm(w - h) < 0.15
        assert abs(_body(st, w)[1]) > abs(_body(st, h)[1])  # lateral of the hip centre
        assert abs(_body(st, P[J[f"{side}_elbow"]])[1]) > 0.3  # elbows out


def test_arms_folded_cross_the_midline():
    for frac in (0.0, 0.5, 1.0):
        st = _hold_state("arms-folded", frac)
        P = MODEL.forward(st).joints
        lw, rw = _body(st, P[J["l_wrist"]]), _body(st, P[J["r_wrist"]])
        assert lw[1] < 0.05 and rw[1] > -0.05
        assert lw[0] > 0.1 and rw[0] > 0.1  # in front of the chest


def test_check_watch_raises_the_left_forearm_only():
    st = _hold_state("check-watch")
    ref = MODEL.reference_state()
    P = MODEL.forward(st).joints
    w = _body(st, P[J["l_wrist"]])
    assert w[0] > 0.2 and abs(w[1]) < 0.1 and w[2] > 0.25  # in front of the chest
    assert np.array_equal(_dense("check-watch")[1][:, 11:16],
                          np.broadcast_to(ref[11:16], (len(_dense("check-watch")[0]), 5)))


def test_circling_and_extension_make_big_arm_movements():
    for name in ("circling", "extension"):
        joints = _dense(name)[2]
        for j in ("l_wrist", "r_wrist"):
            assert np.ptp(joints[:, J[j], 2]) > 0.6
    wl = _dense("circling")[2][:, J["l_wrist"]]
    assert np.ptp(wl[:, 0]) > 0.6  # forward and backward of the shoulder
    up = _hold_state("extension")
    assert MODEL.forward(up).joints[J["l_wrist"], 2] > MODEL.forward(up).joints[J["head"], 2]


def test_seconds_rescales_after_the_hold():
    mo = builtin_motion("hands-on-hips", MODEL, seconds=6.0)
    assert mo.duration == pytest.approx(6.0)
    ref = MODEL.reference_state()
    assert np.max(np.abs(mo.states([0.0, 1.0, HOLD_S]) - ref)) < 1e-9
    slow = builtin_motion("tai-chi", MODEL, seconds=30.0)
    assert slow.duration == pytest.approx(30.0)
    assert foot_drift(MODEL, slow) < 0.06
    with pytest.raises(ValueError):
        builtin_motion("circling", MODEL, seconds=2.0)


def test_placement_in_the_world():
    x0, y0, yaw = 1.2, -0.4, np.radians(30)
    mo = builtin_motion("tai-chi", MODEL, x=x0, y=y0, yaw=yaw)
    ref = MODEL.reference_state(x0, y0, yaw)
    assert np.max(np.abs(mo.states([0.0, 1.0]) - ref)) < 1e-9
    assert foot_drift(MODEL, mo) < 0.06
    base = _motion("tai-chi")
    t = np.arange(0.0, base.duration, 0.5)
    a, b = base.states(t), mo.states(t)
    assert np.allclose(a[:, 4:], b[:, 4:], atol=1e-6)
    assert np.allclose(b[:, 3] - a[:, 3], yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    off = a[:, 0:2] - a[0, 0:2]
    assert np.allclose(b[:, 0:2] - b[0, 0:2], off @ np.array([[c, s], [-s, c]]), atol=1e-6)


def test_plant_feet_reaches_the_ankles():
    ref = MODEL.reference_state()
    feet = ankle_positions(MODEL, ref)
    st = ref.copy()
    st[0:3] += (0.06, -0.05, -0.04)
    st[3] = np.radians(-20)
    solved = plant_feet(MODEL, st, feet)
    assert np.max(np.linalg.norm(ankle_positions(MODEL, solved) - feet, axis=1)) < 1e-5
    assert limit_violation(MODEL, solved) == 0.0
    assert np.all(solved[[19, 24]] > 0)  # knees bend the natural way


def test_clip_and_monotone_velocities():
    st = MODEL.reference_state()
    st[9] = -0.5  # elbow hyperextended
    st[4] = 3.0  # torso pitch
    c = clip_to_limits(MODEL, st)
    assert c[9] == 0.0 and limit_violation(MODEL, c) == 0.0
    assert limit_violation(MODEL, st) == pytest.approx(3.0 - np.radians(80))
    t = np.array([0.0, 1.0, 1.5, 3.0, 4.0])
    x = np.array([0.0, 0.0, 1.0, 1.2, 0.0])[:, None]
    v = monotone_velocities(t, x)
    assert v[0, 0] == 0 and v[1, 0] == 0 and v[-1, 0] == 0 and v[3, 0] == 0
    assert 0 < v[2, 0] <= 2 * 0.2 / 1.5 + 1e-12
