"""The command line: thin click commands over the library.

Each command parses its options, calls the library and turns the library's errors into one
line on stderr and a non-zero exit code. Results go to stdout only where asked (``-``,
``--json``); progress and summaries go to stderr.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import sys

import click

from . import __version__
from .errors import TaichitrackError


def _fail(message: str, code: int):
    """One line on stderr, then exit with ``code``."""
    click.echo(f"taichitrack: error: {' '.join(str(message).split())}", err=True)
    sys.exit(code)


def _friendly(fn):
    """Turn library errors into ``taichitrack: error: <file>: <problem>`` and an exit code.

    Exit codes: 1 other errors, 2 bad input (InputError, bad values), 3 outputs that cannot
    be written (OutputError, OSError), 130 interrupted. Click's own usage errors (exit 2)
    pass through unchanged.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except TaichitrackError as exc:
            _fail(str(exc), exc.exit_code)
        except ValueError as exc:
            _fail(str(exc), 2)
        except BrokenPipeError:
            # the reader went away (``| head``): stop quietly, and keep Python's final flush
            # of stdout from printing a second BrokenPipeError
            with contextlib.suppress(OSError, ValueError, AttributeError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(0)
        except OSError as exc:
            where = exc.filename2 or exc.filename
            _fail(f"{where}: {exc.strerror or exc}" if where else str(exc), 3)
        except KeyboardInterrupt:
            click.echo("taichitrack: interrupted; nothing was written", err=True)
            sys.exit(130)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="taichitrack")
def main():
    """Track 3-D Tai-Chi posture from one webcam and nine body-worn accelerometers."""


@main.command()
@click.option("--motion", "motion_name", metavar="NAME",
              help="built-in motion: hands-on-hips, check-watch, circling, arms-folded, "
                   "extension, tai-chi")
@click.option("--bvh", "bvh_path", type=click.Path(dir_okay=False), help="drive it by a BVH clip")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="session file to create (never overwritten)")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="random seed")
@click.option("--seconds", type=float, help="length of the motion, s (default: the motion's)")
@click.option("--fps", default=10.0, show_default=True, help="video frame rate")
@click.option("--size", default="320x240", show_default=True, help="video size WxH")
@click.option("--measurement-error", default=0.05, show_default=True,
              help="relative error of the six hard-to-measure subject measurements")
@click.option("--accel-noise", default=1.0, show_default=True,
              help="accelerometer noise, times the default")
@click.option("--mounting-error-deg", default=0.0, show_default=True,
              help="random sensor mounting error, degrees")
@click.option("--shadow", default=1.0, show_default=True, help="shadow strength, times default")
@click.option("--flicker", default=1.0, show_default=True, help="flicker, times default")
@click.option("--yaw-deg", default=0.0, show_default=True,
              help="subject's heading relative to facing the camera, degrees")
@click.option("--quiet", is_flag=True, help="no progress bar")
@_friendly
def simulate(motion_name, bvh_path, output, seed, seconds, fps, size, measurement_error,
             accel_noise, mounting_error_deg, shadow, flicker, yaw_deg, quiet):
    """Write a complete simulated session (video, background, accelerometer frames, camera,
    subject, ground truth)."""
    from .errors import OutputError
    from .simulate.session import SimOptions, simulate_session

    if (motion_name is None) == (bvh_path is None):
        raise click.UsageError("give exactly one of --motion NAME or --bvh FILE")
    # say so before the work (the writer checks again when it creates the file)
    if os.path.lexists(output):
        raise OutputError(output, "already exists; refusing to overwrite it")
    folder = os.path.dirname(output) or "."
    if not os.path.isdir(folder):
        raise OutputError(output, f"folder {folder} does not exist")
    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WxH, got {size!r}", param_hint="--size") from None
    opts = SimOptions(fps=fps, width=w, height=h, seconds=seconds,
                      measurement_error=measurement_error, accel_noise=accel_noise,
                      mounting_error_deg=mounting_error_deg, shadow=shadow, flicker=flicker,
                      yaw_deg=yaw_deg)
    info = simulate_session(output, motion_name=motion_name, bvh_path=bvh_path, seed=seed,
                            options=opts, progress=not quiet)
    click.echo(f"wrote {output}: {info['video_frames']} video frames, "
               f"{info['accel_frames']} accelerometer frames, {info['duration_s']:.1f} s",
               err=True)


@main.command()
@click.argument("session", type=click.Path())
@click.option("--particles", default=500, show_default=True, type=click.IntRange(min=2),
              help="particles per body part")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="random seed (the same seed gives the same result)")
@click.option("--method", type=click.Choice(["default", "paper"]), default="default",
              show_default=True, help="taichitrack's method or the paper's as published")
@click.option("--estimate", type=click.Choice(["map", "mean"]), default=None,
              help="estimate per part: eq 18 MAP particle or the weighted mean")
@click.option("--no-accel", is_flag=True, help="ablation: ignore the accelerometers")
@click.option("--no-video", is_flag=True, help="ablation: ignore the camera")
@click.option("--max-frames", type=click.IntRange(min=3),
              help="track only the first N frames (the result covers those frames)")
@click.option("--quiet", is_flag=True, help="no progress bar or summary")
@_friendly
def track(session, particles, seed, method, estimate, no_accel, no_video, max_frames, quiet):
    """Track a session and store the result in it (recorded data is never touched)."""
    from .filter.run import track_session
    from .filter.settings import TrackSettings
    from .session import Session, write_tracking

    if no_accel and no_video:
        raise click.UsageError("--no-accel and --no-video together leave nothing to track "
                               "with; give at most one of them")
    settings = TrackSettings(particles=particles, seed=seed, method=method,
                             estimate=estimate or "", use_accel=not no_accel,
                             use_video=not no_video)
    with Session.open(session) as s:
        res = track_session(s, settings, progress=not quiet, max_frames=max_frames)
    write_tracking(session, res.states, res.joints, res.confidence, settings.to_dict(),
                   res.elapsed_s)
    if not quiet:
        n = res.states.shape[0]
        again = int((res.passes > 1).sum())
        click.echo(f"tracked {n} frames in {res.elapsed_s:.2f} s "
                   f"({n / res.elapsed_s:.0f} frames/s; {again} passed over again) "
                   f"-> {session}", err=True)


@main.command()
@click.argument("session", type=click.Path())
@click.option("--csv", "csv_out", metavar="FILE|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="joint angles and positions as CSV, one row per video frame")
@click.option("--bvh", "bvh_out", metavar="FILE|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="motion as BVH (Y up, centimetres)")
@_friendly
def export(session, csv_out, bvh_out):
    """Export the tracking result as CSV and/or BVH ('-': standard output).

    An existing output file is replaced atomically, and only once every requested output
    has been produced: a failed export leaves existing files as they were.
    """
    from .atomic import atomic_text
    from .body.model import BodyModel
    from .errors import InputError, OutputError
    from .export.bvh import write_bvh
    from .export.csv import write_csv
    from .session import Session

    if not csv_out and not bvh_out:
        raise click.UsageError("give --csv FILE and/or --bvh FILE ('-' for stdout)")
    if csv_out == "-" and bvh_out == "-":
        raise click.UsageError("only one of --csv and --bvh can go to stdout")
    outputs = [p for p in (csv_out, bvh_out) if p and p != "-"]
    if len(outputs) == 2 and os.path.abspath(outputs[0]) == os.path.abspath(outputs[1]):
        raise click.UsageError("--csv and --bvh must be different files")
    for out in outputs:
        if os.path.exists(out) and os.path.exists(session) and os.path.samefile(out, session):
            raise OutputError(out, "is the session file itself; refusing to overwrite it")
    with Session.open(session) as s:
        tr = s.tracking
        if tr is None:
            raise InputError(session, "not tracked yet (run: taichitrack track "
                                      f"{session})")
        times = s.video_times[: tr["state"].shape[0]]
        model = BodyModel(s.subject)
    # produce everything in memory first, so that a failure writes nothing anywhere
    texts = []
    if csv_out:
        buf = io.StringIO()
        write_csv(buf, times, tr["state"], tr["joints"], tr["confidence"])
        texts.append((csv_out, buf.getvalue()))
    if bvh_out:
        dt = float(times[1] - times[0]) if times.size > 1 else 0.1
        buf = io.StringIO()
        try:
            write_bvh(buf, model, tr["state"], dt)
        except ValueError as exc:
            raise InputError(session, f"/tracking cannot be exported as BVH ({exc})") from None
        texts.append((bvh_out, buf.getvalue()))
    # then replace the files together: all temporaries are written before any rename
    with contextlib.ExitStack() as stack:
        handles = [(stack.enter_context(atomic_text(path)), text) for path, text in texts]
        for fh, text in handles:
            fh.write(text)


@main.command()
@click.argument("session", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="one JSON object on stdout")
@_friendly
def evaluate(session, as_json):
    """Compare the tracking result with the session's ground truth."""
    from .errors import InputError
    from .evaluate import evaluate as run_eval
    from .evaluate import format_report
    from .session import Session

    with Session.open(session) as s:
        tr = s.tracking
        gt = s.ground_truth
    if tr is None:
        raise InputError(session, f"not tracked yet (run: taichitrack track {session})")
    if gt is None:
        raise InputError(session, "has no ground truth to evaluate against")
    n = tr["state"].shape[0]
    r = run_eval(tr["joints"], gt["joints"][:n], tr["state"], gt["state"][:n])
    r["settings"] = tr.get("settings", {})
    if as_json:
        click.echo(json.dumps(r, indent=None, sort_keys=False))
    else:
        click.echo(format_report(r))


@main.command()
@click.argument("session", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="one JSON object on stdout")
@_friendly
def info(session, as_json):
    """What a session file holds."""
    from .session import Session

    with Session.open(session) as s:
        d = s.info()
    if as_json:
        click.echo(json.dumps(d, default=_jsonable))
    else:
        for k, v in d.items():
            v = _jsonable(v)
            click.echo(f"{k:<22s} {f'{v:.6g}' if isinstance(v, float) else v}")


def _jsonable(v):
    try:
        import numpy as np

        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            return v.tolist()
    except ImportError:  # pragma: no cover
        pass
    return v if isinstance(v, (str, int, float, bool, type(None), list, dict)) else str(v)


if __name__ == "__main__":  # pragma: no cover
    main()
