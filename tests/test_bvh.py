"""BVH export (read back by an independent reader, as Blender imports it) and BVH mocap
retargeting (synthetic clips with known angles; the real clips when they are present)."""

from __future__ import annotations

import io
from pathlib import Path

import bvh_reader
import numpy as np
import pytest

from taichitrack.body.model import TORSO_LIMITS, BodyModel, rotation_zyx
from taichitrack.body.state import JOINTS, state_names
from taichitrack.body.subject import Measurements, Subject
from taichitrack.export.bvh import (
    BVH_TO_JOINT,
    END_SITE_TO_JOINT,
    bvh_joint_names,
    euler_zxy,
    named_joint_sources,
    save_bvh,
    write_bvh,
)
from taichitrack.simulate import bvh_motion
from taichitrack.simulate.bvh_motion import LEAD_IN_S, clip_joints, motion_from_bvh, retarget

MOCAP = Path("/work/shared/mocap")
DEG = np.pi / 180
NAMES = state_names()
SEGMENTS = ((3, 4), (4, 5), (6, 7), (7, 8), (9, 10), (10, 11), (12, 13), (13, 14))


def subject_model(seed: int = 0) -> BodyModel:
    rng = np.random.default_rng(seed)
    m = Measurements().scaled(**{k: rng.uniform(0.9, 1.1) for k in (
        "torso_length", "upper_arm_length", "forearm_length", "thigh_length",
        "shank_length", "neck_length")})
    return BodyModel(Subject(m))


def random_states(model: BodyModel, n: int, seed: int = 0) -> np.ndarray:
    """(n, 38) valid states: joint angles within limits, random torso pose, constant
    (non-default) subject parameters."""
    rng = np.random.default_rng(seed)
    st = np.tile(model.reference_state(), (n, 1))
    st[:, 0:2] = rng.uniform(-2, 2, (n, 2))
    st[:, 2] += rng.uniform(-0.3, 0.1, n)
    st[:, 3] = rng.uniform(-np.pi, np.pi, n)
    st[:, 4] = rng.uniform(*TORSO_LIMITS[0], n)
    st[:, 5] = rng.uniform(*TORSO_LIMITS[1], n)
    lim = model.limits.reshape(20, 2)
    st[:, 6:26] = rng.uniform(lim[:, 0], lim[:, 1], (n, 20))
    st[:, 26:38] = model.default_params() * rng.uniform(0.92, 1.08, 12)
    return st


def export(model, states, frame_time=1 / 30) -> str:
    buf = io.StringIO()
    write_bvh(buf, model, states, frame_time)
    return buf.getvalue()


def named_positions(bvh: bvh_reader.BVH) -> np.ndarray:
    """(frames, 15, 3) named joints, metres, after Blender's default import at scale 0.01."""
    P = bvh_reader.blender_world(bvh_reader.global_positions(bvh), 0.01)
    src = named_joint_sources()
    idx = [bvh.index(src[j][0] + ("/End Site" if src[j][1] else "")) for j in JOINTS]
    return P[:, idx]


# -- export ------------------------------------------------------------------------------
def test_round_trip_every_joint_within_1mm_of_forward_kinematics():
    model = subject_model(1)
    states = random_states(model, 80, seed=2)
    bvh = bvh_reader.parse(export(model, states))
    got = named_positions(bvh)
    want = model.joints(states)
    err = np.linalg.norm(got - want, axis=2)
    assert err.max() < 1e-3, err.max()
    assert err.max() < 1e-5  # in fact: rounding of the 6-decimal text only
    # the End Site of Head is the top of the head
    top = bvh_reader.blender_world(bvh_reader.global_positions(bvh), 0.01)[
        :, bvh.index("Head/End Site")]
    up = np.stack([rotation_zyx(*s[3:6])[:, 2] for s in states])
    np.testing.assert_allclose(top, want[:, 2] + model.m.head_radius * up, atol=1e-5)


def test_gimbal_rotations_round_trip():
    model = subject_model(2)
    states = random_states(model, 12, seed=3)
    states[:, 6:8] = (90 * DEG, 0.0)  # left shoulder abducted 90: LeftArm's X rotation = 90
    states[:, 11] = -30 * DEG  # right abduction -30 with flexion 90 / 0 in turn
    states[::2, 12] = 90 * DEG
    states[:, 4:6] = 0.0
    states[::3, 3] = 0.0
    text = export(model, states)
    bvh = bvh_reader.parse(text)
    assert np.all(np.isfinite(bvh.values))
    x_left_arm = bvh.values[:, bvh.joints[bvh.index("LeftArm")].first_column + 1]
    np.testing.assert_allclose(np.abs(x_left_arm), 90.0, atol=1e-6)
    assert np.abs(named_positions(bvh) - model.joints(states)).max() < 1e-5


def test_euler_zxy_reproduces_rotations_including_gimbal():
    rng = np.random.default_rng(0)
    a = rng.uniform(-np.pi, np.pi, (200, 3))
    a[:20, 1] = np.pi / 2
    a[20:40, 1] = -np.pi / 2
    rot = bvh_reader._axis_rotation
    R = (rot("Z", np.degrees(a[:, 0])) @ rot("X", np.degrees(a[:, 1]))
         @ rot("Y", np.degrees(a[:, 2])))
    e = np.degrees(euler_zxy(R))
    R2 = rot("Z", e[:, 0]) @ rot("X", e[:, 1]) @ rot("Y", e[:, 2])
    np.testing.assert_allclose(R2, R, atol=1e-9)


@pytest.mark.parametrize("frame_time", [1 / 30, 0.04, 1001 / 30000, 0.0083333])
def test_frame_time_and_count_round_trip(frame_time):
    model = subject_model(0)
    states = random_states(model, 7)
    bvh = bvh_reader.parse(export(model, states, frame_time))
    assert bvh.frame_time == frame_time
    assert bvh.n_frames == 7


def test_varying_subject_parameters_raise():
    model = subject_model(0)
    states = random_states(model, 5)
    states[3, 28] += 0.01  # left upper arm length changes in frame 3
    with pytest.raises(ValueError, match="constant subject parameters"):
        export(model, states)


@pytest.mark.parametrize("bad", ["shape", "nan", "frame_time"])
def test_invalid_input_raises(bad):
    model = subject_model(0)
    states = random_states(model, 3)
    frame_time = 1 / 30
    if bad == "shape":
        states = states[:, :30]
    elif bad == "nan":
        states[1, 7] = np.nan
    else:
        frame_time = 0.0
    with pytest.raises(ValueError):
        export(model, states, frame_time)


def test_reference_pose_has_zero_rotations_and_offsets_draw_it():
    model = subject_model(3)
    ref = model.reference_state()
    bvh = bvh_reader.parse(export(model, ref[None]))
    rot_cols = [j.first_column + c for j in bvh.joints for c, ch in enumerate(j.channels)
                if ch.endswith("rotation")]
    np.testing.assert_allclose(bvh.values[0, rot_cols], 0.0, atol=1e-9)
    J = model.forward(ref).joints
    # the root OFFSET and its position channels: the pelvis of the reference pose
    hips = bvh.joints[bvh.index("Hips")]
    np.testing.assert_allclose(bvh_reader.blender_world(hips.offset), J[0], atol=1e-9)
    np.testing.assert_allclose(bvh_reader.blender_world(bvh.values[0, :3]), J[0], atol=1e-9)
    # every other OFFSET is the joint minus its parent in the reference pose
    pos = {**{b: J[JOINTS.index(j)] for b, j in BVH_TO_JOINT.items()},
           **{b + "/End Site": J[JOINTS.index(j)] for b, j in END_SITE_TO_JOINT.items()}}
    for j in bvh.joints:
        if j.parent >= 0 and j.name in pos:
            parent = bvh.joints[j.parent].name
            np.testing.assert_allclose(bvh_reader.blender_world(j.offset),
                                       pos[j.name] - pos[parent], atol=1e-9, err_msg=j.name)
    # the reference pose stands on the floor: ankles on ankle_height
    assert np.allclose(named_positions(bvh)[0, [11, 14], 2], model.m.ankle_height)


def test_hierarchy_names_channels_and_mapping():
    model = subject_model(0)
    text = export(model, random_states(model, 2))
    bvh = bvh_reader.parse(text)
    names = [j.name for j in bvh.joints if not j.is_end]
    assert tuple(names) == bvh_joint_names()
    assert names[0] == "Hips" and bvh.joints[0].parent == -1
    assert bvh.joints[0].channels == ["Xposition", "Yposition", "Zposition",
                                      "Zrotation", "Xrotation", "Yrotation"]
    assert all(j.channels == ["Zrotation", "Xrotation", "Yrotation"]
               for j in bvh.joints[1:] if not j.is_end)
    parent = {j.name: bvh.joints[j.parent].name for j in bvh.joints if j.parent >= 0}
    assert parent["Neck"] == "Hips" and parent["Head"] == "Neck"
    for side in ("Left", "Right"):
        assert parent[f"{side}Arm"] == "Hips" and parent[f"{side}UpLeg"] == "Hips"
        assert parent[f"{side}ForeArm"] == f"{side}Arm"
        assert parent[f"{side}Leg"] == f"{side}UpLeg"
    assert sorted(named_joint_sources()) == sorted(JOINTS)
    assert "Frame Time: 0.03333333333333333" in text


def test_save_bvh_writes_a_file(tmp_path):
    model = subject_model(0)
    states = random_states(model, 4)
    target = tmp_path / "out.bvh"
    save_bvh(target, model, states, 0.05)
    bvh = bvh_reader.read(target)
    assert bvh.n_frames == 4 and bvh.frame_time == 0.05
    assert [p.name for p in tmp_path.iterdir()] == ["out.bvh"]


def test_package_parser_agrees_with_the_test_reader():
    model = subject_model(0)
    text = export(model, random_states(model, 6))
    for t in (text, synthetic_bvh(), bandai_style(synthetic_bvh())):
        ours = bvh_motion.parse_bvh(t)
        ref = bvh_reader.parse(t)
        assert list(ours.names) == [j.name for j in ref.joints]
        np.testing.assert_allclose(bvh_motion.global_positions(ours),
                                   bvh_reader.global_positions(ref), atol=1e-9)


# -- synthetic mocap clips ------------------------------------------------------------------
ZXY = ("Zrotation", "Xrotation", "Yrotation")
#: A mocap-style skeleton: Y up, centimetres, facing +Z (its left is +X), arms hanging
#: (a Mixamo-like naming, with clavicles). (name, parent, offset, channels, End Site).
SKELETON = [
    ("Hips", None, (0, 95, 0), ("Xposition", "Yposition", "Zposition", "Yrotation",
                                "Xrotation", "Zrotation"), None),
    ("Spine", "Hips", (0, 10, 0), ZXY, None),
    ("Neck", "Spine", (0, 42, 0), ZXY, None),
    ("Head", "Neck", (0, 15, 0), ZXY, (0, 10, 0)),
    ("LeftShoulder", "Spine", (3, 38, 0), ZXY, None),
    ("LeftArm", "LeftShoulder", (14, 0, 0), ("Xrotation", "Yrotation", "Zrotation"), None),
    ("LeftForeArm", "LeftArm", (0, -28, 0), ("Yrotation", "Zrotation", "Xrotation"), None),
    ("LeftHand", "LeftForeArm", (0, -25, 0), ZXY, (0, -8, 0)),
    ("RightShoulder", "Spine", (-3, 38, 0), ZXY, None),
    ("RightArm", "RightShoulder", (-14, 0, 0), ZXY, None),
    ("RightForeArm", "RightArm", (0, -28, 0), ZXY, None),
    ("RightHand", "RightForeArm", (0, -25, 0), ZXY, (0, -8, 0)),
    ("LeftUpLeg", "Hips", (9, -5, 0), ("Zrotation", "Yrotation", "Xrotation"), None),
    ("LeftLeg", "LeftUpLeg", (0, -42, 0), ZXY, None),
    ("LeftFoot", "LeftLeg", (0, -40, 0), ZXY, (0, -5, 12)),
    ("RightUpLeg", "Hips", (-9, -5, 0), ZXY, None),
    ("RightLeg", "RightUpLeg", (0, -42, 0), ZXY, None),
    ("RightFoot", "RightLeg", (0, -40, 0), ZXY, (0, -5, 12)),
]
N_REST = 5  # rest frames first (0.2 s at 25 fps: the heading and floor references)
#: Posed frames: joint -> {axis: degrees}, and the angles they must retarget to (degrees).
POSES = [
    ({"LeftArm": {"Z": 90}, "LeftForeArm": {"X": -90}, "RightArm": {"X": -45},
      "RightForeArm": {"X": -60}, "LeftUpLeg": {"X": -30}, "LeftLeg": {"X": 60},
      "RightUpLeg": {"Z": -20}},
     {"l_shoulder_abduction": 90, "l_shoulder_flexion": 0, "l_shoulder_rotation": 0,
      "l_elbow_flexion": 90, "r_shoulder_flexion": 45, "r_shoulder_abduction": 0,
      "r_shoulder_rotation": 0, "r_elbow_flexion": 60, "l_hip_flexion": 30,
      "l_knee_flexion": 60, "l_hip_abduction": 0, "r_hip_abduction": 20,
      "r_hip_flexion": 0, "r_knee_flexion": 0}),
    ({"LeftArm": {"Y": -45}, "LeftForeArm": {"X": -90}, "RightArm": {"Y": 45},
      "RightForeArm": {"X": -90}, "LeftLeg": {"X": 90}, "LeftUpLeg": {"Y": -30},
      "RightLeg": {"X": 45}},
     {"l_shoulder_rotation": 45, "l_elbow_flexion": 90, "l_shoulder_abduction": 0,
      "l_shoulder_flexion": 0, "r_shoulder_rotation": 45, "r_elbow_flexion": 90,
      "l_hip_rotation": 30, "l_knee_flexion": 90, "l_hip_flexion": 0,
      "r_knee_flexion": 45, "r_hip_flexion": 0}),
    ({"Hips": {"Y": 30, "X": 10, "Z": -8}},
     {"torso_yaw": 30, "torso_pitch": 10, "torso_roll": -8, "l_shoulder_abduction": 0,
      "l_elbow_flexion": 0, "l_hip_flexion": 0, "r_knee_flexion": 0}),
]
FRAME_TIME = 0.04


def format_bvh(joints, values, frame_time) -> str:
    """joints: [(name, parent, offset, channels, end_offset)], values: (N, C)."""
    kids: dict = {}
    for j in joints:
        kids.setdefault(j[1], []).append(j)
    out = ["HIERARCHY"]

    def emit(j, depth):
        ind = "  " * depth
        out.append(f"{ind}{'ROOT' if j[1] is None else 'JOINT'} {j[0]}")
        out.append(ind + "{")
        out.append(f"{ind}  OFFSET {' '.join(repr(float(v)) for v in j[2])}")
        out.append(f"{ind}  CHANNELS {len(j[3])} {' '.join(j[3])}")
        for k in kids.get(j[0], []):
            emit(k, depth + 1)
        if j[4] is not None:
            out.append(f"{ind}  End Site\n{ind}  {{\n{ind}    OFFSET "
                       f"{' '.join(repr(float(v)) for v in j[4])}\n{ind}  }}")
        out.append(ind + "}")

    emit(joints[0], 0)
    out += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {frame_time}"]
    out += [" ".join(repr(float(v)) for v in row) for row in values]
    return "\n".join(out) + "\n"


def synthetic_bvh(unit_per_cm: float = 1.0, rename: dict | None = None) -> str:
    """The SKELETON: N_REST rest frames, then the POSES; lengths in cm * unit_per_cm."""
    frames = [{}] * N_REST + [p for p, _ in POSES]
    rows = []
    for f in frames:
        row = []
        for name, _, off, chans, _ in SKELETON:
            for ch in chans:
                if ch.endswith("position"):
                    row.append(off["XYZ".index(ch[0])] * unit_per_cm)
                else:
                    row.append(f.get(name, {}).get(ch[0], 0.0))
        rows.append(row)
    rn = rename or {}
    joints = [(rn.get(n, n), rn.get(p, p), tuple(np.multiply(o, unit_per_cm)), c,
               None if e is None else tuple(np.multiply(e, unit_per_cm)))
              for n, p, o, c, e in SKELETON]
    return format_bvh(joints, np.array(rows), FRAME_TIME)


def bandai_style(text: str, seed: int = 0) -> str:
    """The same motion re-expressed Bandai-style: a ``joint_Root`` at the floor above the
    ``Hips``, six channels on every joint, each joint's local axes turned at random (the
    rest pose is no longer a standing figure)."""
    bvh = bvh_reader.parse(text)
    P, G = bvh_reader.global_transforms(bvh)
    rng = np.random.default_rng(seed)
    real = [k for k, j in enumerate(bvh.joints) if not j.is_end]
    turn = {}
    for k in real:
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        turn[k] = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    n = bvh.n_frames
    Gn = {k: G[:, k] @ turn[k] for k in real}
    Gn[-1] = np.tile(np.eye(3), (n, 1, 1))
    Pn = {k: P[:, k] for k in real}
    Pn[-1] = np.zeros((n, 3))
    six = ("Xposition", "Yposition", "Zposition") + ZXY
    joints, cols = [("joint_Root", None, (0.0, 0.0, 0.0), six, None)], [np.zeros((n, 6))]
    for k in real:
        j = bvh.joints[k]
        par = j.parent
        Gp = Gn[par]
        t = np.einsum("nji,nj->ni", Gp, Pn[k] - Pn[par])
        L = np.einsum("nji,njk->nik", Gp, Gn[k])
        ends = [e for e in bvh.joints if e.is_end and e.parent == k]
        end = None if not ends else tuple(turn[k].T @ ends[0].offset)
        parent = "joint_Root" if par < 0 else bvh.joints[par].name
        joints.append((j.name, parent, tuple(t[0]), six, end))
        cols.append(np.concatenate([t, np.degrees(euler_zxy(L))], axis=1))
    return format_bvh(joints, np.concatenate(cols, axis=1), bvh.frame_time)


def write(tmp_path, text, name="clip.bvh") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def torso_directions(J: np.ndarray) -> np.ndarray:
    """(N, 8, 3) limb segment unit vectors in a torso frame built from (N, 15, 3) joints
    (z: pelvis -> neck; y: right -> left hips and shoulders, averaged)."""
    def unit(v):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    z = unit(J[:, 1] - J[:, 0])
    y = unit(J[:, 9] - J[:, 12]) + unit(J[:, 3] - J[:, 6])
    y = unit(y - (y * z).sum(1, keepdims=True) * z)
    R = np.stack([np.cross(y, z), y, z], axis=2)
    return np.stack([np.einsum("nji,nj->ni", R, unit(J[:, b] - J[:, a]))
                     for a, b in SEGMENTS], axis=1)


def angle_deg(u, v):
    return np.degrees(np.arccos(np.clip((u * v).sum(-1), -1.0, 1.0)))


def check_expected_angles(states):
    for k, (_, expected) in enumerate(POSES):
        st = states[N_REST + k]
        for name, deg in expected.items():
            assert st[NAMES.index(name)] / DEG == pytest.approx(deg, abs=0.5), (k, name)
    np.testing.assert_allclose(states[:N_REST, 3:26], 0.0, atol=1e-6)


@pytest.mark.parametrize("style", ["mixamo", "bandai", "cmu"])
def test_synthetic_clip_retargets_to_known_angles(tmp_path, style):
    rename = None
    if style == "cmu":
        rename = {"Spine": "Chest", "Neck": "lowerneck", "LeftShoulder": "LeftCollar",
                  "LeftArm": "LeftShoulder", "LeftForeArm": "LeftElbow",
                  "LeftHand": "LeftWrist", "RightShoulder": "RightCollar",
                  "RightArm": "RightShoulder", "RightForeArm": "RightElbow",
                  "RightHand": "RightWrist", "LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee",
                  "LeftFoot": "LeftAnkle", "RightUpLeg": "RightHip",
                  "RightLeg": "RightKnee", "RightFoot": "RightAnkle"}
    elif style == "bandai":
        rename = {"LeftShoulder": "Shoulder_L", "LeftArm": "UpperArm_L",
                  "LeftForeArm": "LowerArm_L", "LeftHand": "Hand_L",
                  "RightShoulder": "Shoulder_R", "RightArm": "UpperArm_R",
                  "RightForeArm": "LowerArm_R", "RightHand": "Hand_R",
                  "LeftUpLeg": "UpperLeg_L", "LeftLeg": "LowerLeg_L", "LeftFoot": "Foot_L",
                  "RightUpLeg": "UpperLeg_R", "RightLeg": "LowerLeg_R", "RightFoot": "Foot_R"}
    text = synthetic_bvh(rename=rename)
    if style == "bandai":
        text = bandai_style(text)
    model = subject_model(4)
    J, dt = clip_joints(write(tmp_path, text))
    assert dt == FRAME_TIME
    check_expected_angles(retarget(J, model, dt))


@pytest.mark.parametrize("unit_per_cm, unit_m", [(1.0, 0.01), (0.01, 1.0), (10.0, 0.001),
                                                 (1 / 2.54, 0.0254), (1 / 5.644, 0.05644)])
def test_length_unit_is_detected(tmp_path, unit_per_cm, unit_m):
    path = write(tmp_path, synthetic_bvh(unit_per_cm))
    clip = bvh_motion.read_bvh(path)
    P = bvh_motion.global_positions(clip)
    assert bvh_motion._unit(P, bvh_motion.find_joints(clip)) == unit_m
    J, _ = clip_joints(path)
    assert J[0, JOINTS.index("neck"), 2] == pytest.approx(1.47, abs=1e-6)  # z up, metres
    check_expected_angles(retarget(J, subject_model(0), FRAME_TIME))


def test_motion_from_bvh_lead_in_placement_and_directions(tmp_path):
    model = subject_model(5)
    x, y, yaw = 1.5, -0.7, 2.0
    path = write(tmp_path, synthetic_bvh())
    motion = motion_from_bvh(path, model, x=x, y=y, yaw=yaw)
    n = N_REST + len(POSES)
    assert motion.duration == pytest.approx(LEAD_IN_S + (n - 1) * FRAME_TIME)
    np.testing.assert_allclose(motion.states(0.0)[0], model.reference_state(x, y, yaw),
                               atol=1e-9)
    st = motion.states(LEAD_IN_S + np.arange(n) * FRAME_TIME)
    J = model.joints(st)
    # the clip starts at (x, y) facing yaw, its ankles on the floor at ankle_height
    np.testing.assert_allclose(st[0, 0:2], (x, y), atol=1e-6)
    assert st[0, 3] == pytest.approx(yaw, abs=1e-6)
    assert J[:N_REST, [11, 14], 2].min() == pytest.approx(model.m.ankle_height, abs=1e-6)
    assert st[-1, 3] / DEG == pytest.approx(yaw / DEG + 30, abs=0.5)
    # joint directions match the clip's, in the torso frame and in the world (turned by yaw)
    Jc, _ = clip_joints(path)
    e = angle_deg(torso_directions(J), torso_directions(Jc))
    assert e.max() < 0.5, e.max()

    def world_dirs(JJ):
        d = np.stack([JJ[:, b] - JJ[:, a] for a, b in SEGMENTS], axis=1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    # the clip faces +z of its file = +x of its z-up frame (left = +x of the file = +y)
    turned = world_dirs(Jc) @ rotation_zyx(yaw, 0, 0).T
    assert angle_deg(world_dirs(J), turned).max() < 0.5


def smooth_states(model: BodyModel, n: int, seed: int = 0) -> np.ndarray:
    """A smooth random motion inside the joint limits, elbows and knees bent >= 15 deg."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    lim = model.limits.reshape(20, 2).copy()
    lim[[3, 8, 13, 18], 0] = 15 * DEG
    lim[[4, 9, 14, 19]] = 0.0  # supination and knee rotation: not retargeted
    mid, half = lim.mean(axis=1), 0.45 * np.ptp(lim, axis=1)
    ph = rng.uniform(0, 2 * np.pi, (2, 20))
    q = mid + half * (0.6 * np.sin(2 * np.pi * t + ph[0]) + 0.4 * np.sin(5 * np.pi * t + ph[1]))
    st = np.tile(model.reference_state(0.3, -0.2, 0.5), (n, 1))
    st[:, 6:26] = q
    st[:, 3] = 0.5 + 1.5 * np.sin(np.pi * t[:, 0])
    st[:, 4] = 0.3 * np.sin(3 * np.pi * t[:, 0])
    st[:, 5] = 0.2 * np.cos(2 * np.pi * t[:, 0]) - 0.2
    st[:, 0:2] += 0.5 * t
    return st


def test_exported_motion_retargets_to_the_same_angles(tmp_path):
    """Our own BVH (End Sites for wrists and ankles) read back: the IK inverts BodyModel."""
    src = subject_model(6)
    states = smooth_states(src, 150)
    path = write(tmp_path, export(src, states, 1 / 30))
    J, dt = clip_joints(path)
    assert dt == 1 / 30
    # clip_joints' z-up frame keeps the file's Y up and turns its X to y: -90 deg about z
    np.testing.assert_allclose(J @ rotation_zyx(-np.pi / 2, 0, 0).T, src.joints(states),
                               atol=1e-5)
    model = subject_model(7)  # another subject: directions carry over, lengths do not
    out = retarget(J, model, dt, x=0.3, y=-0.2, yaw=0.5)
    # the heading is set from the first 0.2 s: the yaw differs by one constant
    assert np.ptp(out[:, 3] - states[:, 3]) / DEG < 0.05
    angles = [i for i in range(4, 26) if i not in (10, 15, 20, 25)]
    np.testing.assert_allclose(out[:, angles] / DEG, states[:, angles] / DEG, atol=0.05)
    e = angle_deg(torso_directions(model.joints(out)), torso_directions(J))
    assert e.max() < 0.05


def test_straight_limbs_and_out_of_range_poses_stay_within_limits(tmp_path):
    model = subject_model(0)
    states = random_states(model, 60, seed=9)
    states[::2, [9, 14, 19, 24]] = 0.0  # straight elbows and knees
    path = write(tmp_path, export(model, states))
    out = retarget(clip_joints(path)[0], model, 1 / 30)
    lim = model.limits.reshape(20, 2)
    assert np.all(out[:, 6:26] >= lim[:, 0] - 1e-12)
    assert np.all(out[:, 6:26] <= lim[:, 1] + 1e-12)
    e = angle_deg(torso_directions(model.joints(out)), torso_directions(model.joints(states)))
    assert np.median(e) < 0.01 and np.percentile(e, 95) < 3.0


@pytest.mark.parametrize("name, side, base", [
    ("LeftArm", "l", "arm"), ("mixamorig:RightForeArm", "r", "forearm"),
    ("UpperArm_L", "l", "upperarm"), ("upperarm_r", "r", "upperarm"),
    ("L_Elbow", "l", "elbow"), ("Hand.R", "r", "hand"), ("lhand", "l", "hand"),
    ("LHipJoint", "", "lhipjoint"), ("lowerneck", "", "lowerneck"), ("Hips", "", "hips"),
    ("ShoulderLeft", "l", "shoulder"), ("LeftCollar", "l", "collar"), ("Spine1", "", "spine1"),
])
def test_joint_name_sides(name, side, base):
    assert bvh_motion._side_and_base(name) == (side, base)


def test_not_a_bvh_or_missing_joints_raise(tmp_path):
    model = subject_model(0)
    with pytest.raises(ValueError, match="not a BVH"):
        motion_from_bvh(write(tmp_path, "hello\nworld\n", "a.bvh"), model)
    with pytest.raises(ValueError, match="cannot read"):
        motion_from_bvh(tmp_path / "missing.bvh", model)
    text = synthetic_bvh()
    with pytest.raises(ValueError, match="truncated|expected"):
        motion_from_bvh(write(tmp_path, text[: len(text) - 40], "b.bvh"), model)
    no_legs = synthetic_bvh(rename={"LeftUpLeg": "LeftTail", "LeftLeg": "LeftTail2"})
    with pytest.raises(ValueError, match=r"lacks the joints \['l_hip', 'l_knee'"):
        motion_from_bvh(write(tmp_path, no_legs, "c.bvh"), model)


# -- the real clips ---------------------------------------------------------------------------
@pytest.mark.skipif(not MOCAP.is_dir(), reason="no /work/shared/mocap here")
@pytest.mark.parametrize("clip", sorted(p.name for p in MOCAP.glob("*.bvh"))
                         if MOCAP.is_dir() else [])
def test_real_clip_directions(clip):
    """Retargeted limb directions (torso frame) against the clip's, every frame."""
    model = BodyModel(Subject())
    path = MOCAP / clip
    J, dt = clip_joints(path)
    motion = motion_from_bvh(path, model, x=0.5, y=0.5, yaw=1.0)
    Jm = model.joints(motion.states(LEAD_IN_S + np.arange(J.shape[0]) * dt))
    e = angle_deg(torso_directions(Jm), torso_directions(J))
    med, p95 = np.median(e), np.percentile(e, 95)
    print(f"{clip}: {J.shape[0]} frames, direction error median {med:.3f} deg, "
          f"95th percentile {p95:.3f} deg, max {e.max():.1f} deg")
    assert med < 1.0 and p95 < 5.0
    feet = Jm[:, [11, 14], 2].min(axis=1)
    assert feet[: max(1, round(0.2 / dt))].mean() == pytest.approx(model.m.ankle_height,
                                                                    abs=1e-6)
