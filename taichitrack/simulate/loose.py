"""Write a simulated session as the loose files another recording tool would leave
(``simulate --loose DIR``), so that ``taichitrack import`` can be tested end to end.

The folder (docs/import.md, "The loose layout"):

- ``video.avi``: the session's video, Motion-JPEG at quality 95, at the session's fps;
- ``background.avi``: the empty scene, same codec;
- ``serial.log``: exactly the bytes the box sent, ``encode_frame`` of every frame back to
  back (lost frames absent); with ``line_errors`` some frames damaged as on a real line;
- ``camera.yaml``: the camera file (``Camera.save``);
- ``subject.toml``: the subject as measured (its hard measurements deliberately off);
- ``ground_truth.npz``: what the simulator knows and a recording does not (see
  :func:`write_ground_truth`); ``import --ground-truth`` stores it in the session;
- ``README.txt``: what the files are and the ``import`` command that brings them in.

The box's first tick is sampled at video frame 0 (``SimOptions.accel_start_s = 0``), the
import rule, so ``import`` with its defaults lines the streams up; should that first frame
be lost or damaged, README.txt gives the ``--accel-offset`` to use.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ..capture.protocol import encode_frame
from ..errors import OutputError
from .session import SimOptions, prepare_simulation

VIDEO, BACKGROUND, SERIAL, CAMERA, SUBJECT, GROUND_TRUTH, README = (
    "video.avi", "background.avi", "serial.log", "camera.yaml", "subject.toml",
    "ground_truth.npz", "README.txt")
#: Every file ``simulate --loose`` writes, in the order it publishes them.
LOOSE_FILES = (VIDEO, BACKGROUND, SERIAL, CAMERA, SUBJECT, GROUND_TRUTH, README)
#: Motion-JPEG quality of the two videos (OpenCV's own MJPEG writer), 1..100.
MJPEG_QUALITY = 95
_FOURCC = cv2.VideoWriter_fourcc(*"MJPG")


def check_loose_folder(folder) -> Path:
    """Refuse a folder that already holds any of the loose files, or whose parent is
    missing; return it as a Path (it need not exist yet)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(folder, "is a file, not a folder")
    if not folder.exists() and not (folder.parent if str(folder.parent) else Path(".")).is_dir():
        raise OutputError(folder, f"folder {folder.parent} does not exist")
    for name in LOOSE_FILES:
        if os.path.lexists(folder / name):
            raise OutputError(folder / name, "already exists; refusing to overwrite it")
    return folder


class _VideoOut:
    """An MJPEG AVI written frame by frame."""

    def __init__(self, path: Path, fps: float, width: int, height: int):
        self.path = path
        self._w = cv2.VideoWriter(str(path), cv2.CAP_OPENCV_MJPEG, _FOURCC, float(fps),
                                  (int(width), int(height)))
        if not self._w.isOpened():
            raise OutputError(path, "OpenCV cannot write a Motion-JPEG AVI here")
        self._w.set(cv2.VIDEOWRITER_PROP_QUALITY, MJPEG_QUALITY)
        self.frames = 0

    def write(self, bgr: np.ndarray) -> None:
        """bgr: (height, width, 3) uint8 BGR."""
        self._w.write(bgr)
        self.frames += 1

    def close(self) -> None:
        self._w.release()


def serial_bytes(counts: np.ndarray, t_us: np.ndarray, seq: np.ndarray, line_errors: int = 0,
                 rng: np.random.Generator | None = None) -> tuple[bytes, list[int]]:
    """The bytes of a serial log: every frame encoded, back to back.

    Args:
        counts: (K, 9, 3) uint16 ADC counts; t_us: (K,) uint32 device clock, us; seq: (K,)
            uint16 counters (the box's frames as sent, lost frames absent).
        line_errors: how many frames to damage, as a real line does: alternately one byte
            of the frame flipped (seq, t_us or a sample: the CRC catches it) and the frame
            cut short; with any, also a little garbage before the first frame. The first
            frame is never damaged (it fixes the time alignment).
        rng: draws the damage (needed when line_errors > 0).
    Returns:
        (log, damaged): the bytes, and the indices (into the K frames) of the damaged
        frames, which a receiver drops.
    """
    k = int(counts.shape[0])
    frames = [bytearray(encode_frame(int(s), int(t), c)) for s, t, c in zip(seq, t_us, counts)]
    e = int(line_errors)
    if e < 0 or (e and e > k - 1):
        raise ValueError(f"--line-errors must be within 0..{max(k - 1, 0)} (the frames after "
                         f"the first), got {line_errors}")
    damaged: list[int] = []
    prefix = b""
    if e:
        damaged = sorted(int(i) for i in rng.choice(np.arange(1, k), size=e, replace=False))
        for j, i in enumerate(damaged):
            f = frames[i]
            if j % 2 == 0:  # a flipped byte in seq, t_us or the samples
                pos = int(rng.integers(4, len(f) - 2))
                f[pos] ^= int(rng.integers(1, 256))
            else:  # the frame cut short (the cable pulled, bytes lost)
                del f[int(rng.integers(10, len(f) - 4)):]
        # garbage before the first sync (bytes below 0xA5: no sync among them)
        prefix = bytes(rng.integers(0, 0xA5, int(rng.integers(5, 40))).astype(np.uint8))
    return prefix + b"".join(bytes(f) for f in frames), damaged


def write_ground_truth(path, times: np.ndarray, state: np.ndarray, joints: np.ndarray,
                       true_subject_toml: str, fps: float) -> None:
    """Write ``ground_truth.npz`` (no pickles; ``np.load(..., allow_pickle=False)``).

    Args:
        times: (N,) float64 video frame times, s, session clock.
        state: (N, 38) float64 true states (body/state.py layout, radians, metres).
        joints: (N, 15, 3) float64 true named joints, metres, world frame W.
        true_subject_toml: the true subject as TOML (``Subject.to_toml()``).
        fps: the video's frame rate, Hz.
    """
    with open(path, "wb") as fh:
        np.savez_compressed(fh, t_s=np.asarray(times, np.float64),
                            state=np.asarray(state, np.float64),
                            joints=np.asarray(joints, np.float64),
                            subject_toml=np.asarray(true_subject_toml),
                            fps=np.float64(fps))


def _readme(summary: dict, fps: float, motion: str, seed: int) -> str:
    offset = summary["accel_offset_s"]
    off = f" --accel-offset {offset:.6f}" if abs(offset) > 1e-9 else ""
    lines = [
        "A simulated taichitrack session as loose files (taichitrack simulate --loose).",
        "",
        f"motion: {motion}, seed {seed}; {summary['video_frames']} video frames at "
        f"{fps:g} fps, {summary['background_frames']} background frames, "
        f"{summary['accel_frames']} accelerometer frames sent.",
        "",
        f"{VIDEO}        the video (Motion-JPEG AVI, quality {MJPEG_QUALITY})",
        f"{BACKGROUND}   the empty scene before the subject stepped in",
        f"{SERIAL}       the sensor box's frames back to back as sent (SENSOR_PROTOCOL.md)",
        f"{CAMERA}      the camera file (CONVENTIONS.md)",
        f"{SUBJECT}     the subject as measured (docs/subject-file.md)",
        f"{GROUND_TRUTH} the truth: state (N, 38), joints (N, 15, 3) m, subject_toml, t_s, fps",
        "",
        "Time alignment: the serial log's first complete frame was sampled "
        + ("at video frame 0." if not off else f"{offset:.6f} s after video frame 0."),
    ]
    if summary["damaged_frames"]:
        lines += ["", f"Line errors: {len(summary['damaged_frames'])} frames damaged (seq "
                      f"{', '.join(str(s) for s in summary['damaged_seq'])}) and garbage before "
                      f"the first; a receiver drops them and counts CRC failures."]
    lines += [
        "",
        "Bring it in, track it and evaluate it (from this folder):",
        "",
        f"  taichitrack import --video {VIDEO} --serial-log {SERIAL} --camera-calib {CAMERA} "
        f"--subject {SUBJECT} --background {BACKGROUND} --ground-truth {GROUND_TRUTH}{off} "
        f"-o session.h5",
        "  taichitrack track session.h5",
        "  taichitrack evaluate session.h5",
    ]
    return "\n".join(lines) + "\n"


def simulate_loose(folder, motion_name=None, bvh_path=None, seed: int = 0,
                   options: SimOptions | None = None, session_path=None,
                   line_errors: int = 0, progress: bool = True) -> dict:
    """Simulate a session and write it as loose files into ``folder`` (module docstring).

    ``folder`` is created if missing (its parent must exist); one that already holds any
    of the loose files is refused. Everything is written into a temporary folder inside it
    and linked into place at the end: on an error nothing is left (a folder created here
    is removed again).

    Args:
        folder: where the loose files go.
        motion_name, bvh_path, seed, options: as for ``simulate_session``; the box's first
            tick is put at video frame 0 (``accel_start_s = 0``) unless options say
            otherwise.
        session_path: also write the same simulation as a session file (None: do not); it
            is what an imported session is compared with.
        line_errors: frames of the serial log to damage (:func:`serial_bytes`).
        progress: a progress bar on stderr while rendering.
    Returns:
        dict: folder, video_frames, background_frames, accel_frames (sent),
        damaged_frames (indices), damaged_seq, accel_offset_s, duration_s, session.
    """
    from ..session import SessionWriter

    folder = check_loose_folder(folder)
    if session_path is not None and os.path.lexists(session_path):
        raise OutputError(session_path, "already exists; refusing to overwrite it")
    o = options or SimOptions()
    if o.accel_start_s is None:
        o = dataclasses.replace(o, accel_start_s=0.0)
    sim = prepare_simulation(motion_name, bvh_path, seed, o)
    acc = sim.accel
    # the damage comes from its own generator: the simulation itself does not change
    log, damaged = serial_bytes(acc["counts"], acc["t_us"], acc["seq"], line_errors,
                                np.random.default_rng([int(seed), 0x5E81A1]))

    created = not folder.exists()
    if created:
        folder.mkdir()
    tmp = Path(tempfile.mkdtemp(prefix=".loose.", suffix=".tmp", dir=folder))
    published = False
    try:
        writer = contextlib.nullcontext() if session_path is None else SessionWriter(
            session_path, "simulate", sim.camera, sim.subject, o.width, o.height,
            encoding=o.encoding)
        with writer as w:
            bg = _VideoOut(tmp / BACKGROUND, o.fps, o.width, o.height)
            for t, img in sim.background_frames():
                bg.write(img)
                if w is not None:
                    w.add_background_frame(img, t)
            bg.close()
            vid = _VideoOut(tmp / VIDEO, o.fps, o.width, o.height)
            for t, img in sim.video_frames(progress):
                vid.write(img)
                if w is not None:
                    w.add_video_frame(img, t)
            vid.close()
            _check_readable(tmp / VIDEO, vid.frames)
            if w is not None:
                sim.store_accel_and_truth(w)
            (tmp / SERIAL).write_bytes(log)
            sim.camera.save(tmp / CAMERA)
            (tmp / SUBJECT).write_text(sim.subject.to_toml())
            write_ground_truth(tmp / GROUND_TRUTH, sim.times, sim.gt_states, sim.gt_joints,
                               sim.true_subject.to_toml(), o.fps)
            summary = {"folder": str(folder), "video_frames": vid.frames,
                       "background_frames": bg.frames, "accel_frames": int(len(acc["seq"])),
                       "damaged_frames": damaged,
                       "damaged_seq": [int(acc["seq"][i]) for i in damaged],
                       # the first frame in the log is never damaged (serial_bytes)
                       "accel_offset_s": float(acc["t_s"][0]) if len(acc["t_s"]) else 0.0,
                       "duration_s": sim.summary()["duration_s"],
                       "session": None if session_path is None else str(session_path)}
            motion = motion_name or f"BVH {bvh_path}"
            (tmp / README).write_text(_readme(summary, o.fps, motion, seed))
        published = session_path is not None  # the writer published it on leaving the with
        _publish(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if published:  # the loose files could not follow: take the session back too
            Path(session_path).unlink(missing_ok=True)
        if created:  # only if still empty: never anything someone else put there
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    shutil.rmtree(tmp, ignore_errors=True)
    return summary


def _check_readable(path: Path, frames: int) -> None:
    """The AVI just written opens in OpenCV and declares its frames."""
    cap = cv2.VideoCapture(str(path))
    try:
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else -1
    finally:
        cap.release()
    if n != frames:
        raise OutputError(path, f"OpenCV cannot read back the video it wrote ({n} frames of "
                                f"{frames})")


def _publish(tmp: Path, folder: Path) -> None:
    """Link every loose file from ``tmp`` into ``folder``; none is ever replaced."""
    done = []
    try:
        for name in LOOSE_FILES:
            src, dst = tmp / name, folder / name
            try:
                os.link(src, dst)  # never replaces an existing file
            except FileExistsError:
                raise OutputError(dst, "appeared while writing; refusing to overwrite it") \
                    from None
            except OSError:  # a file system without hard links
                if os.path.lexists(dst):
                    raise OutputError(dst, "appeared while writing; refusing to overwrite "
                                           "it") from None
                shutil.copyfile(src, dst)
            done.append(dst)
    except BaseException:
        for dst in done:
            dst.unlink(missing_ok=True)
        raise
