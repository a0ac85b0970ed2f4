"""Body model: CPC kinematics, known poses, camera, subject file, accelerometer model."""

import cv2
import numpy as np
import pytest

from taichitrack.body import cpc
from taichitrack.body.camera import Camera, look_at_camera
from taichitrack.body.model import LOWER_PART, UPPER_PART, BodyModel, rotation_zyx
from taichitrack.body.state import JOINTS, STATE_DIM, limb_angles
from taichitrack.body.subject import Subject
from taichitrack.errors import InputError
from taichitrack.likelihoods.accel import G, specific_force

D = np.pi / 2


@pytest.fixture(scope="module")
def model():
    return BodyModel(Subject())


def _j(model, state):
    return dict(zip(JOINTS, model.forward(state).joints))


def test_r_of_b_is_a_rotation_with_z_along_b():
    rng = np.random.default_rng(0)
    for _ in range(20):
        b = rng.normal(size=3)
        b /= np.linalg.norm(b)
        if b[2] < -0.99:
            continue
        R = cpc.r_of_b(b)[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], b, atol=1e-12)
    with pytest.raises(ValueError):
        cpc.r_of_b((0, 0, -1))


def test_closed_form_matches_the_paper_cpc_chain(model):
    rng = np.random.default_rng(1)
    for _ in range(10):
        st = model.reference_state(*rng.normal(size=2), rng.uniform(-3, 3))
        st[3:6] += rng.uniform(-0.5, 0.5, 3)
        st[6:26] = rng.uniform(-1.5, 1.5, 20)
        st[26:38] *= rng.uniform(0.9, 1.1, 12)
        pose = model.forward(st)
        for limb in range(4):
            T = model.limb_chain_cpc(limb, st)
            np.testing.assert_allclose(T[0][:3, 3], pose.seg_o[UPPER_PART[limb]], atol=1e-12)
            np.testing.assert_allclose(T[3][:3, 3], pose.seg_end[UPPER_PART[limb]], atol=1e-12)
            np.testing.assert_allclose(T[5][:3, 3], pose.seg_end[LOWER_PART[limb]], atol=1e-12)


def test_reference_pose_matches_the_measurements(model):
    m = model.m
    j = _j(model, model.reference_state())
    assert j["pelvis"][2] == pytest.approx(m.pelvis_height)
    assert j["neck"][2] - j["pelvis"][2] == pytest.approx(m.torso_length)
    assert j["head"][2] - j["neck"][2] == pytest.approx(m.neck_length)
    assert j["l_shoulder"][1] - j["r_shoulder"][1] == pytest.approx(m.shoulder_width)
    assert j["neck"][2] - j["l_shoulder"][2] == pytest.approx(m.shoulder_drop)
    assert j["l_hip"][1] - j["r_hip"][1] == pytest.approx(m.hip_width)
    assert j["pelvis"][2] - j["l_hip"][2] == pytest.approx(m.hip_drop)
    for prox, dist, length in (("l_shoulder", "l_elbow", m.upper_arm_length),
                               ("r_elbow", "r_wrist", m.forearm_length),
                               ("l_hip", "l_knee", m.thigh_length),
                               ("r_knee", "r_ankle", m.shank_length)):
        np.testing.assert_allclose(j[prox] - j[dist], [0, 0, length], atol=1e-12)
    assert j["l_ankle"][2] == pytest.approx(m.ankle_height)
    pose = model.forward(model.reference_state())
    for R in pose.seg_R:  # anatomical frames parallel to the body frame
        np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("limb,k,prox,dist,direction", [
    (0, 0, "l_shoulder", "l_wrist", (0, 1, 0)),     # left abduction: sideways out
    (1, 0, "r_shoulder", "r_wrist", (0, -1, 0)),
    (0, 1, "l_shoulder", "l_wrist", (1, 0, 0)),     # flexion: forward
    (1, 1, "r_shoulder", "r_wrist", (1, 0, 0)),
    (0, 3, "l_elbow", "l_wrist", (1, 0, 0)),        # elbow flexion: forearm forward
    (2, 0, "l_hip", "l_ankle", (0, 1, 0)),
    (3, 0, "r_hip", "r_ankle", (0, -1, 0)),
    (2, 1, "l_hip", "l_ankle", (1, 0, 0)),
    (2, 3, "l_knee", "l_ankle", (-1, 0, 0)),        # knee flexion: shank backwards
])
def test_known_poses(model, limb, k, prox, dist, direction):
    st = model.reference_state()
    st[limb_angles(limb).start + k] = D
    j = _j(model, st)
    v = j[dist] - j[prox]
    np.testing.assert_allclose(v / np.linalg.norm(v), direction, atol=1e-12)


def test_medial_rotation_and_supination(model):
    st = model.reference_state()
    st[6 + 3] = D  # left elbow flexed: forearm forward
    st[6 + 2] = D  # medial rotation swings it across the belly (-y)
    j = _j(model, st)
    np.testing.assert_allclose(j["l_wrist"] - j["l_elbow"], [0, -model.m.forearm_length, 0],
                               atol=1e-12)
    st = model.reference_state()
    st[6 + 3] = D
    st[6 + 4] = D  # supination: palm (normal -y at neutral) turns up
    np.testing.assert_allclose(-model.forward(st).seg_R[3][:, 1], [0, 0, 1], atol=1e-12)


def test_torso_pose_moves_everything_rigidly(model):
    st = model.reference_state()
    j0 = model.forward(st).joints
    st2 = st.copy()
    st2[0:3] += (0.3, -0.2, 0.05)
    st2[3:6] = (0.4, 0.2, -0.1)
    j1 = model.forward(st2).joints
    R = rotation_zyx(*st2[3:6])
    np.testing.assert_allclose(j1, (j0 - st[0:3]) @ R.T + st2[0:3], atol=1e-12)


def test_forward_rejects_bad_shape(model):
    with pytest.raises(ValueError, match="Expected a state"):
        model.forward(np.zeros(STATE_DIM - 1))


# -- accelerometer model: hand-computed cases ------------------------------------------
def test_static_reference_pose_specific_force(model):
    pose = model.forward(model.reference_state())
    f = specific_force(np.zeros((9, 3)), pose.sensor_R)
    np.testing.assert_allclose(f[0], [G, 0, 0], atol=1e-9)  # torso x up the spine: +1 g
    np.testing.assert_allclose(f[1:, 0], -G, atol=1e-9)     # limb x towards the distal end
    np.testing.assert_allclose(f[1:, 1:], 0, atol=1e-9)


def test_rotating_arm_centripetal_specific_force(model):
    """Left arm swinging forward about the shoulder at a constant rate w, at the moment it
    points forward (horizontal): the sensor at r = L/2 along the arm feels the centripetal
    acceleration w^2 r towards the shoulder plus gravity."""
    w = 2.0
    L = model.m.upper_arm_length
    st = model.reference_state()
    st[6 + 1] = D
    pose = model.forward(st)
    R = pose.sensor_R[1]
    # sensor position relative to the shoulder, world: forward by L/2, 4.5 cm lateral
    r = pose.sensor_p[1] - pose.seg_o[1]
    acc = -w * w * np.array([r[0], 0.0, r[2]])  # rotation about the lateral (y) axis
    f = specific_force(acc, R)
    # sensor x points along the arm (forward): centripetal reads -w^2 L/2 on x
    assert f[0] == pytest.approx(-w * w * L / 2, abs=1e-9)
    # gravity: sensor y = z x x = (+y) x (+x) = -z -> reads -g on y
    assert f[1] == pytest.approx(-G, abs=1e-9)
    assert f[2] == pytest.approx(0.0, abs=1e-9)
    # the same from finite differences of the model's sensor position
    h = 1e-4
    p = []
    for dq in (-h, 0.0, h):
        s = st.copy()
        s[6 + 1] = D + w * dq
        p.append(model.forward(s).sensor_p[1])
    acc_fd = (p[0] - 2 * p[1] + p[2]) / h**2
    np.testing.assert_allclose(acc_fd, acc, atol=1e-4)


# -- camera ----------------------------------------------------------------------------
def test_projection_matches_opencv():
    cam = look_at_camera((3.3, 0.2, 1.1), (0, 0, 1.0), dist=(-0.2, 0.05, 0.001, -0.002, 0.01))
    rng = np.random.default_rng(2)
    pts = rng.uniform([-0.5, -0.5, 0], [0.5, 0.5, 2], (50, 3))
    rvec, _ = cv2.Rodrigues(cam.R)
    want, _ = cv2.projectPoints(pts, rvec, cam.t, cam.K, cam.dist)
    np.testing.assert_allclose(cam.project(pts), want.reshape(-1, 2), atol=1e-6)


def test_camera_file_round_trip_and_bad_files(tmp_path):
    cam = look_at_camera((3, 0, 1.1), (0, 0, 1), dist=(-0.1, 0.01, 0, 0, 0))
    p = tmp_path / "camera.yaml"
    cam.save(p)
    back = Camera.load(p)
    np.testing.assert_allclose(back.K, cam.K)
    np.testing.assert_allclose(back.R, cam.R)
    np.testing.assert_allclose(back.t, cam.t)
    text = p.read_text().replace("rotation", "rotashun")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputError, match="lacks the node 'rotation'"):
        Camera.load(bad)
    with pytest.raises(InputError, match="not found"):
        Camera.load(tmp_path / "missing.yaml")


# -- subject file ------------------------------------------------------------------------
def test_subject_file(tmp_path):
    s = Subject()
    p = tmp_path / "s.toml"
    p.write_text(s.to_toml())
    back = Subject.load(p)
    assert back.measurements == s.measurements
    np.testing.assert_allclose(back.mounting.rotation, s.mounting.rotation)
    text = p.read_text()
    p.write_text(text.replace("thigh_length", "thig_length"))
    with pytest.raises(InputError, match="unknown measurement 'thig_length'"):
        Subject.load(p)
    p.write_text("\n".join(line for line in text.splitlines()
                           if not line.startswith("forearm_length")))
    with pytest.raises(InputError, match="missing measurement 'forearm_length'"):
        Subject.load(p)
    p.write_text("[measurements\n")
    with pytest.raises(InputError, match="not a valid TOML"):
        Subject.load(p)
    height = next(line for line in text.splitlines() if line.startswith("height"))
    for bad, shown in (('"tall"', "'tall'"), ("true", "True")):
        p.write_text(text.replace(height, f"height = {bad}"))
        with pytest.raises(InputError) as e:
            Subject.load(p)
        assert str(e.value) == f"{p}: [measurements] height must be a number, got {shown}"


def test_example_subject_file_loads():
    from pathlib import Path

    s = Subject.load(Path(__file__).parents[1] / "configs" / "subject.example.toml")
    assert s.measurements.upper_arm_length == pytest.approx(0.30)
    assert s.mounting.position[3, 2] == pytest.approx(-0.15)  # the override
