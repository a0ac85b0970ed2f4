"""From part hypotheses to what the measurement models need: segment frames (world) and
their projected 2-D primitives in the ideal pinhole image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.camera import Camera
from ..body.kernels import (
    _carry_lower,
    _lower_frames_limbs,
    _torso_rotations,
    _upper_frames_limbs,
)
from ..body.model import LOWER_PART, SIGNS, UPPER_PART, BodyModel, Pose
from ..likelihoods import shapes as S
from ..likelihoods.silhouette import _project


@dataclass
class Shapes:
    """2-D primitives of N hypotheses in P slots (see likelihoods.shapes): ends a, b
    (P, N, 2) px, half-widths ra, rb (P, N) px (ra < 0: behind the camera), round caps or
    flat ends round_ends (P,) bool."""

    a: np.ndarray
    b: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    round_ends: np.ndarray

    @classmethod
    def empty(cls, round_ends, n: int) -> Shapes:
        p = len(round_ends)
        return cls(np.empty((p, n, 2)), np.empty((p, n, 2)), np.empty((p, n)),
                   np.empty((p, n)), np.asarray(round_ends, bool))

    def flat(self) -> Shapes:
        """Every (slot, hypothesis) as a slot of one hypothesis, hypothesis by hypothesis:
        P slots of N hypotheses -> N P slots of one."""
        p, n = self.ra.shape
        return Shapes(self.a.transpose(1, 0, 2).reshape(n * p, 1, 2).copy(),
                      self.b.transpose(1, 0, 2).reshape(n * p, 1, 2).copy(),
                      self.ra.T.reshape(n * p, 1).copy(), self.rb.T.reshape(n * p, 1).copy(),
                      np.tile(self.round_ends, n))


class PartGeometry:
    """Kinematics and projection of every body part for a subject and a camera."""

    def __init__(self, model: BodyModel, camera: Camera):
        self.model = model
        self.cam = camera
        self.fx = float(camera.K[0, 0])
        self.cam_center = camera.center_world
        self._cam = (camera.R, camera.t, camera.K)
        m, sh = model.m, model.subject.shape
        d = np.zeros(S.N_DIMS)
        d[S.TORSO_LENGTH], d[S.NECK_LENGTH], d[S.HEAD_RADIUS] = (m.torso_length, m.neck_length,
                                                                 m.head_radius)
        d[S.NECK_RADIUS], d[S.HIP_DROP] = sh.neck_radius, m.hip_drop
        d[S.DEPTH_HALF], d[S.WIDTH_HALF] = model.torso_half[0], model.torso_half[1]
        d[S.HAND_LENGTH], d[S.HAND_RADIUS] = sh.hand_length, sh.hand_radius
        d[S.FOOT_LENGTH], d[S.FOOT_RADIUS] = sh.foot_length, sh.foot_radius
        d[S.ANKLE_HEIGHT] = m.ankle_height
        d[S.RADIUS:S.RADIUS + 8] = model.radius
        #: (N_DIMS,) the subject's shape for the kernels (likelihoods.shapes)
        self.dims = d
        fl, w = sh.foot_length, sh.foot_radius
        #: (4, 3) the sole's corners in the shank's frame, m
        self._sole = np.array([[fl, w, 0.0], [fl, -w, 0.0], [-fl / 4, w, 0.0],
                               [-fl / 4, -w, 0.0]]) - [0.0, 0.0, m.ankle_height]

    @property
    def foot_radius(self) -> float:
        """Radius of the silhouette model's foot capsules, m (the subject file's
        ``foot_radius`` unless ``set_foot_radius`` changed it)."""
        return float(self.dims[S.FOOT_RADIUS])

    def set_foot_radius(self, radius: float) -> None:
        """Give the feet's silhouette capsules this radius (m, > 0): a shoe's thickness
        as the camera sees it (filter.init.fit_foot_radius). The soles' footprint for the
        edges (``soles``) stays the subject file's."""
        if not radius > 0:
            raise ValueError(f"Expected a positive foot radius, got {radius!r}")
        self.dims[S.FOOT_RADIUS] = float(radius)

    # -- kinematics ---------------------------------------------------------------------
    def torso_frames(self, x: np.ndarray):
        """(N, 6) torso particles -> frames R (N, 3, 3), pelvis o (N, 3), world."""
        R = np.empty((x.shape[0], 3, 3))
        _torso_rotations(np.ascontiguousarray(x[:, 3:6]), R)
        return R, np.ascontiguousarray(x[:, 0:3])

    def upper_frames(self, R_torso: np.ndarray, o_torso: np.ndarray, x: np.ndarray):
        """The four limbs' upper segments: x (4, N, 6) particles (3 angles, |y|, z,
        length) below the torso at R_torso (3, 3), o_torso (3,) -> R (4, N, 3, 3),
        o (4, N, 3) shoulder/hip, end (4, N, 3) elbow/knee, world."""
        mdl = self.model
        L, n = x.shape[:2]
        R, o, end = np.empty((L, n, 3, 3)), np.empty((L, n, 3)), np.empty((L, n, 3))
        _upper_frames_limbs(R_torso @ mdl.R0, o_torso, _SIDES, mdl.upper_consts, _SIGNS_UP, x,
                            R, o, end, np.empty((3, 3, 3)))
        return R, o, end

    def lower_frames(self, R_upper: np.ndarray, o_lower: np.ndarray, x: np.ndarray):
        """The four limbs' lower segments: x (4, N, 2) particles below the upper segments
        R_upper (4, 3, 3), o_lower (4, 3) -> R (4, N, 3, 3), o (4, N, 3), end (4, N, 3)."""
        mdl = self.model
        L, n = x.shape[:2]
        R, o, end = np.empty((L, n, 3, 3)), np.empty((L, n, 3)), np.empty((L, n, 3))
        _lower_frames_limbs(R_upper, mdl.lower_base, mdl.lower_consts, _SIGNS_LO, o_lower,
                            mdl.lower_length, x, R, o, end, np.empty((3, 3, 3)))
        return R, o, end

    # -- projection ---------------------------------------------------------------------
    def project(self, pts: np.ndarray):
        """(N, 3) world m -> uv (N, 2) px in the ideal image, depth (N,) m."""
        c = self.cam
        n = pts.shape[0]
        uv, z = np.empty((n, 2)), np.empty(n)
        _project(np.ascontiguousarray(pts), c.R, c.t, c.K, uv, z)
        return uv, z

    # -- shapes (the predicted silhouette) ---------------------------------------------------
    def torso_shapes(self, R: np.ndarray, o: np.ndarray) -> Shapes:
        """The torso part's silhouette, 3 slots: cuboid (over the pelvis), head, neck;
        R (N, 3, 3), o (N, 3) the torso hypotheses."""
        out = Shapes.empty(S.ROUND_BODY[:3], o.shape[0])
        c = np.ascontiguousarray  # the layout _body_into passes: one compile
        S._torso_into(c(R), c(o), self.dims, *self._cam, self.cam_center, out.a, out.b, out.ra,
                      out.rb, 0)
        return out

    def segment_shapes(self, seg_R: np.ndarray, seg_o: np.ndarray, seg_end: np.ndarray):
        """The 15 slots (order of :func:`shape_index`) of N bodies given their segment
        frames (seg_R (N, 9, 3, 3), seg_o and seg_end (N, 9, 3), world, as from
        :meth:`BodyModel.segments`)."""
        out = Shapes.empty(S.ROUND_BODY, seg_o.shape[0])
        # as they are: _body_into passes each segment on contiguous, copying only those
        # that are not (the carried bodies' are: copying the whole first cost 0.2 ms)
        S._body_into(seg_R, seg_o, seg_end, self.dims, *self._cam, self.cam_center, out.a,
                     out.b, out.ra, out.rb)
        return out

    def body_shapes(self, states: np.ndarray) -> Shapes:
        """:meth:`segment_shapes` of N (N, 38) states."""
        return self.segment_shapes(*self.model.segments(states))

    def pose_shapes(self, pose: Pose) -> Shapes:
        """:meth:`segment_shapes` of one pose."""
        return self.segment_shapes(pose.seg_R[None], pose.seg_o[None], pose.seg_end[None])

    def soles(self, seg_R: np.ndarray, seg_end: np.ndarray) -> np.ndarray:
        """(N, 2, 3) where the two feet's soles of N bodies (segment frames seg_R
        (N, 9, 3, 3), seg_end (N, 9, 3), world) lie in the image (px, ideal image): per
        foot (the left leg's, the right leg's) the lowest row, the leftmost and the rightmost
        column of its corners. Each sole is a rectangle ``ankle_height`` below the ankle
        in the shank's frame, from foot_length / 4 behind the ankle to foot_length ahead,
        2 foot_radius wide."""
        out = np.empty((seg_end.shape[0], 2, 3))
        S._soles(np.ascontiguousarray(seg_R[:, _SHANKS]),
                 np.ascontiguousarray(seg_end[:, _SHANKS]), self._sole, *self._cam, out)
        return out

    def carried_body(self, R_T: np.ndarray, o_T: np.ndarray, pose: Pose):
        """Segment frames of N torso hypotheses (R_T (N, 3, 3), o_T (N, 3)) that carry
        the limbs rigidly at their pose in ``pose`` (the default method's look-ahead):
        seg_R (N, 9, 3, 3), seg_o, seg_end (N, 9, 3), world."""
        Rt0, o0 = pose.seg_R[0], pose.seg_o[0]
        rel_R = np.einsum("ji,sjk->sik", Rt0, pose.seg_R)
        rel_o = (pose.seg_o - o0) @ Rt0
        rel_end = (pose.seg_end - o0) @ Rt0
        n = o_T.shape[0]
        seg = np.empty((9, n, 3, 3)), np.empty((9, n, 3)), np.empty((9, n, 3))
        S._carry(R_T, np.ascontiguousarray(o_T), rel_R, rel_o, rel_end, *seg)
        # views (N, 9, ...) of the segment-by-segment arrays: each segment's hypotheses
        # contiguous, as the shape kernels read them (segment_shapes copies nothing)
        return tuple(np.swapaxes(v, 0, 1) for v in seg)

    def carried_lower(self, R_up: np.ndarray, o_lo: np.ndarray, pose: Pose):
        """The four lower segments carried by hypotheses of their upper segments (R_up
        (4, N, 3, 3), distal ends o_lo (4, N, 3)) at their joint angles in ``pose``:
        R (4, N, 3, 3) and wrist/ankle (4, N, 3), world."""
        M = np.einsum("lji,ljk->lik", pose.seg_R[list(UPPER_PART)], pose.seg_R[list(LOWER_PART)])
        L, n = o_lo.shape[:2]
        R, end = np.empty((L, n, 3, 3)), np.empty((L, n, 3))
        _carry_lower(R_up, o_lo, M, self.model.lower_length, R, end)
        return R, end

    def limbs_shapes(self, R_lo, o_up, o_lo, end_lo, with_upper=True) -> Shapes:
        """The four limbs' silhouettes in one Shapes of 4 N hypotheses, limb by limb
        (hypothesis l * N + i is limb l's i-th): upper capsule (if ``with_upper``), lower
        capsule, and the hand or foot. R_lo (4, N, 3, 3) lower-segment frames; o_up, o_lo,
        end_lo (4, N, 3) the proximal joints, elbows/knees and wrists/ankles (world m)."""
        out = Shapes.empty([True] * (3 if with_upper else 2), 4 * o_lo.shape[1])
        n = o_lo.shape[1]
        for li in range(4):
            S._limb_into(li, R_lo[li], o_up[li], o_lo[li], end_lo[li], self.dims, *self._cam,
                         out.a, out.b, out.ra, out.rb, 0, with_upper, li * n)
        return out

    def limbs_upper_capsules(self, o: np.ndarray, end: np.ndarray) -> Shapes:
        """The four upper segments' cylinders (o, end (4, N, 3)), one slot of 4 N."""
        n = o.shape[1]
        out = Shapes.empty([True], 4 * n)
        for li in range(4):
            k = slice(li * n, (li + 1) * n)
            S._capsules_into(o[li], end[li], float(self.model.radius[UPPER_PART[li] - 1]),
                             *self._cam, out.a[:, k], out.b[:, k], out.ra[:, k],
                             out.rb[:, k], 0)
        return out


_SHANKS = [LOWER_PART[2], LOWER_PART[3]]


def shape_index(limb: int, which: str) -> int:
    """Slot in :meth:`PartGeometry.segment_shapes` of a limb's "upper", "lower" or
    "extra" (hand/foot) shape; 0, 1 and 2 are the torso, the head and the neck."""
    return 3 + 3 * limb + ("upper", "lower", "extra").index(which)


#: the arms' slots in :meth:`PartGeometry.segment_shapes` (upper arms, forearms, hands)
_ARMS = slice(shape_index(0, "upper"), shape_index(1, "extra") + 1)


def arms_over(shapes: Shapes) -> tuple:
    """The arms' and hands' shapes of N bodies' 15 slots (:meth:`PartGeometry.segment_shapes`),
    the ones that may reach over the head (likelihoods.extent): ends a, b (6, N, 2) and
    half-widths ra, rb (6, N), px (views, C-contiguous)."""
    return shapes.a[_ARMS], shapes.b[_ARMS], shapes.ra[_ARMS], shapes.rb[_ARMS]


_SIDES = np.array([1.0, -1.0, 1.0, -1.0])
_SIGNS_UP = np.ascontiguousarray(SIGNS[:, :3])
_SIGNS_LO = np.ascontiguousarray(SIGNS[:, 3:])
