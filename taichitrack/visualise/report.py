"""``report``: one self-contained HTML page about a tracked session (what it is, the
tracking settings, accuracy against the ground truth, plots and a strip of overlay frames).
Every image is embedded as a data: URI; the page loads nothing from anywhere."""

from __future__ import annotations

import base64
import html
import json
from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from .. import __version__
from ..evaluate import evaluate
from ..session import Session
from .draw import COMPARED, TRACKED, subject_box
from .panels import FrameComposer
from .plots import angle_figure, confidence_figure, error_figure, figure_bytes
from .runs import Run, compared_run, tracked_run, truth_run

_INFO_ROWS = (("source", "source"), ("duration_s", "duration (s)"),
              ("video_frames", "video frames"), ("video_fps", "video rate (frames/s)"),
              ("image_size", "image size (px)"), ("background_frames", "background frames"),
              ("accel_frames", "accelerometer frames"), ("accel_rate_hz",
                                                         "accelerometer rate (Hz)"),
              ("crc_failures", "CRC failures"), ("lost_frames", "lost frames"),
              ("calibration", "accelerometer calibration"), ("created_utc", "recorded (UTC)"),
              ("has_ground_truth", "ground truth"))
_SETTING_ROWS = (("method", "method"), ("particles", "particles per part"), ("seed", "seed"),
                 ("use_accel", "accelerometers"), ("use_video", "camera"))
#: height of the strip's overlay frames, px
STRIP_HEIGHT = 400
_CSS = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;margin:0;color:#1d232a;
background:#f6f7f9}main{max-width:1100px;margin:0 auto;padding:24px}
h1{font-size:24px;margin:0 0 4px}h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid
#d8dce2;padding-bottom:4px}.sub{color:#5b6573;margin:0}
table{border-collapse:collapse;background:#fff;margin:4px 0}td,th{padding:3px 12px;
border-bottom:1px solid #e6e9ee;text-align:left}td.n,th.n{text-align:right;
font-variant-numeric:tabular-nums}.grid{display:flex;flex-wrap:wrap;gap:20px;
align-items:flex-start}img{max-width:100%;height:auto;display:block;background:#fff}
figure{margin:0}figcaption{color:#5b6573;font-size:13px;margin-top:2px}
.strip{display:grid;grid-template-columns:repeat(auto-fill,minmax(230px,1fr));gap:10px}
details{margin-top:8px}pre{background:#fff;padding:8px;overflow:auto;font-size:12px}
.bar{display:inline-block;height:9px;background:#4c8bd6;vertical-align:middle}
"""


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return " x ".join(str(v) for v in value)
    return "" if value is None else str(value)


def data_uri(data: bytes, mime: str) -> str:
    """``data:`` URI of some bytes (the page embeds every image this way)."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _table(rows, header=None) -> str:
    head = ""
    if header:
        head = "<tr>" + "".join(f'<th class="{"n" if k else ""}">{_e(h)}</th>'
                                for k, h in enumerate(header)) + "</tr>"
    body = "".join("<tr>" + "".join(f'<td class="{"n" if k else ""}">{c}</td>'
                                    for k, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table>{head}{body}</table>"


def _accuracy(accuracy: list[tuple[str, dict]]) -> str:
    labels = [label for label, _ in accuracy]
    rows = [["frames compared"] + [str(r["frames"]) for _, r in accuracy]]
    rows += [[_e(name)] + [f"{r[key]:.1f}" for _, r in accuracy] for name, key in (
        ("MPJPE (mm)", "mpjpe_mm"), ("root-relative MPJPE (mm)", "root_relative_mpjpe_mm"),
        ("95th percentile of the frame MPJPE (mm)", "p95_frame_mpjpe_mm"),
        ("joint-angle error (deg)", "angle_error_deg"))]
    out = _table(rows, ["", *labels])
    worst = max(max(r["per_joint_mm"].values()) for _, r in accuracy) or 1.0
    joint_rows = []
    for j in accuracy[0][1]["per_joint_mm"]:
        cells = [f"<code>{_e(j)}</code>"]
        for _, r in accuracy:
            v = r["per_joint_mm"][j]
            cells.append(f'{v:.1f} <span class="bar" style="width:{60 * v / worst:.0f}px">'
                         "</span>")
        joint_rows.append(cells)
    return out + "<h3>Per joint (mm)</h3>" + _table(joint_rows, ["joint", *labels])


def build_html(*, name: str, info: dict, runs: list[Run], accuracy, figures, strip,
               generated_utc: str) -> str:
    """The report page.

    Args:
        name: the session's file name. info: Session.info(). runs: the tracking results
            (the session's first). accuracy: [(label, evaluate() dict)] or None (no ground
            truth). figures: [(heading, caption, PNG bytes)]. strip: [(caption, JPEG
            bytes)] overlay frames. generated_utc: when, ISO 8601.
    """
    run = runs[0]
    parts = [f"<h1>{_e(name)}</h1><p class=\"sub\">taichitrack {_e(__version__)} report, "
             f"made {_e(generated_utc)}</p>", "<h2>Session</h2>",
             _table([[_e(label), _e(_fmt(info.get(key)))] for key, label in _INFO_ROWS
                     if key in info])]
    head = [f"{run.frames} frames tracked", f"method {_e(run.settings.get('method', '?'))}"]
    if accuracy:
        head.append(f"MPJPE {accuracy[0][1]['mpjpe_mm']:.1f} mm against the ground truth")
    parts.insert(1, f"<p><b>{', '.join(head)}</b></p>")
    parts.append("<h2>Tracking</h2>")
    for r in runs:
        st, meta = r.settings, r.meta
        elapsed = meta.get("elapsed_s")
        rows = [[_e(label), _e(_fmt(st.get(key)))] for key, label in _SETTING_ROWS
                if key in st]
        rows.append(["frames tracked", str(r.frames)])
        if meta.get("refined_frames") is not None:
            rows.append(["frames refined", f"{meta['refined_frames']} of {r.frames}"])
        if elapsed:
            rows.append(["time taken (s)", f"{elapsed:.2f} ({r.frames / elapsed:.3g} "
                                           "frames/s)"])
        rows += [[_e(k.replace("_", " ")), _e(meta[k])] for k in ("completed_utc",
                                                                  "software_version")
                 if meta.get(k)]
        parts.append(f"<h3>{_e(r.label)}</h3>" + _table(rows) +
                     "<details><summary>all settings</summary><pre>"
                     f"{_e(json.dumps(st, indent=1, sort_keys=True))}</pre></details>")
    parts.append("<h2>Accuracy</h2>")
    parts.append(_accuracy(accuracy) if accuracy else
                 "<p>The session has no ground truth, so the tracking error is not known.</p>")
    for heading, caption, png in figures:
        parts.append(f"<h2>{_e(heading)}</h2><figure><img alt=\"{_e(heading)}\" "
                     f"src=\"{data_uri(png, 'image/png')}\"><figcaption>{_e(caption)}"
                     "</figcaption></figure>")
    if strip:
        cells = "".join(f"<figure><img alt=\"{_e(c)}\" src=\"{data_uri(j, 'image/jpeg')}\">"
                        f"<figcaption>{_e(c)}</figcaption></figure>" for c, j in strip)
        parts.append(f"<h2>Overlay frames</h2><div class=\"strip\">{cells}</div>")
    title = f"{name}: taichitrack report ({run.frames} frames)"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width,initial-scale=1\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>"
            f"<body><main>{''.join(parts)}</main></body></html>\n")


def strip_indices(frames: int, count: int) -> list[int]:
    """``count`` frame indices spread evenly over ``frames`` frames, first and last
    included (fewer when the session is shorter)."""
    if frames <= 0 or count <= 0:
        return []
    return sorted({int(round(x)) for x in np.linspace(0, frames - 1, min(count, frames))})


def session_report(path, compare=None, strip: int = 8, progress: bool = True) -> str:
    """The report page of a tracked session (and, optionally, a second tracking result of
    the same recording for comparison)."""
    with Session.open(path) as s:
        info = s.info()
        runs = [tracked_run(s)]
        if compare is not None:
            runs.append(compared_run(s, compare))
        truth = truth_run(s)
        times = s.video_times
        n = min(runs[0].frames, s.n_video_frames)
        idx = strip_indices(n, strip)
        bar = tqdm(total=len(idx) + 3, desc="report", unit="step", disable=not progress,
                   leave=False)
        accuracy = None
        figures = []
        if truth is not None:  # every run over the frames all of them cover
            m = min(truth.frames, *(r.frames for r in runs))
            accuracy = [(r.label, evaluate(r.joints[:m], truth.joints[:m], r.states[:m],
                                           truth.states[:m])) for r in runs]
            figures.append(("Error over time", "mean error of the 15 named joints in each "
                            "frame against the ground truth",
                            figure_bytes(error_figure(times, runs, truth))))
        bar.update(1)
        styles = ["solid: tracked"] + ["dotted: compared run"] * (len(runs) > 1) \
            + ["dashed: ground truth"] * (truth is not None)
        figures.append(("Joint angles", "degrees; " + ", ".join(styles), figure_bytes(angle_figure(
                            times, runs[0], truth, runs[1:]))))
        bar.update(1)
        figures.append(("Confidence", "per body part, 0-1: exp of the best hypothesis' "
                        "log-likelihood (1: silhouette and accelerometers agree perfectly)",
                        figure_bytes(confidence_figure(times, runs[0]))))
        bar.update(1)
        palettes = [TRACKED, COMPARED]
        box = subject_box(s.camera, runs[0].joints)  # the strip shows the subject large
        comp = FrameComposer(s.camera, list(zip(runs, palettes)), "overlay",
                             min(4.0, STRIP_HEIGHT / box[3]), box=box)
        strip_imgs = []
        for i in idx:
            _, t, frame = next(s.iter_video_frames(i, i + 1))
            ok, jpg = cv2.imencode(".jpg", comp.compose(i, t, frame),
                                   [cv2.IMWRITE_JPEG_QUALITY, 88])
            strip_imgs.append((f"frame {i}, t = {t:.2f} s", jpg.tobytes()))
            bar.update(1)
        bar.close()
    generated = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return build_html(name=Path(path).name, info=info, runs=runs, accuracy=accuracy,
                      figures=figures, strip=strip_imgs, generated_utc=generated)

