"""The command line, every command, through click's CliRunner (and a few real subprocesses).

Bad input must give exactly one line on stderr that names the file and the problem, a
non-zero exit code, no traceback, and must leave every file as it was.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import bvh_reader
import h5py
import numpy as np
import pytest
from clitools import error_line, invoke, ok, simulated, tracked_copy, usage_error

from taichitrack.body.state import JOINTS
from taichitrack.cli import main
from taichitrack.export.csv import csv_header

ROOT = Path(__file__).resolve().parents[1]
SECONDS = 4  # 41 video frames at 10 fps
N_FRAMES = 41
PARTICLES = "100"


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def recorded(path) -> dict:
    """Every dataset (dtype, shape, bytes) and attribute outside /tracking, by HDF5 path."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if name.split("/")[0] in ("tracking", "tracking_new"):
                return
            if isinstance(obj, h5py.Dataset):
                a = obj[()]
                out[name] = (a.dtype.str, a.shape, hashlib.sha256(a.tobytes()).hexdigest())
            for k, v in obj.attrs.items():
                out[f"{name}@{k}"] = np.asarray(v).tobytes()

        for k, v in f.attrs.items():
            out[f"@{k}"] = np.asarray(v).tobytes()
        f.visititems(visit)
    return out


def tracking_state(path) -> np.ndarray:
    with h5py.File(path, "r") as f:
        assert "tracking_new" not in f
        return f["tracking/state"][()]


# -- sessions, made once per module -----------------------------------------------------
@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    """A simulated, untracked 4 s hands-on-hips session (never modified: copy it)."""
    return simulated(tmp_path_factory.mktemp("session") / "session.h5", SECONDS, 1)


@pytest.fixture(scope="module")
def tracked(session, tmp_path_factory) -> Path:
    """The same session tracked with 100 particles, seed 3 (never modified: copy it)."""
    return tracked_copy(session, tmp_path_factory.mktemp("tracked") / "tracked.h5",
                        PARTICLES, 3)


@pytest.fixture
def copy_of(tmp_path):
    def make(src: Path, name: str | None = None) -> Path:
        dst = tmp_path / (name or src.name)
        shutil.copy(src, dst)
        return dst

    return make


# -- help ----------------------------------------------------------------------------------
COMMANDS = sorted(main.commands)


def test_all_commands_are_tested():
    # each command has its own tests: test_cli.py (evaluate, export, info, simulate,
    # track), test_calibrate.py, test_import.py, test_record.py (record, repair),
    # test_visualise.py (plot, render, report)
    assert COMMANDS == ["calibrate", "evaluate", "export", "import", "info", "plot",
                        "record", "render", "repair", "report", "simulate", "track"]


@pytest.mark.parametrize("name", COMMANDS)
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help(name, flag):
    result = ok(name, flag)
    assert result.stdout.startswith(f"Usage: main {name} ")
    first = main.commands[name].help.split("\n")[0].split()[:3]
    assert " ".join(first) in " ".join(result.stdout.split())


def test_main_help_and_version():
    text = ok("--help").stdout
    for name in COMMANDS:
        assert name in text
    # each command's summary whole, not cut with "..." (80 columns, click's default)
    listed = text.split("Commands:")[1].splitlines()
    assert not [line for line in listed if line.rstrip().endswith("...")], listed
    assert "taichitrack" in ok("--version").stdout


def test_unknown_command():
    usage_error(invoke("trak", "x.h5"), "No such command")


# -- bad input: every command, the same checks -------------------------------------------
#: bad-file kinds that make one value of a dataset non-finite: dataset, index, value
_NOT_FINITE = {
    "nan-video-t": ("video/t_s", 3, np.nan),
    "nan-offset": ("accel/calibration/offset", (2, 1), np.nan),
    "inf-accel-t": ("accel/t_s", 5, np.inf),
    "nan-ground-truth": ("ground_truth/state", (5, 10), np.nan),
    "nan-tracking": ("tracking/state", (5, 10), np.nan),
}


def make_bad(kind: str, tracked: Path, session: Path, folder: Path) -> tuple[Path, str]:
    """A bad session file in ``folder`` and the words its error must contain."""
    path = folder / f"{kind}.h5"
    if kind == "missing":
        return path, "file not found"
    if kind == "folder":
        path.mkdir()
        return path, "is a folder"
    if kind == "text":
        path.write_text("time_s,frame\n0.0,0\n")
        return path, "not an HDF5 file"
    if kind == "not-a-session":
        with h5py.File(path, "w") as f:
            f["x"] = np.arange(3)
        return path, "not a taichitrack session"
    shutil.copy(session if kind == "untracked" else tracked, path)
    if kind == "truncated":
        with open(path, "r+b") as fh:
            fh.truncate(path.stat().st_size // 2)
        return path, "truncated or corrupt"
    if kind == "untracked":
        return path, "not tracked yet"
    with h5py.File(path, "r+") as f:
        if kind == "no-accel-t":
            del f["accel/t_s"]
            return path, "missing dataset /accel/t_s"
        if kind == "no-video-data":
            del f["video/data"]
            return path, "missing dataset /video/data"
        if kind == "short-video-t":
            t = f["video/t_s"][()]
            del f["video/t_s"]
            f["video/t_s"] = t[:-1]
            return path, "inconsistent lengths"
        if kind in _NOT_FINITE:  # one value of a dataset made NaN or infinite
            name, index, value = _NOT_FINITE[kind]
            f[name][index] = value
            return path, f"NaN or infinite values in /{name}"
        if kind == "no-ground-truth":
            del f["ground_truth"]
            return path, "no ground truth"
        if kind == "varying-params":  # a BVH skeleton needs one set of bone lengths
            f["tracking/state"][5, 30] += 0.01
            return path, "cannot be exported as BVH"
    raise AssertionError(kind)


COMMON = ["missing", "folder", "text", "truncated", "not-a-session", "no-accel-t",
          "no-video-data", "short-video-t", "nan-video-t", "nan-offset", "inf-accel-t"]
SHOWN = ("render", "plot", "report")
CASES = ([(cmd, kind) for cmd in ("info", "evaluate", "export", "track", *SHOWN)
          for kind in COMMON]
         + [("evaluate", k) for k in ("untracked", "nan-ground-truth", "nan-tracking",
                                      "no-ground-truth")]
         + [(cmd, k) for cmd in ("export", *SHOWN) for k in ("untracked", "nan-tracking")]
         + [(cmd, "nan-ground-truth") for cmd in ("plot", "report")]
         + [("export-bvh", "varying-params")])


@pytest.mark.parametrize("command, kind", CASES)
def test_bad_session_gives_one_line_and_changes_nothing(command, kind, tracked, session,
                                                       tmp_path):
    path, problem = make_bad(kind, tracked, session, tmp_path)
    before = sha256(path) if path.is_file() else None
    # existing outputs of export must survive a failed export
    csv_out, bvh_out = tmp_path / "out.csv", tmp_path / "out.bvh"
    csv_out.write_text("an older export\n")
    bvh_out.write_text("an older export\n")
    args = {"info": ["info", path],
            "evaluate": ["evaluate", path, "--json"],
            "export": ["export", path, "--csv", csv_out],
            "export-bvh": ["export", path, "--csv", csv_out, "--bvh", bvh_out],
            "track": ["track", path, "--particles", PARTICLES, "--quiet"],
            "render": ["render", path, "-o", tmp_path / "overlay.mp4", "--quiet"],
            "plot": ["plot", path, "-o", tmp_path / "angles.png"],
            "report": ["report", path, "-o", tmp_path / "report.html", "--quiet"]}[command]
    contents = sorted(p.name for p in tmp_path.iterdir())
    line = error_line(invoke(*args), path, problem, code=2)
    assert line.startswith(f"taichitrack: error: {path}: ")
    assert line == " ".join(line.split())
    if before is not None:
        assert sha256(path) == before
    else:
        assert path.is_dir() or not path.exists()
    assert csv_out.read_text() == bvh_out.read_text() == "an older export\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == contents  # no temporaries left


# -- simulate ------------------------------------------------------------------------------
def test_simulate_wrote_a_session(session):
    info = json.loads(ok("info", session, "--json").stdout)
    assert info["source"] == "simulate"
    assert info["video_frames"] == N_FRAMES
    assert info["has_ground_truth"] is True and info["tracked"] is False


def test_simulate_refuses_an_existing_output(session):
    before = sha256(session)
    error_line(invoke("simulate", "--motion", "tai-chi", "-o", session, "--quiet"), session,
               "already exists", code=3)
    assert sha256(session) == before


def test_simulate_into_a_missing_folder(tmp_path):
    out = tmp_path / "nowhere" / "s.h5"
    error_line(invoke("simulate", "--motion", "tai-chi", "-o", out, "--quiet"), out,
               "does not exist", code=3)
    assert not out.parent.exists()


@pytest.mark.parametrize("args, what", [
    (["simulate", "--motion", "tai-chi"], "a session file"),
    (["import", "--video", "v.mp4", "--serial-log", "box.log", "--camera-calib", "c.yaml",
      "--subject", "me.toml"], "a session file"),
    (["record", "--camera", "0", "--serial", "loop://", "--camera-calib", "c.yaml",
      "--subject", "me.toml"], "a session file"),
    (["calibrate", "accel", "six.log"], "a calibration file"),
])
def test_files_made_by_name_cannot_go_to_stdout(args, what, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    usage_error(invoke(*args, "-o", "-"), f"{what} cannot go to stdout")
    assert list(tmp_path.iterdir()) == []  # no file named '-'


@pytest.mark.parametrize("args", [[], ["--motion", "tai-chi", "--bvh", "clip.bvh"]])
def test_simulate_needs_exactly_one_source(args, tmp_path):
    usage_error(invoke("simulate", *args, "-o", tmp_path / "s.h5"), "--motion", "--bvh")
    assert list(tmp_path.iterdir()) == []


def test_simulate_unknown_motion(tmp_path):
    line = error_line(invoke("simulate", "--motion", "tai-cha", "-o", tmp_path / "s.h5",
                             "--quiet"), "'tai-cha'", code=2)
    assert "tai-chi" in line and "hands-on-hips" in line  # it says what there is
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, words", [(["--size", "320"], "--size"),
                                         (["--seed", "-1"], "--seed"),
                                         (["--seconds", "abc"], "--seconds"),
                                         (["--shadow", "-1"], "--shadow"),
                                         (["--shadow", "5"], "--shadow"),
                                         (["--flicker", "nan"], "--flicker"),
                                         (["--accel-noise", "-2"], "--accel-noise")])
def test_simulate_bad_options(args, words, tmp_path):
    usage_error(invoke("simulate", "--motion", "tai-chi", *args, "-o", tmp_path / "s.h5"),
                words)
    assert list(tmp_path.iterdir()) == []


def test_simulate_seconds_out_of_range(tmp_path):
    error_line(invoke("simulate", "--motion", "tai-chi", "--seconds", "0.5",
                      "-o", tmp_path / "s.h5", "--quiet"), "--seconds", code=2)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind, problem", [("missing", "not found"),
                                           ("text", "not a BVH"),
                                           ("truncated", "expected 8 frames")])
def test_simulate_bad_bvh(kind, problem, tmp_path):
    from test_bvh import synthetic_bvh

    clip = tmp_path / "clip.bvh"
    if kind == "text":
        clip.write_text("hello\nworld\n")
    elif kind == "truncated":
        text = synthetic_bvh()
        clip.write_text(text[: len(text) - 40])
    out = tmp_path / "s.h5"
    error_line(invoke("simulate", "--bvh", clip, "-o", out, "--quiet"), clip, problem, code=2)
    assert not out.exists()


def test_simulate_from_a_bvh_clip(tmp_path):
    from test_bvh import synthetic_bvh

    clip = tmp_path / "clip.bvh"
    clip.write_text(synthetic_bvh())
    out = tmp_path / "s.h5"
    result = ok("simulate", "--bvh", clip, "-o", out, "--quiet")
    assert result.stdout == ""
    assert str(out) in result.stderr
    info = json.loads(ok("info", out, "--json").stdout)
    assert info["video_frames"] > 10 and info["has_ground_truth"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh", "s.h5"]


# -- track ---------------------------------------------------------------------------------
def test_track_is_deterministic_and_leaves_recorded_data_alone(session, tracked, copy_of):
    path = copy_of(session, "again.h5")
    want = recorded(session)
    ok("track", path, "--particles", PARTICLES, "--seed", 3, "--quiet")
    first = tracking_state(path)
    assert first.shape == (N_FRAMES, 38) and np.all(np.isfinite(first))
    np.testing.assert_array_equal(first, tracking_state(tracked))  # same seed, same result
    assert recorded(path) == want
    # tracking again replaces the result; the seed matters
    ok("track", path, "--particles", PARTICLES, "--seed", 4, "--quiet")
    assert not np.array_equal(tracking_state(path), first)
    assert recorded(path) == want
    settings = json.loads(ok("evaluate", path, "--json").stdout)["settings"]
    assert settings["seed"] == 4 and settings["particles"] == int(PARTICLES)


def test_track_reports_on_stderr(session, copy_of):
    path = copy_of(session)
    result = ok("track", path, "--particles", "20", "--no-video")
    assert result.stdout == ""
    assert f"tracked {N_FRAMES} frames" in result.stderr and str(path) in result.stderr
    settings = json.loads(ok("evaluate", path, "--json").stdout)["settings"]
    assert settings["use_video"] is False and settings["use_accel"] is True


@pytest.mark.parametrize("args, words", [
    (["--no-accel", "--no-video"], ["--no-accel", "--no-video"]),
    (["--particles", "1"], ["--particles"]),
    (["--particles", "many"], ["--particles"]),
    (["--seed", "-2"], ["--seed"]),
    (["--method", "best"], ["--method"]),
    (["--max-frames", "0"], ["--max-frames"]),
    (["--refine", "--no-video"], ["--refine", "--no-video"]),
    (["--starts", "2"], ["--starts", "--refine"]),
    (["--refine", "--starts", "0"], ["--starts"]),
    (["--no-refine", "--starts", "2"], ["--starts", "--refine"]),
    (["--shadow-threshold", "0"], ["--shadow-threshold"]),
    (["--shadow-threshold", "1"], ["--shadow-threshold"]),
    (["--shadow-threshold", "dark"], ["--shadow-threshold"]),
    (["--shadow-threshold", "0.5", "--no-video"], ["--shadow-threshold", "--no-video"]),
    (["--foot-radius", "0"], ["--foot-radius"]),
    (["--foot-radius", "0.6"], ["--foot-radius"]),
    (["--foot-radius", "thick"], ["--foot-radius"]),
    (["--foot-radius", "0.05", "--no-video"], ["--foot-radius", "--no-video"]),
    (["--subject-sd", "0"], ["--subject-sd"]),
    (["--subject-sd", "0.6"], ["--subject-sd"]),
    (["--subject-sd", "wide"], ["--subject-sd"]),
])
def test_track_bad_options_change_nothing(args, words, session, copy_of):
    path = copy_of(session)
    before = sha256(path)
    usage_error(invoke("track", path, *args, "--quiet"), *words)
    assert sha256(path) == before


def test_track_shadow_threshold_makes_the_silhouettes_and_is_stored(session, copy_of,
                                                                      monkeypatch):
    """--shadow-threshold reaches the background model the tracker's silhouettes come
    from, is stored with the result, and the fig6 render's observed silhouette is made
    with it too (the silhouette the tracker saw)."""
    from taichitrack.likelihoods.background import BackgroundModel, BackgroundSettings

    seen = []
    fit = BackgroundModel.fit.__func__

    def spy(cls, frames, settings=None):
        seen.append(settings)
        return fit(cls, frames, settings)

    monkeypatch.setattr(BackgroundModel, "fit", classmethod(spy))
    path = copy_of(session)
    ok("track", path, "--particles", "20", "--max-frames", "5", "--quiet")
    ok("track", path, "--particles", "20", "--max-frames", "5", "--shadow-threshold", "0.5",
       "--quiet")
    # each track fits the tracker's model, then the framing check's (cli/_framing.py) with
    # the threshold the tracker used: chosen (the default scene keeps 0.55), or given
    assert seen == [BackgroundSettings(), BackgroundSettings(dark_threshold=0.55),
                    BackgroundSettings(dark_threshold=0.5), BackgroundSettings(dark_threshold=0.5)]
    settings = json.loads(ok("evaluate", path, "--json").stdout)["settings"]
    assert settings["shadow_threshold"] == 0.5
    ok("render", path, "-o", path.with_suffix(".avi"), "--layout", "fig6", "--scale", "1",
       "--max-frames", "2", "--quiet")
    assert seen[-1] == BackgroundSettings(dark_threshold=0.5)


def test_track_chooses_the_shadow_threshold_and_stores_it(session, tmp_path):
    """By default the threshold is chosen from the session's frames: the background
    model's own under the simulator's soft shadow, lower under a shadow twice as dark
    (said in the summary line), and the one used is stored; the paper's method and an
    explicit threshold keep theirs."""
    from taichitrack.likelihoods.background import BackgroundSettings

    def tracked_with(path, *args):
        result = ok("track", path, "--particles", "20", "--max-frames", "5", *args)
        return json.loads(ok("evaluate", path, "--json").stdout)["settings"], result.stderr

    deep = tmp_path / "deep.h5"
    ok("simulate", "--motion", "hands-on-hips", "--seconds", SECONDS, "--seed", 1,
       "--shadow", "2", "-o", deep, "--quiet")
    soft = tmp_path / "soft.h5"
    shutil.copy(session, soft)
    own = BackgroundSettings().dark_threshold
    settings, said = tracked_with(soft)
    assert settings["shadow_threshold"] == own and "shadow threshold" not in said
    settings, said = tracked_with(deep)
    assert settings["shadow_threshold"] < own
    assert f"shadow threshold {settings['shadow_threshold']:g} for a deep shadow" in said
    assert tracked_with(deep, "--shadow-threshold", "0.55")[0]["shadow_threshold"] == 0.55
    assert tracked_with(deep, "--method", "paper")[0]["shadow_threshold"] is None


def test_track_fits_the_feet_and_stores_it(session, copy_of, monkeypatch):
    """By default the feet's radius is fitted at the start (at each, with --fit-subject;
    from the subject file's, the
    run's geometry left with it) and stored with the result, and the overlay draws the
    feet with it; --foot-radius is used as given; the paper's method keeps the subject
    file's."""
    from taichitrack.body.subject import Subject
    from taichitrack.filter.geometry import PartGeometry
    from taichitrack.filter.init import FOOT_FACTORS
    from taichitrack.session import Session
    from taichitrack.visualise.runs import tracked_run

    radii = []
    set_radius = PartGeometry.set_foot_radius

    def spy(self, radius):
        radii.append(radius)
        set_radius(self, radius)

    monkeypatch.setattr(PartGeometry, "set_foot_radius", spy)
    path = copy_of(session)

    def tracked_with(*args):
        radii.clear()
        ok("track", path, "--particles", "20", "--max-frames", "5", "--quiet", *args)
        return json.loads(ok("evaluate", path, "--json").stdout)["settings"]["foot_radius_m"]

    base = Subject().shape.foot_radius
    one_fit = 1 + len(FOOT_FACTORS) + 1  # the file's radius, each searched, the best
    fitted = tracked_with()
    assert np.isclose(fitted / base, FOOT_FACTORS).any()
    assert radii[0] == base and len(radii) == one_fit
    assert radii[-1] == fitted
    with Session.open(path) as s:
        assert tracked_run(s).subject.shape.foot_radius == fitted
    # fitting the subject first: at its pass's start, then at the tracking's, for the
    # fitted subject's body, each from the file's radius
    fitted = tracked_with("--fit-subject")
    assert len(radii) == 2 * one_fit and radii[0] == radii[one_fit] == base
    assert radii[-1] == fitted
    assert tracked_with("--foot-radius", "0.05") == 0.05
    assert radii == [0.05]
    assert tracked_with("--foot-radius", "0.05", "--fit-subject") == 0.05
    assert radii == [0.05, 0.05]  # the file's subject's geometry, then the fitted one's
    assert tracked_with("--method", "paper") is None
    assert radii == []
    with Session.open(path) as s:
        assert tracked_run(s).subject.shape.foot_radius == base


def test_track_subject_sd_is_the_subject_parameters_prior(session, copy_of, monkeypatch):
    """--subject-sd is the spread the tracker's prior lets the 12 subject parameters have
    (TrackSettings.param_prior, 0.05 by default): it reaches the filter (the tracking's,
    after the subject fitting pass's), is stored with the result and changes the tracked
    parameters."""
    from taichitrack.filter import tracker as T
    from taichitrack.session import Session

    priors = []
    init = T.Tracker.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        priors.append(self.s.param_prior)

    monkeypatch.setattr(T.Tracker, "__init__", spy)
    path = copy_of(session)

    def tracked_with(*args):
        priors.clear()
        ok("track", path, "--particles", "20", "--max-frames", "5", "--quiet", *args)
        with Session.open(path) as s:
            t = s.tracking
        return t["settings"]["param_prior"], t["state"][:, 26:38]

    default, p_default = tracked_with()
    assert default == 0.05 and priors == [0.05]
    wide, p_wide = tracked_with("--subject-sd", "0.2")
    assert wide == 0.2 and priors == [0.2]
    assert not np.array_equal(p_default, p_wide)
    # with the subject fitting pass first, which has its own wider prior (subject_fit_sd)
    assert tracked_with("--fit-subject")[0] == 0.05 and priors == [0.2, 0.05]


def test_render_refuses_a_bad_stored_shadow_threshold(tracked, copy_of, tmp_path):
    from taichitrack.session import Session, write_tracking

    path = copy_of(tracked)
    with Session.open(path) as s:
        t = s.tracking
    settings = {**t["settings"], "shadow_threshold": 1.5}
    write_tracking(path, t["state"], t["joints"], t["confidence"], settings, t["elapsed_s"])
    line = error_line(invoke("render", path, "-o", tmp_path / "o.avi", "--layout", "fig6",
                             "--quiet"), str(path), "shadow_threshold")
    assert "between 0 and 1" in line


@pytest.mark.parametrize("bad", [0.0, 0.8, "thick", True])
def test_render_refuses_a_bad_stored_foot_radius(tracked, copy_of, tmp_path, bad):
    from taichitrack.session import Session, write_tracking

    path = copy_of(tracked)
    with Session.open(path) as s:
        t = s.tracking
    settings = {**t["settings"], "foot_radius_m": bad}
    write_tracking(path, t["state"], t["joints"], t["confidence"], settings, t["elapsed_s"])
    error_line(invoke("render", path, "-o", tmp_path / "o.avi", "--quiet"), str(path),
               "foot_radius_m")


def test_track_help_gives_how_the_shadow_threshold_is_chosen():
    from taichitrack.likelihoods import shadow
    from taichitrack.likelihoods.background import BackgroundSettings

    text = " ".join(ok("track", "--help").stdout.split())
    assert (f"[default: chosen from the session's frames: "
            f"{BackgroundSettings().dark_threshold:g}, lowered by {shadow.STEP:g} at a time, "
            f"to {shadow.FLOOR:g} at the lowest,") in text


def test_track_max_frames_stores_a_prefix(session, copy_of):
    path = copy_of(session)
    ok("track", path, "--particles", "20", "--max-frames", "10", "--quiet")
    rows = list(csv.reader(io.StringIO(ok("export", path, "--csv", "-").stdout)))
    assert len(rows) == 1 + 10
    assert json.loads(ok("evaluate", path, "--json").stdout)["frames"] == 10
    assert json.loads(ok("info", path, "--json").stdout)["tracked"] is True


def test_track_refines_by_default_only_what_the_filter_fits_poorly(session, copy_of):
    """The filter fits these 12 frames (the 90th percentile of their silhouette sums is
    under poor_fit), so by default nothing is refined: the result is --no-refine's, bit
    for bit, and the summary says so; the stored settings say which was asked for."""
    path = copy_of(session)
    default = invoke("track", path, "--particles", "20", "--max-frames", "12")
    assert default.exit_code == 0 and "0 refined" in default.stderr, default.stderr
    states = tracking_state(path)
    assert json.loads(ok("evaluate", path, "--json").stdout)["settings"]["refine"] is None
    ok("track", path, "--particles", "20", "--max-frames", "12", "--no-refine", "--quiet")
    np.testing.assert_array_equal(tracking_state(path), states)
    assert json.loads(ok("evaluate", path, "--json").stdout)["settings"]["refine"] == "off"


def test_track_refine_stores_a_refined_result(session, copy_of):
    path = copy_of(session)
    want = recorded(path)
    ok("track", path, "--particles", "20", "--max-frames", "12", "--no-refine", "--quiet")
    plain = tracking_state(path)
    ok("track", path, "--particles", "20", "--max-frames", "12", "--refine", "--quiet")
    refined = tracking_state(path)
    assert refined.shape == plain.shape and np.all(np.isfinite(refined))
    assert not np.array_equal(refined[:, :26], plain[:, :26])
    np.testing.assert_array_equal(refined[:, 26:], plain[:, 26:])  # one skeleton, kept
    settings = json.loads(ok("evaluate", path, "--json").stdout)["settings"]
    assert settings["refine"] == "all" and settings["starts"] == 1
    assert recorded(path) == want
    ok("track", path, "--particles", "20", "--max-frames", "12", "--refine", "--starts", "2",
       "--quiet")
    assert json.loads(ok("evaluate", path, "--json").stdout)["settings"]["starts"] == 2
    assert np.all(np.isfinite(tracking_state(path)))


# -- export --------------------------------------------------------------------------------
def test_export_csv_to_stdout(tracked):
    before = sha256(tracked)
    result = ok("export", tracked, "--csv", "-")
    assert result.stderr == ""
    rows = list(csv.reader(io.StringIO(result.stdout)))
    assert rows[0] == csv_header()
    body = rows[1:]
    assert len(body) == N_FRAMES
    assert all(len(r) == len(rows[0]) for r in body)
    values = np.array(body, dtype=float)
    assert np.all(np.isfinite(values))
    np.testing.assert_array_equal(values[:, 1], np.arange(N_FRAMES))
    with h5py.File(tracked, "r") as f:
        t = f["video/t_s"][()]
        joints = f["tracking/joints"][()]
    np.testing.assert_allclose(values[:, 0], t, atol=1e-4)
    cols = [rows[0].index(f"{j}_{a}") for j in JOINTS for a in "xyz"]
    np.testing.assert_allclose(values[:, cols], joints.reshape(N_FRAMES, -1), atol=1e-5)
    assert sha256(tracked) == before


def test_export_bvh_to_stdout(tracked):
    result = ok("export", tracked, "--bvh", "-")
    assert result.stderr == ""
    bvh = bvh_reader.parse(result.stdout)
    assert bvh.n_frames == N_FRAMES
    assert bvh.frame_time == pytest.approx(0.1)
    assert bvh.joints[0].name == "Hips"


def test_export_files_replace_existing_ones_atomically(tracked, tmp_path):
    before = sha256(tracked)
    csv_out, bvh_out = tmp_path / "a.csv", tmp_path / "a.bvh"
    csv_out.write_text("old\n")
    result = ok("export", tracked, "--csv", csv_out, "--bvh", bvh_out)
    assert result.stdout == result.stderr == ""
    assert csv_out.read_text() == ok("export", tracked, "--csv", "-").stdout
    assert bvh_out.read_text() == ok("export", tracked, "--bvh", "-").stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bvh", "a.csv"]
    assert sha256(tracked) == before


def test_export_that_cannot_write_leaves_existing_outputs(tracked, tmp_path, monkeypatch):
    import taichitrack.atomic

    def disk_full(src, dst):
        raise OSError(28, "No space left on device", str(src), None, str(dst))

    csv_out, bvh_out = tmp_path / "a.csv", tmp_path / "a.bvh"
    csv_out.write_text("old\n")
    bvh_out.write_text("old\n")
    monkeypatch.setattr(taichitrack.atomic.os, "replace", disk_full)
    result = invoke("export", tracked, "--csv", csv_out, "--bvh", bvh_out)
    error_line(result, "No space left on device", code=3)
    assert csv_out.read_text() == bvh_out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bvh", "a.csv"]


def test_export_never_overwrites_the_session(tracked, copy_of):
    path = copy_of(tracked)
    before = sha256(path)
    error_line(invoke("export", path, "--csv", path), path, "is one of the inputs", code=3)
    error_line(invoke("export", path, "--bvh", path.parent / "." / path.name),
               "is one of the inputs")
    assert sha256(path) == before


@pytest.mark.parametrize("args, words", [
    ([], ["--csv", "--bvh"]),
    (["--csv", "-", "--bvh", "-"], ["stdout"]),
    (["--csv", "same.txt", "--bvh", "./same.txt"], ["different files"]),
])
def test_export_usage_errors(args, words, tracked, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    usage_error(invoke("export", tracked, *args), *words)
    assert list(tmp_path.iterdir()) == []


def test_export_into_a_folder_or_missing_folder(tracked, tmp_path):
    usage_error(invoke("export", tracked, "--csv", tmp_path), "--csv", "directory")
    out = tmp_path / "nowhere" / "a.csv"
    error_line(invoke("export", tracked, "--csv", out), out, "does not exist", code=3)
    assert list(tmp_path.iterdir()) == []


# -- evaluate ------------------------------------------------------------------------------
def test_evaluate_json(tracked):
    before = sha256(tracked)
    result = ok("evaluate", tracked, "--json")
    assert result.stderr == ""
    r = json.loads(result.stdout)
    assert r["frames"] == N_FRAMES
    assert list(r["per_joint_mm"]) == list(JOINTS) and len(JOINTS) == 15
    for key in ("mpjpe_mm", "root_relative_mpjpe_mm", "angle_error_deg"):
        assert np.isfinite(r[key]) and r[key] > 0, key
    assert all(np.isfinite(v) and v > 0 for v in r["per_joint_mm"].values())
    # the same number from the file directly
    with h5py.File(tracked, "r") as f:
        err = np.linalg.norm(f["tracking/joints"][()] - f["ground_truth/joints"][()], axis=2)
    assert r["mpjpe_mm"] == pytest.approx(1000 * err.mean(), rel=1e-9)
    assert r["mpjpe_mm"] == pytest.approx(np.mean(list(r["per_joint_mm"].values())))
    assert sha256(tracked) == before


def test_evaluate_text(tracked):
    text = ok("evaluate", tracked).stdout
    assert "MPJPE" in text and "joint-angle error" in text
    assert all(j in text for j in JOINTS)


# -- info ----------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["session", "tracked"])
def test_info_json(which, request):
    path = request.getfixturevalue(which)
    before = sha256(path)
    result = ok("info", path, "--json")
    assert result.stderr == ""
    d = json.loads(result.stdout)
    assert d["duration_s"] == pytest.approx(SECONDS + 0.1)
    assert d["video_frames"] == N_FRAMES
    assert isinstance(d["accel_frames"], int) and 100 <= d["accel_frames"] <= 130  # ~30 Hz
    assert d["crc_failures"] == 0
    assert isinstance(d["lost_frames"], int) and d["lost_frames"] >= 0
    assert d["tracked"] is (which == "tracked")
    assert sha256(path) == before


def test_info_text(tracked):
    text = ok("info", tracked).stdout
    assert "video_frames" in text and str(N_FRAMES) in text and "tracked" in text


# -- real processes: what reaches a terminal -----------------------------------------------
def run_cli(*args, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run([sys.executable, "-m", "taichitrack.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=120, **kwargs)


@pytest.mark.parametrize("command", ["info", "evaluate", "export", "track"])
def test_subprocess_bad_input_has_no_traceback(command, tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("not a session\n")
    extra = ["--csv", tmp_path / "out.csv"] if command == "export" else []
    p = run_cli(command, path, *extra)
    assert p.returncode == 2
    assert "Traceback" not in p.stdout + p.stderr
    assert p.stdout == ""
    assert p.stderr.strip() == (f"taichitrack: error: {path}: not an HDF5 file (a session "
                                "file is HDF5)")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["notes.h5"]


def test_subprocess_simulate_refuses_existing(session):
    before = sha256(session)
    p = run_cli("simulate", "--motion", "tai-chi", "-o", session)
    assert p.returncode == 3 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"taichitrack: error: {session}: already exists; refusing to " \
                               "overwrite it"
    assert sha256(session) == before


def test_subprocess_output_is_whole_through_a_pipe(tracked, tmp_path):
    """The command ends without Python's teardown (``taichitrack.cli.run``): what it wrote
    to a pipe arrives whole, the same as to a file, and the exit code is main's."""
    out = tmp_path / "a.csv"
    p = run_cli("export", tracked, "--csv", "-")
    assert p.returncode == 0, p.stderr
    assert ok("export", tracked, "--csv", out) and p.stdout == out.read_text()
    assert len(p.stdout.splitlines()) == N_FRAMES + 1
    assert run_cli("--version").stdout.startswith("taichitrack, version")


_BUFFERED_MAIN = ("import sys, taichitrack.cli as c\n"
                  "def main():\n"
                  "    sys.stdout.write('x' * int(sys.argv[1]) + '\\n')  # left buffered\n"
                  "c.main = main\n"
                  "c.run()\n")


def _buffered(stdout, size: int) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-c", _BUFFERED_MAIN, str(size)], stdout=stdout,
                          stderr=subprocess.PIPE, text=True, env=env, timeout=120)


def test_run_flushes_what_is_left_in_the_buffers():
    """Output still buffered when main ends reaches a pipe whole; output that cannot be
    written (a full disk) is one line on stderr and exit code 120, as Python's own exit
    gives, not a silent success."""
    for size in (100, 100000):  # within the buffer, and beyond it
        p = _buffered(subprocess.PIPE, size)
        assert p.returncode == 0 and p.stdout == "x" * size + "\n", p.stderr
    if not os.path.exists("/dev/full"):
        return
    with open("/dev/full", "w") as full:
        p = _buffered(full, 100)
    assert p.returncode == 120
    assert p.stderr.strip() == "taichitrack: error: output lost: No space left on device"


def test_run_with_a_stream_closed_at_the_start():
    """Started with stdout closed (``>&-``), Python has no sys.stdout: the command still
    ends with its own exit code."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run(f"'{sys.executable}' -m taichitrack.cli --version >&-", shell=True,
                       stderr=subprocess.PIPE, text=True, env=env, timeout=120)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr


class _Exited(Exception):
    pass


@pytest.mark.parametrize("end, code, said", [(None, 0, ""), (0, 0, ""), (3, 3, ""),
                                             ("stopped", 1, "stopped\n")])
def test_run_ends_with_mains_exit_code(monkeypatch, capsys, end, code, said):
    """``run`` runs the exit handlers, then ends the process with main's exit code (a
    message for one prints it and exits 1, as Python does)."""
    import atexit

    import taichitrack.cli as cli

    handlers = []

    def fake_main():
        print("result")
        if end is not None:
            raise SystemExit(end)

    def fake_exit(c):
        raise _Exited(c)

    monkeypatch.setattr(cli, "main", fake_main)
    monkeypatch.setattr(atexit, "_run_exitfuncs", lambda: handlers.append(1))
    monkeypatch.setattr(cli.os, "_exit", fake_exit)
    with pytest.raises(_Exited) as got:
        cli.run()
    assert got.value.args == (code,) and handlers == [1]
    out = capsys.readouterr()
    assert out.out == "result\n" and out.err == said


def test_run_exits_as_usual_while_a_thread_runs(monkeypatch):
    """A thread that is not a daemon still running: the usual exit (``sys.exit``), which
    waits for it, rather than cutting it off."""
    import threading

    import taichitrack.cli as cli

    def fake_exit(c):
        raise AssertionError("os._exit with a thread still running")

    monkeypatch.setattr(cli, "main", lambda: None)
    monkeypatch.setattr(cli.os, "_exit", fake_exit)
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        with pytest.raises(SystemExit) as got:
            cli.run()
        assert got.value.code == 0
    finally:
        stop.set()
        worker.join()


def test_subprocess_export_to_a_closed_pipe(tracked):
    """``taichitrack export S --csv - | head -0``: the reader is gone; no traceback."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "taichitrack.cli", "export", str(tracked),
                             "--csv", "-"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env)
    proc.stdout.close()  # before the command gets to write
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=120) == 0
    assert "Traceback" not in err and "Exception ignored" not in err, err
