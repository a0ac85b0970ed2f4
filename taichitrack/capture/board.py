"""The calibration chessboard: its corners found in images and videos, and its world frame.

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
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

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


def read_image(path: Path) -> np.ndarray:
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
        gray = read_image(path)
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


def is_video(path: Path) -> bool:
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return True
    try:
        return not cv2.haveImageReader(str(path))
    except cv2.error:
        return True
