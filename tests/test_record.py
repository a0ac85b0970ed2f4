"""``record`` and ``repair`` end to end, with no hardware: a pseudo-terminal with a simulated
sensor box (tests/fakebox.py) stands in for the serial port, a video file for the camera."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from fakebox import FakeBox

from taichitrack.capture import journal as J
from taichitrack.capture.replay import replay
from taichitrack.capture.stream import ClockMap, decode_stream, fit_clock
from taichitrack.cli import main
from taichitrack.errors import InputError
from taichitrack.session import Session
from taichitrack.simulate.session import default_camera

ROOT = Path(__file__).resolve().parents[1]
SUBJECT = ROOT / "configs" / "subject.example.toml"
BITS = 10


def _frame(i: int) -> np.ndarray:
    """A 320x240 frame whose index i shows as 10 black or white bands (survives MJPG)."""
    img = np.full((240, 320, 3), 90, np.uint8)
    for b in range(BITS):
        img[20:220, 16 + 29 * b:40 + 29 * b] = 255 if (i >> b) & 1 else 0
    return img


def _index(img: np.ndarray) -> int:
    return sum(1 << b for b in range(BITS) if img[40:200, 20 + 29 * b:36 + 29 * b].mean() > 128)


def _video(path: Path, n: int, fps: float = 10.0) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (320, 240))
    for i in range(n):
        w.write(_frame(i))
    w.release()
    return path


@pytest.fixture()
def setup(tmp_path):
    cam = tmp_path / "camera.yaml"
    default_camera().save(cam)
    return tmp_path, cam


def _args(out, video, port, cam, *extra):
    return ["record", "-o", str(out), "--camera", str(video), "--serial", port,
            "--camera-calib", str(cam), "--subject", str(SUBJECT), "--background-seconds", "1",
            "--countdown-seconds", "0", "--reference-seconds", "1", "--quiet", *extra]


def _sent_between(box, seqs):
    """The box's intact frames from the first to the last seq recorded (in order)."""
    sent = [s[0] for s in box.sent]
    i0, i1 = sent.index(int(seqs[0])), sent.index(int(seqs[-1]))
    return box.sent[i0:i1 + 1]


def test_record_checks_the_framing_of_what_it_wrote(setup, monkeypatch):
    """The session written is checked for the subject's framing (cli/_framing.py) while it
    can still be recorded again."""
    import taichitrack.cli.capture as cli_capture

    checked = []
    monkeypatch.setattr(cli_capture, "check_recorded", checked.append)
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 30)
    out = tmp / "s.h5"
    with FakeBox() as box:
        r = CliRunner().invoke(main, _args(out, video, box.port, cam))
    assert r.exit_code == 0, r.output
    assert checked == [str(out)] and out.is_file()


def test_record_keeps_every_intact_frame_in_order(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 50)
    out = tmp / "s.h5"
    calib = ROOT / "configs" / "accel.example.toml"
    with FakeBox(flip_every=23, garbage_every=31, lose_every=41) as box:
        r = CliRunner().invoke(main, _args(out, video, box.port, cam, "--accel-calib",
                                           str(calib)))
    assert r.exit_code == 0, r.output
    assert "the video file ended" in r.output
    assert not J.journal_path(out).exists()
    with Session.open(out) as s:
        assert s.source == "record"
        bg = [_index(img) for img in s.background_frames()]
        vid = [(i, t, _index(img)) for i, t, img in s.iter_video_frames()]
        seq, t_us, counts, t_s = s.accel_seq, s.accel_t_us, s.accel_counts, s.accel_t_s
        meta = s.accel_meta
        offset, counts_per_g = s.accel_calibration
    from taichitrack.capture.accel_calibration import load_accel_calibration

    cal = load_accel_calibration(calib)  # stored as given
    assert np.array_equal(offset, cal.offset) and np.array_equal(counts_per_g, cal.counts_per_g)
    # background: the file's first second; video: the rest, in order, none twice
    assert 8 <= len(bg) <= 11 and bg == sorted(bg) and bg[0] <= 1
    idx = [k for _, _, k in vid]
    assert idx == sorted(set(idx)) and idx[0] >= bg[-1] + 1 and idx[-1] >= 48
    assert len(idx) >= 50 - len(bg) - 2
    t = np.array([t for _, t, _ in vid])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0.05) and np.all(np.diff(t) < 0.2)
    # accelerometer: every intact frame the box sent while recording, in order
    span = _sent_between(box, seq)
    assert [f[0] for f in span] == seq.tolist()
    assert [f[1] for f in span] == t_us.tolist()
    assert np.array_equal(np.stack([f[2] for f in span]), counts)
    assert meta["crc_failures"] >= 1 and meta["lost_frames"] >= 1
    # seq and t_us wrapped during the recording and the clock map followed them
    assert seq.min() < 100 < 65400 < seq.max()
    sent_t = np.array([f[3] for f in span])
    lag = sent_t - t_s  # host time of sending minus the session time: a constant
    assert np.ptp(lag) < 0.05 and np.all(np.diff(t_s) > 0)
    # nothing cut at either end: the first frame kept is the first the port could see
    # (frames written before the recorder opened the port are dropped by the tty); the last
    # was sent no earlier than the video's end
    first = [f[0] for f in box.sent].index(int(seq[0]))
    assert first <= 3 or box.sent[first][3] - box.sent[0][3] < 1.5
    assert sent_t[-1] - lag.mean() >= t[-1] - 0.1
    # one clock: accelerometer frames lie within the video's span
    assert t_s[-1] > t[-1] - 0.5 and abs(meta["clock_drift"]) < 1e-3
    # the stored map reproduces t_s from the raw device clock (docs/session-format.md)
    from taichitrack.capture.protocol import unwrap_counter

    mapped = meta["clock_offset_s"] + (1 + meta["clock_drift"]) * unwrap_counter(
        t_us, 2**32) * 1e-6
    assert np.allclose(mapped, t_s, atol=1e-6)


def test_record_survives_sigkill_and_repair_recovers(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 150)
    out = tmp / "killed.h5"
    with FakeBox() as box:
        p = _spawn(_args(out, video, box.port, cam), stdin=subprocess.DEVNULL)
        _wait_for(p, "3/3 Perform")
        time.sleep(3.0)
        t_kill = time.monotonic()
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    assert not out.exists() and J.journal_path(out).exists()
    r = CliRunner().invoke(main, ["info", str(out)])
    assert r.exit_code == 2 and "taichitrack repair" in r.output
    r = CliRunner().invoke(main, ["repair", str(out)])
    assert r.exit_code == 0, r.output
    assert "recovered" in r.output and not J.journal_path(out).exists()
    with Session.open(out) as s:
        seq, t_s, t_video = s.accel_seq, s.accel_t_s, s.video_times
        n_video = s.n_video_frames
    sent_times = {f[0]: f[3] for f in box.sent}
    # at most the last second is lost: the last frame kept was sent less than 1 s before
    assert t_kill - sent_times[int(seq[-1])] < 1.0
    assert n_video >= 30 and t_video[-1] > t_s[-1] - 0.5
    span = _sent_between(box, seq)
    assert [f[0] for f in span] == seq.tolist()


def _spawn(args, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "taichitrack.cli", *args],
                            stderr=subprocess.PIPE, env=env, text=True, **kw)


def _wait_for(p, text):
    line = ""
    while text not in line:
        line = p.stderr.readline()
        assert line, f"record ended before printing {text!r}"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_ends_the_performance_and_keeps_it(setup, sig):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 150)
    out = tmp / "s.h5"
    with FakeBox() as box:
        p = _spawn(_args(out, video, box.port, cam), stdin=subprocess.DEVNULL)
        _wait_for(p, "3/3 Perform")
        time.sleep(1.5)
        p.send_signal(sig)
        err = p.stderr.read()
        assert p.wait(20) == 0, err
    assert "stopped by" in err and not J.journal_path(out).exists(), err
    with Session.open(out) as s:
        assert s.n_video_frames >= 20 and s.n_accel_frames >= 60, (s.info(), err)


def test_ctrl_c_before_the_performance_keeps_nothing(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 150)
    out = tmp / "s.h5"
    with FakeBox() as box:
        args = _args(out, video, box.port, cam)
        args[args.index("--background-seconds") + 1] = "30"
        p = _spawn(args, stdin=subprocess.DEVNULL)
        _wait_for(p, "1/3")
        p.send_signal(signal.SIGINT)
        err = p.stderr.read()
        assert p.wait(20) == 130, err
    assert "before the performance began; nothing was written" in err, err
    assert not out.exists() and not J.journal_path(out).exists()


def test_attended_waits_for_enter_then_counts_down(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 150)
    out = tmp / "s.h5"
    master, slave = os.openpty()
    with FakeBox() as box:
        p = _spawn(_args(out, video, box.port, cam, "--countdown-seconds", "0.5",
                         "--duration", "1"), stdin=slave)
        _wait_for(p, "press Enter")
        t0 = time.monotonic()
        time.sleep(1.0)
        os.write(master, b"\n")
        _wait_for(p, "Recording starts in 0.5 s")
        assert time.monotonic() - t0 >= 1.0  # nothing moved on before Enter
        err = p.stderr.read()
        assert p.wait(20) == 0, err
    os.close(master)
    os.close(slave)
    with Session.open(out) as s:
        # background: one second after Enter; the video: the reference hold and 1 s more
        assert 8 <= s.n_background_frames <= 12
        assert 18 <= s.n_video_frames <= 23
        first = _index(next(s.iter_video_frames())[2])
        assert first >= 24  # 1 s waiting + 1 s background + 0.5 s countdown at 10 fps


def test_a_restart_of_the_box_keeps_the_times_increasing(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 60)
    out = tmp / "s.h5"
    with FakeBox(restart_after_s=3.0) as box:
        r = CliRunner().invoke(main, _args(out, video, box.port, cam))
    assert r.exit_code == 0, r.output
    assert "the sensor box restarted 1 time" in r.output
    with Session.open(out) as s:
        seq, t_s, s_t_us = s.accel_seq, s.accel_t_s, s.accel_t_us
    assert np.all(np.diff(t_s) > 0)
    k = int(np.flatnonzero(np.diff(seq.astype(np.int64)) % 2**16 > 100)[0]) + 1
    assert seq[k] <= 2 and s_t_us[k] < 200_000  # the box started again at 0
    sent = {(f[0], f[1]): f[3] for f in box.sent}
    lag = np.array([sent[(int(q), int(u))] for q, u in zip(seq, s_t_us)]) - t_s
    # frames on both sides of the restart keep one relation to the host's clock
    assert np.ptp(lag) < 0.05


def test_repair_refuses_a_journal_that_is_being_recorded(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 150)
    out = tmp / "live.h5"
    with FakeBox() as box:
        p = _spawn(_args(out, video, box.port, cam), stdin=subprocess.DEVNULL)
        _wait_for(p, "3/3 Perform")
        r = CliRunner().invoke(main, ["repair", str(out)])
        assert r.exit_code == 2 and "being recorded right now" in r.output, r.output
        assert J.journal_path(out).exists()
        p.send_signal(signal.SIGINT)
        err = p.stderr.read()
        assert p.wait(20) == 0, err
    with Session.open(out) as s:
        assert s.n_video_frames >= 10


def test_pulled_cable_ends_the_recording_cleanly(setup):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 100)
    out = tmp / "s.h5"
    with FakeBox(stop_after_s=4.0) as box:
        r = CliRunner().invoke(main, _args(out, video, box.port, cam))
    assert r.exit_code == 0, r.output
    assert "serial port failed" in r.output
    with Session.open(out) as s:
        assert s.n_video_frames >= 10 and s.n_accel_frames >= 60
        assert s.accel_seq[-1] == box.sent[-1][0]


def test_any_pyserial_url_works_socket(setup):
    import socket
    import threading

    from taichitrack.capture.protocol import encode_frame

    tmp, cam = setup
    video = _video(tmp / "cam.avi", 30)
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    done = threading.Event()

    def serve():  # a sensor box on the network: 30 frames a second until the end
        conn, _ = server.accept()
        k = 0
        with conn:
            while not done.is_set():
                try:
                    conn.sendall(encode_frame(k, 33333 * k, np.full((9, 3), 2048)))
                except OSError:  # the recorder closed the connection
                    return
                k += 1
                done.wait(1 / 30)

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    out = tmp / "s.h5"
    r = CliRunner().invoke(main, _args(out, video, f"socket://127.0.0.1:{port}", cam))
    done.set()
    t.join(2)
    server.close()
    assert r.exit_code == 0, r.output
    with Session.open(out) as s:
        seq = s.accel_seq
        assert len(seq) >= 60 and np.all(np.diff(seq.astype(int)) == 1)


class _LiveCamera:
    """A stand-in for cv2.VideoCapture of a live 30 fps camera that is unplugged after
    ``frames`` frames: from then on read() fails. Frame k is due 1/30 s after frame k - 1
    was (on a loaded machine it may come late, not sooner); ``delivered`` holds the host
    time each frame was handed out."""

    #: the last instance made (the test reads its delivery times)
    last = None

    def __init__(self, index, frames=45):
        self.k, self.frames, self.delivered = 0, frames, []
        _LiveCamera.last = self

    def isOpened(self):
        return True

    def set(self, prop, value):
        return True

    def get(self, prop):
        return 30.0

    def read(self):
        if self.k >= self.frames:
            time.sleep(0.01)
            return False, None
        if self.delivered:
            wait = self.delivered[-1] + 1 / 30 - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        self.delivered.append(time.monotonic())
        self.k += 1
        return True, _frame(self.k - 1)

    def release(self):
        pass


def test_a_live_camera_is_kept_at_fps_and_its_loss_ends_the_stream(monkeypatch):
    import queue
    import threading

    from taichitrack.capture import sources

    monkeypatch.setattr(sources.cv2, "VideoCapture", _LiveCamera)
    cam = sources.VideoSource("0", 320, 240, fps=10.0)
    q, stop = queue.Queue(), threading.Event()
    cam.start(q, stop)
    items = []
    while not items or items[-1][0] != "end":
        items.append(q.get(timeout=10))
    cam.join()
    frames = [(t, _index(cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)))
              for kind, t, b in items if kind == "frame"]
    delivered = np.array(_LiveCamera.last.delivered)
    assert delivered.size == 45
    # kept at 10 fps of the camera's 30 (period P = 0.1 s), whatever the machine's load:
    # not too many (the k-th kept frame after the first is stamped (k - 1/4) P after it or
    # later; the cap's schedule), not too few (a frame delivered P or more after the
    # last kept one's stamp is stamped later still, so it is kept: none such is dropped)
    P = 0.1
    times = np.array([t for t, _ in frames])
    ks = [k for _, k in frames]
    k = np.arange(times.size)
    assert ks[0] == 0 and ks == sorted(ks) and len(set(ks)) == len(ks)
    assert np.all(times - times[0] >= (k - 0.25) * P - 1e-6)
    for i, j in enumerate(ks):
        following = ks[i + 1] if i + 1 < len(ks) else delivered.size
        dropped = delivered[j + 1:following]
        assert np.all(dropped < times[i] + P), (i, j, following)
    # the camera went silent: the stream ends CAMERA_TIMEOUT_S after its last frame, not never
    kind, t_end, reason = items[-1]
    assert "no frame for 2 s" in reason
    assert sources.CAMERA_TIMEOUT_S <= t_end - delivered[-1] < sources.CAMERA_TIMEOUT_S + 1.0


@pytest.mark.parametrize("case", ["port", "camera", "not_a_video", "camera_file", "subject",
                                  "exists"])
def test_bad_input_gives_one_line_and_leaves_nothing(setup, case):
    tmp, cam = setup
    video = _video(tmp / "cam.avi", 5)
    out = tmp / "s.h5"
    port = "/dev/ttyDOESNOTEXIST"
    with FakeBox() as box:
        if case != "port":
            port = box.port
        args = _args(out, video, port, cam)
        if case == "camera":
            args[args.index("--camera") + 1] = "7"
        elif case == "not_a_video":
            text = tmp / "notes.txt"
            text.write_text("not a video\n")
            args[args.index("--camera") + 1] = str(text)
        elif case == "camera_file":
            bad = tmp / "bad.yaml"
            bad.write_text("%YAML:1.0\n---\nimage_width: 320\n")
            args[args.index("--camera-calib") + 1] = str(bad)
        elif case == "subject":
            text = SUBJECT.read_text().splitlines()
            bad = tmp / "bad.toml"
            bad.write_text("\n".join(x for x in text if not x.startswith("thigh_length")))
            args[args.index("--subject") + 1] = str(bad)
        elif case == "exists":
            out.write_bytes(b"precious")
        r = CliRunner().invoke(main, args)
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("taichitrack: error: "), r.output
    expected = {"port": (2, "/dev/ttyDOESNOTEXIST"), "camera": (2, "7: "),
                "not_a_video": (2, "notes.txt: not a video OpenCV can read"),
                "camera_file": (2, "bad.yaml"), "subject": (2, "thigh_length"),
                "exists": (3, "already exists")}[case]
    assert r.exit_code == expected[0] and expected[1] in lines[0]
    assert not J.journal_path(out).exists()
    if case == "exists":
        assert out.read_bytes() == b"precious"
    else:
        assert not out.exists()
    assert not list(tmp.glob(".*.tmp"))


# -- the journal ------------------------------------------------------------------------------
def _journal(tmp, frames=5, serial=b""):
    cam = default_camera()
    from taichitrack.body.subject import Subject

    header = {"format": "taichitrack-journal", "version": 1, "encoding": "jpeg",
              "camera": {k: getattr(v, "tolist", lambda v=v: v)()
                         for k, v in cam.to_dict().items()},
              "subject_toml": Subject.load(SUBJECT).to_toml()}
    path = tmp / "s.h5.journal"
    w = J.JournalWriter(path, header)
    for k in range(frames):
        ok, buf = cv2.imencode(".jpg", _frame(k))
        w.append(J.VIDEO, buf.tobytes(), 100.0 + 0.1 * k)
    if serial:
        w.append(J.SERIAL, serial, 100.0)
    w.close()
    return path


def test_a_torn_tail_or_a_damaged_record_costs_only_that_record(tmp_path):
    path = _journal(tmp_path, frames=6)
    data = path.read_bytes()
    with J.read_journal(path) as c:
        times = [t for t, _, _ in c.video]
    path.write_bytes(data[:-500])  # the last frame torn mid-write
    with J.read_journal(path) as c:
        assert len(c.video) == 5 and c.torn > 0 and c.skipped == 0
    corrupt = bytearray(data)
    corrupt[len(data) // 2] ^= 0xFF  # a flipped bit inside one frame's record
    path.write_bytes(bytes(corrupt))
    with J.read_journal(path) as c:
        kept, skipped = [t for t, _, _ in c.video], c.skipped
        assert c.torn == 0 and skipped > 0
    assert len(kept) == 5 and set(kept) < set(times) and kept[-1] == times[-1]
    r = CliRunner().invoke(main, ["repair", str(path)])
    assert r.exit_code == 0, r.output
    assert "5 video frames" in r.output and f"{skipped} bytes of damaged journal" in r.output


def test_journal_refuses_what_it_cannot_read(tmp_path):
    bad = tmp_path / "x.journal"
    bad.write_bytes(b"not a journal")
    with pytest.raises(InputError, match="not a taichitrack recording journal"):
        J.read_journal(bad)
    empty = _journal(tmp_path, frames=0)
    with pytest.raises(InputError, match="no video frames"):
        replay(empty, tmp_path / "s.h5")
    assert not (tmp_path / "s.h5").exists()
    with pytest.raises(Exception, match="already exists"):
        J.JournalWriter(empty, {})


def test_repair_cli_messages(tmp_path):
    r = CliRunner().invoke(main, ["repair", str(tmp_path / "none.h5")])
    assert r.exit_code == 2 and "no unfinished recording" in r.output
    path = _journal(tmp_path, frames=3)
    (tmp_path / "s.h5").write_bytes(b"x")
    r = CliRunner().invoke(main, ["repair", str(path)])
    assert r.exit_code == 3 and "already exists" in r.output and path.exists()


# -- the device clock ---------------------------------------------------------------------------
def test_fit_clock_finds_offset_and_drift_under_latency():
    rng = np.random.default_rng(1)
    d = np.arange(0, 120, 1 / 30)
    truth = ClockMap(offset_s=12.345, drift=60e-6)
    arrival = truth(d) + rng.exponential(0.004, d.size) + 0.0005
    fit = fit_clock(d, arrival)
    assert abs(fit.drift - truth.drift) < 5e-6
    assert np.all(fit(d) <= arrival + 1e-9)
    assert np.abs(fit(d) - truth(d)).max() < 0.002


def test_decode_stream_times_each_frame_by_the_chunk_that_completes_it():
    from taichitrack.capture.protocol import encode_frame

    raw = b"".join(encode_frame(k, 1000 * k, np.full((9, 3), 2048)) for k in range(4))
    chunks = [raw[:70], raw[70:200], raw[200:]]
    s = decode_stream(chunks, times=[1.0, 2.0, 3.0])
    assert s.seq.tolist() == [0, 1, 2, 3]
    assert s.arrival_s.tolist() == [1.0, 2.0, 2.0, 3.0]
    assert s.device_s.tolist() == pytest.approx([0, 1e-3, 2e-3, 3e-3])
