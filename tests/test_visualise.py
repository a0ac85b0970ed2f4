"""render, plot and report: what they write decodes, shows the tracked posture where the
camera sees it, and appears atomically; bad requests give one line and leave files alone."""

from __future__ import annotations

import base64
import hashlib
import html.parser
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from clitools import error_line, invoke, ok

from taichitrack.body.camera import Camera
from taichitrack.body.model import BodyModel
from taichitrack.body.state import JOINTS, PARTS
from taichitrack.likelihoods.background import BackgroundModel
from taichitrack.session import Session
from taichitrack.visualise import draw, panels, plots, report, sinks
from taichitrack.visualise.runs import tracked_run, truth_run

SECONDS = 3  # 31 video frames at 10 fps, 320 x 240
FRAMES = 31
W, H = 320, 240


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> dict:
    """An untracked simulated session, the same tracked with the camera and accelerometers,
    and tracked with --no-accel (never modified: copy them)."""
    d = tmp_path_factory.mktemp("visualise")
    raw = d / "raw.h5"
    ok("simulate", "--motion", "check-watch", "--seconds", SECONDS, "--seed", 2, "-o", raw,
       "--quiet")
    out = {"raw": raw}
    for name, extra in (("tracked", []), ("no_accel", ["--no-accel"])):
        path = d / f"{name}.h5"
        shutil.copy(raw, path)
        ok("track", path, "--particles", 60, "--seed", 1, "--quiet", *extra)
        out[name] = path
    return out


def read_video(path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        good, frame = cap.read()
        if not good:
            break
        frames.append(frame)
    cap.release()
    return frames


def camera_frames(path) -> list[np.ndarray]:
    with Session.open(path) as s:
        return [f for _, _, f in s.iter_video_frames()]


def projected_joints(path) -> np.ndarray:
    """(M, 15, 2) the tracked joints in the real camera image, px."""
    with Session.open(path) as s:
        return s.camera.project(s.tracking["joints"])


# -- render --------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix, scale, size", [(".mp4", "1", (W, H)),
                                                 (".avi", None, (2 * W, 2 * H)),
                                                 (".webm", "1", (W, H))])
def test_render_video_decodes_with_every_frame(suffix, scale, size, sessions, tmp_path):
    out = tmp_path / f"overlay{suffix}"
    args = ["render", sessions["tracked"], "-o", out] + (["--scale", scale] if scale else [])
    result = ok(*args, stdout_empty=True)
    assert f"rendered {FRAMES} frames ({size[0]}x{size[1]})" in result.stderr
    frames = read_video(out)
    assert len(frames) == FRAMES
    assert all(f.shape == (size[1], size[0], 3) for f in frames)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temporaries


def test_render_draws_every_joint_in_its_side_colour(sessions, tmp_path):
    out = tmp_path / "frames"
    ok("render", sessions["tracked"], "-o", out, "--scale", 1, "--draw", "wireframe",
       "--quiet")
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"frame_{i:05d}.png" for i in range(FRAMES)]
    colours = {draw.TRACKED.left, draw.TRACKED.right, draw.TRACKED.centre}
    own = [draw.TRACKED.left if j.startswith("l_") else draw.TRACKED.right
           if j.startswith("r_") else draw.TRACKED.centre for j in JOINTS]
    uv = projected_joints(sessions["tracked"])
    checked = mine = 0
    for i, cam in enumerate(camera_frames(sessions["tracked"])):
        img = cv2.imread(str(out / names[i]))
        assert img.shape == cam.shape
        for k, (x, y) in enumerate(np.rint(uv[i]).astype(int)):
            if 8 <= x < W - 8 and 8 <= y < H - 8:
                drawn = tuple(int(c) for c in img[y, x])
                assert drawn in colours and drawn != tuple(int(c) for c in cam[y, x])
                checked += 1
                mine += drawn == own[k]  # a dot drawn later may cover it
        # the caption's box and text change the top left; most of the image is untouched
        assert np.mean(np.abs(img.astype(int) - cam).sum(2) > 0) < 0.2
    assert checked >= 0.9 * FRAMES * 15
    assert mine >= 0.95 * checked  # left joints azure, right ones orange, the middle grey


def test_render_scales_the_drawing_with_the_frame(sessions, tmp_path):
    out = tmp_path / "big"
    ok("render", sessions["tracked"], "-o", out, "--scale", 2, "--draw", "wireframe",
       "--max-frames", 3, "--quiet")
    uv = (projected_joints(sessions["tracked"])[:3] + 0.5) * 2 - 0.5
    colours = {draw.TRACKED.left, draw.TRACKED.right, draw.TRACKED.centre}
    for i in range(3):
        img = cv2.imread(str(out / f"frame_{i:05d}.png"))
        assert img.shape == (2 * H, 2 * W, 3)
        for x, y in np.rint(uv[i]).astype(int):
            assert tuple(int(c) for c in img[y, x]) in colours


def test_render_compare_and_truth_add_their_colours(sessions, tmp_path):
    """Both are drawn underneath the tracked result, so how much of them shows depends on
    how far the results differ: each colour must show in every frame."""
    def count(folder, colour):  # per frame, pixels of about that colour (anti-aliased lines)
        return np.array([int((np.abs(cv2.imread(str(p)).astype(int) - colour).sum(2)
                              < 60).sum()) for p in sorted(folder.iterdir())])

    alone, both = tmp_path / "alone", tmp_path / "both"
    ok("render", sessions["tracked"], "-o", alone, "--scale", 1, "--quiet")
    ok("render", sessions["tracked"], "-o", both, "--scale", 1, "--quiet",
       "--compare", sessions["no_accel"], "--truth")
    for palette in (draw.COMPARED, draw.TRUTH):
        assert count(alone, palette.centre).sum() < 20
        assert count(both, palette.centre).min() >= 3


def test_render_fig6_puts_four_panels_side_by_side(sessions, tmp_path):
    out = tmp_path / "fig6.avi"
    ok("render", sessions["tracked"], "-o", out, "--layout", "fig6", "--scale", 1, "--quiet")
    frames = read_video(out)
    assert len(frames) == FRAMES and frames[0].shape == (H, 4 * W, 3)
    with Session.open(sessions["tracked"]) as s:
        bg = BackgroundModel.fit(s.background_frames())
        comp = panels.FrameComposer(s.camera, [(tracked_run(s), draw.TRACKED)], "fig6", 1.0,
                                    "both", bg)
        _, t, cam = next(s.iter_video_frames(10, 11))
        exact = comp.compose(10, t, cam)
        model_mask = comp.drawer.model_mask(s.tracking["state"][10])
    label = slice(int(0.1 * H), H)  # below the panels' names
    assert np.array_equal(exact[label, :W], cam[label])  # the camera image itself
    assert np.array_equal(exact[label, W:2 * W, 0], (bg.segment(cam) * 255)[label])
    assert np.array_equal(exact[label, 2 * W:3 * W, 0], model_mask[label])
    assert 0.02 < model_mask.mean() / 255 < 0.3
    # the video is lossy (MJPEG) but is the same picture
    assert np.abs(frames[10].astype(int) - exact).mean() < 6


def test_render_writes_atomically_and_cleans_up(sessions, tmp_path, monkeypatch):
    out = tmp_path / "overlay.mp4"
    out.write_bytes(b"an older render")
    calls = []

    def broken(self, i, t, frame):
        calls.append(i)
        if len(calls) > 3:
            raise OSError(28, "No space left on device")
        return np.zeros((self.size[1], self.size[0], 3), np.uint8)

    monkeypatch.setattr(panels.FrameComposer, "compose", broken)
    error_line(invoke("render", sessions["tracked"], "-o", out, "--quiet"),
               "No space left on device", code=3)
    assert out.read_bytes() == b"an older render"
    folder = tmp_path / "frames"
    error_line(invoke("render", sessions["tracked"], "-o", folder, "--quiet"), code=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["overlay.mp4"]
    monkeypatch.undo()
    ok("render", sessions["tracked"], "-o", out, "--quiet", "--max-frames", 2)
    assert len(read_video(out)) == 2  # a complete render replaces the older file


@pytest.mark.parametrize("suffix", [".mp4", ".avi", ".webm"])
def test_a_video_the_writer_could_not_finish_is_refused(suffix, sessions, tmp_path,
                                                       monkeypatch):
    # OpenCV's writer reports no failed write (a full disk: it warns and goes on), so the
    # video is read back before it replaces the target
    out = tmp_path / f"overlay{suffix}"
    out.write_bytes(b"an older render")
    real = sinks._frames_in
    monkeypatch.setattr(sinks, "_frames_in", lambda path: real(path) - 1)
    line = error_line(invoke("render", sessions["tracked"], "-o", out, "--quiet",
                             "--max-frames", 3), out, code=3)
    assert "the video could not be written whole (2 of its 3 frames read back" in line
    assert out.read_bytes() == b"an older render"
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]
    cut = tmp_path / f"cut{suffix}"  # a file cut short, as a full disk leaves it
    monkeypatch.undo()
    ok("render", sessions["tracked"], "-o", cut, "--quiet", "--max-frames", 3)
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    assert sinks._frames_in(cut) < 3


@pytest.mark.parametrize("case", ["gif", "full-folder", "file-as-folder", "missing-folder",
                                  "session-itself", "other-recording", "untracked-compare",
                                  "no-truth", "fig6-without-background"])
def test_render_refuses_bad_requests(case, sessions, tmp_path):
    tracked = tmp_path / "tracked.h5"
    shutil.copy(sessions["tracked"], tracked)
    args = ["render", tracked, "-o", tmp_path / "out.mp4", "--quiet"]
    code = 2
    if case == "gif":
        args[3], words = tmp_path / "out.gif", ["out.gif", "cannot write '.gif'"]
    elif case == "full-folder":
        (tmp_path / "frames").mkdir()
        (tmp_path / "frames" / "notes.txt").write_text("mine")
        args[3], words, code = tmp_path / "frames", ["not an empty folder"], 3
    elif case == "file-as-folder":
        args[3], words, code = tmp_path, ["not an empty folder"], 3
    elif case == "missing-folder":
        args[3], words, code = tmp_path / "nope" / "o.mp4", ["does not exist"], 3
    elif case == "session-itself":
        args[3], words, code = tracked, ["is one of the inputs"], 3
    elif case in ("other-recording", "untracked-compare"):
        other = tmp_path / "other.h5"
        if case == "other-recording":
            ok("simulate", "--motion", "circling", "--seconds", 3, "--seed", 5, "-o", other,
               "--quiet")
            ok("track", other, "--particles", 20, "--quiet")
            words = [other, "not the same recording"]
        else:
            shutil.copy(sessions["raw"], other)
            words = [other, "not tracked yet"]
        args += ["--compare", other]
    elif case == "no-truth":
        import h5py

        with h5py.File(tracked, "r+") as f:
            del f["ground_truth"]
        args += ["--truth"]
        words = [tracked, "no ground truth"]
    else:
        import h5py

        with h5py.File(tracked, "r+") as f:
            for name in list(f["background"]):
                del f["background"][name]
        args += ["--layout", "fig6"]
        words = [tracked]
    before = {p.name: (sha256(p) if p.is_file() else None) for p in tmp_path.iterdir()}
    error_line(invoke(*args), *words, code=code)
    assert {p.name: (sha256(p) if p.is_file() else None) for p in tmp_path.iterdir()} == \
        before


# -- plot ----------------------------------------------------------------------------------
def _png(data: bytes) -> np.ndarray:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.size > 0
    return img


def test_plot_writes_a_png_with_a_panel_per_limb(sessions, tmp_path):
    out = tmp_path / "angles.png"
    ok("plot", sessions["tracked"], "-o", out, stdout_empty=True)
    img = _png(out.read_bytes())
    assert img.shape[1] == 1000 and img.shape[0] == 100 * (0.6 + 2.0 * 5)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # lines, not a blank canvas
    stdout = ok("plot", sessions["tracked"], "-o", "-", "--joints", "l_elbow").stdout_bytes
    assert _png(stdout).shape[0] == 100 * (0.6 + 2.0 * 1)
    svg = tmp_path / "angles.svg"
    ok("plot", sessions["tracked"], "-o", svg, "--joints", "torso,r_knee")
    assert "<svg" in svg.read_text()[:500]


def test_plot_draws_the_truth_dashed_and_compared_runs_dotted(sessions):
    with Session.open(sessions["tracked"]) as s:
        run, times = tracked_run(s), s.video_times
        truth = truth_run(s)
    with Session.open(sessions["no_accel"]) as s:
        other = tracked_run(s)
    chosen = plots.select_panels(["l_elbow", "torso_yaw"])
    assert [t for t, _ in chosen] == ["torso", "left arm"]
    assert [a for _, rows in chosen for _, a in rows] == ["torso_yaw", "l_elbow_flexion",
                                                          "l_elbow_supination"]
    fig = plots.angle_figure(times, run, truth, [other], chosen)
    styles = [ln.get_linestyle() for ax in fig.axes for ln in ax.get_lines()]
    assert styles.count("-") == styles.count("--") == styles.count(":") == 3
    fig = plots.angle_figure(times, run, None, [], chosen)
    assert [ln.get_linestyle() for ax in fig.axes for ln in ax.get_lines()] == ["-"] * 3
    # the plotted values are the state's angles in degrees
    line = fig.axes[1].get_lines()[0]
    assert np.allclose(line.get_ydata(), np.degrees(run.states[:, 9]))


def test_angles_are_unwrapped_and_aligned():
    a = np.radians([170.0, 179.0, -178.0, -170.0])
    assert np.allclose(plots.unwrapped_deg(a), [170, 179, 182, 190])
    assert np.allclose(plots.unwrapped_deg(a + 2 * np.pi), [170, 179, 182, 190])
    assert np.allclose(plots._near(np.array([-190.0, -181.0]), np.array([170.0, 179.0])),
                       [170, 179])


@pytest.mark.parametrize("args, words", [(["--joints", "l_wrist"], ["unknown joint 'l_wrist'"]),
                                         (["-o", "x.gif"], ["cannot write '.gif'"])])
def test_plot_bad_requests(args, words, sessions, tmp_path):
    os.chdir(tmp_path)
    result = invoke("plot", sessions["tracked"], "-o", "angles.png", *args)
    assert result.exit_code == 2 and "Traceback" not in result.stderr
    for w in words:
        assert w in result.stderr
    assert list(tmp_path.iterdir()) == []


# -- report --------------------------------------------------------------------------------
class _Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.srcs, self.links, self.text = [], [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if "src" in a:
            self.srcs.append(a["src"])
        if "href" in a:
            self.links.append(a["href"])

    def handle_data(self, data):
        self.text.append(data)


def parse(page: str) -> _Page:
    p = _Page()
    p.feed(page)
    p.close()
    return p


def embedded_images(p: _Page) -> list[np.ndarray]:
    out = []
    for src in p.srcs:
        m = re.fullmatch(r"data:image/(png|jpeg);base64,([A-Za-z0-9+/=]+)", src)
        assert m, src[:60]
        data = base64.b64decode(m.group(2), validate=True)
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.size > 0
        out.append(img)
    return out


def test_report_is_one_self_contained_page(sessions, tmp_path):
    out = tmp_path / "report.html"
    ok("report", sessions["tracked"], "-o", out, "--quiet", "--compare", sessions["no_accel"],
       stdout_empty=True)
    page = out.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    p = parse(page)
    assert p.tags[:3] == ["html", "head", "meta"] and "title" in p.tags
    assert p.links == []  # no stylesheet, script or link to fetch
    assert "<script" not in page and "http://" not in page and "https://" not in page
    imgs = embedded_images(p)
    # error over time, joint angles, confidence, then the eight overlay frames, cropped to
    # where the subject moves and 400 px tall
    assert len(imgs) == 3 + 8
    assert len({i.shape for i in imgs[3:]}) == 1 and imgs[3].shape[0] == report.STRIP_HEIGHT
    text = " ".join(" ".join(p.text).split())
    for run in ("tracked", "no_accel"):
        mpjpe = json.loads(ok("evaluate", sessions[run], "--json").stdout)["mpjpe_mm"]
        assert f"{mpjpe:.1f}" in text
    for words in ("simulate", "particles per part", "60",
                  "MPJPE (mm)", "l_wrist", "Overlay frames", "frame 30, t = 3.00 s"):
        assert words in text, words
    for run in ("tracked", "no_accel"):  # each run's refined frames, as track stored them
        refined = json.loads(ok("info", sessions[run], "--json").stdout)
        assert f"frames refined {refined['tracking_refined_frames']} of " \
               f"{refined['tracking_frames']}" in text


def test_report_without_ground_truth_to_stdout(sessions, tmp_path):
    import h5py

    path = tmp_path / "no_truth.h5"
    shutil.copy(sessions["tracked"], path)
    with h5py.File(path, "r+") as f:
        del f["ground_truth"]
    page = ok("report", path, "-o", "-", "--quiet", "--frames", 3).stdout
    p = parse(page)
    assert len(embedded_images(p)) == 2 + 3  # no error plot
    assert "no ground truth" in " ".join(p.text)
    assert "degrees; solid: tracked" in page  # the angles' caption: only what is drawn
    assert "dashed: ground truth" not in page and "dotted: compared run" not in page
    assert list(tmp_path.iterdir()) == [path]


def test_report_strip_frames_are_spread_over_the_session():
    assert report.strip_indices(22, 8) == [0, 3, 6, 9, 12, 15, 18, 21]
    assert report.strip_indices(3, 8) == [0, 1, 2]
    assert report.strip_indices(5, 0) == []


def test_report_shows_in_a_headless_browser(sessions, tmp_path):
    browser = next((shutil.which(b) for b in ("chromium", "chromium-browser",
                                               "google-chrome") if shutil.which(b)), None)
    if browser is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; "
                    "`make test-browser` does it)")
    out = tmp_path / "report.html"
    ok("report", sessions["tracked"], "-o", out, "--quiet", "--frames", 4)
    shot = tmp_path / "shot.png"
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                    "--hide-scrollbars", "--window-size=1200,3000", f"--screenshot={shot}",
                    out.as_uri()], capture_output=True, timeout=120, check=True)
    img = _png(shot.read_bytes())
    assert img.shape[:2] == (3000, 1200)
    # the plots' lines and the overlay frames are there, not a page of text alone
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 2000
    dom = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                          "--dump-dom", out.as_uri()], capture_output=True, timeout=120,
                         check=True, text=True).stdout
    assert dom.count("<img") == 3 + 4


# -- the pieces ----------------------------------------------------------------------------
def test_capsule_outline_is_the_hull_of_its_quad_and_discs():
    poly = draw.primitive_outline(np.array([10.0, 10.0]), np.array([40.0, 10.0]), 5.0, 5.0,
                                  True)
    area = cv2.contourArea(poly.astype(np.float32))
    assert area == pytest.approx(30 * 10 + np.pi * 25, rel=0.01)
    quad = draw.primitive_outline(np.array([0.0, 0.0]), np.array([0.0, 20.0]), 4.0, 2.0,
                                  False)
    assert cv2.contourArea(quad.astype(np.float32)) == pytest.approx(20 * (8 + 4) / 2)
    assert np.max(np.linalg.norm(np.diff(np.vstack([poly, poly[:1]]), axis=0), axis=1)) <= 2.0


def test_ideal_to_real_matches_the_distorting_projection(sessions):
    with Session.open(sessions["tracked"]) as s:
        cam = s.camera
        pts = s.tracking["joints"].reshape(-1, 3)
    from taichitrack.body.camera import Camera

    bent = Camera(cam.width, cam.height, cam.K, [-0.2, 0.05, 0.001, -0.002, 0.0], cam.R, cam.t)
    for c in (cam, bent):
        assert np.allclose(c.ideal_to_real(c.project(pts, distort=False)), c.project(pts),
                           atol=1e-9)


def test_output_kinds():
    assert sinks.output_kind("a.mp4") == "mp4" and sinks.output_kind("A.AVI") == "avi"
    assert sinks.output_kind("a.webm") == "webm"
    assert sinks.output_kind("frames") == sinks.output_kind("frames.d/") == "png"
    with pytest.raises(ValueError, match="cannot write '.mov'"):
        sinks.output_kind("x.mov")
    assert panels.auto_scale(240) == 2 and panels.auto_scale(480) == 1
    assert panels.auto_scale(200) == 3


def test_subject_box_holds_every_joint_and_stays_in_the_image(sessions):
    with Session.open(sessions["tracked"]) as s:
        cam, joints = s.camera, s.tracking["joints"]
    x0, y0, w, h = draw.subject_box(cam, joints)
    uv = cam.project(joints).reshape(-1, 2)
    assert 0 <= x0 and 0 <= y0 and x0 + w <= W and y0 + h <= H
    assert (uv[:, 0] >= x0).all() and (uv[:, 0] <= x0 + w).all()
    assert (uv[:, 1] >= y0).all() and (uv[:, 1] <= y0 + h).all()
    assert w >= 0.75 * h - 2 and h < H  # the subject, not the whole frame
    assert draw.subject_box(cam, joints[:0]) == (0, 0, W, H)


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_outlines_cover_the_body_through_a_strong_lens(sessions, scale):
    """The drawn model silhouette is where the simulator renders the body, through a lens
    with strong barrel distortion (the outlines are mapped through the distortion)."""
    from taichitrack.simulate.render import Renderer

    with Session.open(sessions["tracked"]) as s:
        cam, gt = s.camera, s.ground_truth
    bent = Camera(cam.width, cam.height, cam.K, [-0.35, 0.12, 0.0, 0.0, 0.0], cam.R, cam.t)
    model = BodyModel(gt["subject"])
    truth = Renderer(model, bent)

    def iou(drawer, state):
        mask = drawer.model_mask(state)
        if scale != 1:
            mask = cv2.resize(mask, (W, H), interpolation=cv2.INTER_AREA)
        a, b = mask >= 128, truth.model_mask(state, include_extras=True) > 0
        return (a & b).sum() / (a | b).sum()

    lens = draw.PoseDrawer(model, bent, scale)
    pinhole = draw.PoseDrawer(model, Camera(cam.width, cam.height, cam.K, np.zeros(5), cam.R,
                                            cam.t), scale)
    # in the reference pose each limb's outline lies nearest to a joint of its own side
    uv = lens.joints_px(gt["joints"][0])
    sides = np.array([j[:2] for j in JOINTS])
    limb_outlines = [(side, poly) for side, poly in lens.outlines(gt["state"][0])
                     if side != "centre"]
    assert len(limb_outlines) == 12
    for side, poly in limb_outlines:
        nearest = sides[np.argmin(np.linalg.norm(uv - poly.mean(axis=0), axis=1))]
        assert nearest == side[0] + "_", (side, nearest)
    for i in (0, 15, 30):
        state = gt["state"][i].copy()
        state[1] += 0.9  # to the image's side, where the lens bends most
        assert iou(lens, state) > 0.88
        assert iou(pinhole, state) < iou(lens, state) - 0.1


def test_confidence_bars_show_each_parts_confidence(sessions):
    with Session.open(sessions["tracked"]) as s:
        run = tracked_run(s)
        cam = s.camera
        _, t, frame = next(s.iter_video_frames(12, 13))
    for conf in (np.linspace(0.0, 1.0, 9), np.linspace(1.0, 0.0, 9)):
        run.confidence[12] = conf
        comp = panels.FrameComposer(cam, [(run, draw.TRACKED)], "overlay", 2.0)
        img = comp.compose(12, t, frame)
        for k, x, base, bw, bh in panels.bar_layout(img.shape[0]):
            colour = (draw.TRACKED.left if PARTS[k].startswith("left_") else
                      draw.TRACKED.right if PARTS[k].startswith("right_") else
                      draw.TRACKED.centre)
            column = img[base - bh:base + 1, x + bw // 2]
            filled = int(np.all(column == colour, axis=1).sum())
            assert abs(filled - conf[k] * bh) <= 1.5, (k, conf[k], filled)


def test_render_shows_untracked_frames_too(sessions, tmp_path):
    part = tmp_path / "part.h5"
    shutil.copy(sessions["raw"], part)
    ok("track", part, "--particles", 30, "--max-frames", 10, "--quiet")
    out = tmp_path / "frames"
    result = ok("render", part, "-o", out, "--scale", 1, "--draw", "wireframe")
    assert "rendered 31 frames (320x240; the last 21 are not tracked)" in result.stderr
    assert len(list(out.iterdir())) == FRAMES
    cams = camera_frames(part)
    for i in (9, 10, 30):
        img = cv2.imread(str(out / f"frame_{i:05d}.png")).astype(int)
        changed = np.abs(img - cams[i]).sum(2) > 0
        changed[:30] = False  # the caption
        changed[-40:, :80] = False  # the bars
        assert changed.any() == (i < 10)


def test_mp4_frames_get_even_sides(sessions, tmp_path):
    out = tmp_path / "odd.mp4"
    result = ok("render", sessions["tracked"], "-o", out, "--scale", 1.01, "--max-frames", 3)
    assert "(324x243 " not in result.stderr and "(324x242" in result.stderr
    frames = read_video(out)
    assert len(frames) == 3 and frames[0].shape == (242, 324, 3)
    error_line(invoke("render", sessions["tracked"], "-o", out, "--scale", 8, "--layout",
                      "fig6", "--quiet"), "too large for MP4", code=3)
    assert len(read_video(out)) == 3


@pytest.mark.parametrize("command, out, words", [
    ("render", "-", "cannot go to stdout"), ("render", ".mp4", "give the video a name"),
    ("render", "", "an empty path"), ("plot", "out/", "is a folder"),
    ("plot", ".png", "no name before its suffix"), ("report", "", "is a folder"),
    ("report", "page.txt", "cannot write '.txt' files")])
def test_odd_output_paths_are_refused(command, out, words, sessions, tmp_path):
    os.chdir(tmp_path)
    result = invoke(command, sessions["tracked"], "-o", out, "--quiet" if command != "plot"
                    else "--no-truth")
    assert result.exit_code == 2 and "Traceback" not in result.stderr
    assert words in result.stderr, result.stderr
    assert list(tmp_path.iterdir()) == []


def test_sigterm_interrupts_like_ctrl_c():
    import signal

    from taichitrack.cli._common import _signals_interrupt

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), _signals_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):  # the handler runs between bytecodes
            pass
    assert signal.getsignal(signal.SIGTERM) is before


def test_report_compares_runs_over_their_common_frames(sessions, tmp_path):
    part = tmp_path / "part.h5"
    shutil.copy(sessions["raw"], part)
    ok("track", part, "--particles", 30, "--max-frames", 12, "--quiet")
    page = ok("report", sessions["tracked"], "-o", "-", "--quiet", "--frames", 2,
              "--compare", part).stdout
    text = " ".join(" ".join(parse(page).text).split())
    assert "frames compared 12 12" in text
