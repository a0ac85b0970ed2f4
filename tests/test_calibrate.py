"""`taichitrack calibrate camera` and `calibrate accel`, and the calibration libraries.

Camera: chessboard views rendered through a known camera (K, OpenCV distortion, poses),
with blur and noise, a floor view under a camera placed like configs/camera.example.yaml;
the calibration must give the camera back. Accelerometers: six-position serial logs
synthesised with known per-axis offset and scale; the calibration must give them back.
"""

from __future__ import annotations

import itertools
import re
import sys
from pathlib import Path

import click
import cv2
import numpy as np
import pytest
from clitools import error_line, invoke, ok

from taichitrack.body.camera import Camera, look_at_camera
from taichitrack.capture.accel_calibration import (
    calibrate_accel,
    calibrate_accel_log,
    load_accel_calibration,
    save_accel_calibration,
)
from taichitrack.capture.board import Board, View, find_board
from taichitrack.capture.camera_calibration import calibrate_camera, floor_extrinsics, write_camera
from taichitrack.capture.protocol import AccelCalibration, encode_frame
from taichitrack.capture.stream import decode_stream
from taichitrack.cli import main
from taichitrack.errors import InputError, OutputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def no_leftovers(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


# == camera =================================================================================
COLS, ROWS = 9, 6
SQUARE = 0.08  # m
SIZE = (640, 480)
#: the truth: the example camera's lens at twice its resolution, off-centre a little
K_TRUE = np.array([[612.0, 0.0, 323.0], [0.0, 606.0, 236.5], [0.0, 0.0, 1.0]])
DIST_TRUE = np.array([-0.12, 0.03, 0.0008, -0.0005, 0.0])
Q = 24  # texture pixels per square
MARGIN = 24


def board_texture() -> np.ndarray:
    """The printed board, (H, W) uint8: 10 x 7 squares, square (0, 0) (top left) black."""
    img = np.full(((ROWS + 1) * Q + 2 * MARGIN, (COLS + 1) * Q + 2 * MARGIN), 235, np.uint8)
    for i, j in itertools.product(range(ROWS + 1), range(COLS + 1)):
        if (i + j) % 2 == 0:
            img[MARGIN + i * Q:MARGIN + (i + 1) * Q, MARGIN + j * Q:MARGIN + (j + 1) * Q] = 20
    return img


TEXTURE = board_texture()
#: texture pixel (u, v, 1) -> print frame metres (x right, y down the page, 1): the origin
#: at the inner corner next to the top-left (black) square, z into the page
_TEX_TO_PRINT = np.array([[SQUARE / Q, 0, (0.5 - MARGIN - Q) * SQUARE / Q],
                          [0, SQUARE / Q, (0.5 - MARGIN - Q) * SQUARE / Q], [0, 0, 1]])
#: print frame -> world frame of a board on the floor (the module's convention: origin at
#: the bottom-left inner corner as printed, x right, y up the page, z out of the page)
PRINT_TO_WORLD_R = np.diag([1.0, -1.0, -1.0])
PRINT_TO_WORLD_T = np.array([0.0, (ROWS - 1) * SQUARE, 0.0])
BOARD_CENTRE_WORLD = np.array([(COLS - 1) * SQUARE / 2, (ROWS - 1) * SQUARE / 2, 0.0])

_IDEAL_MAPS = Camera(*SIZE, K_TRUE, DIST_TRUE, np.eye(3), np.zeros(3)).distort_maps()


def render(R_print: np.ndarray, t_print: np.ndarray, rng, noise: float = 2.0) -> np.ndarray:
    """The board seen through the true camera, (480, 640) uint8.

    R_print, t_print: print frame -> camera, x_cam = R p + t, metres. Every output pixel is
    traced through the lens (distortion) and the plane homography onto the texture.
    """
    H = K_TRUE @ np.column_stack([R_print[:, 0], R_print[:, 1], t_print]) @ _TEX_TO_PRINT
    mx, my = _IDEAL_MAPS
    p = np.stack([mx, my, np.ones_like(mx)], axis=-1) @ np.linalg.inv(H).T
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(p[..., 2] > 0, p[..., 0] / p[..., 2], -1e4).astype(np.float32)
        v = np.where(p[..., 2] > 0, p[..., 1] / p[..., 2], -1e4).astype(np.float32)
    img = cv2.remap(TEXTURE, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=120)
    img = cv2.GaussianBlur(img, (0, 0), 0.7).astype(np.float64)
    return np.clip(img + rng.normal(0.0, noise, img.shape), 0, 255).astype(np.uint8)


def _board_in_view(R, t) -> bool:
    w, h = (COLS + 1) * SQUARE, (ROWS + 1) * SQUARE
    outline = np.array([[-1, -1, 0], [w, -1, 0], [w, h, 0], [-1, h, 0]], float)
    outline[:, :2] -= SQUARE  # the outer squares around the inner corners
    pts = cv2.projectPoints(outline, cv2.Rodrigues(R)[0], t, K_TRUE, DIST_TRUE)[0].reshape(-1, 2)
    return bool((pts > 15).all() and (pts[:, 0] < SIZE[0] - 15).all()
                and (pts[:, 1] < SIZE[1] - 15).all())


def handheld_poses(rng, n: int):
    """n poses of the board held in front of the camera, all of it in view."""
    centre = np.array([(COLS - 1) * SQUARE / 2, (ROWS - 1) * SQUARE / 2, 0.0])
    out = []
    while len(out) < n:
        R = cv2.Rodrigues(rng.normal(0.0, 0.4, 3))[0]
        d = rng.uniform(1.4, 2.2)
        t = np.array([*(rng.uniform(-0.3, 0.3, 2) * d), d]) - R @ centre
        if _board_in_view(R, t):
            out.append((R, t))
    return out


def floor_camera() -> Camera:
    """A camera placed like configs/camera.example.yaml: 1.15 m up, looking along -x and a
    little down over the board on the floor (2 m away, so that 640 x 480 pixels resolve
    it), with the true lens."""
    eye = BOARD_CENTRE_WORLD + [2.0, 0.25, 1.15]
    pose = look_at_camera(eye, BOARD_CENTRE_WORLD + [0.0, 0.0, 0.35], *SIZE)
    return Camera(*SIZE, K_TRUE, DIST_TRUE, pose.R, pose.t)


def render_floor(camera: Camera, rng, board_to_world=None) -> np.ndarray:
    """The board lying on the floor seen by ``camera``; ``board_to_world`` (rotation (3, 3),
    translation (3,) m) moves the board from the pose that defines the world frame."""
    Rb, tb = board_to_world or (np.eye(3), np.zeros(3))
    R_print = camera.R @ Rb @ PRINT_TO_WORLD_R
    t_print = camera.R @ (Rb @ PRINT_TO_WORLD_T + tb) + camera.t
    return render(R_print, t_print, rng)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """12 hand-held views and the floor view (last) as PNG files, and the true camera."""
    folder = tmp_path_factory.mktemp("views")
    rng = np.random.default_rng(11)
    paths = []
    for k, (R, t) in enumerate(handheld_poses(rng, 12)):
        path = folder / f"view{k:02d}.png"
        cv2.imwrite(str(path), render(R, t, rng))
        paths.append(path)
    truth = floor_camera()
    path = folder / "floor.png"
    cv2.imwrite(str(path), render_floor(truth, rng))
    paths.append(path)
    return paths, truth


def rotation_error_deg(Ra, Rb) -> float:
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def assert_camera_close(camera: Camera, truth: Camera, rel=0.01, centre_m=0.03, deg=1.0):
    K, T = camera.K, truth.K
    for (i, j) in ((0, 0), (1, 1)):
        assert abs(K[i, j] / T[i, j] - 1) < rel, (K, T)
    for (i, j) in ((0, 2), (1, 2)):  # principal point within rel of the focal length
        assert abs(K[i, j] - T[i, j]) < rel * T[0, 0], (K, T)
    assert abs(np.linalg.det(camera.R) - 1.0) < 1e-9
    assert np.linalg.norm(camera.center_world - truth.center_world) < centre_m, \
        (camera.center_world, truth.center_world)
    assert rotation_error_deg(camera.R, truth.R) < deg
    assert camera.center_world[2] > 0


def test_the_renderer_places_corners_where_the_camera_projects_them(scene):
    paths, truth = scene
    view = find_board(cv2.imread(str(paths[-1]), cv2.IMREAD_GRAYSCALE), Board(9, 6, SQUARE))
    assert view is not None
    # world corners in OpenCV's order as found, whatever it is: compare as sets
    a, b = np.divmod(np.arange(54), 9)
    world = np.stack([b * SQUARE, a * SQUARE, np.zeros(54)], axis=1)
    proj = truth.project(world)
    d = np.linalg.norm(view.corners[:, None] - proj[None], axis=2).min(axis=1)
    assert d.max() < 0.5


def test_calibrate_from_images(scene):
    paths, truth = scene
    result = calibrate_camera(paths, Board(COLS, ROWS, SQUARE))
    assert_camera_close(result.camera, truth)
    assert result.rms_px < 0.5 and result.floor_rms_px < 0.5
    assert result.view_rms_px.shape == (13,) and (result.view_rms_px < 0.5).all()
    assert result.floor_view == str(paths[-1]) and result.rejected == ()
    assert np.allclose(result.camera.dist[:2], DIST_TRUE[:2], atol=0.02)
    assert result.camera.dist[4] == 0.0  # k3 held unless asked for
    # the same board named the other way round (6 columns of 9 rows) is the same board on
    # the floor: the same world frame
    other = calibrate_camera(paths, Board(ROWS, COLS, SQUARE), estimate_k3=True)
    assert_camera_close(other.camera, truth)
    assert np.allclose(other.camera.center_world, result.camera.center_world, atol=0.01)
    assert other.camera.dist[4] != 0.0 and other.rms_px < 0.5


def test_a_board_turned_half_round_on_the_floor_turns_the_world_with_it(scene, tmp_path):
    """The world frame is the board's, whichever way round it lies (and whatever order
    OpenCV returns its corners in)."""
    paths, truth = scene
    rng = np.random.default_rng(5)
    Rz = np.diag([-1.0, -1.0, 1.0])  # half a turn about the board's centre, on the floor
    move = (Rz, BOARD_CENTRE_WORLD - Rz @ BOARD_CENTRE_WORLD)
    floor = tmp_path / "turned.png"
    cv2.imwrite(str(floor), render_floor(truth, rng, move))
    result = calibrate_camera(paths[:-1], Board(COLS, ROWS, SQUARE), floor=floor)
    # in the turned board's frame the camera sits where it sat, turned back half round
    expect = Camera(*SIZE, K_TRUE, DIST_TRUE, truth.R @ Rz, truth.R @ move[1] + truth.t)
    assert_camera_close(result.camera, expect)
    assert result.floor_view == str(floor)
    # the corner order does not matter: reversed corners (and so the other parity black)
    view = find_board(cv2.imread(str(floor), cv2.IMREAD_GRAYSCALE), Board(COLS, ROWS, SQUARE))
    board = Board(COLS, ROWS, SQUARE)
    R1, t1, _ = floor_extrinsics(view, board, result.camera.K, result.camera.dist)
    flipped = View(view.name, view.corners[::-1].copy(), 1 - view.dark_parity)
    R2, t2, _ = floor_extrinsics(flipped, board, result.camera.K, result.camera.dist)
    assert np.allclose(R1, R2, atol=1e-6) and np.allclose(t1, t2, atol=1e-6)


def test_calibrate_from_a_video(scene, tmp_path):
    paths, truth = scene
    video = tmp_path / "calib.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, SIZE)
    assert writer.isOpened()
    frames = [cv2.imread(str(p)) for p in paths[:-1]] + [cv2.imread(str(paths[-1]))] * 6
    for frame in frames:
        writer.write(frame)
    writer.release()
    out = tmp_path / "camera.yaml"
    result = ok("calibrate", "camera", video, "--square", SQUARE, "-o", out,
                "--max-views", 8, stdout_empty=True)
    camera = Camera.load(out)
    assert_camera_close(camera, truth, rel=0.02, centre_m=0.05)
    err = result.stderr
    rms = float(re.search(r"reprojection error: ([0-9.]+) px RMS over (\d+) views", err)[1])
    assert rms < 0.5
    used = int(re.search(r"views: (\d+) used", err)[1])
    assert 3 <= used <= 9  # at most 8 sampled views and the floor view
    assert "frame 17" in err  # the floor view: the video's last frame
    no_leftovers(tmp_path)


def test_cli_images_write_the_camera_file_and_never_overwrite(scene, tmp_path):
    paths, truth = scene
    out = tmp_path / "camera.yaml"
    result = ok("calibrate", "camera", *paths, "--square", SQUARE, "-o", out, "--verbose",
                stdout_empty=True)
    assert "view07.png" in result.stderr and f"wrote {out}" in result.stderr
    assert out.read_text().startswith("%YAML")
    assert_camera_close(Camera.load(out), truth)
    before = out.read_bytes()
    error_line(invoke("calibrate", "camera", *paths, "--square", SQUARE, "-o", out),
               out, "already exists", code=3)
    assert out.read_bytes() == before
    ok("calibrate", "camera", *paths, "--square", SQUARE, "-o", out, "--force", "--quiet",
       stdout_empty=True)
    no_leftovers(tmp_path)


def test_write_camera_is_atomic(scene, tmp_path):
    _, truth = scene
    out = tmp_path / "cam.yaml"
    write_camera(out, truth)
    assert np.allclose(Camera.load(out).K, truth.K)
    with pytest.raises(OutputError, match="already exists"):
        write_camera(out, truth)
    no_leftovers(tmp_path)


@pytest.fixture(scope="module")
def blanks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("blank")
    rng = np.random.default_rng(2)
    paths = []
    for k in range(3):
        path = folder / f"blank{k}.png"
        cv2.imwrite(str(path), rng.integers(90, 160, (SIZE[1], SIZE[0]), dtype=np.uint8))
        paths.append(path)
    return paths


def test_cli_bad_camera_input(scene, blanks, tmp_path):
    paths, _ = scene
    out = tmp_path / "camera.yaml"
    run = ("calibrate", "camera", "--square", SQUARE, "-o", out)
    # no board anywhere: the floor view (the last image) is named
    error_line(invoke(*run, *blanks), blanks[-1], "no 9x6 chessboard", code=2)
    # boards in too few views
    error_line(invoke(*run, *blanks, paths[0], paths[-1]), "found in 2 of 5 views", code=2)
    error_line(invoke(*run, paths[0], tmp_path / "missing.png"), "missing.png", "not found",
               code=2)
    error_line(invoke(*run, *paths, "--floor", blanks[0]), blanks[0], "floor view", code=2)
    error_line(invoke(*run, *paths, "--board", "8x6"), "8x6", "half round", code=2)
    error_line(invoke(*run, *paths, "-o", tmp_path / "nowhere" / "c.yaml"), "does not exist",
               code=3)
    text = tmp_path / "notes.txt"
    text.write_text("not a video")
    error_line(invoke(*run, text), text, "not a video", code=2)
    assert not out.exists()
    no_leftovers(tmp_path)


def test_cli_calibrate_help():
    for name in ("camera", "accel"):
        result = ok("calibrate", name, "--help")
        assert result.stdout.startswith(f"Usage: main calibrate {name} ")
        command = main.commands["calibrate"].commands[name]
        assert command.help.strip()
        for param in command.params:
            if isinstance(param, click.Option):
                assert param.help and param.help.strip(), (name, param.opts)
    assert "accel" in ok("calibrate", "--help").stdout


# == accelerometers =========================================================================
#: the six positions in the order a person turns through them: x, y, z up, then down
ORDER = ("x+", "y+", "z+", "x-", "y-", "z-")
RATE = 30.0


def _proper_axis_rotations():
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


def _up(position: str) -> np.ndarray:
    u = np.zeros(3)
    u["xyz".index(position[0])] = 1.0 if position[1] == "+" else -1.0
    return u


def six_positions(rng, order=ORDER, hold_s=2.5, move_s=1.5, tilt_deg=3.0, holds=None):
    """(K, 3) float64 specific force in g, in the frame of the thing turned (a board): a
    still rest in an orientation of no position's, then the positions of ``order``: still
    holds (tilted by about tilt_deg on each axis) and moves between them (shaken by the
    hand). ``holds``: per position, a hold other than hold_s."""
    prev = np.array([0.5, 0.4, 0.77]) / np.linalg.norm([0.5, 0.4, 0.77])
    parts = [np.repeat(prev[None], int(2.0 * RATE), 0)]
    for position in order:
        u = _up(position)
        n = int(move_s * RATE)
        a = np.linspace(0.0, 1.0, n)[:, None]
        v = (1 - a) * prev + a * u
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        parts.append(v + np.sin(np.pi * a) * rng.normal(0.0, 0.3, (n, 3)))
        tilt = rng.normal(0.0, np.radians(tilt_deg), 3)
        still = u + np.cross(tilt, u)
        hold = holds.get(position, hold_s) if holds else hold_s
        parts.append(np.repeat((still / np.linalg.norm(still))[None], int(hold * RATE), 0))
        prev = u
    return np.concatenate(parts)


def encode_log(offset, counts_per_g, force_g, rng, noise=1.5, t0_us=4_294_000_000) -> bytes:
    """Frames back to back: force_g (K, 9, 3) g in each sensor's axes -> counts, 30 Hz,
    a device clock that wraps, uint16 seq."""
    counts = np.rint(offset + counts_per_g * force_g + rng.normal(0.0, noise, force_g.shape))
    counts = np.clip(counts, 0, 4095).astype(np.uint16)
    t_us = t0_us + np.rint(np.arange(len(counts)) * 1e6 / RATE).astype(np.int64)
    return b"".join(encode_frame(i + 65000, int(t), c)
                    for i, (t, c) in enumerate(zip(t_us, counts)))


def truth(rng):
    offset = 2048.0 + rng.normal(0.0, 40.0, (9, 3))
    cpg = 682.67 * (1.0 + rng.normal(0.0, 0.02, (9, 3)))
    return offset, cpg


def on_one_board(rng, mountings=None, **kw):
    """All nine sensors strapped to one board, each turned its own way on it (axes along
    the board's edges), the board turned through the positions."""
    f = six_positions(rng, **kw)
    rots = _proper_axis_rotations()
    if mountings is None:
        mountings = np.array([rots[i] for i in rng.integers(0, len(rots), 9)])
    return np.einsum("sji,kj->ksi", mountings, f)  # each sensor reads M^T f


@pytest.fixture(scope="module")
def board_log(tmp_path_factory):
    rng = np.random.default_rng(3)
    offset, cpg = truth(rng)
    path = tmp_path_factory.mktemp("accel") / "six.log"
    path.write_bytes(encode_log(offset, cpg, on_one_board(rng), rng))
    return path, offset, cpg


def test_six_positions_on_one_board(board_log):
    path, offset, cpg = board_log
    result = calibrate_accel_log(path)
    cal = result.calibration
    assert np.abs(cal.offset - offset).max() < 1.0
    assert np.abs(cal.counts_per_g / cpg - 1.0).max() < 0.005
    # the rest checks the fit: its magnitude after calibration is 1 g
    assert (result.residual_g < 0.002).all() and (result.still_stretches == 7).all()
    assert (result.hold_s > 2.0).all()


def test_six_positions_one_sensor_after_another():
    """Each sensor in turn goes through its positions while the others lie still."""
    rng = np.random.default_rng(4)
    offset, cpg = truth(rng)
    parts = []
    for s in range(9):
        f = six_positions(rng, hold_s=1.6, move_s=1.0)
        block = np.empty((len(f), 9, 3))
        block[:] = [0.0, 0.0, 1.0]  # the others lie on the table, z up
        block[:, s] = f
        parts.append(block)
    force = np.concatenate(parts)
    result = calibrate_accel(decode_stream(encode_log(offset, cpg, force, rng)), "log")
    assert np.abs(result.calibration.offset - offset).max() < 1.0
    assert np.abs(result.calibration.counts_per_g / cpg - 1.0).max() < 0.005


def _log(tmp_path, rng, name="bad.log", offset=None, **kw) -> Path:
    off, cpg = truth(rng)
    if offset is not None:
        off = offset
    path = tmp_path / name
    path.write_bytes(encode_log(off, cpg, on_one_board(rng, np.repeat(np.eye(3)[None], 9, 0),
                                                       **kw), rng))
    return path


def test_missing_short_and_saturated_positions(tmp_path):
    rng = np.random.default_rng(6)
    path = _log(tmp_path, rng, order=ORDER[:-1])
    with pytest.raises(InputError, match="torso: the z axis down position is missing"):
        calibrate_accel_log(path)
    path = _log(tmp_path, rng, holds={"y+": 0.6})
    with pytest.raises(InputError, match=r"torso: the y axis up position is held still for "
                                         r"only 0\.\d s"):
        calibrate_accel_log(path)
    offset = np.full((9, 3), 2048.0)
    offset[3, 0] = 3600.0  # left forearm: +1 g on x reads beyond 4095
    path = _log(tmp_path, rng, offset=offset)
    with pytest.raises(InputError, match="left forearm: the x axis up position reads "
                                         "saturated"):
        calibrate_accel_log(path)


def test_save_and_load_round_trip(board_log, tmp_path):
    path, _, _ = board_log
    result = calibrate_accel_log(path)
    out = tmp_path / "accel.toml"
    save_accel_calibration(out, result.calibration, source='six "quoted" \\ log',
                           residual_g=result.residual_g, still_stretches=result.still_stretches)
    back = load_accel_calibration(out)
    assert isinstance(back, AccelCalibration) and back.offset.shape == (9, 3)
    assert np.allclose(back.offset, result.calibration.offset, atol=1e-4)
    assert np.allclose(back.counts_per_g, result.calibration.counts_per_g, atol=1e-4)
    doc = tomllib.loads(out.read_text())
    assert doc["source"] == 'six "quoted" \\ log' and doc["method"] == "six-position"
    assert doc["sensors"]["left_forearm"]["residual_g"] < 0.005
    with pytest.raises(OutputError, match="already exists"):
        save_accel_calibration(out, result.calibration)
    save_accel_calibration(out, AccelCalibration.default(), overwrite=True)
    assert np.allclose(load_accel_calibration(out).offset, 2048.0)
    no_leftovers(tmp_path)


def test_the_example_and_the_docs_load():
    cal = load_accel_calibration(ROOT / "configs" / "accel.example.toml")
    assert cal.offset.shape == (9, 3) and (cal.counts_per_g > 600).all()
    text = (ROOT / "docs" / "calibration.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", text, re.DOTALL)
    assert blocks, "docs/calibration.md shows no accel.toml example"
    doc = tomllib.loads(blocks[0])
    assert set(doc["sensors"]) >= {"torso", "left_forearm"}


def _example_text() -> str:
    return (ROOT / "configs" / "accel.example.toml").read_text()


@pytest.mark.parametrize("edit, needle", [
    (lambda t: t.replace("method =", "mehtod ="), "unknown key 'mehtod'"),
    (lambda t: t.replace("counts_per_g = [680.4000", "gain = [1.0, 1.0, 1.0]\n"
                         "counts_per_g = [680.4000"), "unknown key 'sensors.torso.gain'"),
    (lambda t: t.replace("[sensors.left_shank]", "[sensors.left_shin]"),
     "unknown key 'sensors.left_shin'"),
    (lambda t: t.split("[sensors.right_shank]")[0], "lacks the sensor 'right_shank'"),
    (lambda t: t.replace("counts_per_g = [680.4000", "counts_per_g = [-680.4000"),
     "sensors.torso.counts_per_g must be positive"),
    (lambda t: t.replace("counts_per_g = [680.4000", "counts_per_g = [0"),
     "sensors.torso.counts_per_g must be positive"),
    (lambda t: t.replace("offset = [2051.2500, ", "offset = ["),
     "sensors.torso.offset must be three finite numbers"),
    (lambda t: t.replace("version = 1", "version = 2"), "version 2"),
    (lambda t: t.replace("[sensors.torso]", "[sensors.torso"), "not a valid TOML file"),
])
def test_loader_refuses_bad_files(tmp_path, edit, needle):
    path = tmp_path / "accel.toml"
    path.write_text(edit(_example_text()))
    with pytest.raises(InputError) as info:
        load_accel_calibration(path)
    assert needle in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_loader_missing_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_accel_calibration(tmp_path / "nope.toml")


def test_cli_accel(board_log, tmp_path):
    log, offset, _ = board_log
    out = tmp_path / "accel.toml"
    result = ok("calibrate", "accel", log, "-o", out, stdout_empty=True)
    assert "left forearm" in result.stderr and f"wrote {out}" in result.stderr
    assert np.abs(load_accel_calibration(out).offset - offset).max() < 1.0
    before = out.read_bytes()
    error_line(invoke("calibrate", "accel", log, "-o", out), out, "already exists", code=3)
    assert out.read_bytes() == before
    ok("calibrate", "accel", log, "-o", out, "--force", "--quiet", stdout_empty=True)
    error_line(invoke("calibrate", "accel", log, "-o", log, "--force"), "is one of the inputs",
               code=3)
    no_leftovers(tmp_path)


def test_cli_bad_accel_input(tmp_path):
    out = tmp_path / "accel.toml"
    error_line(invoke("calibrate", "accel", tmp_path / "none.log", "-o", out), "none.log",
               "not found", code=2)
    empty = tmp_path / "empty.log"
    empty.write_bytes(b"")
    error_line(invoke("calibrate", "accel", empty, "-o", out), empty, "no frames", code=2)
    garbage = tmp_path / "garbage.log"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, np.uint8).tobytes())
    error_line(invoke("calibrate", "accel", garbage, "-o", out), garbage, "no frames", code=2)
    short = _log(tmp_path, np.random.default_rng(7), "five.log", order=ORDER[:-1])
    error_line(invoke("calibrate", "accel", short, "-o", out), short, "torso",
               "z axis down", "missing", code=2)
    assert not out.exists()
    no_leftovers(tmp_path)
