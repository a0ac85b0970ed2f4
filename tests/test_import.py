"""``simulate --loose`` and ``import``, end to end through the command line.

A 4 s hands-on-hips session is simulated once as loose files (with three serial frames
damaged as on a noisy line) and, from the same simulation, as a session file; the loose
files are imported. The imported session must hold what was recorded (video at i / fps,
every intact accelerometer frame in order, the receiver's counters) and track as well as
the simulated one. Bad input must give one line naming the file, a non-zero exit code and
no session file (nor a temporary ``.name.*.tmp``) left behind.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from clitools import error_line, invoke, ok

from taichitrack.body.camera import Camera
from taichitrack.capture import importer
from taichitrack.capture.protocol import encode_frame, unwrap_counter
from taichitrack.evaluate import evaluate
from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.session import Session
from taichitrack.simulate.loose import LOOSE_FILES

ROOT = Path(__file__).resolve().parents[1]
SECONDS, FPS, N_FRAMES = 4, 10.0, 41
LINE_ERRORS = 3
PARTICLES = 150
TRACK_SEEDS = (0, 1, 2, 3)
#: The imported session's mean MPJPE over TRACK_SEEDS may exceed the simulated one's by
#: this much, mm. Measured (150 particles, four simulation seeds, eight tracker seeds
#: each): a single run's MPJPE scatters by 2-5 mm (sd) from seed to seed, so a mean of
#: four has a standard error of about 1.5 mm and the difference of two such means about
#: 2 mm; the mean differences seen were -3.3 .. +2.9 mm (the imported video is compressed
#: twice, three accelerometer frames are dropped, the sample times carry the box's
#: jitter). 7 mm is three and a half standard errors: an honest import passes, a broken
#: one (video shifted or timed wrongly, accelerometers misplaced) does not: --fps 12 on
#: this session measured +10 mm. Alignment itself is checked exactly by the timestamp tests.
MPJPE_MARGIN_MM = 7.0


def nothing_left(out: Path) -> None:
    """No session at ``out`` and no temporary sibling of it."""
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.*")), list(out.parent.iterdir())


def import_args(loose: Path, out: Path, **changes):
    """The import command line for the loose folder; changes replace (None drops) options."""
    opts = {"--video": loose / "video.avi", "--serial-log": loose / "serial.log",
            "--camera-calib": loose / "camera.yaml", "--subject": loose / "subject.toml",
            "--background": loose / "background.avi",
            "--ground-truth": loose / "ground_truth.npz"}
    opts.update({"--" + k.replace("_", "-"): v for k, v in changes.items()})
    args = ["import"]
    for k, v in opts.items():
        if v is not None:
            args += [k, v]
    return [*args, "-o", out, "--quiet"]


# -- one simulation, loose and as a session; its import -------------------------------------
@pytest.fixture(scope="module")
def made(tmp_path_factory):
    root = tmp_path_factory.mktemp("import")
    loose, sim, imp = root / "loose", root / "simulated.h5", root / "imported.h5"
    ok("simulate", "--motion", "hands-on-hips", "--seconds", SECONDS, "--seed", 1,
       "--loose", loose, "-o", sim, "--line-errors", LINE_ERRORS, "--quiet")
    result = ok(*import_args(loose, imp))
    assert result.stdout == ""
    return {"loose": loose, "simulated": sim, "imported": imp}


def test_the_loose_folder_holds_the_files_a_recorder_would_leave(made):
    loose = made["loose"]
    assert sorted(p.name for p in loose.iterdir()) == sorted(LOOSE_FILES)
    with Session.open(made["simulated"]) as s:
        cam, toml = s.camera, s.subject.to_toml()
    assert Camera.load(loose / "camera.yaml").to_dict().keys() == cam.to_dict().keys()
    np.testing.assert_allclose(Camera.load(loose / "camera.yaml").K, cam.K)
    assert (loose / "subject.toml").read_text() == toml
    cap = cv2.VideoCapture(str(loose / "video.avi"))  # OpenCV reads back what it wrote
    assert cap.get(cv2.CAP_PROP_FPS) == FPS
    n = 0
    while True:
        got, frame = cap.read()
        if not got:
            break
        assert frame.shape == (240, 320, 3)
        n += 1
    cap.release()
    assert n == N_FRAMES
    log = (loose / "serial.log").read_bytes()
    assert log[:2] != b"\xa5\x5a"  # garbage before the first frame, as on a real line
    readme = (loose / "README.txt").read_text()
    assert "taichitrack import --video video.avi" in readme
    assert "--accel-offset" not in readme  # the first frame was sampled at video frame 0


def test_the_video_is_timed_by_its_frame_rate(made):
    with Session.open(made["imported"]) as imp, Session.open(made["simulated"]) as sim:
        assert imp.info()["source"] == "import"
        assert imp.n_video_frames == N_FRAMES
        np.testing.assert_array_equal(imp.video_times, np.arange(N_FRAMES) / FPS)
        diffs = [np.abs(a.astype(np.int16) - b).mean()
                 for (_, _, a), (_, _, b) in zip(imp.iter_video_frames(),
                                                 sim.iter_video_frames())]
        assert max(diffs) < 3.0, diffs  # the same frames, compressed once more
        assert imp.n_background_frames == sim.n_background_frames == 20
        np.testing.assert_array_equal(imp.background_times, 0.0)  # unknown


def test_every_intact_accelerometer_frame_arrives_in_order(made):
    with Session.open(made["imported"]) as imp, Session.open(made["simulated"]) as sim:
        seq, sent_seq = imp.accel_seq, sim.accel_seq
        kept = np.isin(sent_seq, seq)
        assert int((~kept).sum()) == LINE_ERRORS  # the damaged frames, and only those
        np.testing.assert_array_equal(seq, sent_seq[kept])
        np.testing.assert_array_equal(imp.accel_t_us, sim.accel_t_us[kept])
        np.testing.assert_array_equal(imp.accel_counts, sim.accel_counts[kept])
        meta = imp.accel_meta
        gaps = int((np.diff(unwrap_counter(sent_seq, 2**16)) - 1).sum())  # lost in the box
        assert meta["lost_frames"] == gaps + LINE_ERRORS
        assert meta["crc_failures"] >= LINE_ERRORS
        assert meta["bytes_dropped"] > 0
        assert meta["clock_drift"] == 0.0
        # the first frame at video frame 0; the map stored as the format defines it
        t = imp.accel_t_s
        assert t[0] == 0.0
        d = unwrap_counter(imp.accel_t_us, 2**32) * 1e-6
        np.testing.assert_allclose(meta["clock_offset_s"] + d, t, rtol=0, atol=1e-9)
        # against the true sample times: the stamps' jitter (+-1 ms, twice) and the
        # ignored drift (<= 100 ppm over 4 s)
        assert np.abs(t - sim.accel_t_s[kept]).max() <= 2e-3 + 4.1 * 100e-6 + 1e-6


def test_accel_offset_moves_the_accelerometer_times_later(made, tmp_path):
    out = tmp_path / "late.h5"
    ok(*import_args(made["loose"], out, accel_offset="0.25"))
    with Session.open(out) as late, Session.open(made["imported"]) as imp:
        np.testing.assert_allclose(late.accel_t_s, imp.accel_t_s + 0.25, rtol=0, atol=1e-9)
        assert late.accel_t_s[0] == pytest.approx(0.25)
        np.testing.assert_array_equal(late.video_times, imp.video_times)


def test_the_ground_truth_comes_along(made):
    with Session.open(made["imported"]) as imp, Session.open(made["simulated"]) as sim:
        a, b = imp.ground_truth, sim.ground_truth
    np.testing.assert_array_equal(a["state"], b["state"])
    np.testing.assert_array_equal(a["joints"], b["joints"])


def _mpjpe(path) -> list[float]:
    out = []
    for seed in TRACK_SEEDS:
        with Session.open(path) as s:
            res = track_session(s, TrackSettings(particles=PARTICLES, seed=seed),
                                progress=False)
            gt = s.ground_truth
        out.append(evaluate(res.joints, gt["joints"], res.states, gt["state"])["mpjpe_mm"])
    return out


def test_the_imported_session_tracks_as_well_as_the_simulated_one(made):
    sim, imp = _mpjpe(made["simulated"]), _mpjpe(made["imported"])
    print(f"MPJPE mm, {PARTICLES} particles, seeds {TRACK_SEEDS}: simulated "
          f"{np.round(sim, 1)} mean {np.mean(sim):.1f}; imported {np.round(imp, 1)} mean "
          f"{np.mean(imp):.1f}")
    assert np.mean(imp) <= np.mean(sim) + MPJPE_MARGIN_MM
    assert np.mean(imp) < 40.0  # the README's bound for the built-in motions


def test_track_and_evaluate_work_on_the_imported_session(made, tmp_path):
    path = tmp_path / "imported.h5"
    shutil.copy(made["imported"], path)
    ok("track", path, "--particles", 100, "--max-frames", 10, "--quiet")
    assert '"mpjpe_mm"' in ok("evaluate", path, "--json").stdout


# -- refusals -------------------------------------------------------------------------------
def test_a_camera_file_without_a_required_node(made, tmp_path):
    cam = tmp_path / "camera.yaml"
    fs = cv2.FileStorage(str(cam), cv2.FILE_STORAGE_WRITE)
    c = Camera.load(made["loose"] / "camera.yaml")
    for name, v in c.to_dict().items():
        if name != "rotation":
            fs.write(name, v)
    fs.release()
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, camera_calib=cam)), cam, "rotation",
               code=2)
    nothing_left(out)


def test_a_camera_file_that_does_not_parse(made, tmp_path):
    cam = tmp_path / "camera.yaml"
    cam.write_text("%YAML:1.0\ncamera_matrix: [1, 2\n")
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, camera_calib=cam)), cam,
               "FileStorage", code=2)
    nothing_left(out)


def test_a_cut_video_gives_clean_lines_even_where_opencv_prints_itself(made, tmp_path):
    """OpenCV and FFmpeg print to file descriptor 2 themselves (``[mjpeg @ ...] overread``),
    which only a real process shows: stderr must still hold taichitrack's lines only."""
    video = tmp_path / "cut.avi"
    video.write_bytes((made["loose"] / "video.avi").read_bytes()[:5000])  # one frame and a bit

    def run(out, **changes):
        args = [str(a) for a in import_args(made["loose"], out, video=video, **changes)]
        done = subprocess.run([sys.executable, "-m", "taichitrack.cli", *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=120)
        assert done.stdout == ""
        return done.returncode, [line for line in done.stderr.splitlines() if line.strip()]

    code, lines = run(tmp_path / "bad.h5")  # the ground truth has 41 rows
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("taichitrack: error: ") and "1 frames" in lines[0], lines
    nothing_left(tmp_path / "bad.h5")
    code, lines = run(tmp_path / "cut.h5", ground_truth=None)
    assert code == 0, lines
    assert all(line.startswith("taichitrack: warning: ") for line in lines), lines
    assert any(f"{video}: read 1 frames of the {N_FRAMES}" in line for line in lines), lines


def test_a_subject_file_with_a_missing_measurement(made, tmp_path):
    text = (made["loose"] / "subject.toml").read_text()
    subj = tmp_path / "subject.toml"
    subj.write_text("\n".join(line for line in text.splitlines()
                              if not line.startswith("forearm_length")))
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, subject=subj)), subj, "forearm_length",
               code=2)
    nothing_left(out)


@pytest.mark.parametrize("what", ["video", "background"])
def test_a_file_that_is_not_a_video(made, tmp_path, what):
    bad = tmp_path / "notes.avi"
    bad.write_text("not a video\n")
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, **{what: bad})), bad, "OpenCV",
               code=2)
    nothing_left(out)


def test_a_missing_video(made, tmp_path):
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, video=tmp_path / "nope.avi")),
               "nope.avi", "not found", code=2)
    nothing_left(out)


def test_a_video_of_another_size_than_the_camera(made, tmp_path):
    c = Camera.load(made["loose"] / "camera.yaml")
    cam = tmp_path / "camera640.yaml"
    Camera(640, 480, c.K * [[2], [2], [1]], c.dist, c.R, c.t).save(cam)
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, camera_calib=cam)), "video.avi",
               "320x240", "640x480", code=2)
    nothing_left(out)


def test_a_video_without_a_frame_rate_needs_fps(made, tmp_path, monkeypatch):
    opened = importer.VideoFile.__init__

    def no_rate(self, *args, **kwargs):
        opened(self, *args, **kwargs)
        self.rate_hz = float("nan")  # as for a file whose header gives 0 or nothing

    monkeypatch.setattr(importer.VideoFile, "__init__", no_rate)
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out)), "video.avi", "--fps", code=2)
    nothing_left(out)
    ok(*import_args(made["loose"], out, fps=20))
    with Session.open(out) as s:
        np.testing.assert_array_equal(s.video_times, np.arange(N_FRAMES) / 20.0)
    error_line(invoke(*import_args(made["loose"], tmp_path / "b.h5", fps=0)), "--fps")


def test_a_serial_log_without_valid_frames(made, tmp_path):
    log = tmp_path / "serial.log"
    log.write_bytes(np.random.default_rng(0).integers(0, 256, 5000).astype(np.uint8)
                    .tobytes())
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, serial_log=log)), log,
               "no valid sensor frame", code=2)
    nothing_left(out)


def test_a_serial_log_whose_frames_do_not_carry_nine_sensors(made, tmp_path):
    log = tmp_path / "serial.log"
    log.write_bytes(b"".join(encode_frame(k, 33_333 * k, np.full((8, 3), 2048))
                             for k in range(30)))
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, serial_log=log)), log, "9 sensors",
               code=2)
    nothing_left(out)


@pytest.mark.parametrize("uptime_us", [1_000_000, 3_000_000_000])
def test_a_serial_log_in_which_the_box_restarted(made, tmp_path, uptime_us):
    """A restart steps the clock back; after 35.8 min of uptime (3e9 us) the step back reads
    as a forward wrap of t_us, and only the frame counter gives it away."""
    log = tmp_path / "serial.log"
    t_us = [uptime_us + 33_333 * k for k in range(10)] + [500_000 + 33_333 * k
                                                          for k in range(10)]
    log.write_bytes(b"".join(encode_frame(k, t, np.full((9, 3), 2048))
                             for k, t in enumerate(t_us)))
    out = tmp_path / "out.h5"
    error_line(invoke(*import_args(made["loose"], out, serial_log=log)), log, "restart",
               "frame 10", code=2)
    nothing_left(out)


def test_ground_truth_of_another_length(made, tmp_path):
    with np.load(made["loose"] / "ground_truth.npz") as z:
        d = {k: z[k] for k in z.files}
    gt = tmp_path / "gt.npz"
    np.savez(gt, **{k: (v[:-1] if k in ("state", "joints", "t_s") else v)
                    for k, v in d.items()})
    out = tmp_path / "out.h5"
    # found only once the whole video is read: the begun session must go again
    error_line(invoke(*import_args(made["loose"], out, ground_truth=gt)), gt, "40 rows",
               code=2)
    nothing_left(out)


def test_ground_truth_that_is_not_an_npz_archive(made, tmp_path):
    gt = tmp_path / "gt.txt"
    gt.write_text("frame,x,y,z\n0,1,2,3\n")  # numpy would try it as a pickle
    out = tmp_path / "out.h5"
    line = error_line(invoke(*import_args(made["loose"], out, ground_truth=gt)), gt, code=2)
    assert line.endswith("not a ground-truth .npz file (a NumPy .npz archive, as simulate "
                         "--loose writes)")
    nothing_left(out)


def test_an_existing_output_is_never_overwritten(made, tmp_path):
    out = tmp_path / "out.h5"
    out.write_bytes(b"precious")
    error_line(invoke(*import_args(made["loose"], out)), out, "refusing to overwrite",
               code=3)
    assert out.read_bytes() == b"precious"
    assert not list(tmp_path.glob(".out.h5.*"))


def test_simulate_loose_never_writes_into_a_folder_holding_its_files(made, tmp_path):
    loose = tmp_path / "loose"
    loose.mkdir()
    (loose / "serial.log").write_bytes(b"recorded")
    error_line(invoke("simulate", "--motion", "hands-on-hips", "--seconds", 2, "--loose",
                      loose, "--quiet"), "serial.log", "refusing to overwrite", code=3)
    assert [p.name for p in loose.iterdir()] == ["serial.log"]
    assert (loose / "serial.log").read_bytes() == b"recorded"


def test_simulate_needs_an_output(tmp_path):
    for args in ([], ["--line-errors", 2, "-o", tmp_path / "s.h5"]):
        result = invoke("simulate", "--motion", "hands-on-hips", *args)
        assert result.exit_code == 2 and "Error:" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
    assert not list(tmp_path.iterdir())
