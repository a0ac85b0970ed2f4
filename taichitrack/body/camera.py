"""The calibrated monocular camera (CONVENTIONS.md, "Camera file").

OpenCV's pinhole model with 5 distortion coefficients. ``x_cam = R x_world + t`` with x_cam
in metres in the camera frame (x right, y down, z forward), pixels from the image's top-left.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

_NODES = ("image_width", "image_height", "camera_matrix", "distortion_coefficients",
          "rotation", "translation")


@dataclass(frozen=True)
class Camera:
    """A calibrated camera.

    Attributes:
        width, height: image size in pixels.
        K: (3, 3) float64 intrinsic matrix, pixels.
        dist: (5,) float64 distortion coefficients k1 k2 p1 p2 k3.
        R: (3, 3) float64 rotation world -> camera.
        t: (3,) float64 translation in metres, ``x_cam = R x_world + t``.
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray

    def __post_init__(self):
        for name, shape in (("K", (3, 3)), ("dist", (5,)), ("R", (3, 3)), ("t", (3,))):
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(shape)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"Expected finite {name}, got {arr!r}")
            object.__setattr__(self, name, arr)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Expected a positive image size, got {self.width}x{self.height}")
        if abs(np.linalg.det(self.R) - 1.0) > 1e-3:
            raise ValueError("Expected a rotation matrix with determinant 1")

    @property
    def center_world(self) -> np.ndarray:
        """(3,) camera centre in world metres."""
        return -self.R.T @ self.t

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """(..., 3) world metres -> (..., 3) camera-frame metres."""
        return np.asarray(points_world, float) @ self.R.T + self.t

    def project(self, points_world: np.ndarray, distort: bool = True) -> np.ndarray:
        """Project world points to pixels.

        Args:
            points_world: (..., 3) float, metres, world frame.
            distort: apply the lens distortion (True: the real image; False: the ideal
                pinhole image the tracker works in after undistorting the silhouette).
        Returns:
            (..., 2) float64 pixel coordinates (u right, v down). Points behind the camera
            come back as NaN.
        """
        pc = self.world_to_camera(points_world)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = pc[..., 0] / z
            y = pc[..., 1] / z
        out = self._to_pixels(x, y, distort)
        out[z <= 1e-9] = np.nan
        return out

    def ideal_to_real(self, uv_ideal: np.ndarray) -> np.ndarray:
        """Ideal pinhole pixels (the tracker's undistorted image, same K) -> real pixels.

        Args:
            uv_ideal: (..., 2) float, pixels in the ideal image.
        Returns:
            (..., 2) float64 pixels in the real (distorted) image.
        """
        uv = np.asarray(uv_ideal, np.float64)
        K = self.K
        y = (uv[..., 1] - K[1, 2]) / K[1, 1]
        x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return self._to_pixels(x, y, True)

    def _to_pixels(self, x: np.ndarray, y: np.ndarray, distort: bool) -> np.ndarray:
        """Normalised image coordinates x, y (...,) -> (..., 2) pixels, distorted or not."""
        if distort:
            k1, k2, p1, p2, k3 = self.dist
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x, y = xd, yd
        K = self.K
        u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
        v = K[1, 1] * y + K[1, 2]
        return np.stack([u, v], axis=-1)

    def undistort_maps(self):
        """Maps for ``cv2.remap`` taking a real (distorted) image to the ideal pinhole image
        with the same K. Returns (map_x, map_y), each (height, width) float32."""
        return cv2.initUndistortRectifyMap(self.K, self.dist, None, self.K,
                                           (self.width, self.height), cv2.CV_32FC1)

    def distort_maps(self):
        """Maps for ``cv2.remap`` taking an ideal pinhole image (same K) to the real,
        distorted image: for every real pixel, where it lies in the ideal image."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64),
                           np.arange(self.height, dtype=np.float64))
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        ideal = cv2.undistortPoints(pts, self.K, self.dist, P=self.K).reshape(
            self.height, self.width, 2)
        return ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)

    def save(self, path) -> None:
        """Write the camera as OpenCV FileStorage YAML (CONVENTIONS.md nodes)."""
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(self.width))
        fs.write("image_height", int(self.height))
        fs.write("camera_matrix", self.K)
        fs.write("distortion_coefficients", self.dist.reshape(1, 5))
        fs.write("rotation", self.R)
        fs.write("translation", self.t.reshape(3, 1))
        fs.release()

    @classmethod
    def load(cls, path) -> Camera:
        """Read a camera file; raise :class:`InputError` naming the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise InputError(path, "camera file not found")
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:
            # OpenCV 5 raises a SystemError whose cause is the cv2.error of the parser
            raise InputError(path, f"not a valid OpenCV FileStorage file "
                             f"({_parse_problem(exc)})") from None
        if not fs.isOpened():
            raise InputError(path, "not an OpenCV FileStorage file")
        try:
            values = {}
            for name in _NODES:
                node = fs.getNode(name)
                if node.empty():
                    raise InputError(path, f"camera file lacks the node '{name}'")
                values[name] = int(node.real()) if name.startswith("image_") else node.mat()
                if values[name] is None:
                    raise InputError(path, f"camera node '{name}' is not a matrix")
        finally:
            fs.release()
        try:
            return cls(values["image_width"], values["image_height"], values["camera_matrix"],
                       values["distortion_coefficients"], values["rotation"],
                       values["translation"])
        except ValueError as exc:
            raise InputError(path, f"bad camera: {exc}") from None

    def to_dict(self) -> dict:
        return {"image_width": self.width, "image_height": self.height, "camera_matrix": self.K,
                "distortion_coefficients": self.dist, "rotation": self.R,
                "translation": self.t}

    @classmethod
    def from_dict(cls, d) -> Camera:
        return cls(int(d["image_width"]), int(d["image_height"]), d["camera_matrix"],
                   d["distortion_coefficients"], d["rotation"], d["translation"])


def _parse_problem(exc: BaseException) -> str:
    """The parser's complaint in a cv2.error (or a SystemError caused by one): 'line N:
    what', else the message on one line."""
    cause = exc if isinstance(exc, cv2.error) else (exc.__cause__ or exc)
    text = str(getattr(cause, "msg", "") or cause)
    m = re.search(r"\((\d+)\): (.*?)'?\s*$", text)
    return f"line {m[1]}: {m[2]}" if m else " ".join(text.split())


def look_at_camera(eye, target, width=320, height=240, focal_px=300.0, dist=(0, 0, 0, 0, 0)):
    """A camera at ``eye`` (3,) m looking at ``target`` (3,) m, world z up, no roll."""
    eye = np.asarray(eye, float)
    fwd = np.asarray(target, float) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])  # rows: camera axes in world
    K = np.array([[focal_px, 0, (width - 1) / 2], [0, focal_px, (height - 1) / 2], [0, 0, 1]])
    return Camera(width, height, K, np.asarray(dist, float), R, -R @ eye)
