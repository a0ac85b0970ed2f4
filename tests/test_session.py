"""The HDF5 session file: writer, reader, validation, tracking results."""

from __future__ import annotations

import hashlib
import inspect
import os
import shutil
import signal
import time

import h5py
import numpy as np
import pytest

from taichitrack.body.camera import look_at_camera
from taichitrack.body.subject import Measurements, Subject
from taichitrack.errors import InputError, OutputError
from taichitrack.session import Session, SessionWriter, read_tracking, write_tracking
from taichitrack.session import format as fmt
from taichitrack.session.results import deferred_signals

W, H, N, K = 32, 24, 5, 12


def camera():
    return look_at_camera((3, 0, 1.1), (0, 0, 1), width=W, height=H)


def make_data(seed=0):
    rng = np.random.default_rng(seed)
    return {
        "frames": rng.integers(0, 256, (N, H, W, 3), dtype=np.uint8),
        "t": 0.5 + np.arange(N) / 30.0 + rng.uniform(0, 1e-3, N),
        "background": rng.integers(0, 256, (2, H, W, 3), dtype=np.uint8),
        "counts": rng.integers(0, 4096, (K, 9, 3)).astype(np.uint16),
        "t_us": (4_294_900_000 + np.arange(K) * 33_333).astype(np.uint32),  # wraps
        "seq": ((65530 + np.arange(K)) % 65536).astype(np.uint16),
        "t_s": np.arange(K) / 30.0 + 0.01,
        "offset": 2048 + rng.normal(0, 5, (9, 3)),
        "cpg": 682.67 + rng.normal(0, 3, (9, 3)),
        "state": rng.normal(size=(N, 38)),
        "joints": rng.normal(size=(N, 15, 3)),
    }


def write_session(path, data, encoding="png", ground_truth=True):
    true_subject = Subject(Measurements().scaled(thigh_length=1.05), name="truth")
    with SessionWriter(path, "simulate", camera(), Subject(), W, H, encoding=encoding) as w:
        for img, t in zip(data["frames"], data["t"], strict=True):
            w.add_video_frame(img, t)
        for img in data["background"]:
            w.add_background_frame(img)
        half = K // 2
        for sl in (slice(0, half), slice(half, K)):
            w.add_accel(data["counts"][sl], data["t_us"][sl], data["seq"][sl], data["t_s"][sl])
        w.set_accel_meta(data["offset"], data["cpg"], crc_failures=3, lost_frames=2,
                         bytes_dropped=70, clock_offset_s=0.25, clock_drift=4e-5)
        if ground_truth:
            w.set_ground_truth(data["state"], data["joints"], true_subject)
    return true_subject


@pytest.fixture
def data():
    return make_data()


@pytest.fixture
def session_path(tmp_path, data):
    path = tmp_path / "s.h5"
    write_session(path, data)
    return path


def recorded_digest(path) -> dict:
    """sha256 of every dataset's bytes and every attribute outside /tracking."""
    out = {}

    def visit(name, obj):
        if name.split("/")[0] in (fmt.TRACKING, fmt.TRACKING_NEW):
            return
        attrs = {k: repr(obj.attrs[k]) for k in sorted(obj.attrs)}
        raw = obj[()].tobytes() if isinstance(obj, h5py.Dataset) else b""
        out[name] = (hashlib.sha256(raw).hexdigest(), attrs)

    with h5py.File(path, "r") as f:
        out["/"] = {k: repr(f.attrs[k]) for k in sorted(f.attrs)}
        f.visititems(visit)
    return out


def test_round_trip_every_dataset(session_path, data):
    truth = Subject(Measurements().scaled(thigh_length=1.05), name="truth")
    with Session.open(session_path) as s:
        cam = camera()
        for a, b in ((s.camera.K, cam.K), (s.camera.dist, cam.dist), (s.camera.R, cam.R),
                     (s.camera.t, cam.t)):
            np.testing.assert_array_equal(a, b)
        assert (s.camera.width, s.camera.height) == (W, H)
        assert s.subject.to_toml() == Subject().to_toml()
        assert s.source == "simulate" and s.format_version == 1
        assert s.n_video_frames == N
        np.testing.assert_array_equal(s.video_times, data["t"])
        for i in range(N):
            np.testing.assert_array_equal(s.video_frame(i), data["frames"][i])
        np.testing.assert_array_equal(s.video_frame(-1), data["frames"][-1])
        got = list(s.iter_video_frames(1, 4))
        assert [g[0] for g in got] == [1, 2, 3]
        assert [g[1] for g in got] == list(data["t"][1:4])
        np.testing.assert_array_equal(got[0][2], data["frames"][1])
        assert s.n_background_frames == 2
        np.testing.assert_array_equal(np.array(list(s.background_frames())),
                                      data["background"])
        np.testing.assert_array_equal(s.background_times, [0.0, 0.0])
        for attr, key, dtype in (("accel_counts", "counts", np.uint16),
                                 ("accel_t_us", "t_us", np.uint32),
                                 ("accel_seq", "seq", np.uint16),
                                 ("accel_t_s", "t_s", np.float64)):
            arr = getattr(s, attr)
            assert arr.dtype == dtype
            np.testing.assert_array_equal(arr, data[key])
        offset, cpg = s.accel_calibration
        np.testing.assert_array_equal(offset, data["offset"])
        np.testing.assert_array_equal(cpg, data["cpg"])
        assert s.accel_meta == {"crc_failures": 3, "lost_frames": 2, "bytes_dropped": 70,
                                "clock_offset_s": 0.25, "clock_drift": 4e-5,
                                "nominal_rate_hz": 30.0}
        gt = s.ground_truth
        np.testing.assert_array_equal(gt["state"], data["state"])
        np.testing.assert_array_equal(gt["joints"], data["joints"])
        assert gt["subject"].to_toml() == truth.to_toml()
        assert s.tracking is None
        assert s.duration_s == pytest.approx(data["t"][-1] - data["t"][0] + 1 / 30, abs=2e-3)
        info = s.info()
    assert info["video_frames"] == N and info["accel_frames"] == K
    assert info["background_frames"] == 2 and info["image_size"] == [W, H]
    assert info["video_fps"] == pytest.approx(30, rel=0.05)
    assert info["accel_rate_hz"] == pytest.approx(30, rel=1e-6)
    assert (info["crc_failures"], info["lost_frames"], info["bytes_dropped"]) == (3, 2, 70)
    assert info["calibration"] == "per-axis"
    assert info["has_ground_truth"] and not info["tracked"]
    assert info["source"] == "simulate" and info["format_version"] == 1


def test_layout_matches_schema(session_path):
    with h5py.File(session_path, "r") as f:
        assert fmt.get_text_attr(f, "format") == "taichitrack-session"
        assert f.attrs["format_version"] == 1
        data = f["video/data"]
        assert data.chunks == (1, min(data.shape[1], fmt.FRAME_CHUNK))
        assert data.compression == "lzf" and data.fillvalue == 0
        assert data.maxshape == (None, data.shape[1])
        assert data.shape[1] >= 3 * W * H + 1024
        assert f["video/nbytes"].dtype == np.int32
        assert f["accel/counts"].dtype == np.uint16


def test_jpeg_and_default_calibration(tmp_path, data):
    path = tmp_path / "j.h5"
    with SessionWriter(path, "import", camera(), Subject(), W, H) as w:
        w.add_video_frame(data["frames"][0], 0.0)
    with Session.open(path) as s:
        img = s.video_frame(0)
        assert img.shape == (H, W, 3) and img.dtype == np.uint8
        info = s.info()
        assert info["calibration"] == "default" and info["accel_frames"] == 0
        assert info["encoding"] == "jpeg" and s.ground_truth is None
        assert s.duration_s == 0.0 and info["video_fps"] is None


def test_a_frame_larger_than_a_chunk_reads_back_exactly(tmp_path):
    """A lossless 320x240 noise frame spans many 16 kB chunks; the chunks past the frame
    are never written, and the frame reads back bit for bit."""
    from taichitrack.body.camera import look_at_camera

    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    small = np.full((240, 320, 3), 90, np.uint8)
    path = tmp_path / "big.h5"
    cam = look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95))
    with SessionWriter(path, "import", cam, Subject(), 320, 240, encoding="png") as w:
        w.add_video_frame(img, 0.0)
        w.add_video_frame(small, 0.1)
    with h5py.File(path, "r") as f:
        data, nbytes = f["video/data"], f["video/nbytes"][()]
        assert data.chunks == (1, fmt.FRAME_CHUNK) and nbytes[0] > 10 * fmt.FRAME_CHUNK
        stored = data.id.get_num_chunks()
        assert stored == sum(-(-int(b) // fmt.FRAME_CHUNK) for b in nbytes)
        assert not data[1, nbytes[1]:].any()  # unwritten: the fill value
    with Session.open(path) as s:
        np.testing.assert_array_equal(s.video_frame(0), img)
        np.testing.assert_array_equal(s.video_frame(1), small)


def test_a_closed_session_says_so(session_path):
    s = Session.open(session_path)
    s.close()
    with pytest.raises(ValueError, match="open session"):
        s.video_frame(0)


def test_iter_video_frames_is_lazy(session_path, monkeypatch):
    with Session.open(session_path) as s:
        calls = []
        real = s._frame
        monkeypatch.setattr(s, "_frame", lambda g, i: calls.append(i) or real(g, i))
        it = s.iter_video_frames()
        assert inspect.isgenerator(it)
        assert calls == []
        next(it)
        assert calls == [0]
        with pytest.raises(IndexError):
            s.iter_video_frames(0, N + 1)


def test_writer_refuses_existing_file(tmp_path, data):
    path = tmp_path / "s.h5"
    path.write_bytes(b"precious recording")
    with pytest.raises(OutputError, match="already exists; refusing to overwrite it"):
        SessionWriter(path, "record", camera(), Subject(), W, H)
    assert path.read_bytes() == b"precious recording"
    assert sorted(os.listdir(tmp_path)) == ["s.h5"]


def test_exception_inside_with_leaves_nothing(tmp_path, data):
    path = tmp_path / "s.h5"
    with pytest.raises(RuntimeError, match="boom"):
        with SessionWriter(path, "simulate", camera(), Subject(), W, H) as w:
            w.add_video_frame(data["frames"][0], 0.0)
            assert w.tmp_path.name.startswith(".s.h5.") and w.tmp_path.name.endswith(".tmp")
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


def test_ground_truth_length_checked_at_close(tmp_path, data):
    path = tmp_path / "s.h5"
    with pytest.raises(ValueError, match="Expected ground truth with one row per video frame"):
        with SessionWriter(path, "simulate", camera(), Subject(), W, H) as w:
            w.add_video_frame(data["frames"][0], 0.0)
            w.set_ground_truth(data["state"], data["joints"], Subject())
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("call, match", [
    (lambda w, d: w.add_video_frame(d["frames"][0][:, :-1], 0.0), r"shape \(24, 32, 3\)"),
    (lambda w, d: w.add_video_frame(d["frames"][0].astype(float), 0.0), "dtype uint8"),
    (lambda w, d: w.add_video_frame(d["frames"][0], np.nan), "finite t_s"),
    (lambda w, d: w.add_accel(d["counts"][:, :8], d["t_us"], d["seq"], d["t_s"]),
     r"counts of shape \(k, 9, 3\)"),
    (lambda w, d: w.add_accel(d["counts"], d["t_us"][:-1], d["seq"], d["t_s"]), "t_us"),
    (lambda w, d: w.add_accel(np.full((K, 9, 3), -1), d["t_us"], d["seq"], d["t_s"]),
     "within 0..65535"),
    (lambda w, d: w.add_accel(d["counts"], d["t_us"], d["seq"], d["t_s"] * np.inf),
     "finite t_s"),
    (lambda w, d: w.set_accel_meta(d["offset"], -d["cpg"]), "positive counts_per_g"),
    (lambda w, d: w.set_accel_meta(d["offset"], d["cpg"], lost_frames=-1), "lost_frames"),
    (lambda w, d: w.set_ground_truth(d["state"][:, :37], d["joints"], Subject()),
     r"state of shape \(N, 38\)"),
])
def test_writer_validates_arguments(tmp_path, data, call, match):
    with SessionWriter(tmp_path / "s.h5", "simulate", camera(), Subject(), W, H) as w:
        w.add_video_frame(data["frames"][0], 0.0)
        with pytest.raises(ValueError, match="Expected"):
            call(w, data)
        with pytest.raises(ValueError, match=match):
            call(w, data)
        with pytest.raises(ValueError, match="increasing"):
            w.add_video_frame(data["frames"][1], 0.0)


def test_writer_rejects_bad_construction(tmp_path):
    with pytest.raises(ValueError, match="source"):
        SessionWriter(tmp_path / "a.h5", "live", camera(), Subject(), W, H)
    with pytest.raises(ValueError, match="camera's image size"):
        SessionWriter(tmp_path / "a.h5", "record", camera(), Subject(), W + 1, H)
    with pytest.raises(OutputError, match="does not exist"):
        SessionWriter(tmp_path / "no" / "a.h5", "record", camera(), Subject(), W, H)
    assert os.listdir(tmp_path) == []


def _edit(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)


def _set_t(f, i, value):
    f["video/t_s"][i] = value


BAD_FILES = {
    "missing dataset": (lambda f: f.__delitem__("accel/counts"),
                        "missing dataset /accel/counts"),
    "missing group": (lambda f: f.__delitem__("subject"), "missing group /subject"),
    "nan video t": (lambda f: _set_t(f, 2, np.nan), "NaN or infinite values in /video/t_s"),
    "not increasing": (lambda f: _set_t(f, 3, 0.0), "video timestamps are not increasing"),
    "wrong format": (lambda f: fmt.set_text_attr(f, "format", "something-else"),
                     "not a taichitrack session"),
    "future version": (lambda f: f.attrs.__setitem__("format_version", 2),
                       "unsupported format_version 2"),
    "lengths": (lambda f: f["video/t_s"].resize((N - 1,)), "inconsistent lengths"),
    "nan calibration": (lambda f: f["accel/calibration/offset"].__setitem__((0, 0), np.nan),
                        "NaN or infinite values in /accel/calibration/offset"),
    "nan camera": (lambda f: f["camera/rotation"].__setitem__((0, 0), np.inf),
                   "NaN or infinite values in /camera/rotation"),
    "wrong dtype": (lambda f: (f.__delitem__("accel/seq"),
                               f.create_dataset("accel/seq", data=np.zeros(K, np.float32))),
                    "dataset /accel/seq has shape"),
    "bad subject": (lambda f: fmt.set_text_attr(f["subject"], "toml", "[measurements]\nx=1"),
                    "bad subject in /subject"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_reader_rejects_bad_session(session_path, case):
    edit, phrase = BAD_FILES[case]
    _edit(session_path, edit)
    with pytest.raises(InputError) as exc:
        Session.open(session_path)
    assert str(session_path) in str(exc.value) and phrase in str(exc.value)


def test_reader_rejects_missing_text_and_truncated(tmp_path, session_path):
    with pytest.raises(InputError, match="file not found") as exc:
        Session.open(tmp_path / "nope.h5")
    assert str(tmp_path / "nope.h5") in str(exc.value)
    text = tmp_path / "notes.h5"
    text.write_text("just some text\n")
    with pytest.raises(InputError, match="not an HDF5 file") as exc:
        Session.open(text)
    assert str(text) in str(exc.value)
    cut = tmp_path / "cut.h5"
    shutil.copy(session_path, cut)
    with open(cut, "r+b") as fh:
        fh.truncate(os.path.getsize(cut) // 2)
    with pytest.raises(InputError, match="truncated or corrupt") as exc:
        Session.open(cut)
    assert str(cut) in str(exc.value)
    with pytest.raises(InputError, match="is a folder"):
        Session.open(tmp_path)


def test_nan_in_ground_truth_raises_on_access(session_path):
    _edit(session_path, lambda f: f["ground_truth/state"].__setitem__((1, 1), np.nan))
    with Session.open(session_path) as s:
        assert s.n_video_frames == N
        with pytest.raises(InputError, match="NaN or infinite values in /ground_truth/state"):
            _ = s.ground_truth


def tracking_args(seed=1, n=N):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, 38)), rng.normal(size=(n, 15, 3)), rng.uniform(0, 1, (n, 9)),
            {"particles": 200 + seed, "layers": [1, 2]}, 12.5 + seed)


def test_write_tracking_adds_then_replaces(session_path):
    before = recorded_digest(session_path)
    state, joints, conf, settings, elapsed = tracking_args(1)
    write_tracking(session_path, state, joints, conf, settings, elapsed)
    with Session.open(session_path) as s:
        tr = s.tracking
        assert s.tracked and s.info()["tracked"]
    np.testing.assert_array_equal(tr["state"], state)
    np.testing.assert_array_equal(tr["joints"], joints)
    np.testing.assert_array_equal(tr["confidence"], conf)
    assert tr["settings"] == settings and tr["elapsed_s"] == elapsed
    assert tr["completed_utc"].endswith("Z") and tr["software_version"]
    assert recorded_digest(session_path) == before

    state2, joints2, conf2, settings2, elapsed2 = tracking_args(2)
    write_tracking(session_path, state2, joints2, conf2, settings2, elapsed2)
    tr2 = read_tracking(session_path)
    np.testing.assert_array_equal(tr2["state"], state2)
    assert tr2["settings"] == settings2 and tr2["elapsed_s"] == elapsed2
    assert recorded_digest(session_path) == before
    with h5py.File(session_path, "r") as f:
        assert fmt.TRACKING_NEW not in f
    assert sorted(os.listdir(session_path.parent)) == ["s.h5"]


@pytest.mark.parametrize("change, match", [
    (lambda a: (a[0][:-1],) + a[1:], "joints of shape"),
    (lambda a: (a[0], a[1], a[2] + 1.0) + a[3:], r"confidence in \[0, 1\]"),
    (lambda a: a[:3] + ({"f": np.nan},) + a[4:], "JSON-serialisable"),
    (lambda a: a[:4] + (-1.0,), "elapsed_s"),
    (lambda a: tracking_args(1, N + 1), "one row per video frame"),
])
def test_write_tracking_validates_first(session_path, change, match):
    raw = session_path.read_bytes()
    with pytest.raises(ValueError, match=match):
        write_tracking(session_path, *change(tracking_args(1)))
    assert session_path.read_bytes() == raw


def test_write_tracking_needs_a_session(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        write_tracking(tmp_path / "none.h5", *tracking_args(1))


def test_write_tracking_stores_how_many_frames_were_refined(session_path):
    write_tracking(session_path, *tracking_args(1))
    assert read_tracking(session_path)["refined_frames"] is None  # not given: not stored
    write_tracking(session_path, *tracking_args(1), refined_frames=3)
    assert read_tracking(session_path)["refined_frames"] == 3
    with Session.open(session_path) as s:
        assert s.info()["tracking_refined_frames"] == 3
    raw = session_path.read_bytes()
    for bad in (-1, N + 1, 2.5, True):
        with pytest.raises(ValueError, match="refined_frames"):
            write_tracking(session_path, *tracking_args(2), refined_frames=bad)
    assert session_path.read_bytes() == raw


def test_write_tracking_refuses_before_writing_without_room(session_path, monkeypatch):
    from taichitrack.session import results

    raw = session_path.read_bytes()
    need = results.tracking_bytes(N)
    assert need > N * (38 + 45 + 9) * 8
    monkeypatch.setattr(results.shutil, "disk_usage",
                        lambda p: shutil_usage(free=need - 1))
    with pytest.raises(OutputError, match=r"no room to store the tracking results: they "
                                          r"need about \d+ KiB, the device has \d+ KiB free"):
        write_tracking(session_path, *tracking_args(1))
    assert session_path.read_bytes() == raw
    monkeypatch.setattr(results.shutil, "disk_usage", lambda p: shutil_usage(free=need))
    write_tracking(session_path, *tracking_args(1))  # just enough


def test_write_tracking_refuses_a_file_it_cannot_write(session_path, monkeypatch):
    from taichitrack.session import results

    raw = session_path.read_bytes()
    monkeypatch.setattr(results, "_writable", lambda p: False)
    with pytest.raises(OutputError, match="cannot be written"):
        write_tracking(session_path, *tracking_args(1))
    assert session_path.read_bytes() == raw


def test_a_failed_flush_is_an_output_error(session_path, monkeypatch):
    from taichitrack.session import results

    def full(f, *args):  # h5py's error when the device fills during a flush
        raise RuntimeError("Unable to flush file's cached information (file write failed: "
                           "errno = 28, error message = 'No space left on device')")

    monkeypatch.setattr(results, "_swap_in", full)
    with pytest.raises(OutputError, match="could not write the tracking results .*No space"):
        write_tracking(session_path, *tracking_args(1))
    with Session.open(session_path) as s:
        assert not s.tracked


_DISK_USAGE = type(shutil.disk_usage("."))  # before any test replaces shutil.disk_usage


def shutil_usage(free: int):
    """What shutil.disk_usage returns, for a device with ``free`` bytes free."""
    return _DISK_USAGE(10 * free, 9 * free, free)


@pytest.fixture
def sigint_default():
    """SIGINT at Python's default handler for the test, whatever this process inherited (a
    job started in the background without job control inherits SIGINT ignored)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def _interrupted_block(inside: list) -> None:
    """Run a deferred_signals block that sends itself SIGINT and then finishes (appends
    to ``inside``)."""
    with deferred_signals():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        inside.append("finished")


def test_signals_are_deferred_not_lost(sigint_default):
    inside = []
    with pytest.raises(KeyboardInterrupt):
        _interrupted_block(inside)
    assert inside == ["finished"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_ignored_signal_stays_ignored(sigint_default):
    """A process that ignores SIGINT (nohup, a background job) still ignores it after the
    block: the signal that arrived inside is handed back to SIG_IGN, not raised."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    inside = []
    _interrupted_block(inside)
    assert inside == ["finished"]
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_file_errors_survive_pickling():
    """Raised in a worker process, they reach the parent with their path and problem."""
    import pickle

    for cls in (InputError, OutputError):
        e = pickle.loads(pickle.dumps(cls("/x/s.h5", "file not found")))
        assert type(e) is cls and e.path == "/x/s.h5" and e.problem == "file not found"
        assert str(e) == "/x/s.h5: file not found"
