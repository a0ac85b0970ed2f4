"""Commands that let people see a result: render, plot, report."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from ._common import _friendly, _refuse_inputs, _signals_interrupt

_COMPARE = click.option("--compare", type=click.Path(), metavar="OTHER.h5",
                        help="also show the tracking result in OTHER.h5 (the same recording "
                             "tracked otherwise, e.g. with --no-accel), in yellow")


def _file_output(out: str, suffixes: tuple[str, ...]) -> str:
    """The output's format (its suffix without the dot; "-" is stdout): a file name with one
    of ``suffixes``. Anything else is a usage error naming the problem."""
    if out == "-":
        return "-"
    p = Path(out)
    if not out or out.endswith(("/", os.sep)) or p.is_dir():
        raise click.BadParameter(f"{out!r} is a folder; give a file name ending in "
                                 f"{' or '.join(suffixes)}", param_hint="'-o'")
    if p.name.lower() in suffixes:  # ".png": a hidden file with no name
        raise click.BadParameter(f"{out!r} has no name before its suffix",
                                 param_hint="'-o'")
    if p.suffix.lower() not in suffixes:
        raise click.BadParameter(f"cannot write '{p.suffix or p.name}' files; give "
                                 f"{', '.join(suffixes)}", param_hint="'-o'")
    return p.suffix.lower()[1:]


def _write_bytes(out: str, data: bytes) -> None:
    """``data`` to the file ``out`` atomically, or to stdout for ``-``."""
    from ..atomic import atomic_path

    if out == "-":
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return
    with atomic_path(out) as tmp:
        Path(tmp).write_bytes(data)


@click.command()
@click.argument("session", type=click.Path())
@click.option("-o", "--output", "out", required=True, type=click.Path(),
              metavar="OUT.mp4|OUT.avi|OUT.webm|FOLDER",
              help="video file (.mp4, .avi; .webm plays in web browsers) or a folder for "
                   "PNG frames")
@click.option("--layout", type=click.Choice(["overlay", "fig6"]), default="overlay",
              show_default=True, help="the overlay alone, or the paper's Fig. 6: image, "
                                      "silhouette, model silhouette and overlay side by side")
@_COMPARE
@click.option("--truth", is_flag=True, help="also draw the ground truth (simulated sessions), "
                                            "in green")
@click.option("--draw", type=click.Choice(["both", "outline", "wireframe"]), default="both",
              show_default=True, help="the model's projected shapes, the joints' wire-frame "
                                      "or both")
@click.option("--scale", type=click.FloatRange(min=0.25, max=8), default=None,
              help="output pixels per camera pixel  [default: the smallest whole number "
                   "giving frames at least 480 px tall]")
@click.option("--max-frames", type=click.IntRange(min=1), help="render only the first N "
                                                               "frames")
@click.option("--quiet", is_flag=True, help="no progress bar or summary")
@_friendly
def render(session, out, layout, compare, truth, draw, scale, max_frames, quiet):
    """Draw the tracked posture over every video frame of SESSION.

    Left limbs are drawn in azure, right limbs in orange; the caption gives the time and
    each body part's confidence (T torso, UA upper arms, FA forearms, TH thighs, SH shanks,
    left bar then right). The output appears only once complete.
    """
    from ..visualise.video import RenderOptions, render_session

    _refuse_inputs(out, session, compare)
    opts = RenderOptions(layout=layout, compare=compare, truth=truth, scale=scale, draw=draw,
                         max_frames=max_frames)
    with _signals_interrupt():
        n, tracked, (w, h) = render_session(session, out, opts, progress=not quiet)
    if not quiet:
        note = "" if tracked == n else f"; the last {n - tracked} are not tracked"
        click.echo(f"rendered {n} frames ({w}x{h}{note}) -> {out}", err=True)


@click.command(short_help="Plot the joint angles over time, one panel per limb.")
@click.argument("session", type=click.Path())
@click.option("-o", "--output", "out", required=True, metavar="FILE|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="image file (.png, .svg or .pdf); '-' writes PNG to stdout")
@click.option("--joints", "joints", multiple=True, metavar="NAMES",
              help="joints to plot, comma-separated or repeated: torso, l_shoulder, "
                   "l_elbow, r_shoulder, r_elbow, l_hip, l_knee, r_hip, r_knee, or angle "
                   "names such as l_elbow_flexion  [default: all]")
@_COMPARE
@click.option("--no-truth", is_flag=True, help="leave out the ground truth even where the "
                                               "session has one")
@_friendly
def plot(session, out, joints, compare, no_truth):
    """Plot SESSION's joint angles over time, one panel per limb (ground truth dashed,
    compared run dotted)."""
    from ..session import Session
    from ..visualise.plots import FORMATS, angle_figure, figure_bytes, select_panels
    from ..visualise.runs import compared_run, tracked_run, truth_run

    if out == "-" and sys.stdout.isatty():
        raise click.UsageError("refusing to write a PNG image to the terminal; redirect "
                               "stdout or give -o FILE")
    fmt = _file_output(out, tuple(f".{f}" for f in FORMATS)).replace("-", "png")
    names = [n.strip() for j in joints for n in j.split(",") if n.strip()]
    panels = select_panels(names)
    _refuse_inputs(out, session, compare)
    with Session.open(session) as s:
        run = tracked_run(s)
        others = [compared_run(s, compare)] if compare else []
        truth = None if no_truth else truth_run(s)
        times = s.video_times
    with _signals_interrupt():
        fig = angle_figure(times, run, truth, others, panels, title=Path(session).name)
        _write_bytes(out, figure_bytes(fig, fmt))


@click.command(short_help="Write one self-contained HTML page about a session.")
@click.argument("session", type=click.Path())
@click.option("-o", "--output", "out", required=True, metavar="FILE.html|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="the HTML page ('-': stdout)")
@_COMPARE
@click.option("--frames", "strip", default=8, show_default=True, type=click.IntRange(0, 100),
              help="overlay frames in the page's strip")
@click.option("--quiet", is_flag=True, help="no progress bar")
@_friendly
def report(session, out, compare, strip, quiet):
    """Write one self-contained HTML page about SESSION: the recording, the tracking
    settings, accuracy (where there is ground truth), plots and overlay frames. Every image
    is embedded; the page needs no server or internet."""
    from ..visualise.report import session_report

    _file_output(out, (".html", ".htm"))
    _refuse_inputs(out, session, compare)
    with _signals_interrupt():
        page = session_report(session, compare, strip, progress=not quiet)
        _write_bytes(out, page.encode("utf-8"))
