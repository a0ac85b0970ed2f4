"""Plots of a tracking result with matplotlib (no pyplot: figures are objects, drawn
off-screen by the Agg canvas): joint angles over time, per-frame error, confidence."""

from __future__ import annotations

import io

import numpy as np

from ..body.state import ARM_ANGLES, LEG_ANGLES, LIMB_PREFIX, LIMBS, PARTS, limb_angles
from .runs import Run

#: panels of the angle plot: (title, [(state index, angle name)])
PANELS = [("torso", [(3, "torso_yaw"), (4, "torso_pitch"), (5, "torso_roll")])] + [
    (limb.replace("_", " "), [(limb_angles(k).start + j, f"{LIMB_PREFIX[limb]}_{a}")
                              for j, a in enumerate(ARM_ANGLES if "arm" in limb
                                                    else LEG_ANGLES)])
    for k, limb in enumerate(LIMBS)]
ANGLE_NAMES = [name for _, rows in PANELS for _, name in rows]
#: what --joints accepts besides angle names: a joint stands for its angles
JOINT_CHOICES = ("torso", "l_shoulder", "l_elbow", "r_shoulder", "r_elbow", "l_hip", "l_knee",
                 "r_hip", "r_knee")
FORMATS = ("png", "svg", "pdf")


def select_panels(names: list[str] | None) -> list[tuple[str, list[tuple[int, str]]]]:
    """The panels holding the chosen angles: ``names`` are joints (JOINT_CHOICES: a joint
    stands for its angles, "torso" for yaw, pitch and roll) or angle names (ANGLE_NAMES);
    None or empty: every angle. Unknown names raise ValueError."""
    if not names:
        return PANELS
    keep = set()
    for name in names:
        if name in ANGLE_NAMES:
            keep.add(name)
        elif name in JOINT_CHOICES:
            keep.update(a for a in ANGLE_NAMES if a.startswith(name + "_") or
                        (name == "torso" and a.startswith("torso_")))
        else:
            raise ValueError(f"unknown joint '{name}' for --joints; choose from "
                             f"{', '.join(JOINT_CHOICES)} or an angle name such as "
                             "l_elbow_flexion")
    out = []
    for title, rows in PANELS:
        chosen = [(i, a) for i, a in rows if a in keep]
        if chosen:
            out.append((title, chosen))
    return out


def unwrapped_deg(angles_rad: np.ndarray) -> np.ndarray:
    """(N,) angle in radians -> degrees without 360-degree jumps, started in
    (-180, 180]."""
    a = np.degrees(np.unwrap(np.asarray(angles_rad, float)))
    if a.size:
        a -= 360.0 * np.round(a[0] / 360.0)
    return a


def _near(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``a`` (deg) moved by whole turns to lie nearest ``ref`` over their common span."""
    n = min(a.size, ref.size)
    if n == 0:
        return a
    return a - 360.0 * np.round(np.mean(a[:n] - ref[:n]) / 360.0)


def _figure(width_in: float, height_in: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")


def angle_figure(times: np.ndarray, run: Run, truth: Run | None = None,
                 others: list[Run] = (), panels=None, title: str = ""):
    """Joint angles over time, one panel per limb (and the torso).

    Args:
        times: (M,) float64 video times, s, of the run's frames.
        run: the tracking result (solid lines). truth: ground truth, dashed, or None.
        others: further results (dotted), e.g. a --compare run.
        panels: from :func:`select_panels` (None: every angle).
    Returns:
        a matplotlib Figure.
    """
    panels = PANELS if panels is None else panels
    fig = _figure(10.0, 0.6 + 2.0 * len(panels))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    colours = [f"C{k}" for k in range(10)]
    for ax, (name, rows) in zip(axes, panels):
        for (idx, angle), c in zip(rows, colours):
            est = unwrapped_deg(run.states[:, idx])
            ax.plot(times[:est.size], est, color=c, lw=1.4, label=angle)
            for other in others:
                o = _near(unwrapped_deg(other.states[:, idx]), est)
                n = min(o.size, times.size)
                ax.plot(times[:n], o[:n], color=c, lw=1.0, ls=":")
            if truth is not None:
                g = _near(unwrapped_deg(truth.states[:, idx]), est)
                n = min(g.size, times.size)
                ax.plot(times[:n], g[:n], color=c, lw=1.0, ls="--")
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
    axes[-1].set_xlabel("time (s)")
    styles = ["solid: " + run.label] + [f"dotted: {o.label}" for o in others]
    if truth is not None:
        styles.append("dashed: ground truth")
    fig.suptitle((title + "\n" if title else "") + ";  ".join(styles), fontsize=9)
    return fig


def error_figure(times: np.ndarray, runs: list[Run], truth: Run):
    """Per-frame MPJPE (mm) of each run against the ground truth over time."""
    fig = _figure(10.0, 2.6)
    ax = fig.subplots()
    for k, run in enumerate(runs):
        n = min(run.frames, truth.frames)
        err = np.linalg.norm(run.joints[:n] - truth.joints[:n], axis=2).mean(axis=1) * 1e3
        ax.plot(times[:n], err, color=f"C{k}", lw=1.2, label=run.label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("MPJPE (mm)")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, frameon=False)
    return fig


def confidence_figure(times: np.ndarray, run: Run):
    """Each body part's confidence (0-1) over time."""
    fig = _figure(10.0, 2.6)
    ax = fig.subplots()
    for k, part in enumerate(PARTS):
        ax.plot(times[:run.frames], run.confidence[:, k], lw=1.0, label=part.replace("_", " "),
                ls="-" if k < 5 else "--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("confidence")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
    return fig


def figure_bytes(fig, fmt: str = "png") -> bytes:
    """A figure rendered to PNG, SVG or PDF bytes (Agg: no display needed)."""
    if fmt not in FORMATS:
        raise ValueError(f"Expected a format in {FORMATS}, got {fmt!r}")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt)
    return buf.getvalue()

