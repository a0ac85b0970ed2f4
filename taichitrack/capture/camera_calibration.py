"""Camera calibration from chessboard views: intrinsics and the floor's world frame.

Zhang's method as OpenCV implements it (``cv2.calibrateCamera``): the chessboard's inner
corners are found in many views (image files, or frames sampled evenly from one video;
capture.board), the intrinsics K and the distortion k1 k2 p1 p2 k3 are fitted to all of
them, and one view of the board lying flat on the floor (the *floor view*) gives the
camera's pose in the world frame of CONVENTIONS.md, as capture.board defines it from the
board. docs/calibration.md is the user's guide.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..atomic import atomic_path
from ..body.camera import Camera
from ..errors import InputError
from .board import (
    VIDEO_SUFFIXES,
    Board,
    View,
    find_board,
    is_video,
    read_image,
    views_from_images,
    views_from_video,
)

#: Fewest views with the board found that a calibration accepts.
MIN_VIEWS = 3


@dataclass(frozen=True)
class CameraCalibration:
    """What ``calibrate_camera`` found.

    Attributes:
        camera: the calibrated camera; R, t from the floor view (world frame: module
            docstring).
        rms_px: RMS reprojection error over every corner of every view used, pixels.
        view_names: (V,) names of the views used, the floor view among them.
        view_rms_px: (V,) float64 RMS reprojection error of each view used, pixels.
        rejected: views in which no board was found.
        outliers: views found but dropped for a reprojection error far above the others'.
        floor_view: name of the floor view.
        floor_rms_px: RMS reprojection error of the floor view under the final camera, px.
        estimate_k3: whether k3 was fitted (else held at 0).
    """

    camera: Camera
    rms_px: float
    view_names: tuple[str, ...]
    view_rms_px: np.ndarray
    rejected: tuple[str, ...]
    outliers: tuple[str, ...]
    floor_view: str
    floor_rms_px: float
    estimate_k3: bool = False


# -- finding the board ---------------------------------------------------------------------


def fit_intrinsics(views, board: Board, image_size, estimate_k3: bool = False):
    """Zhang's method over the views: K and the distortion.

    Args:
        views: Views of the board (at least MIN_VIEWS).
        board: the board.
        image_size: (width, height) pixels.
        estimate_k3: fit k3 too (wide-angle lenses, many views reaching the corners);
            else k3 = 0.
    Returns:
        (K (3, 3) float64 px, dist (5,) float64 k1 k2 p1 p2 k3, per-view RMS
        reprojection error (V,) float64 px, overall RMS px).
    """
    obj = board.object_points().astype(np.float32)
    objs = [obj] * len(views)
    imgs = [v.corners.astype(np.float32).reshape(-1, 1, 2) for v in views]
    flags = 0 if estimate_k3 else cv2.CALIB_FIX_K3
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-10)
    try:
        _, K, dist, rvecs, tvecs = cv2.calibrateCamera(objs, imgs, tuple(image_size), None,
                                                       None, flags=flags, criteria=criteria)
    except cv2.error as exc:
        raise ValueError(f"OpenCV could not calibrate from these views ({exc.msg.strip()})") \
            from None
    dist = np.asarray(dist, np.float64).ravel()[:5]
    dist = np.concatenate([dist, np.zeros(5 - dist.size)])
    sq = []
    for v, r, t in zip(views, rvecs, tvecs):
        proj = cv2.projectPoints(obj.astype(np.float64), r, t, K, dist)[0].reshape(-1, 2)
        sq.append(((proj - v.corners) ** 2).sum(axis=1))
    per_view = np.sqrt([s.mean() for s in sq])
    overall = float(np.sqrt(np.concatenate(sq).mean()))
    return np.asarray(K, np.float64), dist, per_view, overall


def floor_extrinsics(view: View, board: Board, K: np.ndarray, dist: np.ndarray):
    """The camera's pose in the world frame that the board on the floor defines.

    Args:
        view: the floor view (its dark_parity must be known).
        board: the board; it must fix the axes (``board.fixes_axes``).
        K: (3, 3) float64 intrinsics, px. dist: (5,) float64 k1 k2 p1 p2 k3.
    Returns:
        (R (3, 3) float64 world -> camera, det +1; t (3,) float64 metres,
        x_cam = R x_world + t; RMS reprojection error of the view, px). The camera lies on
        the z > 0 side of the floor.
    """
    if not board.fixes_axes:
        raise ValueError(f"a {board.name} board looks the same turned half round, so it "
                         "cannot fix the world axes: use one with an odd and an even number "
                         "of inner corners (e.g. 9x6)")
    if view.dark_parity is None:
        raise InputError(view.name, "cannot tell the black squares from the white ones in "
                                    "the floor view (too dark, or overexposed?)")
    r, c = np.divmod(np.arange(board.n_corners), board.columns)
    odd_cols = board.columns % 2 == 1
    a, b = (c, r) if odd_cols else (r, c)  # a: along the odd count (world x), b: world y
    na, nb = (board.columns, board.rows) if odd_cols else (board.rows, board.columns)
    # the end at a = 0 has black corner squares when the even-parity inner squares are
    # black (the corner squares share their parity: module docstring)
    if view.dark_parity != 0:
        a = na - 1 - a
    s = board.square_m
    for flip_b in (False, True):
        bb = nb - 1 - b if flip_b else b
        world = np.stack([a * s, bb * s, np.zeros(board.n_corners)], axis=1)
        R, t = _pnp(world, view.corners, K, dist)
        if (-R.T @ t)[2] > 0:
            break
    proj = cv2.projectPoints(world, cv2.Rodrigues(R)[0], t, K, dist)[0].reshape(-1, 2)
    rms = float(np.sqrt(((proj - view.corners) ** 2).sum(axis=1).mean()))
    return R, t, rms


def _pnp(world: np.ndarray, corners: np.ndarray, K, dist):
    ok, rvec, tvec = cv2.solvePnP(world, corners, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ValueError("OpenCV could not find the floor board's pose")
    rvec, tvec = cv2.solvePnPRefineLM(world, corners, K, dist, rvec, tvec)
    R = cv2.Rodrigues(rvec)[0]
    return R, tvec.ravel().astype(np.float64)


def calibrate_views(views, floor: View, board: Board, image_size, rejected=(),
                    estimate_k3: bool = False, outlier_px: float = 1.0) -> CameraCalibration:
    """Intrinsics from ``views``, extrinsics from ``floor``.

    Views whose RMS reprojection error exceeds both ``outlier_px`` and three times the
    median are dropped once and the fit repeated (the floor view is always kept).

    Args:
        views: Views of the board, the floor view among them or not (it is added).
        floor: the floor view.
        board: the board.
        image_size: (width, height) pixels.
        rejected: names of views in which no board was found (for the report).
        estimate_k3: fit k3 too; else k3 = 0.
        outlier_px: see above, pixels.
    """
    views = list(views)
    if floor.name not in {v.name for v in views}:
        views.append(floor)
    _need_views(views, rejected, board)
    K, dist, per_view, overall = fit_intrinsics(views, board, image_size, estimate_k3)
    limit = max(outlier_px, 3.0 * float(np.median(per_view)))
    bad = [k for k, e in enumerate(per_view) if e > limit and views[k].name != floor.name]
    outliers = tuple(views[k].name for k in bad)
    if bad and len(views) - len(bad) >= MIN_VIEWS:
        views = [v for k, v in enumerate(views) if k not in set(bad)]
        K, dist, per_view, overall = fit_intrinsics(views, board, image_size, estimate_k3)
    else:
        outliers = ()
    R, t, floor_rms = floor_extrinsics(floor, board, K, dist)
    camera = Camera(int(image_size[0]), int(image_size[1]), K, dist, R, t)
    return CameraCalibration(camera, overall, tuple(v.name for v in views), per_view,
                             tuple(rejected), outliers, floor.name, floor_rms, estimate_k3)


def _need_views(views, rejected, board: Board) -> None:
    if len(views) >= MIN_VIEWS:
        return
    names = [v.name for v in views] + list(rejected)
    where = names[0] if len(names) == 1 else f"{names[0]} ... {names[-1]}"
    raise InputError(where, f"a {board.name} chessboard was found in {len(views)} of "
                            f"{len(names)} views; at least {MIN_VIEWS} are needed (--board "
                            "counts inner corners, columns x rows: 9x6 for 10 x 7 squares)")


def calibrate_camera(inputs, board: Board, floor=None, max_views: int = 40,
                     estimate_k3: bool = False, progress=None) -> CameraCalibration:
    """Calibrate from image files or one video file.

    Args:
        inputs: several image files, or one video file (by its name's ending, or a single
            file that is not an image).
        board: the board (it must fix the world axes: ``Board.fixes_axes``).
        floor: the floor view's image file; None: the last image given, or the last frame
            of the video with the board found (within its last 2 s).
        max_views: most video frames used for the intrinsics.
        estimate_k3: fit k3 too; else k3 = 0.
        progress: None, or a callable(done, total) called as images or frames are read.
    Raises:
        InputError: a missing or unreadable file, too few views with the board, no board
            in the floor view.
        ValueError: a board that cannot fix the world axes.
    """
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise ValueError("Expected image files or one video file, got none")
    if not board.fixes_axes:
        raise ValueError(f"a {board.name} board looks the same turned half round, so it "
                         "cannot fix the world axes: use one with an odd and an even number "
                         "of inner corners (e.g. 9x6)")
    for p in inputs + ([Path(floor)] if floor is not None else []):
        if not p.is_file():
            raise InputError(p, "not found" if not p.exists() else "not a file")
    if len(inputs) == 1 and is_video(inputs[0]):
        views, rejected, size, floor_view = views_from_video(
            inputs[0], board, max_views, 2.0 if floor is None else None, progress)
    else:
        for p in inputs:
            if p.suffix.lower() in VIDEO_SUFFIXES:
                raise InputError(p, "a video among images: give several images or one video")
        total = len(inputs)
        done = [0]

        def tick():
            done[0] += 1
            if progress is not None:
                progress(done[0], total)

        views, rejected, size = views_from_images(inputs, board, tick)
        floor_view = None
        if floor is None:
            floor_path = inputs[-1]
            floor_view = next((v for v in views if v.name == str(floor_path)), None)
            if floor_view is None:
                raise InputError(floor_path, f"no {board.name} chessboard found in the floor "
                                             "view (the last image, unless --floor says "
                                             "otherwise)")
    if floor is not None:
        floor_path = Path(floor)
        same = [v for v in views if _same_file(v.name, floor_path)]
        if same:
            floor_view = same[0]
        else:
            gray = read_image(floor_path)
            if (gray.shape[1], gray.shape[0]) != tuple(size):
                raise InputError(floor_path, f"image is {gray.shape[1]}x{gray.shape[0]} "
                                             f"pixels but the views are {size[0]}x{size[1]}")
            floor_view = find_board(gray, board, str(floor_path))
            if floor_view is None:
                raise InputError(floor_path, f"no {board.name} chessboard found in the floor "
                                             "view")
    return calibrate_views(views, floor_view, board, size, rejected, estimate_k3)


def _same_file(name: str, path: Path) -> bool:
    try:
        return os.path.samefile(name, path)
    except OSError:
        return False


# -- output --------------------------------------------------------------------------------
def write_camera(path, camera: Camera, overwrite: bool = False) -> None:
    """Write the camera file (CONVENTIONS.md) atomically: a failure leaves ``path`` as it
    was. With ``overwrite=False`` an existing file raises OutputError."""
    with tempfile.TemporaryDirectory() as folder:
        scratch = Path(folder) / "camera.yaml"  # the name tells OpenCV to write YAML
        camera.save(scratch)
        Camera.load(scratch)  # what is written must read back
        data = scratch.read_bytes()
    with atomic_path(path, overwrite=overwrite) as tmp:
        Path(tmp).write_bytes(data)


def format_report(result: CameraCalibration, per_view: bool = False) -> str:
    """The calibration's summary, a few lines of text (the command prints it to stderr)."""
    cam = result.camera
    K, d = cam.K, cam.dist
    lines = []
    n_found = len(result.view_names) + len(result.outliers)
    lines.append(f"views: {len(result.view_names)} used, {len(result.rejected)} without the "
                 f"board, {len(result.outliers)} dropped as outliers ({n_found} found)")
    if result.rejected:
        lines.append("  without the board: " + _names(result.rejected))
    if result.outliers:
        lines.append("  outliers: " + _names(result.outliers))
    lines.append(f"intrinsics: fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} "
                 f"cy {K[1, 2]:.2f} px ({cam.width}x{cam.height})")
    k3 = f"{d[4]:.4f}" if result.estimate_k3 else "0 (held)"
    lines.append(f"distortion: k1 {d[0]:.4f} k2 {d[1]:.4f} p1 {d[2]:.5f} p2 {d[3]:.5f} k3 {k3}")
    worst = int(np.argmax(result.view_rms_px))
    lines.append(f"reprojection error: {result.rms_px:.3f} px RMS over {len(result.view_names)} "
                 f"views (worst {result.view_rms_px[worst]:.3f} px: "
                 f"{result.view_names[worst]})")
    if per_view:
        for name, e in zip(result.view_names, result.view_rms_px):
            lines.append(f"  {e:7.3f} px  {name}")
    c = cam.center_world
    forward = cam.R[2]
    down_deg = math.degrees(math.asin(float(np.clip(-forward[2], -1, 1))))
    lines.append(f"floor view {result.floor_view}: {result.floor_rms_px:.3f} px RMS; camera "
                 f"at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m, {c[2]:.2f} m above the floor, "
                 f"looking {down_deg:.1f} deg {'down' if down_deg >= 0 else 'up'}")
    return "\n".join(lines)


def _names(names, most: int = 5) -> str:
    names = list(names)
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more
