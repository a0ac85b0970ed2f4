"""Drawing a posture over a camera frame: the model's projected outlines (the shapes the
silhouette term scores), a wire-frame of the named joints, left and right in their own
colours.

Every position here is in pixels of the real (distorted) camera image, multiplied by the
drawing scale: pixel centre (ix, iy) of the camera image lands on ((ix + 0.5) s - 0.5,
(iy + 0.5) s - 0.5) of an image ``s`` times larger (less the drawn box's corner, where only
a part of the image is drawn).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..body.camera import Camera
from ..body.model import BodyModel
from ..body.state import JOINTS, LIMBS, PARTS
from ..filter.geometry import PartGeometry
from ..likelihoods.shapes import ROUND_BODY

BGR = tuple[int, int, int]

#: Bones of the wire-frame, pairs of named joints (CONVENTIONS.md), proximal first.
BONES = (("pelvis", "neck"), ("neck", "head"),
         ("neck", "l_shoulder"), ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"),
         ("neck", "r_shoulder"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
         ("pelvis", "l_hip"), ("l_hip", "l_knee"), ("l_knee", "l_ankle"),
         ("pelvis", "r_hip"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"))
_BONE_INDEX = np.array([(JOINTS.index(a), JOINTS.index(b)) for a, b in BONES])


def side_of(name: str) -> str:
    """"left", "right" or "centre" for a named joint ("l_elbow"), limb ("left_arm") or
    body part ("right_shank")."""
    return {"l": "left", "left": "left", "r": "right", "right": "right"}.get(
        name.split("_")[0], "centre")


#: side of each of the 15 silhouette slots (filter.geometry.shape_index): torso, head and
#: neck, then each limb's upper, lower and hand/foot shapes
SLOT_SIDES = ("centre",) * 3 + tuple(side_of(limb) for limb in LIMBS for _ in range(3))
JOINT_SIDES = tuple(side_of(j) for j in JOINTS)
BONE_SIDES = tuple(side_of(b) for _, b in BONES)
PART_SIDES = tuple(side_of(p) for p in PARTS)


@dataclass(frozen=True)
class Palette:
    """Colours (BGR uint8) of one drawn result."""

    left: BGR
    right: BGR
    centre: BGR

    def of(self, side: str) -> BGR:
        return getattr(self, side)


#: the tracking result: the subject's left in azure, right in orange, the middle light grey
TRACKED = Palette(left=(255, 170, 30), right=(30, 120, 255), centre=(235, 235, 235))
#: a second result drawn for comparison (--compare): all yellow
COMPARED = Palette(left=(0, 225, 255), right=(0, 225, 255), centre=(0, 225, 255))
#: the simulator's ground truth (--truth): all green
TRUTH = Palette(left=(90, 230, 60), right=(90, 230, 60), centre=(90, 230, 60))

_SHIFT = 4  # sub-pixel bits for OpenCV's drawing functions
_ONE = float(1 << _SHIFT)


def _fixed(points: np.ndarray) -> np.ndarray:
    """(M, 2) float px -> (M, 1, 2) int32 in OpenCV's fixed point (``shift=_SHIFT``)."""
    return np.rint(np.clip(points, -1e5, 1e5) * _ONE).astype(np.int32).reshape(-1, 1, 2)


def primitive_outline(a: np.ndarray, b: np.ndarray, ra: float, rb: float, round_ends: bool,
                      step_px: float = 2.0) -> np.ndarray:
    """Outline of one silhouette primitive (likelihoods.silhouette._span_score): the hull
    of the quad a +- n ra, b +- n rb (n the unit normal of b - a) and, with round ends, the
    discs of radius ra at a and rb at b.

    Args:
        a, b: (2,) float ends, px. ra, rb: half-widths at a and b, px (>= 0).
        round_ends: round caps (limbs, head) or flat ends (the torso quad).
        step_px: longest edge of the returned polygon, px.
    Returns:
        (M, 2) float64 closed convex polygon (last vertex not repeated), px.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.hypot(*d))
    n = np.array([-d[1], d[0]]) / length if length > 1e-9 else np.array([0.0, 1.0])
    pts = [a + n * ra, a - n * ra, b + n * rb, b - n * rb]
    if round_ends:
        for c, r in ((a, ra), (b, rb)):
            k = max(12, int(np.ceil(2 * np.pi * r / step_px)))
            phi = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
            pts.extend(c + r * np.stack([np.cos(phi), np.sin(phi)], 1))
    hull = cv2.convexHull(np.asarray(np.vstack(pts), np.float32)).reshape(-1, 2)
    return _densify(hull.astype(np.float64), step_px)


def _densify(poly: np.ndarray, step_px: float) -> np.ndarray:
    """Closed polygon (M, 2) with extra vertices so that no edge is longer than step_px
    (its edges then follow the lens distortion when the vertices are mapped)."""
    edge = np.roll(poly, -1, axis=0) - poly
    k = np.maximum(1, np.ceil(np.hypot(edge[:, 0], edge[:, 1]) / step_px)).astype(np.int64)
    e = np.repeat(np.arange(poly.shape[0]), k)  # the edge of every output vertex
    f = np.arange(e.size) - np.repeat(np.cumsum(k) - k, k)  # its step along the edge
    return poly[e] + edge[e] * (f / k[e])[:, None]


class PoseDrawer:
    """Projects postures of one subject into one camera's real image and draws them.

    Args:
        model: the tracked subject's body model.
        camera: the session's camera.
        scale: output pixels per camera pixel (> 0).
        box: (x0, y0, width, height) int, the part of the camera image drawn on, px;
            None: the whole image.
    """

    def __init__(self, model: BodyModel, camera: Camera, scale: float = 1.0,
                 box: tuple[int, int, int, int] | None = None):
        if not scale > 0:
            raise ValueError(f"Expected a positive scale, got {scale!r}")
        self.model = model
        self.camera = camera
        self.scale = float(scale)
        self.box = tuple(int(v) for v in (box or (0, 0, camera.width, camera.height)))
        self._origin = np.array(self.box[:2], float)
        self.size = (int(round(self.box[2] * scale)), int(round(self.box[3] * scale)))
        self._geom = PartGeometry(model, camera)
        s = self.scale
        self._last = None  # (state bytes, outlines) of the last posture projected
        self.line = max(1, int(round(1.0 * s)))
        self.dot = max(2.0, 2.2 * s)

    def to_canvas(self, uv_real: np.ndarray) -> np.ndarray:
        """(..., 2) real-image px -> (..., 2) px of the scaled canvas (of the box)."""
        return (np.asarray(uv_real, float) - self._origin + 0.5) * self.scale - 0.5

    # -- geometry ------------------------------------------------------------------------
    def joints_px(self, joints: np.ndarray) -> np.ndarray:
        """Named joints on the canvas.

        Args:
            joints: (15, 3) float64 metres, world frame (JOINTS order).
        Returns:
            (15, 2) float64 canvas px; NaN for joints behind the camera.
        """
        return self.to_canvas(self.camera.project(joints))

    def outlines(self, state: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The model's 15 silhouette shapes of one posture as canvas polygons.

        Args:
            state: (38,) float64 posture state (body/state.py).
        Returns:
            [(side, (M, 2) float64 canvas px)], one per shape in front of the camera, in
            slot order (torso, head, neck, then each limb's upper, lower, hand/foot).
        """
        state = np.asarray(state, float)
        key = state.tobytes()
        if self._last is not None and self._last[0] == key:  # draw, then model_mask
            return self._last[1]
        sh = self._geom.body_shapes(state[None])
        sides, polys = [], []
        for p in range(sh.ra.shape[0]):
            ra, rb = float(sh.ra[p, 0]), float(sh.rb[p, 0])
            if ra < 0 or rb < 0:
                continue  # behind the camera
            sides.append(SLOT_SIDES[p])
            polys.append(primitive_outline(sh.a[p, 0], sh.b[p, 0], ra, rb,
                                           bool(ROUND_BODY[p])))
        out = []
        if polys:  # through the lens all at once
            real = self.to_canvas(self.camera.ideal_to_real(np.vstack(polys)))
            ends = np.cumsum([len(q) for q in polys])[:-1]
            out = list(zip(sides, np.split(real, ends)))
        self._last = (key, out)
        return out

    # -- drawing -------------------------------------------------------------------------
    def model_mask(self, state: np.ndarray) -> np.ndarray:
        """(H_canvas, W_canvas) uint8 silhouette of the model, 255 = body."""
        mask = np.zeros(self.size[::-1], np.uint8)
        for _, poly in self.outlines(state):
            cv2.fillPoly(mask, [_fixed(poly)], 255, cv2.LINE_8, _SHIFT)
        return mask

    def draw(self, canvas: np.ndarray, state: np.ndarray, joints: np.ndarray,
             palette: Palette = TRACKED, outline: bool = True, wireframe: bool = True,
             fill: float = 0.25) -> None:
        """Draw one posture onto ``canvas`` in place.

        Args:
            canvas: (H_canvas, W_canvas, 3) uint8 BGR, modified in place.
            state: (38,) float64 posture state. joints: (15, 3) float64 m, world frame.
            palette: the colours of this result.
            outline: the model's projected shapes, outlined and filled with ``fill``
                opacity. wireframe: bones between the named joints and a dot per joint.
        """
        if outline:
            polys = self.outlines(state)
            if fill > 0 and polys:
                layer = canvas.copy()
                for side, poly in polys:
                    cv2.fillPoly(layer, [_fixed(poly)], palette.of(side), cv2.LINE_AA, _SHIFT)
                cv2.addWeighted(layer, fill, canvas, 1.0 - fill, 0.0, dst=canvas)
            for side, poly in polys:
                cv2.polylines(canvas, [_fixed(poly)], True, palette.of(side), self.line,
                              cv2.LINE_AA, _SHIFT)
        if wireframe:
            uv = self.joints_px(joints)
            for (i, j), side in zip(_BONE_INDEX, BONE_SIDES):
                if np.isfinite(uv[[i, j]]).all():
                    cv2.line(canvas, tuple(_fixed(uv[i])[0, 0]), tuple(_fixed(uv[j])[0, 0]),
                             palette.of(side), self.line + 1, cv2.LINE_AA, _SHIFT)
            r = int(round(self.dot * _ONE))
            seen = [k for k in range(len(JOINT_SIDES)) if np.isfinite(uv[k]).all()]
            for k in seen:  # every dark rim first, so that no rim covers another dot
                cv2.circle(canvas, tuple(_fixed(uv[k])[0, 0]), r + int(_ONE), (20, 20, 20),
                           -1, cv2.LINE_AA, _SHIFT)
            for k in seen:
                cv2.circle(canvas, tuple(_fixed(uv[k])[0, 0]), r, palette.of(JOINT_SIDES[k]),
                           -1, cv2.LINE_AA, _SHIFT)


def subject_box(camera: Camera, joints: np.ndarray, margin: float = 0.25,
                aspect: float = 0.75) -> tuple[int, int, int, int]:
    """The part of the camera image the subject moves in over a whole run.

    Args:
        joints: (M, 15, 3) float64 named joints, metres, world frame.
        margin: padding on every side, as a share of the joints' image height.
        aspect: the box is at least this wide for its height.
    Returns:
        (x0, y0, width, height) int px within the image; the whole image where no joint
        is in front of the camera.
    """
    uv = camera.project(np.asarray(joints, float).reshape(-1, 3))
    uv = uv[np.isfinite(uv).all(axis=1)]
    W, H = camera.width, camera.height
    if uv.shape[0] == 0:
        return 0, 0, W, H
    (x0, y0), (x1, y1) = uv.min(axis=0), uv.max(axis=0)
    pad = margin * max(y1 - y0, 1.0)
    x0, x1, y0, y1 = x0 - pad, x1 + pad, y0 - pad, y1 + pad
    grow = max(0.0, aspect * (y1 - y0) - (x1 - x0)) / 2
    x0, x1 = x0 - grow, x1 + grow
    x0, y0 = int(np.clip(np.floor(x0), 0, W - 1)), int(np.clip(np.floor(y0), 0, H - 1))
    x1, y1 = int(np.clip(np.ceil(x1), x0 + 1, W)), int(np.clip(np.ceil(y1), y0 + 1, H))
    return x0, y0, x1 - x0, y1 - y0
