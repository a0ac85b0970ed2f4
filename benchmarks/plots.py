"""Small helpers for the benchmarks' PNG plots: matplotlib with the Agg backend (no display),
one house style, atomic writes, and where a report's plots go.

matplotlib is a benchmark dependency only (the ``dev`` extra), never the package's."""

from __future__ import annotations

import os
from pathlib import Path

#: Colours of the plots (matplotlib's tab10): what is measured, the reference, a failure.
BLUE, ORANGE, GREEN, RED, GREY = "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#7f7f7f"
DPI = 110


def pyplot():
    """matplotlib.pyplot on the Agg backend (works without a display, in any process)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def style(ax, title: str | None = None, xlabel: str | None = None,
          ylabel: str | None = None) -> None:
    """The house style: light horizontal grid behind the data, no top/right frame."""
    if title:
        ax.set_title(title, fontsize=11, loc="left")
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(axis="y", color="#dddddd", linewidth=0.8)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def figure(width_in: float = 8.0, height_in: float = 4.0):
    """A new (figure, axes) of this size, inches."""
    return pyplot().subplots(figsize=(width_in, height_in))


def save(fig, path) -> Path:
    """Write ``fig`` as a PNG to ``path`` atomically (folders made as needed) and close it."""
    from taichitrack.atomic import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.tight_layout()
        with atomic_path(path) as tmp:
            # no metadata: the same figure gives the same bytes (no needless diffs)
            fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
    finally:
        pyplot().close(fig)
    return path


def plot_dir(report: Path) -> Path:
    """Where a report's plots go: the folder beside it named after it (docs/benchmarks.md:
    docs/benchmarks/)."""
    report = Path(report)
    return report.with_name(report.stem)


def link(report: Path, png: Path) -> str:
    """``png``'s path relative to the report's folder (forward slashes), for markdown."""
    return Path(os.path.relpath(Path(png), Path(report).parent)).as_posix()
