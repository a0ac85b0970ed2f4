"""Commands over a session file: track, export, evaluate, info."""

from __future__ import annotations

import contextlib
import io
import json
import os

import click

from ._common import _friendly, _jsonable, _refuse_inputs, distinct_sessions, each_session


@click.command(short_help="Track sessions; each result is stored in its session file.")
@click.argument("sessions", metavar="SESSION...", nargs=-1, required=True,
                type=click.Path())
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
@click.option("--refine/--no-refine", default=None,
              help="refine the whole trajectory against the recording afterwards (slower, "
                   "more accurate; use it for fast movements, which the default's check "
                   "of the silhouette's fit can miss) / the filter alone; by default only "
                   "the stretches the filter fits poorly are refined, and every stretch "
                   "when the subject starts turned 25° or more from the camera "
                   "(docs/method.md)")
@click.option("--starts", default=1, show_default=True, type=click.IntRange(min=1),
              help="with --refine: track N times (seeds SEED, SEED+1, ...) and keep, window "
                   "by window, the refined trajectory that fits the recording best")
@click.option("--max-frames", type=click.IntRange(min=3),
              help="track only the first N frames (the result covers those frames)")
@click.option("--shadow-threshold", type=click.FloatRange(0, 1, min_open=True, max_open=True),
              metavar="ALPHA", help="a pixel at most this share of the background's "
              "brightness (its colour kept) is the subject, not its shadow [default: chosen "
              "from the session's frames: 0.55, lowered by 0.05 at a time, to 0.4 at the "
              "lowest, while the subject's shadow is about as dark; 0.3 for a black shadow: "
              "docs/recording.md]")
@click.option("--foot-radius", type=click.FloatRange(0, 0.5, min_open=True), metavar="METRES",
              help="the feet's radius in the silhouette model [default: fitted to the first "
              "frame at the start, 0.75 to 1.5 times the subject file's foot_radius; "
              "--method paper: the subject file's]")
@click.option("--subject-sd", type=click.FloatRange(0, 0.5, min_open=True), metavar="SHARE",
              help="how far the 12 subject parameters may stray while tracking from where "
              "the start put them by the subject file: a standard deviation, SHARE of each "
              "upper-arm and thigh length and shoulder and hip half-width, SHARE x 0.5 m of "
              "each shoulder and hip height (within +-25 % and +-6 cm of the file's, "
              "whatever SHARE) [default: 0.05; 0.2 for rough measurements, 20 % off: "
              "better there, worse on good ones; docs/subject-file.md]")
@click.option("--fit-subject", is_flag=True,
              help="fit the subject file's six hard-to-measure measurements (shoulder and "
              "hip width and drop, upper-arm and thigh length) to the recording first, in "
              "a quicker pass over every other frame, and track with them: for rough "
              "measurements (20 % off: 35.5 -> 26.6 mm), in a well-lit, whole-body "
              "recording (a black shadow or feet out of the picture: far worse; "
              "docs/subject-file.md)")
@click.option("--quiet", is_flag=True, help="no progress bar or summary")
@_friendly
def track(sessions, particles, seed, method, estimate, no_accel, no_video, refine, starts,
          max_frames, shadow_threshold, foot_radius, subject_sd, fit_subject, quiet):
    """Track sessions and store each one's result in it (recorded data is never touched).

    Several session files are tracked one after another with the same options, in one
    process (the kernels compiled or loaded once); one that cannot be tracked gets its
    error line and leaves its file as it was, and the others go on (the exit code is then
    the first failure's)."""
    from ..filter import warmup
    from ..filter.settings import TrackSettings

    distinct_sessions(sessions)
    if no_accel and no_video:
        raise click.UsageError("--no-accel and --no-video together leave nothing to track "
                               "with; give at most one of them")
    if refine and no_video:
        raise click.UsageError("--refine needs the camera; it cannot be used with --no-video")
    if starts > 1 and not refine:
        raise click.UsageError("--starts needs --refine (it chooses between refined runs)")
    if shadow_threshold is not None and no_video:
        raise click.UsageError("--shadow-threshold is for the camera's silhouettes; it "
                               "cannot be used with --no-video")
    if foot_radius is not None and no_video:
        raise click.UsageError("--foot-radius is for the camera's silhouettes; it cannot be "
                               "used with --no-video")
    if fit_subject and no_video:
        raise click.UsageError("--fit-subject fits the subject to the camera's silhouettes; "
                               "it cannot be used with --no-video")
    settings = TrackSettings(particles=particles, seed=seed, method=method,
                             estimate=estimate or "", use_accel=not no_accel,
                             use_video=not no_video, starts=starts,
                             shadow_threshold=shadow_threshold, foot_radius_m=foot_radius,
                             refine={True: "all", False: "off", None: None}[refine],
                             subject_fit=fit_subject,
                             **({} if subject_sd is None else {"param_prior": subject_sd}))
    started = []  # the cold-start helper, once: for the first file that opens

    def helper():
        if started:
            return None
        started.append(warmup.start())  # on a cold Numba cache only (else None)
        return started[0]

    try:
        each_session(sessions, lambda path: _track_one(path, settings, max_frames, quiet,
                                                       helper), "tracked", headers=not quiet)
    finally:
        for h in started:
            warmup.stop(h)


def _track_one(session, settings, max_frames, quiet, helper) -> None:
    """``track`` of one session file with TrackSettings ``settings``; ``helper()``: the
    cold-start helper (filter.warmup) to track with, or None, asked once the file opens."""
    from ..session import Session, check_room, write_tracking
    from ._framing import first_silhouette, framing_problems, warn

    with Session.open(session) as s:
        from ..filter.run import track_session

        # before the work, not after it: the result is stored in the session file
        check_room(session, min(s.n_video_frames, max_frames or s.n_video_frames))
        res = track_session(s, settings, progress=not quiet, max_frames=max_frames,
                            helper=helper())
        mask = first_silhouette(s, res.settings) if settings.use_video else None
    write_tracking(session, res.states, res.joints, res.confidence, res.settings.to_dict(),
                   res.elapsed_s, res.refined_frames)
    warn(session, framing_problems(mask) + tracking_problems(res))
    if not quiet:
        n = res.states.shape[0]
        again = int((res.passes > 1).sum())
        deep = (f"; shadow threshold {res.settings.shadow_threshold:g} for a deep shadow"
                if res.shadow is not None and res.shadow.lowered else "")
        if settings.refine is None and res.settings.refine == "all":
            deep += (f"; every window refined: the subject stood turned "
                     f"{abs(res.start_turn_deg):.0f}° from the camera at the start")
        click.echo(f"tracked {n} frames in {res.elapsed_s:.2f} s "
                   f"({n / res.elapsed_s:.0f} frames/s; {again} passed over again, "
                   f"{res.refined_frames} refined{deep}) -> {session}", err=True)
        if res.subject is not None:
            click.echo(f"subject fitted to the recording: {fit_summary(s.subject, res.subject)}"
                       f" (export --subject FILE writes it)", err=True)


def tracking_problems(res) -> list[str]:
    """What the tracking of a TrackResult ``res`` found wrong with the recording or could
    not do, one sentence each (``warn``'s lines)."""
    out = []
    if res.shadow is not None and res.shadow.unresolved:
        out.append(f"a deep shadow joins the subject's silhouette even at the lowest shadow "
                   f"threshold chosen automatically ({res.shadow.threshold:g}), and the "
                   f"tracking may suffer; a lower --shadow-threshold (0.3, say) takes more "
                   f"of it out, unless the subject wears dark clothes of the background's "
                   f"colour (docs/method.md, \"The shadow threshold, chosen per session\")")
    if res.fit_declined:
        out.append(f"--fit-subject declined: {res.fit_declined}, and the fit would fit the "
                   f"wrong body; tracked with the subject file's measurements")
    return out


def fit_summary(file, fitted, least: float = 0.02) -> str:
    """The hard measurements (body.subject.HARD) the fit changed by ``least`` (a share)
    or more, as "upper arm 0.300 -> 0.331 m, ...", between Subjects ``file`` and
    ``fitted``; or that the file's hold."""
    from ..body.subject import HARD

    a, b = file.measurements, fitted.measurements
    moved = [f"{k.removesuffix('_length').replace('_', ' ')} {getattr(a, k):.3f} -> "
             f"{getattr(b, k):.3f} m" for k in HARD
             if abs(getattr(b, k) - getattr(a, k)) >= least * getattr(a, k)]
    return ", ".join(moved) or f"the file's measurements hold (within {least:.0%})"


@click.command(short_help="Export a tracking result as CSV, BVH or a subject file.")
@click.argument("session", type=click.Path())
@click.option("--csv", "csv_out", metavar="FILE|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="joint angles and positions as CSV, one row per video frame")
@click.option("--bvh", "bvh_out", metavar="FILE|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="motion as BVH (Y up, centimetres)")
@click.option("--subject", "subject_out", metavar="FILE|-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="the subject file (TOML) with the six hard-to-measure measurements "
                   "as tracked: the file for this subject's next session")
@_friendly
def export(session, csv_out, bvh_out, subject_out):
    """Export the tracking result as CSV, BVH and/or a subject file ('-': standard output).

    An existing output file is replaced atomically, and only once every requested output
    has been produced: a failed export leaves existing files as they were.
    """
    from ..atomic import atomic_text
    from ..body.model import BodyModel
    from ..errors import InputError
    from ..export.bvh import write_bvh
    from ..export.csv import write_csv
    from ..session import Session
    from ..visualise.runs import tracked_subject

    asked = [p for p in (csv_out, bvh_out, subject_out) if p]
    if not asked:
        raise click.UsageError("give --csv FILE, --bvh FILE and/or --subject FILE ('-' for "
                               "stdout)")
    if asked.count("-") > 1:
        raise click.UsageError("only one of --csv, --bvh and --subject can go to stdout")
    outputs = [p for p in asked if p != "-"]
    if len({os.path.abspath(p) for p in outputs}) < len(outputs):
        raise click.UsageError("--csv, --bvh and --subject must be different files")
    for out in outputs:
        _refuse_inputs(out, session)
    with Session.open(session) as s:
        tr = s.tracking
        if tr is None:
            raise InputError(session, "not tracked yet (run: taichitrack track "
                                      f"{session})")
        times = s.video_times[: tr["state"].shape[0]]
        model = BodyModel(s.subject)
        subject = tracked_subject(s, tr) if subject_out else None
    # produce everything in memory first, so that a failure writes nothing anywhere
    texts = [(subject_out, subject.to_toml())] if subject_out else []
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


@click.command()
@click.argument("sessions", metavar="SESSION...", nargs=-1, required=True,
                type=click.Path())
@click.option("--json", "as_json", is_flag=True,
              help="one JSON object per session file on stdout, one per line, each with "
                   "its \"session\" (the path as given)")
@_friendly
def evaluate(sessions, as_json):
    """Compare the tracking result with the session's ground truth.

    Several session files: one row each and their mean (each file's errors counted once,
    whatever its length); a file that cannot be evaluated gets its error line, the others
    go on (the exit code is then the first failure's)."""
    from ..evaluate import format_report

    distinct_sessions(sessions)
    rows = []

    def one(session):
        r = _evaluated(session)
        if as_json:  # the same shape for one file as for several (a glob that matches one)
            click.echo(json.dumps({"session": str(session), **r}))
        elif len(sessions) == 1:
            click.echo(format_report(r))
        else:
            rows.append((str(session), r))

    try:
        each_session(sessions, one, "evaluated")
    finally:
        if rows:
            click.echo(format_table(rows))


#: format_table's columns: (heading, the evaluate() key, decimals)
_COLUMNS = (("frames", "frames", 0), ("MPJPE mm", "mpjpe_mm", 1),
            ("root-rel. mm", "root_relative_mpjpe_mm", 1),
            ("p95 frame mm", "p95_frame_mpjpe_mm", 1), ("angle deg", "angle_error_deg", 1))


def format_table(rows) -> str:
    """Several sessions' evaluate() results ``rows`` [(name, result), ...] as a plain-text
    table, one line per session and a last line with the errors' means over the sessions
    (each counted once, whatever its length)."""
    width = max(len("session"), *(len(n) for n, _ in rows))

    def line(name, cells):
        return f"{name:<{width}}  " + "  ".join(f"{c:>12s}" for c in cells)

    out = [line("session", [h for h, _, _ in _COLUMNS])]
    out += [line(name, [f"{r[k]:.{d}f}" for _, k, d in _COLUMNS]) for name, r in rows]
    out.append(line(f"mean of {len(rows)}", [
        "" if k == "frames" else f"{sum(r[k] for _, r in rows) / len(rows):.{d}f}"
        for _, k, d in _COLUMNS]))
    return "\n".join(out)


def _evaluated(session) -> dict:
    """``evaluate.evaluate`` of one session file's tracking against its ground truth, with
    the tracking's settings."""
    from ..errors import InputError
    from ..evaluate import evaluate as run_eval
    from ..session import Session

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
    r["refined_frames"] = tr.get("refined_frames")
    return r


@click.command()
@click.argument("session", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="one JSON object on stdout")
@_friendly
def info(session, as_json):
    """What a session file holds."""
    from ..session import Session

    with Session.open(session) as s:
        d = s.info()
    if as_json:
        click.echo(json.dumps(d, default=_jsonable))
    else:
        width = max(map(len, d), default=0)
        for k, v in d.items():
            v = _jsonable(v)
            click.echo(f"{k:<{width}s} {f'{v:.6g}' if isinstance(v, float) else v}")
