"""Commands that make session files: simulate and import."""

from __future__ import annotations

import math
import os

import click

from ._common import _friendly, no_stdout
from ._framing import check_recorded

#: the largest --shadow (the default shadow's strength, 0.25, times 4: black) and --flicker
#: (the default's 3 % amplitude times 30: 90 %) factors
SHADOW_MAX, FLICKER_MAX = 4.0, 30.0


@click.command(short_help="Write a complete simulated session, ground truth included.")
@click.option("--motion", "motion_name", metavar="NAME",
              help="built-in motion: hands-on-hips, check-watch, circling, arms-folded, "
                   "extension, tai-chi")
@click.option("--bvh", "bvh_path", type=click.Path(dir_okay=False), help="drive it by a BVH clip")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="session file to create (never overwritten); required without --loose")
@click.option("--loose", "loose_dir", metavar="DIR", type=click.Path(file_okay=False),
              help="write the session as loose files for 'import' (video.avi, background.avi, "
                   "serial.log, camera.yaml, subject.toml, ground_truth.npz; docs/import.md)")
@click.option("--line-errors", default=0, show_default=True, type=click.IntRange(min=0),
              help="with --loose: damage N frames of serial.log as a noisy line would")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="random seed")
@click.option("--seconds", type=float,
              help="a built-in motion: its length, s, the motion time-scaled to it (the "
                   "reference hold kept: shorter is faster, and harder to track; more than "
                   "2.5 s); a BVH clip: cut to this length [default: the motion's own]")
@click.option("--fps", default=10.0, show_default=True, help="video frame rate")
@click.option("--size", default="320x240", show_default=True, help="video size WxH")
@click.option("--measurement-error", default=0.05, show_default=True,
              help="relative error of the six hard-to-measure subject measurements")
@click.option("--accel-noise", default=1.0, show_default=True,
              help="accelerometer noise, times the default")
@click.option("--mounting-error-deg", default=0.0, show_default=True,
              help="random sensor mounting error, degrees")
@click.option("--shadow", default=1.0, show_default=True,
              help="shadow strength, times the default (0..4; 4: a black shadow)")
@click.option("--flicker", default=1.0, show_default=True,
              help="lighting flicker's amplitude, times the default (0..30)")
@click.option("--yaw-deg", default=0.0, show_default=True,
              help="subject's heading relative to facing the camera, degrees")
@click.option("--quiet", is_flag=True, help="no progress bar")
@_friendly
def simulate(motion_name, bvh_path, output, loose_dir, line_errors, seed, seconds, fps, size,
             measurement_error, accel_noise, mounting_error_deg, shadow, flicker, yaw_deg,
             quiet):
    """Write a complete simulated session (video, background, accelerometer frames, camera,
    subject, ground truth).

    With --loose DIR the session is written as the loose files another recording tool
    would leave, for 'taichitrack import' (DIR/README.txt says how); -o then also writes
    the same simulation as a session file.
    """
    from ..errors import OutputError
    from ..simulate.session import SimOptions, simulate_session

    if (motion_name is None) == (bvh_path is None):
        raise click.UsageError("give exactly one of --motion NAME or --bvh FILE")
    if output is None and loose_dir is None:
        raise click.UsageError("give -o FILE and/or --loose DIR")
    if line_errors and loose_dir is None:
        raise click.UsageError("--line-errors needs --loose DIR (it damages serial.log)")
    # say so before the work (the writer checks again when it creates the file)
    no_stdout(output, "a session file", ".h5")
    if output is not None:
        if os.path.lexists(output):
            raise OutputError(output, "already exists; refusing to overwrite it")
        folder = os.path.dirname(output) or "."
        if not os.path.isdir(folder):
            raise OutputError(output, f"folder {folder} does not exist")
    if loose_dir is not None:
        from ..simulate.loose import check_loose_folder

        check_loose_folder(loose_dir)
    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WxH, got {size!r}", param_hint="--size") from None
    for hint, v, most in (("--accel-noise", accel_noise, None), ("--shadow", shadow, SHADOW_MAX),
                          ("--flicker", flicker, FLICKER_MAX)):
        if not (v >= 0 and math.isfinite(v)) or (most is not None and v > most):
            span = "of at least 0" if most is None else f"in 0..{most:g}"
            raise click.BadParameter(f"expected a factor of the default {span}, got {v:g}",
                                     param_hint=hint)
    opts = SimOptions(fps=fps, width=w, height=h, seconds=seconds,
                      measurement_error=measurement_error, accel_noise=accel_noise,
                      mounting_error_deg=mounting_error_deg, shadow=shadow, flicker=flicker,
                      yaw_deg=yaw_deg)
    if loose_dir is not None:
        from ..simulate.loose import simulate_loose

        info = simulate_loose(loose_dir, motion_name=motion_name, bvh_path=bvh_path,
                              seed=seed, options=opts, session_path=output,
                              line_errors=line_errors, progress=not quiet)
        also = f" and {output}" if output is not None else ""
        click.echo(f"wrote {loose_dir}/ (see README.txt){also}: {info['video_frames']} video "
                   f"frames, {info['accel_frames']} accelerometer frames "
                   f"({len(info['damaged_frames'])} damaged), {info['duration_s']:.1f} s",
                   err=True)
        return
    info = simulate_session(output, motion_name=motion_name, bvh_path=bvh_path, seed=seed,
                            options=opts, progress=not quiet)
    click.echo(f"wrote {output}: {info['video_frames']} video frames, "
               f"{info['accel_frames']} accelerometer frames, {info['duration_s']:.1f} s",
               err=True)


@click.command("import", short_help="Make a session file from another tool's recording.")
@click.option("--video", required=True, type=click.Path(),
              help="the session's video: any file OpenCV reads")
@click.option("--serial-log", required=True, type=click.Path(),
              help="the sensor box's frames back to back, as they came off the wire")
@click.option("--camera-calib", required=True, type=click.Path(),
              help="the camera file (OpenCV FileStorage YAML, CONVENTIONS.md)")
@click.option("--subject", "subject_path", required=True, type=click.Path(),
              help="the subject file (TOML, docs/subject-file.md)")
@click.option("--background", type=click.Path(), help="a video of the empty scene")
@click.option("--accel-offset", default=0.0, show_default=True, type=float, metavar="SECONDS",
              help="when the serial log's first complete frame was sampled, s after video "
                   "frame 0")
@click.option("--fps", "fps", type=float,
              help="the video's frame rate, when the file declares none or a wrong one")
@click.option("--accel-calib", type=click.Path(dir_okay=False),
              help="per-axis accelerometer calibration (taichitrack calibrate accel)")
@click.option("--ground-truth", type=click.Path(),
              help="a simulation's ground_truth.npz (simulate --loose) to store with it")
@click.option("-o", "--output", required=True, type=click.Path(),
              help="session file to create (never overwritten)")
@click.option("--quiet", is_flag=True, help="no progress bar or summary")
@_friendly
def import_(video, serial_log, camera_calib, subject_path, background, accel_offset, fps,
            accel_calib, ground_truth, output, quiet):
    """Make a session file from a video, a serial log, the camera file and the subject file
    recorded by other tools (docs/import.md).

    Video frame i is at i / fps (the file's frame rate unless --fps); the serial log's
    first complete frame was sampled at video frame 0 plus --accel-offset.
    """
    from ..capture.importer import import_session

    no_stdout(output, "a session file", ".h5")
    calibration = None
    if accel_calib is not None:
        from ..capture.accel_calibration import load_accel_calibration

        calibration = load_accel_calibration(accel_calib)
    info = import_session(output, video, serial_log, camera_calib, subject_path,
                          background=background, accel_offset_s=accel_offset, fps=fps,
                          ground_truth=ground_truth, calibration=calibration,
                          progress=not quiet)
    for warning in info["warnings"]:
        click.echo(f"taichitrack: warning: {warning}", err=True)
    check_recorded(output)
    if not quiet:
        click.echo(f"wrote {output}: {info['video_frames']} video frames at "
                   f"{info['fps']:g} fps, {info['background_frames']} background frames, "
                   f"{info['accel_frames']} accelerometer frames (CRC failures "
                   f"{info['crc_failures']}, lost {info['lost_frames']}, bytes dropped "
                   f"{info['bytes_dropped']}), {info['duration_s']:.1f} s", err=True)
