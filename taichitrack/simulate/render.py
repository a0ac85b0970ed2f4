"""A synthetic webcam: the subject's body in a procedural room, as the real camera sees it.

Each frame is drawn in the ideal pinhole image at 2x supersampling (painter's algorithm,
far to near by camera depth) over the ten shapes of the paper's model (torso cuboid, head
sphere, eight limb cylinders) plus unmodelled hands and feet, so that the tracker meets
realistic silhouettes. A soft shadow darkens the background only. The image is then
downsampled (cv2.INTER_AREA), lens-distorted with ``Camera.distort_maps``, multiplied by a
global flicker gain and given Gaussian noise. Images are BGR, pixels from the top-left.

The ideal canvas carries a margin around the camera's image so that the distortion never
samples outside it; every image this module returns has the camera's size.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from ..body.camera import Camera
from ..body.model import BodyModel, Pose

_SHIFT = 4  # fixed-point bits of the polygon vertices given to cv2.fillConvexPoly
_AMBIENT = 0.55


def _unit_circle(n: int) -> np.ndarray:
    """(n, 2) cos, sin of n points evenly around a circle."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


_CS_CYL, _CS_SPHERE = _unit_circle(16), _unit_circle(28)  # cylinder ends, head outline
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SceneStyle:
    """Look of the scene. Colours are BGR uint8 triples.

    Attributes:
        seed: seed of the room (blotches, objects, textures) and of the flicker phase.
        shirt_bgr, trousers_bgr, skin_bgr, shoes_bgr: clothing (torso and arms, thighs and
            shanks, head and hands, feet); all differ in chromaticity or brightness from the
            low-saturation room.
        noise_sigma: Gaussian pixel noise, grey levels per channel.
        flicker_amplitude: relative amplitude of the global gain: a flicker_hz sinusoid of
            this amplitude plus per-frame random jitter of 0.2 times it.
        flicker_hz: frequency of the flicker, Hz.
        shadow_strength: darkening of the background under the body's shadow, 0..1.
        shadow_offset: (dx, dy) shift of the shadow from the body's mask, pixels.
        shadow_blur: Gaussian sigma of the shadow's softness, pixels.
        wall_distance: the back wall's distance behind the world origin, metres, measured
            horizontally along the camera's viewing direction.
    """

    seed: int = 0
    shirt_bgr: tuple[int, int, int] = (60, 50, 185)
    trousers_bgr: tuple[int, int, int] = (125, 60, 35)
    skin_bgr: tuple[int, int, int] = (105, 145, 205)
    shoes_bgr: tuple[int, int, int] = (45, 40, 40)
    noise_sigma: float = 2.0
    flicker_amplitude: float = 0.03
    flicker_hz: float = 1.3
    shadow_strength: float = 0.25
    shadow_offset: tuple[float, float] = (6.0, 3.0)
    shadow_blur: float = 4.0
    wall_distance: float = 1.5

    def __post_init__(self):
        for name in ("shirt_bgr", "trousers_bgr", "skin_bgr", "shoes_bgr"):
            c = tuple(int(v) for v in getattr(self, name))
            if len(c) != 3 or min(c) < 0 or max(c) > 255:
                raise ValueError(f"Expected {name} as 3 values in 0..255, got {c!r}")
            object.__setattr__(self, name, c)
        off = tuple(float(v) for v in self.shadow_offset)
        if len(off) != 2:
            raise ValueError(f"Expected shadow_offset (dx, dy), got {self.shadow_offset!r}")
        object.__setattr__(self, "shadow_offset", off)
        for name in ("noise_sigma", "flicker_amplitude", "flicker_hz", "shadow_blur"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"Expected {name} >= 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.shadow_strength <= 1.0:
            raise ValueError(f"Expected shadow_strength in 0..1, got {self.shadow_strength!r}")
        if not self.wall_distance > 0:
            raise ValueError(f"Expected wall_distance > 0, got {self.wall_distance!r}")

    def replace(self, **changes) -> SceneStyle:
        """A copy with some fields replaced."""
        return dataclasses.replace(self, **changes)

    def scale(self, shadow: float = 1.0, flicker: float = 1.0,
              noise: float = 1.0) -> SceneStyle:
        """A copy for robustness sweeps: shadow_strength times ``shadow`` (clipped to 1),
        flicker_amplitude times ``flicker``, noise_sigma times ``noise``."""
        return dataclasses.replace(self, shadow_strength=min(self.shadow_strength * shadow, 1.0),
                                   flicker_amplitude=self.flicker_amplitude * flicker,
                                   noise_sigma=self.noise_sigma * noise)


# -- the room --------------------------------------------------------------------------------
def _room(camera: Camera, style: SceneStyle, K: np.ndarray, width: int,
          height: int) -> np.ndarray:
    """The empty room in an ideal pinhole image with intrinsics K (3, 3), pixels.

    Returns (height, width, 3) float32 BGR grey levels. Deterministic in ``style.seed``.
    """
    rng = np.random.default_rng(style.seed)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    d = pix @ np.linalg.inv(K).T @ camera.R  # ray directions, world frame
    C = camera.center_world
    f_h = np.array([camera.R[2, 0], camera.R[2, 1], 0.0])
    f_h = f_h / np.linalg.norm(f_h) if np.linalg.norm(f_h) > 1e-6 else np.array([1.0, 0, 0])
    l_h = np.cross(_UP, f_h)  # lateral axis along the wall (to the camera's left)
    d_wall = max(float(f_h @ -C) + style.wall_distance, 0.5)
    df = d @ f_h
    with np.errstate(divide="ignore", invalid="ignore"):
        s_w = np.where(df > 1e-6, d_wall / df, np.inf)
        s_f = np.where(d[..., 2] < -1e-6, -C[2] / d[..., 2], np.inf)
    floor = s_f < s_w
    s = np.where(floor, s_f, np.where(np.isfinite(s_w), s_w, 50.0))
    P = C + s[..., None] * d
    a = (P - C) @ l_h - float(-C @ l_h)  # lateral coordinate, 0 behind the world origin
    fw = (P - C) @ f_h  # distance along the view, metres
    z = P[..., 2]
    img = np.zeros((height, width, 3))

    def tint(grey, spread=6.0):
        return np.clip(grey + rng.uniform(-spread, spread, 3), 0, 255)

    def rect(mask, a0, a1, z0, z1):
        return mask & (a >= a0) & (a < a1) & (z >= z0) & (z < z1)

    wall = ~floor
    img[wall] = tint(np.array([172.0, 170.0, 164.0]), 4)
    img[rect(wall, -50, 50, -1, 0.10)] = tint(np.array([132.0, 136.0, 140.0]), 4)  # baseboard
    jit = rng.uniform(-0.2, 0.2, 8)
    objects = (  # (a0, a1, z0, z1, colour, border): a door, a window, a picture, a cabinet
        (1.3 + jit[0], 2.2 + jit[0], 0.0, 2.05, (118.0, 128.0, 140.0), 0.05),
        (0.35 + jit[1], 1.05 + jit[1], 1.15 + jit[2] / 2, 1.95, (222.0, 218.0, 210.0), 0.06),
        (-1.6 + jit[3], -0.8 + jit[3], 1.3 + jit[4] / 2, 1.9, (150.0, 140.0, 132.0), 0.04),
        (-2.5 + jit[5], -1.7 + jit[5], 0.0, 0.9 + jit[6] / 2, (98.0, 102.0, 106.0), 0.03),
    )
    for a0, a1, z0, z1, col, b in objects:
        img[rect(wall, a0, a1, z0, z1)] = tint(np.array(col) * 0.82, 3)
        img[rect(wall, a0 + b, a1 - b, z0 + b * (z0 > 0), z1 - b)] = tint(np.array(col), 3)
    # the window's cross bars and the picture's stripes: edges and texture
    a0, a1, z0, z1 = objects[1][:4]
    bars = rect(wall, a0, a1, z0, z1) & ((np.abs(a - (a0 + a1) / 2) < 0.02)
                                         | (np.abs(z - (z0 + z1) / 2) < 0.02))
    img[bars] = tint(np.array([150.0, 150.0, 148.0]), 3)
    a0, a1, z0, z1 = objects[2][:4]
    inner = rect(wall, a0 + 0.1, a1 - 0.1, z0 + 0.1, z1 - 0.1)
    stripes = np.sin((a + 0.6 * z) * 40.0) > 0.3
    img[inner & stripes] = tint(np.array([120.0, 128.0, 128.0]), 4)
    # floor: planks along the view with seams, a rug under the subject
    plank = np.floor(a / 0.15).astype(np.int64)
    shade = rng.uniform(-7, 7, 512)[plank % 512]
    img[floor] = tint(np.array([104.0, 112.0, 120.0]), 3) + shade[floor, None]
    seam = floor & ((np.abs(a / 0.15 - np.round(a / 0.15)) * 0.15 < 0.006)
                    | (np.abs(fw / 1.2 - np.round(fw / 1.2)) * 1.2 < 0.006))
    img[seam] *= 0.7
    rug = floor & (np.abs(a) < 1.0) & (np.abs(fw - float(f_h @ -C)) < 0.7)
    img[rug] = tint(np.array([138.0, 134.0, 130.0]), 4)
    # low-frequency blotches (uneven light, stains), vignetting and a fine static texture
    blot = cv2.resize(rng.normal(size=(5, 7, 3)), (width, height), interpolation=cv2.INTER_CUBIC)
    lum = 1.0 + 0.07 * blot.mean(axis=2, keepdims=True) + 0.02 * (blot - blot.mean(
        axis=2, keepdims=True))
    rr = ((u - K[0, 2]) / width) ** 2 + ((v - K[1, 2]) / height) ** 2
    img *= lum * (1.0 - 0.25 * rr)[..., None]
    img += cv2.GaussianBlur(rng.normal(0, 3.0, (height, width)), (0, 0), 0.7)[..., None]
    return np.clip(img, 0, 255).astype(np.float32)


def make_background(camera: Camera, style: SceneStyle | None = None,
                    distort: bool = True) -> np.ndarray:
    """The empty room, noise- and flicker-free, as the camera sees it.

    Args:
        camera: the calibrated camera (world z up, the floor is z = 0).
        style: the scene's look; None: ``SceneStyle()``.
        distort: the real (distorted) image; False: the ideal pinhole image.
    Returns:
        (height, width, 3) uint8 BGR.
    """
    style = style or SceneStyle()
    geo = _Geometry(camera)
    ideal = _room(camera, style, geo.K2, *geo.size2)
    ideal = cv2.resize(ideal, geo.size1, interpolation=cv2.INTER_AREA)
    m = geo.margin
    out = geo.distort(ideal) if distort else ideal[m:m + camera.height, m:m + camera.width]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


class _Geometry:
    """The ideal canvases (1x with a margin, 2x) and the distortion maps of a camera."""

    def __init__(self, camera: Camera):
        W, H = camera.width, camera.height
        mx, my = camera.distort_maps()
        over = max(-float(mx.min()), float(mx.max()) - (W - 1), -float(my.min()),
                   float(my.max()) - (H - 1), 0.0)
        m = int(min(np.ceil(over) + 2, max(W, H)))
        self.margin = m
        self.maps = (mx + np.float32(m), my + np.float32(m))
        self.size1 = (W + 2 * m, H + 2 * m)  # (width, height), cv2 order
        self.size2 = (2 * self.size1[0], 2 * self.size1[1])
        # 2x canvas: 1x pixel u covers 2x pixels 2u, 2u + 1, so its centre is at 2u + 0.5
        self.K2 = np.diag([2.0, 2.0, 1.0]) @ camera.K + np.array([[0, 0, 2 * m + 0.5],
                                                                  [0, 0, 2 * m + 0.5], [0, 0, 0]])

    def distort(self, ideal: np.ndarray) -> np.ndarray:
        return cv2.remap(ideal, *self.maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


# -- the body --------------------------------------------------------------------------------
def _box_faces() -> np.ndarray:
    """(6, 4) the faces of a box as cyclic corner indices; corner i takes the box's upper
    bound on axis a where bit a of i is set. Face 2a + side has normal (2 side - 1) e_a."""
    faces = []
    for ax in range(3):
        b, c = [k for k in range(3) if k != ax]
        for side in (0, 1):
            faces.append([(side << ax) | (i << b) | (j << c)
                          for i, j in ((0, 0), (1, 0), (1, 1), (0, 1))])
    return np.array(faces)


_BITS = ((np.arange(8)[:, None] >> np.arange(3)) & 1).astype(bool)  # (8, 3)
_FACES = _box_faces()
_FACE_AXIS = np.repeat(np.arange(3), 2)
_FACE_SIGN = np.tile([-1.0, 1.0], 3)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (np.cross is slow on small arrays)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)


def _rings(centres: np.ndarray, normals: np.ndarray, radii: np.ndarray,
           cs: np.ndarray) -> np.ndarray:
    """Circles: centres (N, 3) m, unit normals (N, 3), radii (N,) m, cs (n, 2) cos/sin
    -> (N, n, 3) world points."""
    ref = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = _unit(_cross(normals, ref))
    e2 = _cross(normals, e1)
    return centres[:, None] + radii[:, None, None] * (cs[None, :, :1] * e1[:, None]
                                                      + cs[None, :, 1:] * e2[:, None])


class Renderer:
    """Renders the subject in the room as the real (distorted) camera image.

    Args:
        model: the body model of the subject (true measurements and shape).
        camera: the calibrated camera.
        style: the scene's look; None: ``SceneStyle()``.
    """

    def __init__(self, model: BodyModel, camera: Camera, style: SceneStyle | None = None):
        self.model = model
        self.camera = camera
        self.style = style or SceneStyle()
        self._geo = _Geometry(camera)
        g = self._geo
        room = _room(camera, self.style, g.K2, *g.size2)
        self._bg_ideal = cv2.resize(room, g.size1, interpolation=cv2.INTER_AREA)
        self._bg_real = g.distort(self._bg_ideal)
        self._C = camera.center_world
        f_h = np.array([camera.R[2, 0], camera.R[2, 1], 0.0])
        light = -f_h + 1.6 * _UP + 0.4 * np.cross(_UP, f_h)
        self._light = light / np.linalg.norm(light)
        self._phase = float(np.random.default_rng(self.style.seed + 7).uniform(0, 2 * np.pi))
        # boxes in their segment's frame (lo, hi), m: the torso cuboid from L5 up; the hands
        # beyond the wrists, palms facing the thighs; the feet from the ankles forward and
        # down to the floor (in the reference pose)
        h, ah = model.torso_half, model.m.ankle_height
        # the torso box reaches down over the pelvis to the hip centres; a neck joins the
        # torso to the head (both rigid with the torso, as in the tracker's silhouette model)
        m, nr = model.m, model.subject.shape.neck_radius
        lo = [(-h[0], -h[1], -m.hip_drop), (-nr, -nr, h[2] - 0.01)] + \
            [(-0.04, -0.015, -0.09)] * 2 + [(-0.06, -0.045, -ah)] * 2
        hi = [(h[0], h[1], h[2]), (nr, nr, h[2] + m.neck_length - 0.5 * m.head_radius)] + \
            [(0.04, 0.015, 0.0)] * 2 + [(0.2, 0.045, 0.03)] * 2
        self._box_local = np.where(_BITS, np.array(hi)[:, None], np.array(lo)[:, None])

    # -- public ------------------------------------------------------------------------------
    def flicker_gain(self, t_s: float, rng: np.random.Generator) -> float:
        """Global gain of the frame at session time ``t_s`` (s); draws its jitter from rng."""
        st = self.style
        a = st.flicker_amplitude
        return float(1.0 + a * np.sin(2 * np.pi * st.flicker_hz * t_s + self._phase)
                     + 0.2 * a * rng.standard_normal())

    def render(self, state: np.ndarray, t_s: float, rng: np.random.Generator) -> np.ndarray:
        """One camera frame.

        Args:
            state: (38,) float64 posture state (body/state.py: metres, radians, world frame).
            t_s: the frame's session time, seconds (sets the flicker).
            rng: source of the flicker jitter and the pixel noise.
        Returns:
            (height, width, 3) uint8 BGR, the real (distorted) image.
        """
        pose = self.model.forward(state)
        colour, mask = self._draw(pose, colour=True, extras=True)
        g, st = self._geo, self.style
        bx, by, bw, bh = cv2.boundingRect(mask)
        if bw == 0:  # nothing of the body on the canvas
            return self._finish(self._bg_real, t_s, rng)
        # work in a region of interest: the body's box, padded for the shadow
        dx, dy = st.shadow_offset
        pad = int(np.ceil(max(abs(dx), abs(dy)) + 3 * st.shadow_blur)) + 2
        x0, y0 = max(bx // 2 - pad, 0), max(by // 2 - pad, 0)
        x1, y1 = min((bx + bw + 1) // 2 + pad, g.size1[0]), min((by + bh + 1) // 2 + pad,
                                                                g.size1[1])
        roi = (x1 - x0, y1 - y0)
        col = cv2.resize(colour[2 * y0:2 * y1, 2 * x0:2 * x1], roi,
                         interpolation=cv2.INTER_AREA).astype(np.float32)
        alpha = cv2.resize(mask[2 * y0:2 * y1, 2 * x0:2 * x1], roi,
                           interpolation=cv2.INTER_AREA).astype(np.float32) * np.float32(1 / 255)
        keep = 1.0 - alpha
        if st.shadow_strength > 0:
            sh = cv2.warpAffine(alpha, np.float32([[1, 0, dx], [0, 1, dy]]), roi)
            if st.shadow_blur > 0:
                sh = cv2.GaussianBlur(sh, (0, 0), st.shadow_blur)
            keep *= 1.0 - np.float32(st.shadow_strength) * sh
        ideal = self._bg_ideal.copy()
        ideal[y0:y1, x0:x1] = ideal[y0:y1, x0:x1] * keep[..., None] + col
        return self._finish(g.distort(ideal), t_s, rng)

    def render_background(self, t_s: float, rng: np.random.Generator) -> np.ndarray:
        """The empty scene at session time ``t_s`` (s) with the same flicker and noise as
        :meth:`render`. Returns (height, width, 3) uint8 BGR, the real image."""
        return self._finish(self._bg_real, t_s, rng)

    def model_mask(self, state: np.ndarray, include_extras: bool = False) -> np.ndarray:
        """The exact silhouette of the body in the real (distorted) image.

        Args:
            state: (38,) float64 posture state.
            include_extras: also the unmodelled hands and feet (what :meth:`render` draws);
                False: the ten model shapes alone.
        Returns:
            (height, width) uint8, 1 = body (pixels at least half covered).
        """
        _, mask = self._draw(self.model.forward(state), colour=False, extras=include_extras)
        cov = cv2.resize(mask, self._geo.size1, interpolation=cv2.INTER_AREA).astype(np.float32)
        return (self._geo.distort(cov) >= 127.5).astype(np.uint8)

    # -- internals ---------------------------------------------------------------------------
    def _finish(self, img: np.ndarray, t_s: float, rng: np.random.Generator) -> np.ndarray:
        out = img * np.float32(self.flicker_gain(t_s, rng))
        if self.style.noise_sigma > 0:
            # cv2.randn is 3x faster than numpy's normals; seeded from rng, so deterministic.
            # A one-channel view: with 3 channels a scalar sigma would reach channel 0 only.
            noise = np.empty((out.shape[0], out.shape[1] * out.shape[2]), np.float32)
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
            cv2.randn(noise, 0.0, float(self.style.noise_sigma))
            out += noise.reshape(out.shape)
        return np.clip(out, 0, 255).astype(np.uint8)

    def _project(self, P: np.ndarray):
        """(..., 3) world m -> (..., 2) pixels on the 2x ideal canvas, (...,) depth m."""
        pc = P @ self.camera.R.T + self.camera.t
        z = pc[..., 2]
        K = self._geo.K2
        x = pc[..., 0] / np.maximum(z, 1e-6)
        y = pc[..., 1] / np.maximum(z, 1e-6)
        return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], -1), z

    def _draw(self, pose: Pose, colour: bool, extras: bool):
        """Body on the 2x ideal canvas, painter's algorithm far to near.

        Returns colour (H2, W2, 3) uint8 BGR (black where empty; None when not asked) and
        mask (H2, W2) uint8, 255 = body.
        """
        L, C = self._light, self._C
        # boxes: torso, then hands and feet; (o, R, lo, hi) in the segment's frame
        nb = 6 if extras else 2
        box_i = [0, 0, 3, 4, 7, 8][:nb]
        o = np.concatenate([pose.seg_o[:1], pose.seg_o[:1], pose.seg_end[box_i[2:]]])
        Rb = pose.seg_R[box_i]
        corners = o[:, None] + np.einsum("bij,bkj->bki", Rb, self._box_local[:nb])
        # limb cylinders and their highlight, the head sphere and its highlight
        A, B, r = pose.seg_o[1:], pose.seg_end[1:], self.model.radius
        ax = _unit(B - A)
        lp = L - (ax @ L)[:, None] * ax
        lit = np.linalg.norm(lp, axis=1)
        off = 0.4 * r[:, None] * _unit(lp)
        cyl = [np.concatenate([_rings(A, ax, r, _CS_CYL), _rings(B, ax, r, _CS_CYL)], 1)]
        if colour:
            cyl.append(np.concatenate([_rings(A + off, ax, 0.5 * r, _CS_CYL),
                                       _rings(B + off, ax, 0.5 * r, _CS_CYL)], 1))
        S = pose.joints[2]
        rh = self.model.m.head_radius
        sc = np.stack([S, S + 0.4 * rh * L])
        sr = np.array([rh, 0.5 * rh])
        v = C - sc
        dd = (v * v).sum(1)  # the silhouette: the circle where the cone from C touches
        head = _rings(sc + v * (sr * sr / dd)[:, None], _unit(v),
                      sr * np.sqrt(np.maximum(1 - sr * sr / dd, 0)), _CS_SPHERE)
        uv_box, z_box = self._project(corners)
        uv_cyl = [self._project(c)[0] for c in cyl]
        uv_head = self._project(head)[0]
        z_cyl = self._project(np.stack([A, B]))[1]
        z_head = self._project(S)[1]
        polys = []  # (depth, [(points (n, 2) or None for a hull, shade)], colour index)
        if colour:
            fc = corners[:, _FACES].mean(axis=2)  # (nb, 6, 3) face centres
            n = np.transpose(Rb, (0, 2, 1))[:, _FACE_AXIS] * _FACE_SIGN[:, None]
            vis = ((C - fc) * n).sum(-1) > 0
            shade = _AMBIENT + (1 - _AMBIENT) * np.maximum(n @ L, 0.0)
        for b, ci in enumerate([0, 2, 2, 2, 3, 3][:nb]):
            if z_box[b].min() > 1e-2:
                parts = [(cv2.convexHull(uv_box[b].astype(np.float32)), 1.0)]
                if colour:
                    parts += [(uv_box[b][_FACES[f]], shade[b, f]) for f in range(6) if vis[b, f]]
                polys.append((z_box[b].mean(), parts, ci))
        base = _AMBIENT + (1 - _AMBIENT) * 0.6 * lit
        for i in range(8):
            if min(z_cyl[0, i], z_cyl[1, i]) > r[i]:
                parts = [(cv2.convexHull(uv_cyl[0][i].astype(np.float32)), base[i])]
                if colour:
                    parts.append((cv2.convexHull(uv_cyl[1][i].astype(np.float32)),
                                  min(base[i] + 0.25, 1.0)))
                polys.append((z_cyl[:, i].mean(), parts, 0 if i < 4 else 1))
        if z_head > rh:
            polys.append((float(z_head), [(uv_head[0], 0.8), (uv_head[1], 1.0)][:1 + colour], 2))
        polys.sort(key=lambda p: -p[0])
        W2, H2 = self._geo.size2
        mask = np.zeros((H2, W2), np.uint8)
        img = np.zeros((H2, W2, 3), np.uint8) if colour else None
        st = self.style
        palette = (st.shirt_bgr, st.trousers_bgr, st.skin_bgr, st.shoes_bgr)
        scale = float(1 << _SHIFT)
        for _, parts, ci in polys:
            for k, (uv, sh) in enumerate(parts):
                fp = np.rint(np.clip(uv.reshape(-1, 2), -1e6, 1e6) * scale).astype(np.int32)
                if k == 0:
                    cv2.fillConvexPoly(mask, fp, 255, cv2.LINE_8, _SHIFT)
                if colour:
                    c = tuple(min(int(x * sh), 255) for x in palette[ci])
                    cv2.fillConvexPoly(img, fp, c, cv2.LINE_8, _SHIFT)
        return img, mask
