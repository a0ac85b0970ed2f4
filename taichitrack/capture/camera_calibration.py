"""Camera calibration from chessboard views: intrinsics and the floor's world frame.

Zhang's method as OpenCV implements it (``cv2.calibrateCamera``): the chessboard's inner
corners are found in many views (image files, or frames sampled evenly from one video),
the intrinsics K and the distortion k1 k2 p1 p2 k3 are fitted to all of them, and one view
of the board lying flat on the floor (the *floor view*) gives the camera's pose in the world
frame of CONVENTIONS.md. docs/calibration.md is the user's guide.

The world frame from the floor board. A board of ``columns x rows`` inner corners (9x6:
10 x 7 squares) with one count odd and the other even has two distinguishable ends along
the odd count's direction: one end's two corner squares are black, the other end's white.
Held as printed, black-cornered end on the left: the origin is the bottom-left inner
corner, x runs to the right along the odd count (9 corners for 9x6), y up the page, z out
of the page; on the floor, z points up, towards the camera. A board whose counts are both
odd or both even looks the same turned half round and cannot fix the axes, so it is refused.

The order in which OpenCV returns the corners (which may start at either end for some
boards) does not matter for the intrinsics: any reordering that maps the grid onto itself
is a rigid motion of the board, absorbed by that view's own pose. It matters only for the
floor view, whose axes are fixed from the colours of its squares and from which side of
the board the camera is on, never from the corner order.
"""

from __future__ import annotations

import collections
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

#: Fewest views with the board found that a calibration accepts.
MIN_VIEWS = 3
#: File name endings read as a video (anything else is read as an image).
VIDEO_SUFFIXES = frozenset({".avi", ".mp4", ".mov", ".mkv", ".webm", ".m4v", ".mpg",
                            ".mpeg", ".wmv", ".mjpg", ".mjpeg"})
_FIND_FLAGS = (cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
               | cv2.CALIB_CB_FAST_CHECK)
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
_MIN_CONTRAST = 20.0  # grey levels between black and white squares in the floor view


@dataclass(frozen=True)
class Board:
    """A printed chessboard.

    Attributes:
        columns, rows: inner corners along a row and along a column (9x6: 9 columns of
            corners across 10 squares, 6 rows across 7 squares); OpenCV's pattern size.
        square_m: side of one square, metres (of the board used for the floor view).
    """

    columns: int
    rows: int
    square_m: float

    def __post_init__(self):
        for name in ("columns", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2:
                raise ValueError(f"Expected a board of at least 2x2 inner corners, got "
                                 f"{name} {v!r}")
            object.__setattr__(self, name, int(v))
        s = float(self.square_m)
        if not (math.isfinite(s) and 0 < s <= 1.0):
            raise ValueError(f"Expected a square size in metres in (0, 1], got {self.square_m!r}")
        object.__setattr__(self, "square_m", s)

    @classmethod
    def parse(cls, spec: str, square_m: float) -> Board:
        """``"9x6"`` (inner corners, columns x rows) and the square size in metres."""
        try:
            cols, rows = (int(v) for v in str(spec).lower().split("x"))
        except ValueError:
            raise ValueError(f"Expected a board as COLUMNSxROWS of inner corners (e.g. 9x6), "
                             f"got {spec!r}") from None
        return cls(cols, rows, square_m)

    @property
    def name(self) -> str:
        return f"{self.columns}x{self.rows}"

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(columns, rows): OpenCV's patternSize."""
        return self.columns, self.rows

    @property
    def n_corners(self) -> int:
        return self.columns * self.rows

    @property
    def fixes_axes(self) -> bool:
        """One count odd and the other even: the board's two ends differ (module docstring)."""
        return (self.columns + self.rows) % 2 == 1

    def object_points(self) -> np.ndarray:
        """(N, 3) float64 metres: the inner corners in OpenCV's order (row by row, ``columns``
        corners a row), in a board frame with corner 0 at the origin, z = 0."""
        r, c = np.divmod(np.arange(self.n_corners), self.columns)
        return np.stack([c * self.square_m, r * self.square_m, np.zeros(self.n_corners)],
                        axis=1)


@dataclass(frozen=True)
class View:
    """The chessboard as found in one image.

    Attributes:
        name: where it came from (a file name, or ``"<video> frame <i>"``).
        corners: (N, 2) float64 pixels (u right, v down, from the top-left pixel's centre),
            the inner corners in OpenCV's order, refined to sub-pixel.
        dark_parity: 0 or 1: the parity of (row + column) of the inner squares that are
            black (square (i, j) lies between corner rows i, i+1 and columns j, j+1); None
            where black and white could not be told apart.
    """

    name: str
    corners: np.ndarray
    dark_parity: int | None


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
def find_board(gray: np.ndarray, board: Board, name: str = "") -> View | None:
    """Find the board's inner corners in one image.

    Args:
        gray: (H, W) uint8 grey image (or (H, W, 3) uint8 BGR, converted).
        board: the board to look for.
        name: the view's name, for reports.
    Returns:
        The View, or None where the whole board was not found.
    """
    gray = _gray(gray)
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=_FIND_FLAGS)
    if not found or corners is None or len(corners) != board.n_corners:
        return None
    grid = corners.reshape(board.rows, board.columns, 2).astype(np.float64)
    spacing = min(np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
                  np.linalg.norm(np.diff(grid, axis=1), axis=2).min())
    half = int(np.clip(0.4 * spacing, 2, 11))  # the window must stay inside one square
    corners = cv2.cornerSubPix(gray, corners.astype(np.float32), (half, half), (-1, -1),
                               _SUBPIX_CRITERIA)
    corners = corners.reshape(-1, 2).astype(np.float64)
    return View(name, corners, _dark_parity(gray, corners, board))


def _gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"Expected an (H, W) uint8 grey image, got {image.shape} {image.dtype}")
    return image


def _dark_parity(gray: np.ndarray, corners: np.ndarray, board: Board) -> int | None:
    """Which parity of inner squares is black: 0, 1, or None if the contrast is too low."""
    grid = corners.reshape(board.rows, board.columns, 2)
    centres = (grid[:-1, :-1] + grid[:-1, 1:] + grid[1:, :-1] + grid[1:, 1:]) / 4.0
    i, j = np.meshgrid(np.arange(board.rows - 1), np.arange(board.columns - 1), indexing="ij")
    blurred = cv2.blur(gray, (3, 3)).astype(np.float64)
    h, w = gray.shape
    u = np.clip(np.rint(centres[..., 0]).astype(int), 0, w - 1)
    v = np.clip(np.rint(centres[..., 1]).astype(int), 0, h - 1)
    level = blurred[v, u]
    even = (i + j) % 2 == 0
    if even.all() or not even.any():
        return None
    diff = level[~even].mean() - level[even].mean()
    if abs(diff) < _MIN_CONTRAST:
        return None
    return 0 if diff > 0 else 1


def _read_image(path: Path) -> np.ndarray:
    if not path.is_file():
        raise InputError(path, "image not found")
    try:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    except cv2.error:
        image = None
    if image is None:
        raise InputError(path, "not an image OpenCV can read")
    return image


def views_from_images(paths, board: Board, progress=None):
    """Look for the board in each image file.

    Args:
        paths: image files (any format cv2.imread reads), all of one size.
        board: the board.
        progress: None, or a callable called once per image done.
    Returns:
        (views, rejected, (width, height)): the views found, in the order given; the names
        of the images without the board.
    """
    views, rejected, size, first = [], [], None, None
    for path in map(Path, paths):
        gray = _read_image(path)
        this = (gray.shape[1], gray.shape[0])
        if size is None:
            size, first = this, path
        elif this != size:
            raise InputError(path, f"image is {this[0]}x{this[1]} pixels but {first} is "
                                   f"{size[0]}x{size[1]}: every view must come from the "
                                   "same camera at the same resolution")
        view = find_board(gray, board, str(path))
        if view is None:
            rejected.append(str(path))
        else:
            views.append(view)
        if progress is not None:
            progress()
    return views, rejected, size


def views_from_video(path, board: Board, max_views: int = 40, floor_search_s: float | None = 2.0,
                     progress=None):
    """Look for the board in frames of one video file, and take its floor view.

    Up to ``2 * max_views`` frames spread evenly over the video are searched; of those with
    the board found, at most ``max_views`` (evenly spread) are kept. The floor view is the
    last frame with the board found within the last ``floor_search_s`` seconds of the
    video: a recording ends with the board lying on the floor (None: no floor view wanted).

    Args:
        path: the video file (anything cv2.VideoCapture reads).
        board: the board.
        max_views: most views kept for the intrinsics (the floor view comes on top).
        floor_search_s: how far back from the end to look for the floor view, s; None: do
            not look for one (the floor view is another file).
        progress: None, or a callable called with the number of frames read so far
            and the expected total.
    Returns:
        (views, rejected, (width, height), floor): views with the board found, names of
        sampled frames without it, the frame size, and the floor View (also among views;
        None when ``floor_search_s`` is None).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "video not found")
    n = _frame_count(path)
    if n == 0:
        raise InputError(path, "no frames OpenCV can read in this video")
    n_samples = min(n, 2 * max(1, int(max_views)))
    wanted = set(np.rint(np.linspace(0, n - 1, n_samples)).astype(int).tolist())
    cap = cv2.VideoCapture(str(path))
    fps = cap.get(cv2.CAP_PROP_FPS)
    fps = fps if math.isfinite(fps) and 0 < fps < 1000 else 30.0
    tail = collections.deque(maxlen=max(1, int(round((floor_search_s or 0) * fps))))
    found, rejected, size, index = {}, [], None, 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            gray = _gray(frame)
            size = size or (gray.shape[1], gray.shape[0])
            name = f"{path} frame {index}"
            if index in wanted:
                view = find_board(gray, board, name)
                if view is None:
                    rejected.append(name)
                else:
                    found[index] = view
            tail.append((index, gray))
            index += 1
            if progress is not None:
                progress(index, n)
    finally:
        cap.release()
    if size is None:
        raise InputError(path, "no frames OpenCV can read in this video")
    floor = None
    for i, gray in reversed(tail if floor_search_s is not None else ()):
        floor = found.get(i) or find_board(gray, board, f"{path} frame {i}")
        if floor is not None:
            break
    if floor is None and floor_search_s is not None:
        raise InputError(path, f"no {board.name} chessboard in the last {floor_search_s:g} s "
                               "of the video: end the recording with the board lying on the "
                               "floor, in view, for a few seconds (or give --floor IMAGE)")
    keys = sorted(found)
    if len(keys) > max_views:
        keys = [keys[k] for k in np.rint(np.linspace(0, len(keys) - 1, max_views)).astype(int)]
    views = [found[k] for k in keys]
    if floor is not None and floor.name not in {v.name for v in views}:
        views.append(floor)
    return views, rejected, size, floor


def _frame_count(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError(path, "not a video OpenCV can read")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        if n > 0:
            return n
        while cap.grab():  # the container does not say: count them
            n += 1
        return n
    finally:
        cap.release()


# -- fitting -------------------------------------------------------------------------------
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
    if len(inputs) == 1 and _is_video(inputs[0]):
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
            gray = _read_image(floor_path)
            if (gray.shape[1], gray.shape[0]) != tuple(size):
                raise InputError(floor_path, f"image is {gray.shape[1]}x{gray.shape[0]} "
                                             f"pixels but the views are {size[0]}x{size[1]}")
            floor_view = find_board(gray, board, str(floor_path))
            if floor_view is None:
                raise InputError(floor_path, f"no {board.name} chessboard found in the floor "
                                             "view")
    return calibrate_views(views, floor_view, board, size, rejected, estimate_k3)


def _is_video(path: Path) -> bool:
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return True
    try:
        return not cv2.haveImageReader(str(path))
    except cv2.error:
        return True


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
