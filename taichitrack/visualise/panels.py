"""Frames of a rendered session: the tracked posture over the camera image with a caption
(time, per-part confidence), or the paper's Fig. 6 layout (observed image, observed
silhouette, the model's silhouette and the overlay side by side)."""

from __future__ import annotations

import cv2
import numpy as np

from ..body.model import BodyModel
from ..likelihoods.background import BackgroundModel
from .draw import PART_SIDES, Palette, PoseDrawer
from .runs import Run

LAYOUTS = ("overlay", "fig6")
FIG6_PANELS = ("image", "silhouette", "model", "overlay")
DRAW_MODES = ("both", "outline", "wireframe")
_FONT = cv2.FONT_HERSHEY_SIMPLEX
#: confidence bars: (group label, the PARTS indices of its bars)
_BAR_GROUPS = (("T", (0,)), ("UA", (1, 2)), ("FA", (3, 4)), ("TH", (5, 6)), ("SH", (7, 8)))


def _font_scale(height: int) -> float:
    """OpenCV font scale of the captions on a frame ``height`` px tall."""
    return max(0.3, height / 1000.0)


def auto_scale(height: int) -> int:
    """The smallest whole scale that makes frames ``height`` px tall at least 480 px."""
    return max(1, -(-480 // max(int(height), 1)))


def bar_layout(height: int) -> list[tuple[int, int, int, int, int]]:
    """Where the confidence bars go in a frame ``height`` px tall: (part index in PARTS,
    left x, bottom row, width, full height) px per bar, bottom left, grouped as
    _BAR_GROUPS (left bar, then right)."""
    bw, bh, pad = max(3, height // 80), height // 12, int(0.02 * height)
    (_, th), _ = cv2.getTextSize("UA", _FONT, _font_scale(height) * 0.7, 1)
    base = height - pad - th - 4  # bars stand on this row
    out, x = [], pad
    for _, parts in _BAR_GROUPS:
        for k in parts:
            out.append((k, x, base, bw, bh))
            x += bw + 2
        x += bw
    return out


class FrameComposer:
    """Turns camera frames into rendered frames.

    Args:
        camera: the session's camera.
        runs: [(Run, Palette)]; the first is the tracking result shown (its confidence in
            the bars, its silhouette in "fig6"), the others are drawn under it. Each is
            drawn with its own subject's body model.
        layout: "overlay" or "fig6". scale: output px per camera px.
        draw: "both", "outline" (the model's projected shapes) or "wireframe".
        background: the session's background model (needed by "fig6").
        box: (x0, y0, width, height) px, the part of the camera image shown (None: all;
            see :func:`~taichitrack.visualise.draw.subject_box`).
    """

    def __init__(self, camera, runs: list[tuple[Run, Palette]], layout: str = "overlay",
                 scale: float = 1.0, draw: str = "both",
                 background: BackgroundModel | None = None, box=None):
        if layout not in LAYOUTS:
            raise ValueError(f"Expected a layout in {LAYOUTS}, got {layout!r}")
        if draw not in DRAW_MODES:
            raise ValueError(f"Expected a draw mode in {DRAW_MODES}, got {draw!r}")
        if layout == "fig6" and background is None:
            raise ValueError("the fig6 layout needs the session's background model")
        models: dict[int, BodyModel] = {}
        #: one PoseDrawer per run (runs of one subject share its model)
        self.drawers = [PoseDrawer(models.setdefault(id(run.subject),
                                                     BodyModel(run.subject)),
                                   camera, scale, box) for run, _ in runs]
        self.drawer = self.drawers[0]
        self.runs = runs
        self.layout = layout
        self.background = background
        self.outline = draw in ("both", "outline")
        self.wireframe = draw in ("both", "wireframe")
        w, h = self.drawer.size
        #: (width, height) of every composed frame, px
        self.size = (4 * w, h) if layout == "fig6" else (w, h)
        self._font = _font_scale(h)
        self._thick = max(1, int(round(h / 400)))

    def compose(self, i: int, t_s: float, frame: np.ndarray) -> np.ndarray:
        """Rendered frame ``i`` at session time ``t_s`` (s) from its camera image; a frame
        beyond a run's end shows nothing of that run.

        Args:
            frame: (H, W, 3) uint8 BGR, the real camera image.
        Returns:
            (height, width, 3) uint8 BGR of ``self.size``.
        """
        w, h = self.drawer.size
        x0, y0, bw, bh = self.drawer.box
        image = cv2.resize(frame[y0:y0 + bh, x0:x0 + bw], (w, h),
                           interpolation=cv2.INTER_LINEAR)
        over = image.copy()
        # the compared runs underneath, outlined only; the tracking result on top
        for k in [*range(1, len(self.runs)), 0]:
            run, palette = self.runs[k]
            if i < run.frames:
                self.drawers[k].draw(over, run.states[i], run.joints[i], palette,
                                     outline=self.outline, wireframe=self.wireframe,
                                     fill=0.25 if k == 0 else 0.0)
        self._caption(over, i, t_s)
        if self.layout == "overlay":
            return over
        sil = self.background.segment(frame)[y0:y0 + bh, x0:x0 + bw] * np.uint8(255)
        sil = cv2.resize(sil, (w, h), interpolation=cv2.INTER_NEAREST)
        run0 = self.runs[0][0]
        model = (self.drawer.model_mask(run0.states[i]) if i < run0.frames
                 else np.zeros((h, w), np.uint8))
        panels = [image, cv2.cvtColor(sil, cv2.COLOR_GRAY2BGR),
                  cv2.cvtColor(model, cv2.COLOR_GRAY2BGR), over]
        for p, name in zip(panels[:3], FIG6_PANELS[:3]):
            self._label(p, name)
        return np.hstack(panels)

    # -- caption -------------------------------------------------------------------------
    def _text(self, img, text, org, colour, scale=1.0):
        """``text`` with its baseline's left end at ``org``, on a darkened box."""
        fs, th = self._font * scale, self._thick
        (tw, tht), base = cv2.getTextSize(text, _FONT, fs, th)
        m = max(2, tht // 4)
        x0, y0 = max(org[0] - m, 0), max(org[1] - tht - m, 0)
        x1, y1 = min(org[0] + tw + m, img.shape[1]), min(org[1] + base + m, img.shape[0])
        if x1 > x0 and y1 > y0:
            img[y0:y1, x0:x1] = (img[y0:y1, x0:x1] * 0.45).astype(np.uint8)
        cv2.putText(img, text, org, _FONT, fs, colour, th, cv2.LINE_AA)

    def _label(self, img, name):
        h = img.shape[0]
        self._text(img, name, (int(0.02 * h), int(0.06 * h)), (255, 255, 255))

    def _caption(self, img: np.ndarray, i: int, t_s: float) -> None:
        """Time and frame top left, a legend of the runs top right, the first run's
        per-part confidence as bars bottom left."""
        h, w = img.shape[:2]
        pad = int(0.02 * h)
        run0 = self.runs[0][0]
        note = "" if i < run0.frames else "  (not tracked)"
        self._text(img, f"t {t_s:6.2f} s  frame {i}{note}", (pad, int(0.06 * h)),
                   (255, 255, 255))
        if len(self.runs) > 1:
            y = int(0.06 * h)
            for k, (run, palette) in enumerate(self.runs):
                label = run.label if len(run.label) <= 28 else run.label[:25] + "..."
                (tw, _), _ = cv2.getTextSize(label, _FONT, self._font, self._thick)
                colour = (255, 255, 255) if k == 0 else palette.centre
                self._text(img, label, (w - pad - tw, y), colour)
                y += int(0.055 * h)
        conf = run0.confidence
        if conf is not None and i < conf.shape[0]:
            self._bars(img, conf[i], self.runs[0][1])

    def _bars(self, img: np.ndarray, conf: np.ndarray, palette: Palette) -> None:
        h = img.shape[0]
        fs = self._font * 0.7
        layout = bar_layout(h)
        for k, x, base, bw, bh in layout:
            top = base - int(round(float(np.clip(conf[k], 0, 1)) * bh))
            cv2.rectangle(img, (x - 1, base - bh - 1), (x + bw, base + 1), (0, 0, 0), 1)
            if top < base:
                cv2.rectangle(img, (x, top), (x + bw - 1, base), palette.of(PART_SIDES[k]), -1)
        first = {k: x for k, x, *_ in layout}
        for label, parts in _BAR_GROUPS:
            cv2.putText(img, label, (first[parts[0]], h - int(0.02 * h)), _FONT, fs,
                        (255, 255, 255), 1, cv2.LINE_AA)
