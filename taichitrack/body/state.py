"""Layout of the 38-D posture state vector and the named joints.

The state (paper, section III-B): the torso's 6 DOF, 20 joint angles (5 per limb) and the
12 subject parameters (3 per limb). Angles in radians, lengths in metres.

Index  meaning
0-2    pelvis (L5 pivot) position x, y, z in the world frame, metres
3-5    torso yaw (about world z), pitch (about the body's y, + leans forward),
       roll (about the body's x, + leans to the subject's right): R = Rz(yaw) Ry(pitch) Rx(roll)
6-25   per limb (left arm, right arm, left leg, right leg), 5 joint angles each
26-37  per limb, 3 subject parameters each: proximal joint's lateral offset |y| and height
       z in the torso frame, then the upper segment's length (upper arm / thigh)
"""

from __future__ import annotations

LIMBS = ("left_arm", "right_arm", "left_leg", "right_leg")
LIMB_PREFIX = {"left_arm": "l", "right_arm": "r", "left_leg": "l", "right_leg": "r"}

ARM_ANGLES = ("shoulder_abduction", "shoulder_flexion", "shoulder_rotation",
              "elbow_flexion", "elbow_supination")
LEG_ANGLES = ("hip_abduction", "hip_flexion", "hip_rotation", "knee_flexion", "knee_rotation")
ARM_PARAMS = ("shoulder_offset_y", "shoulder_offset_z", "upper_arm_length")
LEG_PARAMS = ("hip_offset_y", "hip_offset_z", "thigh_length")

TORSO = slice(0, 6)
STATE_DIM = 38


def limb_angles(limb_index: int) -> slice:
    """Slice of the 5 joint angles of limb ``limb_index`` (0..3, order of LIMBS)."""
    return slice(6 + 5 * limb_index, 11 + 5 * limb_index)


def limb_params(limb_index: int) -> slice:
    """Slice of the 3 subject parameters of limb ``limb_index``."""
    return slice(26 + 3 * limb_index, 29 + 3 * limb_index)


def state_names() -> list[str]:
    """Names of the 38 state components (angles in radians, lengths in metres)."""
    names = ["pelvis_x", "pelvis_y", "pelvis_z", "torso_yaw", "torso_pitch", "torso_roll"]
    for limb in LIMBS:
        p = LIMB_PREFIX[limb]
        names += [f"{p}_{a}" for a in (ARM_ANGLES if "arm" in limb else LEG_ANGLES)]
    for limb in LIMBS:
        p = LIMB_PREFIX[limb]
        names += [f"{p}_{a}" for a in (ARM_PARAMS if "arm" in limb else LEG_PARAMS)]
    return names


#: Named joints of CONVENTIONS.md, in the order of every (..., 15, 3) joints array.
JOINTS = ("pelvis", "neck", "head", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder",
          "r_elbow", "r_wrist", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")

#: Body parts tracked (one particle filter each), in sensor order.
PARTS = ("torso", "left_upper_arm", "right_upper_arm", "left_forearm", "right_forearm",
         "left_thigh", "right_thigh", "left_shank", "right_shank")
