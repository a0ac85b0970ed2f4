"""Commands that calibrate: the camera (intrinsics, the floor's world frame), the sensors."""

from __future__ import annotations

import os
import sys

import click

from ._common import _friendly, _refuse_inputs, no_stdout


@click.group(short_help="Calibrate the camera or the accelerometers.")
def calibrate():
    """Calibrate the camera (intrinsics and the world frame of a board on the floor) or the
    accelerometers (six positions), docs/calibration.md."""


def _check_output(output, force, inputs):
    """Refuse an output that exists (unless --force), sits in no folder, or is an input."""
    from ..errors import OutputError

    no_stdout(output, "a calibration file", "")
    _refuse_inputs(output, *inputs)
    if os.path.lexists(output) and not force:
        raise OutputError(output, "already exists; refusing to overwrite it (--force "
                                  "replaces it)")
    folder = os.path.dirname(output) or "."
    if not os.path.isdir(folder):
        raise OutputError(output, f"folder {folder} does not exist")


@calibrate.command("camera")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(), metavar="IMAGES...|VIDEO")
@click.option("--board", default="9x6", show_default=True, metavar="COLSxROWS",
              help="inner corners of the chessboard, columns x rows (9x6: 10 x 7 squares)")
@click.option("--square", required=True, type=float, metavar="METRES",
              help="side of one square of the board on the floor, metres")
@click.option("--floor", "floor", type=click.Path(dir_okay=False), metavar="IMAGE",
              help="the view of the board lying on the floor [default: the last image, or "
                   "the last frame of the video with the board]")
@click.option("--max-views", default=40, show_default=True, type=click.IntRange(min=3),
              help="most video frames used for the intrinsics")
@click.option("--k3", "estimate_k3", is_flag=True,
              help="fit k3 too (wide-angle lenses); else k3 = 0")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="camera file to write (OpenCV YAML, CONVENTIONS.md)")
@click.option("--force", is_flag=True, help="replace an existing output file")
@click.option("--verbose", is_flag=True, help="list every view's reprojection error")
@click.option("--quiet", is_flag=True, help="no progress bar or summary")
@_friendly
def calibrate_camera(inputs, board, square, floor, max_views, estimate_k3, output, force,
                     verbose, quiet):
    """Calibrate the camera from chessboard views: image files, or one video file.

    The intrinsics come from every view; the camera's pose from the floor view, a view of
    the board lying flat on the floor, which defines the world frame. Seen as printed,
    with the short end whose corner squares are black on the left: the origin is the
    bottom-left inner corner, x runs right, y up the page, z out of it (up from the
    floor); docs/calibration.md. Prints the reprojection error; writes the camera file
    atomically.
    """
    from tqdm import tqdm

    from ..capture.board import Board
    from ..capture.camera_calibration import calibrate_camera as run_calibration
    from ..capture.camera_calibration import format_report, write_camera

    _check_output(output, force, list(inputs) + [floor])
    b = Board.parse(board, square)
    bar = tqdm(desc="calibrate", unit="view" if len(inputs) > 1 else "frame", leave=False,
               disable=quiet or not sys.stderr.isatty())

    def progress(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        result = run_calibration(inputs, b, floor=floor, max_views=max_views,
                                 estimate_k3=estimate_k3, progress=progress)
    finally:
        bar.close()
    write_camera(output, result.camera, overwrite=force)
    if not quiet:
        click.echo(format_report(result, per_view=verbose), err=True)
        click.echo(f"wrote {output}", err=True)


@calibrate.command("accel")
@click.argument("serial_log", type=click.Path())
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="calibration file to write (TOML, docs/calibration.md)")
@click.option("--min-hold", default=1.0, show_default=True, type=click.FloatRange(min=0.1),
              metavar="SECONDS", help="shortest still hold of a position that counts, s")
@click.option("--force", is_flag=True, help="replace an existing output file")
@click.option("--quiet", is_flag=True, help="no summary")
@_friendly
def calibrate_accel(serial_log, output, min_hold, force, quiet):
    """Calibrate the nine accelerometers (offset and scale per axis) from a serial log of
    six still positions: each sensor's x, y and z axis pointing up, then down."""
    from ..capture.accel_calibration import (
        calibrate_accel_log,
        format_report,
        save_accel_calibration,
    )

    _check_output(output, force, [serial_log])
    result = calibrate_accel_log(serial_log, min_hold_s=min_hold)
    save_accel_calibration(output, result.calibration, source=os.path.basename(serial_log),
                           residual_g=result.residual_g,
                           still_stretches=result.still_stretches, overwrite=force)
    if not quiet:
        click.echo(format_report(result), err=True)
        click.echo(f"wrote {output}", err=True)
