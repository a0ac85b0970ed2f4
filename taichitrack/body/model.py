"""The generic CPC body model adapted to a subject (paper section III-B).

Frames: world W (z up); torso frame = body frame at the L5 pivot; each limb is a CPC chain
V0 Q1 V1 Q2 V2 Q3 V3 Q4 V4 Q5 V5 from the torso to the wrist/ankle (docs/body-model.md).
Anatomical segment frames (CONVENTIONS.md) are the CPC frames after Q3 (upper segments) and
Q5 (lower segments) times a constant rotation that makes them parallel to the body frame in
the reference pose.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import cpc
from .kernels import _segments
from .state import STATE_DIM, limb_angles, limb_params
from .subject import Subject

# CPC z-axis directions b_i (eq 8), identical for the four limbs: abduction axis (anterior),
# flexion axis (lateral), long axis (distal), flexion axis, long axis.
_B = ((1.0, 0, 0), (0, 1.0, 0), (1.0, 0, 0), (-1.0, 0, 0), (1.0, 0, 0))

#: Sign parameters s_i (eq 6) per limb: left arm, right arm, left leg, right leg.
SIGNS = np.array([[+1, -1, +1, -1, -1],
                  [-1, -1, -1, -1, +1],
                  [+1, -1, +1, +1, -1],
                  [-1, -1, -1, +1, +1]], dtype=np.float64)

_DEG = np.pi / 180
#: Joint limits (radians) per limb joint, from human ranges of motion.
ARM_LIMITS = np.array([[-30, 170], [-60, 180], [-90, 90], [0, 150], [-90, 90]]) * _DEG
LEG_LIMITS = np.array([[-30, 45], [-30, 120], [-45, 45], [0, 140], [-30, 30]]) * _DEG
#: Torso pitch and roll limits, radians.
TORSO_LIMITS = np.array([[-30, 80], [-40, 40]]) * _DEG

#: two ankles whose heights differ by at most this (m) both stand (``standing``)
STANCE_LEVEL_M = 0.02


def standing(ankle_z: np.ndarray) -> np.ndarray:
    """(..., 2) bool: which of two feet stand on the floor, from their ankles' heights
    ankle_z (..., 2) (m, world z): the lower one, both when level within STANCE_LEVEL_M."""
    return ankle_z <= ankle_z.min(axis=-1, keepdims=True) + STANCE_LEVEL_M


def _R(b) -> np.ndarray:
    return cpc.r_of_b(b)[:3, :3]


def rotation_zyx(yaw, pitch, roll) -> np.ndarray:
    """(3, 3) torso rotation body -> world, R = Rz(yaw) Ry(pitch) Rx(roll), radians."""
    cy, sy, cp, sp, cr, sr = (np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch),
                              np.cos(roll), np.sin(roll))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Pose:
    """A posture in the world frame (all metres, world frame W).

    Attributes:
        seg_R: (9, 3, 3) anatomical segment frame -> world, PARTS order.
        seg_o: (9, 3) segment origins (proximal joints).
        seg_end: (9, 3) distal ends (torso: neck).
        joints: (15, 3) named joints, JOINTS order.
        sensor_p: (9, 3) accelerometer positions.
        sensor_R: (9, 3, 3) sensor frame -> world (columns: sensor axes in W).
    """

    seg_R: np.ndarray
    seg_o: np.ndarray
    seg_end: np.ndarray
    joints: np.ndarray
    sensor_p: np.ndarray
    sensor_R: np.ndarray


class BodyModel:
    """The CPC model of one subject: constants for the kernels and forward kinematics."""

    def __init__(self, subject: Subject):
        self.subject = subject
        m = subject.measurements
        self.m = m
        R = [_R(b) for b in _B]
        self.R_chain = R  # R0..R4 (3, 3)
        #: constant factors of the closed-form chains (see _chain_rotations in the kernels)
        self.upper_consts = np.stack([R[1], R[2], (R[0] @ R[1] @ R[2]).T])  # M1, M2, C3
        self.lower_consts = np.stack([R[4], (R[0] @ R[1] @ R[2] @ R[3] @ R[4]).T])  # M1, C5
        self.R0 = R[0]
        self.R3 = R[3]
        #: upper segment's anatomical frame -> the base of its lower segment's chain
        self.lower_base = (R[0] @ R[1] @ R[2]) @ R[3]
        self.lower_length = np.array([m.forearm_length, m.forearm_length,
                                      m.shank_length, m.shank_length])
        s = subject.shape
        self.radius = np.array([s.upper_arm_radius, s.upper_arm_radius, s.forearm_radius,
                                s.forearm_radius, s.thigh_radius, s.thigh_radius,
                                s.shank_radius, s.shank_radius])  # limb segments, PARTS[1:]
        self.limits = np.stack([ARM_LIMITS, ARM_LIMITS, LEG_LIMITS, LEG_LIMITS])
        self.mount_p = subject.mounting.position
        self.mount_R = subject.mounting.rotation
        self.torso_half = np.array([s.torso_depth / 2, s.torso_width_ratio * m.shoulder_width / 2,
                                    m.torso_length])

    # -- parameters ------------------------------------------------------------------------
    def default_params(self) -> np.ndarray:
        """(12,) subject parameters from the measurements (state indices 26-37)."""
        m = self.m
        sz = m.torso_length - m.shoulder_drop
        arm = [m.shoulder_width / 2, sz, m.upper_arm_length]
        leg = [m.hip_width / 2, -m.hip_drop, m.thigh_length]
        return np.array(arm + arm + leg + leg, dtype=np.float64)

    def fitted_subject(self, params: np.ndarray) -> Subject:
        """The subject with its six hard-to-measure measurements (shoulder and hip width
        and drop, upper-arm and thigh length) read from subject parameters ``params`` (12,)
        float64 (state indices 26-37, m; ``default_params`` undone), the left and right
        sides averaged (one body, as the subject file has it); a drop is kept at 1 mm at
        least. The rest of the subject, its sensor mounting included, is the file's."""
        p = np.asarray(params, np.float64).reshape(4, 3)
        arm, leg = (p[0] + p[1]) / 2, (p[2] + p[3]) / 2
        m = self.m
        fitted = replace(m, shoulder_width=2 * arm[0],
                         shoulder_drop=max(m.torso_length - arm[1], 1e-3),
                         upper_arm_length=arm[2], hip_width=2 * leg[0],
                         hip_drop=max(-leg[1], 1e-3), thigh_length=leg[2])
        return replace(self.subject, measurements=fitted)

    def param_bounds(self) -> np.ndarray:
        """(12, 2) bounds of the subject parameters: +-25 % of lengths, +-6 cm of heights."""
        p = self.default_params()
        lo, hi = p * 0.75, p * 1.25
        for i in (1, 4, 7, 10):
            lo[i], hi[i] = p[i] - 0.06, p[i] + 0.06
        return np.stack([lo, hi], axis=1)

    def reference_state(self, x=0.0, y=0.0, yaw=0.0) -> np.ndarray:
        """(38,) the reference pose standing at floor position (x, y) m facing ``yaw`` rad."""
        st = np.zeros(STATE_DIM)
        st[0:3] = (x, y, self.m.pelvis_height)
        st[3] = yaw
        st[26:38] = self.default_params()
        return st

    @staticmethod
    def l0(limb: int, params3: np.ndarray) -> np.ndarray:
        """CPC translation l_0 (3,) of a limb from its parameters (|y|, z, length)."""
        side = 1.0 if limb in (0, 2) else -1.0
        return np.array([-params3[1], side * params3[0], 0.0])

    # -- forward kinematics (closed form, batched through the kernels) -------------------
    def segments(self, states: np.ndarray):
        """Segment frames of N postures.

        Args:
            states: (N, 38) or (38,) float64 states (metres, radians).
        Returns:
            seg_R (N, 9, 3, 3) segment frame -> world, seg_o (N, 9, 3) proximal joints and
            seg_end (N, 9, 3) distal ends (torso: neck), metres, world, PARTS order.
        """
        x = np.atleast_2d(np.asarray(states, dtype=np.float64))
        if x.ndim != 2 or x.shape[1] != STATE_DIM:
            raise ValueError(f"Expected states of shape (N, {STATE_DIM}), got {x.shape}")
        n = x.shape[0]
        seg_R = np.empty((n, 9, 3, 3))
        seg_o = np.empty((n, 9, 3))
        seg_end = np.empty((n, 9, 3))
        _segments(x, self.R0, self.upper_consts, self.lower_base, self.lower_consts, SIGNS,
                  self.lower_length, float(self.m.torso_length), seg_R, seg_o, seg_end,
                  np.empty((5, 3, 3)))
        return seg_R, seg_o, seg_end

    def forward(self, state: np.ndarray) -> Pose:
        """Forward kinematics of one (38,) state (metres, radians) to a :class:`Pose`."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (STATE_DIM,):
            raise ValueError(f"Expected a state of shape ({STATE_DIM},), got {state.shape}")
        seg_R, seg_o, seg_end = (v[0] for v in self.segments(state))
        sensor_p = seg_o + np.einsum("sij,sj->si", seg_R, self.mount_p)
        sensor_R = seg_R @ self.mount_R
        return Pose(seg_R, seg_o, seg_end, self.named_joints(seg_R, seg_o, seg_end), sensor_p,
                    sensor_R)

    def joints(self, states: np.ndarray) -> np.ndarray:
        """(N, 38) states -> (N, 15, 3) named joint positions, metres, world."""
        return self.named_joints(*self.segments(states))

    def named_joints(self, seg_R: np.ndarray, seg_o: np.ndarray,
                     seg_end: np.ndarray) -> np.ndarray:
        """(..., 15, 3) named joints (JOINTS order) from segment frames (..., 9, 3, 3) and
        origins and ends (..., 9, 3), metres; the head centre is above the neck."""
        o, e = seg_o, seg_end
        head = o[..., 0, :] + seg_R[..., 0, :, 2] * (self.m.torso_length + self.m.neck_length)
        return np.stack([o[..., 0, :], e[..., 0, :], head,
                         o[..., 1, :], o[..., 3, :], e[..., 3, :], o[..., 2, :], o[..., 4, :],
                         e[..., 4, :], o[..., 5, :], o[..., 7, :], e[..., 7, :], o[..., 6, :],
                         o[..., 8, :], e[..., 8, :]], axis=-2)

    # -- the paper's 4x4 CPC chain (reference implementation) -------------------------------
    def limb_chain_cpc(self, limb: int, state: np.ndarray) -> list[np.ndarray]:
        """The paper's eqs 1-8 for one limb: [W T_0 V0, ..., after V5], six (4, 4)."""
        q = state[limb_angles(limb)]
        par = state[limb_params(limb)]
        T0 = np.eye(4)
        T0[:3, :3] = rotation_zyx(*state[3:6])
        T0[:3, 3] = state[0:3]
        zero = (0.0, 0.0, 0.0)
        ls = [self.l0(limb, par), zero, zero, (par[2], 0.0, 0.0), zero,
              (0.0, 0.0, self.lower_length[limb])]
        bs = list(_B) + [(0.0, 0.0, 1.0)]
        V = [cpc.v_matrix(0.0, b, l) for b, l in zip(bs, ls)]
        return cpc.chain(T0, V, SIGNS[limb], q)


#: PARTS index of each limb's upper and lower segment.
_UPPER_PART = (1, 2, 5, 6)
_LOWER_PART = (3, 4, 7, 8)
UPPER_PART = _UPPER_PART
LOWER_PART = _LOWER_PART
