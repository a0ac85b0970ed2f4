"""``track`` warns when the subject is not framed whole at the start (taichitrack/cli/
_framing.py): with the feet out of the picture the distance from the camera is tracked
poorly (docs/method.md, "Framing")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from clitools import ok

from taichitrack.cli._framing import framing_problems

ROOT = Path(__file__).resolve().parents[1]


def _mask(rows, cols) -> np.ndarray:
    m = np.zeros((240, 320), np.uint8)
    m[rows, cols] = 1
    return m


def test_each_edge_the_silhouette_reaches_is_one_problem():
    assert framing_problems(_mask(slice(40, 210), slice(130, 190))) == []
    assert framing_problems(None) == []  # no silhouette to judge
    bottom = framing_problems(_mask(slice(80, 240), slice(130, 190)))
    assert len(bottom) == 1 and "feet are out of the picture" in bottom[0]
    top = framing_problems(_mask(slice(0, 200), slice(130, 190)))
    assert len(top) == 1 and "head is out of the picture" in top[0]
    side = framing_problems(_mask(slice(40, 210), slice(280, 320)))
    assert len(side) == 1 and "image's side" in side[0]
    assert len(framing_problems(_mask(slice(0, 240), slice(0, 320)))) == 3
    # a speck of noise at the edge is not the subject
    speck = _mask(slice(40, 210), slice(130, 190))
    speck[239, 10:12] = 1
    assert framing_problems(speck) == []


def test_track_warns_when_the_feet_are_out_of_the_picture(framed):
    whole, cut = framed
    res = ok("track", cut, "--particles", 40, "--quiet", stdout_empty=True)
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"taichitrack: warning: {cut}: ")
    assert "feet are out of the picture" in lines[0]
    res = ok("track", whole, "--particles", 40, "--quiet", stdout_empty=True)
    assert res.stderr == ""
    # without the camera there is no silhouette to judge
    assert ok("track", cut, "--particles", 40, "--quiet", "--no-video").stderr == ""


def test_a_session_just_written_is_checked_too(framed, capsys):
    """``record`` and ``import`` call ``check_recorded`` on the session they wrote, while it
    can still be recorded again."""
    from taichitrack.cli._framing import check_recorded

    whole, cut = framed
    check_recorded(cut)
    err = capsys.readouterr().err
    assert err.startswith(f"taichitrack: warning: {cut}: ") and "feet are out" in err
    check_recorded(whole)
    assert capsys.readouterr().err == ""


def test_import_checks_the_session_it_wrote(tmp_path, monkeypatch):
    import taichitrack.cli.sessions as cli_sessions

    checked = []
    monkeypatch.setattr(cli_sessions, "check_recorded", checked.append)
    loose = tmp_path / "loose"
    ok("simulate", "--motion", "hands-on-hips", "--seconds", 3, "--seed", 1, "--loose", loose,
       "--quiet")
    out = tmp_path / "imported.h5"
    ok("import", "--video", loose / "video.avi", "--serial-log", loose / "serial.log",
       "--camera-calib", loose / "camera.yaml", "--subject", loose / "subject.toml",
       "--background", loose / "background.avi", "-o", out, "--quiet")
    assert checked == [str(out)]



def test_the_framing_is_judged_in_the_cameras_own_image(framed):
    """Before the undistortion: its image has no edge of the real one's (with a pincushion
    lens the undistorted image's outer rows map outside the real image and stay empty)."""
    from taichitrack.cli._framing import first_silhouette
    from taichitrack.likelihoods.background import BackgroundModel, BackgroundSettings
    from taichitrack.session import Session

    _, cut = framed
    with Session.open(cut) as s:
        mask = first_silhouette(s)
        real = BackgroundModel.fit(s.background_frames(), BackgroundSettings()).segment(
            s.video_frame(0))
    assert np.array_equal(mask, real)


def test_a_check_that_cannot_be_made_only_warns(tmp_path, capsys):
    from taichitrack.cli._framing import check_recorded

    bad = tmp_path / "written.h5"
    bad.write_bytes(b"not a session")
    check_recorded(bad)  # no exception: the session was written, the check only warns
    err = capsys.readouterr().err
    assert err.startswith(f"taichitrack: warning: {bad}: the subject's framing could not be "
                          "checked (")
