"""Sessions made from simulated ones: the subject framed off-centre, partly out of the image.

The simulator's camera always frames the subject in the middle of the image. A webcam in a
real room often does not: the student stands to one side, or the camera on a desk leaves
the feet out of the picture. ``shift_session`` moves a session's images by (dx, dy) pixels
and the camera's principal point with them, so the session stays calibrated: every world
point projects dx, dy pixels from where it did, and what is moved past the border is lost,
as it would be. The strip the move uncovers repeats the image's edge (background, in every
frame alike, so the silhouette sees nothing there). Everything else is copied unchanged:
the accelerometers, the subject file, the ground truth (world frame). The frames are
decoded and encoded again in the session's encoding (JPEG at quality 90, as the simulator
writes them): one more round of compression on both the background and the video.
"""

from __future__ import annotations

import shutil

import numpy as np


def shift_image(img: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """(H, W, C) uint8 image moved dx px right and dy px down (negative: left, up); the
    uncovered strips repeat the nearest row or column that is still in the image."""
    h, w = img.shape[:2]
    if not (abs(dx) < w and abs(dy) < h):
        raise ValueError(f"Expected a shift within the {w}x{h} image, got {dx}, {dy}")
    ys = np.clip(np.arange(h) - dy, 0, h - 1)
    xs = np.clip(np.arange(w) - dx, 0, w - 1)
    return np.ascontiguousarray(img[ys][:, xs])


def shift_session(src, dst, dx: int, dy: int, quality: int = 90) -> None:
    """Write the session ``src`` moved by (dx, dy) px (``shift_image``) to ``dst``,
    atomically (a finished file or none); the camera matrix's principal point moved alike.
    """
    import h5py

    from taichitrack.atomic import atomic_path
    from taichitrack.session import format as fmt

    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
        with h5py.File(tmp, "r+") as f:
            k = f["camera/camera_matrix"][...]
            k[0, 2] += dx
            k[1, 2] += dy
            f["camera/camera_matrix"][...] = k
            for group in (fmt.VIDEO, fmt.BACKGROUND):
                g = f[group]
                enc = fmt.get_text_attr(g, "encoding")
                data, nbytes = g["data"], g["nbytes"]
                for i in range(nbytes.shape[0]):
                    img = fmt.decode_frame(data[i, :nbytes[i]])
                    buf = fmt.encode_frame(shift_image(img, dx, dy), enc, quality)
                    if buf.size > data.shape[1]:
                        raise ValueError(f"{src}: frame {i} of /{group} takes {buf.size} "
                                         f"bytes moved, more than a row's {data.shape[1]}")
                    row = np.zeros(data.shape[1], np.uint8)
                    row[:buf.size] = buf
                    data[i] = row
                    nbytes[i] = buf.size
