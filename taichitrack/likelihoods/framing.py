"""Which of the image's edges the subject's silhouette reaches: the body partly out of the
picture.

One camera sees the distance to the subject mostly through where the feet stand on the
floor, and the subject's measurements through the whole body's outline. ``record``,
``import`` and ``track`` warn when the first frame's silhouette reaches an edge
(cli/_framing.py), and ``track --fit-subject`` declines to fit the measurements to a body
whose feet are out of the picture (filter.run).
"""

from __future__ import annotations

import numpy as np

#: a silhouette with at least this many pixels in an edge's outer two rows or columns
#: reaches that edge (fewer: a speck of noise)
EDGE_PIXELS = 3


def edges_reached(mask: np.ndarray | None) -> tuple[str, ...]:
    """The edges ("bottom", "top", "side", in that order) the silhouette reaches.

    Args:
        mask: (H, W) uint8 silhouette (nonzero = subject) in the camera's own image (not
            undistorted: the undistorted image has no edge of the real one's); None: none.
    """
    if mask is None:
        return ()
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    hits = {"bottom": ys >= h - 2, "top": ys <= 1, "side": (xs <= 1) | (xs >= w - 2)}
    return tuple(k for k, v in hits.items() if int(np.count_nonzero(v)) >= EDGE_PIXELS)
