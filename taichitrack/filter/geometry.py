"""From part hypotheses to what the measurement models need: segment frames (world) and
their projected 2-D primitives in the ideal pinhole image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.camera import Camera
from ..body.kernels import (
    _chain_rotations,
    _limb_origins,
    _place_all,
    _rotate_all,
    _segment_ends,
    _torso_rotations,
)
from ..body.model import SIGNS, BodyModel, Pose
from ..likelihoods.silhouette import _project, _project_capsule


@dataclass
class Primitives:
    """2-D primitives of N hypotheses: ends a, b (N, 2) px, half-widths ra, rb (N,) px
    (negative: behind the camera), round caps or flat ends."""

    a: np.ndarray
    b: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    round_ends: bool


class PartGeometry:
    """Kinematics and projection of every body part for a subject and a camera."""

    def __init__(self, model: BodyModel, camera: Camera):
        self.model = model
        self.cam = camera
        self.fx = float(camera.K[0, 0])
        self.cam_center = camera.center_world
        m = model.m
        self.head_offset = m.torso_length + m.neck_length

    # -- kinematics ---------------------------------------------------------------------
    def torso_frames(self, x: np.ndarray):
        """(N, 6) torso particles -> R (N, 3, 3), o (N, 3), neck (N, 3)."""
        R = _torso_rotations(np.ascontiguousarray(x[:, 3:6]))
        o = np.ascontiguousarray(x[:, 0:3])
        neck = o + R[:, :, 2] * self.model.m.torso_length
        return R, o, neck

    def upper_frames(self, limb: int, R_torso: np.ndarray, o_torso: np.ndarray, x: np.ndarray):
        """(N, 6) upper-segment particles (3 angles, |y|, z, length) -> R, o, end."""
        mdl = self.model
        R_base = R_torso @ mdl.R0
        side = 1.0 if limb in (0, 2) else -1.0
        o = _limb_origins(o_torso, R_base, side, np.ascontiguousarray(x[:, 3:5]))
        R = _chain_rotations(R_base, mdl.upper_consts, SIGNS[limb, :3],
                             np.ascontiguousarray(x[:, 0:3]))
        end = _segment_ends(o, R, np.ascontiguousarray(x[:, 5]))
        return R, o, end

    def lower_frames(self, limb: int, R_upper: np.ndarray, o_lower: np.ndarray, x: np.ndarray):
        """(N, 2) lower-segment particles -> R, o, end; R_upper (3, 3), o_lower (3,)."""
        mdl = self.model
        R_base = R_upper @ mdl.lower_base
        R = _chain_rotations(R_base, mdl.lower_consts, SIGNS[limb, 3:],
                             np.ascontiguousarray(x))
        n = x.shape[0]
        o = np.broadcast_to(o_lower, (n, 3)).copy()
        end = _segment_ends(o, R, np.full(n, mdl.lower_length[limb]))
        return R, o, end

    # -- projection ---------------------------------------------------------------------
    def project(self, pts: np.ndarray):
        """(N, 3) world m -> uv (N, 2) px in the ideal image, depth (N,) m."""
        c = self.cam
        return _project(np.ascontiguousarray(pts), c.R, c.t, c.K)

    def capsule(self, o: np.ndarray, end: np.ndarray, radius: float) -> Primitives:
        """A limb cylinder of ``radius`` m between o and end (N, 3) as a 2-D capsule."""
        c = self.cam
        a, b, ra, rb = _project_capsule(np.ascontiguousarray(o), np.ascontiguousarray(end),
                                        float(radius), c.R, c.t, c.K)
        return Primitives(a, b, ra, rb, True)

    def appendage(self, limb: int, R: np.ndarray, end: np.ndarray) -> Primitives:
        """The hand (arms) or foot (legs) beyond a lower segment's distal end, as a capsule;
        R (N, 3, 3) the lower segment's frames, end (N, 3) its distal ends (world m)."""
        sh = self.model.subject.shape
        if limb < 2:
            a = end
            b = end - sh.hand_length * R[:, :, 2]
            return self.capsule(a, b, sh.hand_radius)
        drop = R[:, :, 2] * (self.model.m.ankle_height * 0.5)
        a = end - drop - 0.03 * R[:, :, 0]
        b = end - drop + (sh.foot_length - 0.06) * R[:, :, 0]
        return self.capsule(a, b, sh.foot_radius)

    def torso_quad(self, R: np.ndarray, o: np.ndarray, neck: np.ndarray) -> Primitives:
        """The torso cuboid as a flat-ended quad from pelvis to neck, its half-width the
        cuboid's extent across the axis as seen from the camera."""
        depth_half, width_half, _ = self.model.torso_half
        axis = R[:, :, 2]
        centre = 0.5 * (o + neck)
        view = centre - self.cam_center
        e = np.cross(axis, view)
        e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-9)
        ext = width_half * np.abs(np.einsum("ni,ni->n", e, R[:, :, 1])) + depth_half * np.abs(
            np.einsum("ni,ni->n", e, R[:, :, 0]))
        # the outline's edges lie on the near half of the cuboid: take their depth there
        v = view / np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-9)
        near = 0.5 * (width_half * np.abs(np.einsum("ni,ni->n", v, R[:, :, 1]))
                      + depth_half * np.abs(np.einsum("ni,ni->n", v, R[:, :, 0])))
        base = o - axis * self.model.m.hip_drop  # the cuboid covers the pelvis too
        a, za = self.project(base)
        b, zb = self.project(neck)
        ra = self.fx * ext / np.maximum(za - near, 1e-3)
        rb = self.fx * ext / np.maximum(zb - near, 1e-3)
        behind = (za < 0.05) | (zb < 0.05)
        ra[behind] = -1.0
        return Primitives(a, b, ra, rb, False)

    def neck_capsule(self, R: np.ndarray, o: np.ndarray) -> Primitives:
        m = self.model.m
        a = o + R[:, :, 2] * m.torso_length
        b = o + R[:, :, 2] * (m.torso_length + m.neck_length - 0.5 * m.head_radius)
        return self.capsule(a, b, self.model.subject.shape.neck_radius)

    def torso_shapes(self, R: np.ndarray, o: np.ndarray, neck: np.ndarray) -> list:
        """The torso part's silhouette: cuboid (over the pelvis), head disc, neck."""
        return [self.torso_quad(R, o, neck), self.head_disc(R, o), self.neck_capsule(R, o)]

    def head_disc(self, R: np.ndarray, o: np.ndarray) -> Primitives:
        centre = o + R[:, :, 2] * self.head_offset
        c, z = self.project(centre)
        r = self.fx * self.model.m.head_radius / np.maximum(z, 1e-3)
        r[z < 0.05] = -1.0
        return Primitives(c, c.copy(), r, r.copy(), True)

    def carried_limb(self, limb: int, R_T: np.ndarray, o_T: np.ndarray, pose: Pose):
        """A limb carried rigidly by N torso hypotheses at its pose in ``pose`` (the
        previous estimate): the default method's look-ahead.

        Args:
            R_T: (N, 3, 3) torso frames, world. o_T: (N, 3) pelvis positions, world m.
        Returns:
            upper (R, o, end) and lower (R, o, end), each (N, 3, 3), (N, 3), (N, 3).
        """
        iu, il = _UP[limb], _LO[limb]
        Rt0, o0 = pose.seg_R[0], pose.seg_o[0]
        Ru = _rotate_all(R_T, Rt0.T @ pose.seg_R[iu])
        ou = _place_all(R_T, o_T, Rt0.T @ (pose.seg_o[iu] - o0))
        eu = _place_all(R_T, o_T, Rt0.T @ (pose.seg_end[iu] - o0))
        lower = self.carried_lower(limb, Ru, eu, pose.seg_R[iu], pose.seg_R[il])
        return (Ru, ou, eu), lower

    def carried_lower(self, limb: int, R_up: np.ndarray, o_lo: np.ndarray,
                      R_up0: np.ndarray, R_lo0: np.ndarray):
        """A lower segment carried by N upper-segment hypotheses (R_up (N, 3, 3), its
        distal ends o_lo (N, 3)) at the relative rotation R_up0^T R_lo0 (both (3, 3))."""
        Rl = _rotate_all(R_up, R_up0.T @ R_lo0)
        el = _place_all(Rl, o_lo, np.array([0.0, 0.0, -self.model.lower_length[limb]]))
        return Rl, o_lo, el

    def limb_shapes(self, limb: int, upper, lower) -> list[Primitives]:
        """Silhouette of a limb: upper and lower capsules and the hand or foot."""
        r = self.model.radius
        return [self.capsule(upper[1], upper[2], r[_UP[limb] - 1]),
                self.capsule(lower[1], lower[2], r[_LO[limb] - 1]),
                self.appendage(limb, lower[0], lower[2])]

    def pose_primitives(self, poses: list[Pose]) -> list[Primitives]:
        """The shapes of N poses, for coverage: see :meth:`segment_primitives`."""
        return self.segment_primitives(np.stack([p.seg_R for p in poses]),
                                       np.stack([p.seg_o for p in poses]),
                                       np.stack([p.seg_end for p in poses]))

    def segment_primitives(self, R: np.ndarray, o: np.ndarray, end: np.ndarray):
        """The shapes of N postures given their segment frames (R (N, 9, 3, 3), o and end
        (N, 9, 3), world, as from :meth:`BodyModel.segments`): torso, head, neck, then per
        limb its upper segment, lower segment and hand/foot (15 in all, the order of
        :func:`shape_index`), each with N hypotheses."""
        prims = self.torso_shapes(R[:, 0], o[:, 0], end[:, 0])
        for limb in range(4):
            iu, il = _UP[limb], _LO[limb]
            prims += self.limb_shapes(limb, (R[:, iu], o[:, iu], end[:, iu]),
                                      (R[:, il], o[:, il], end[:, il]))
        return prims

    def body_primitives(self, states: np.ndarray) -> list[Primitives]:
        """:meth:`segment_primitives` of N (N, 38) states."""
        return self.segment_primitives(*self.model.segments(states))


def shape_index(limb: int, which: str) -> int:
    """Index in :meth:`PartGeometry.body_primitives` of a limb's "upper", "lower" or
    "extra" (hand/foot) shape; 0, 1 and 2 are the torso, the head and the neck."""
    return 3 + 3 * limb + ("upper", "lower", "extra").index(which)


_UP = (1, 2, 5, 6)
_LO = (3, 4, 7, 8)
