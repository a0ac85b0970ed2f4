"""Fitting the subject file's hard-to-measure measurements to the recording before tracking
(TrackSettings.subject_fit, ``track --fit-subject``, ``export --subject``)."""

from __future__ import annotations

import shutil
from dataclasses import replace

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import h5py
import pytest
from clitools import error_line, invoke, ok, usage_error

from taichitrack.body.model import BodyModel
from taichitrack.body.subject import HARD, Measurements, Subject
from taichitrack.evaluate import evaluate
from taichitrack.filter import tracker as T
from taichitrack.filter.run import track_session
from taichitrack.filter.settings import TrackSettings
from taichitrack.session import Session, write_tracking
from taichitrack.session import format as fmt

#: the subject file's errors of the rough session: what a hurried tape measure gives
ROUGH = {"thigh_length": 1.25, "upper_arm_length": 0.8, "shoulder_width": 1.2}


@pytest.fixture(scope="module")
def rough(tmp_path_factory):
    """A 7 s circling session (the arms swing out sideways and up: their length shows)
    whose subject file has ROUGH's errors on top of the simulator's; and its true
    subject."""
    path = tmp_path_factory.mktemp("fit") / "rough.h5"
    ok("simulate", "--motion", "circling", "--seconds", 7, "--seed", 4, "-o", path, "--quiet")
    with Session.open(path) as s:
        true = s.ground_truth["subject"]
    file = replace(true, measurements=true.measurements.scaled(**ROUGH))
    with h5py.File(path, "r+") as f:  # a test's own copy: the file as the user wrote it
        fmt.set_text_attr(f[fmt.SUBJECT], "toml", file.to_toml())
    return path, true


def _errors(subject: Subject, true: Subject) -> dict:
    return {k: abs(getattr(subject.measurements, k) / getattr(true.measurements, k) - 1)
            for k in HARD}


def test_fitted_subject_undoes_default_params():
    """fitted_subject reads the measurements back from their 12 parameters: the same
    measurements, the rest of the subject (its mounting included) the file's."""
    m = Measurements(shoulder_width=0.42, shoulder_drop=0.05, hip_width=0.22, hip_drop=0.09,
                     upper_arm_length=0.33, thigh_length=0.45)
    subject = Subject(m, name="someone")
    model = BodyModel(subject)
    back = model.fitted_subject(model.default_params())
    for k in HARD:
        assert getattr(back.measurements, k) == pytest.approx(getattr(m, k), abs=1e-12)
    assert back.mounting == subject.mounting and back.shape == subject.shape
    assert back.name == "someone"


def test_fitted_subject_averages_the_sides_and_keeps_the_drops_positive():
    model = BodyModel(Subject())
    p = model.default_params().reshape(4, 3)
    p[0, 2], p[1, 2] = 0.30, 0.34  # upper arms
    p[2, 2], p[3, 2] = 0.40, 0.46  # thighs
    p[:2, 1] = model.m.torso_length + 0.01  # shoulders above the torso's top
    p[2:, 1] = 0.02  # hips above the pelvis
    m = model.fitted_subject(p.reshape(-1)).measurements
    assert m.upper_arm_length == pytest.approx(0.32) and m.thigh_length == pytest.approx(0.43)
    assert m.shoulder_drop == 1e-3 and m.hip_drop == 1e-3


def test_settings_fit_the_subject_only_when_asked_and_with_the_camera():
    assert not TrackSettings().subject_fit and not TrackSettings(method="paper").subject_fit
    with pytest.raises(ValueError, match="needs the camera"):
        TrackSettings(use_video=False, subject_fit=True)
    for bad in (0.0, 0.6):
        with pytest.raises(ValueError, match="subject_fit_sd"):
            TrackSettings(subject_fit_sd=bad)


def test_the_fitting_pass_comes_first_loose_and_on_every_other_frame(rough, monkeypatch):
    """The first filter is the fitting pass: its prior subject_fit_sd wide, its frames
    0.2 s apart (every other one at 10 fps, the filter's period with them), no refinement;
    the tracking's filter then starts from the fitted subject, and the result reports the
    subject as tracked (its session-wide parameters)."""
    path, _ = rough
    made = []
    init = T.Tracker.__init__

    def spy(self, model, geom, settings, dt):
        init(self, model, geom, settings, dt)
        made.append((model, settings, dt))

    steps = []
    step = T.Tracker.step

    def counted(self, *args, **kwargs):
        steps.append(id(self))
        return step(self, *args, **kwargs)

    monkeypatch.setattr(T.Tracker, "__init__", spy)
    monkeypatch.setattr(T.Tracker, "step", counted)
    with Session.open(path) as s:
        res = track_session(s, TrackSettings(particles=30, refine="off", subject_fit=True),
                            progress=False, max_frames=21)
        file = s.subject
    (m_fit, s_fit, dt_fit), (m_track, s_track, dt_track) = made
    assert s_fit.param_prior == 0.2 and s_fit.refine == "off"
    assert s_track.param_prior == 0.05
    assert dt_fit == pytest.approx(2 * dt_track) and dt_track == pytest.approx(0.1)
    # frames 0, 2, .., 20, then every one; each start settles with init_iterations steps
    settle = TrackSettings().init_iterations
    first = steps[0]
    assert steps.count(first) == 11 + settle and len(steps) == 11 + 21 + 2 * settle
    assert m_fit.subject == file and m_track.subject != file
    assert res.subject == m_track.fitted_subject(res.states[0, 26:38])
    assert res.subject.measurements != file.measurements


def test_fitting_recovers_a_rough_subject_file(rough):
    """On a file 20-25 % off in three measurements, the fitted subject is nearer the truth
    in each of them, and the tracking is better than with the file's."""
    path, true = rough
    with Session.open(path) as s:
        gt = s.ground_truth
        fitted = track_session(s, TrackSettings(particles=200, subject_fit=True),
                               progress=False)
        unfitted = track_session(s, TrackSettings(particles=200), progress=False)
        file = s.subject
    before, after = _errors(file, true), _errors(fitted.subject, true)
    for k in ROUGH:
        assert after[k] < before[k], (k, before[k], after[k])
    assert unfitted.subject is None

    def mpjpe(r):
        return evaluate(r.joints, gt["joints"], r.states, gt["state"])["mpjpe_mm"]

    assert mpjpe(fitted) < mpjpe(unfitted)


def test_track_says_what_the_fit_changed_and_export_writes_the_subject(rough, tmp_path):
    path, _ = rough
    own = tmp_path / "s.h5"
    shutil.copy(path, own)
    said = ok("track", own, "--particles", "30", "--max-frames", "12", "--fit-subject").stderr
    line = [x for x in said.splitlines() if x.startswith("subject fitted to the recording:")]
    assert len(line) == 1 and "thigh" in line[0] and " -> " in line[0]
    toml = ok("export", own, "--subject", "-").stdout
    with Session.open(own) as s:
        want = BodyModel(s.subject).fitted_subject(s.tracking["state"][0, 26:38])
    written = tmp_path / "subject.toml"
    ok("export", own, "--subject", written)
    for got in (Subject.load(written), Subject.from_dict(tomllib.loads(toml))):
        for k in HARD:
            assert getattr(got.measurements, k) == pytest.approx(getattr(want.measurements, k),
                                                                  abs=1e-4)
    from taichitrack.visualise.runs import tracked_run

    with Session.open(own) as s:  # the pictures draw the subject as tracked
        assert tracked_run(s).subject.measurements == want.measurements
        t = s.tracking
    bad = tmp_path / "bad.h5"
    shutil.copy(own, bad)
    state = t["state"].copy()
    state[:, [28, 31]] = 0.0  # upper arms of no length
    write_tracking(bad, state, t["joints"], t["confidence"], t["settings"], t["elapsed_s"])
    error_line(invoke("render", bad, "-o", tmp_path / "o.avi", "--quiet"), str(bad),
               "bad subject parameters")
    error_line(invoke("export", bad, "--subject", tmp_path / "x.toml"), str(bad),
               "bad subject parameters")
    assert not (tmp_path / "x.toml").exists()
    ok("track", own, "--particles", "30", "--max-frames", "12")
    with Session.open(own) as s:
        assert s.tracking["settings"]["subject_fit"] is False
        assert tracked_run(s).subject.measurements == s.subject.measurements


def test_fit_subject_and_export_refuse_what_they_cannot_do(rough, tmp_path):
    path, _ = rough
    usage_error(invoke("track", path, "--no-video", "--fit-subject"), "--fit-subject",
                "--no-video")
    out = tmp_path / "same.txt"
    usage_error(invoke("export", path, "--csv", out, "--subject", out), "different files")
    usage_error(invoke("export", path, "--csv", "-", "--subject", "-"), "stdout")
    error_line(invoke("export", path, "--subject", out), str(path), "not tracked yet")
    assert not out.exists()


@pytest.fixture(scope="module")
def unfit(tmp_path_factory, framed):
    """Sessions whose silhouette is not the body's whole outline: a black shadow (the
    simulator's x4), the feet out of the picture (conftest's ``framed``); and one with a
    shadow twice the default's, which the shadow threshold takes out."""
    d = tmp_path_factory.mktemp("unfit")
    paths = {"feet-cut": framed[1]}
    for name, shadow in (("black", 4), ("shadow2", 2)):
        paths[name] = d / f"{name}.h5"
        ok("simulate", "--motion", "hands-on-hips", "--seconds", 3, "--seed", 2,
           "--shadow", shadow, "-o", paths[name], "--quiet")
    return paths


@pytest.mark.parametrize("name, why", [("black", "deep shadow"),
                                       ("feet-cut", "feet are out of the picture")])
def test_the_fit_is_declined_where_the_silhouette_is_not_the_whole_body(unfit, name, why):
    """There the fitting pass would fit the wrong body (docs/method.md): the fit is not
    made, the result says why, and the tracking is the one without it, bit for bit."""
    st = TrackSettings(particles=30, subject_fit=True)
    with Session.open(unfit[name]) as s:
        res = track_session(s, st, progress=False)
        plain = track_session(s, replace(st, subject_fit=False), progress=False)
    assert why in res.fit_declined
    assert res.subject is None and not res.settings.subject_fit  # stored as not fitted
    assert (res.states == plain.states).all() and plain.fit_declined == ""
    r = ok("track", unfit[name], "--particles", 30, "--fit-subject", stdout_empty=True)
    assert "--fit-subject declined: " in r.stderr and why in r.stderr
    assert "subject fitted to the recording" not in r.stderr


def test_a_shadow_the_threshold_takes_out_leaves_the_fit_alone(unfit):
    with Session.open(unfit["shadow2"]) as s:
        res = track_session(s, TrackSettings(particles=30, subject_fit=True), progress=False)
    assert res.shadow.lowered and not res.shadow.unresolved
    assert res.fit_declined == "" and res.subject is not None


def test_track_warns_of_a_shadow_deeper_than_the_threshold_takes_out(unfit):
    r = ok("track", unfit["black"], "--particles", 30, "--quiet", stdout_empty=True)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "a deep shadow joins the subject's silhouette" in lines[0]
    assert "--shadow-threshold" in lines[0]
    r = ok("track", unfit["shadow2"], "--particles", 30, "--quiet", stdout_empty=True)
    assert r.stderr == ""
