"""Accelerometer calibration by the six-position method, and the calibration file (TOML).

At rest an axis pointing straight up reads +1 g and pointing straight down -1 g
(SENSOR_PROTOCOL.md, "Counts to acceleration"). Held still in six orientations (each of
its x, y, z axes up, then down), a sensor gives, per axis, the counts ``up`` and ``down``:

    offset = (up + down) / 2          [counts at 0 g]
    counts_per_g = (up - down) / 2    [counts per g]

``calibrate_accel`` finds the still stretches of every sensor on its own (so the nine
sensors may be turned together, strapped to one board, or one after another), takes for
each axis the still stretch in which it reads most positive and most negative, and applies
the formulas above with ``up`` and ``down`` corrected for how far the axis was tilted from
the vertical (the other two axes show it; a hand-held position is easily 5 degrees off,
which would cost 0.4 % of scale uncorrected). A still stretch: over every window of
``window_s`` inside it, the standard deviation of each axis stays below ``still_g``; it
counts when it lasts ``min_hold_s``.

The residual: how far the magnitude of every still stretch lies from 1 g after calibration.
The six positions fix the six unknowns exactly, so their own residual is ~0; a seventh
still orientation (any: the recording starts with the sensors lying still) checks the fit.

The file (docs/calibration.md; an example in configs/accel.example.toml)::

    version = 1
    method = "six-position"
    source = "six-positions.log"
    created = 2026-05-09T10:11:12Z

    [sensors.torso]
    offset = [2051.5, 2046.0, 2049.25]     # counts at 0 g, x y z
    counts_per_g = [680.0, 684.5, 681.0]   # counts per g, x y z
    residual_g = 0.0021                    # optional: largest | |a| - 1 g | when still
    still_stretches = 8                    # optional: how many still stretches it saw

with one ``[sensors.<name>]`` table for each of the nine sensors, named as in the subject
file (``torso``, ``left_upper_arm``, ... ``right_shank``). ``load_accel_calibration`` reads
it into an AccelCalibration; ``save_accel_calibration`` writes it atomically.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..body.subject import SENSORS
from ..errors import InputError
from .protocol import DEFAULT_COUNTS_PER_G, DEFAULT_OFFSET, MAX_COUNT, AccelCalibration
from .stream import N_SENSORS, AccelStream, decode_stream

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FORMAT_VERSION = 1
#: The six positions, in the order of ``AccelCalibrationResult.hold_s``: axis, sign.
POSITIONS = (("x", +1), ("x", -1), ("y", +1), ("y", -1), ("z", +1), ("z", -1))
_TOP_KEYS = ("version", "method", "source", "created", "notes", "sensors")
_SENSOR_KEYS = ("offset", "counts_per_g", "residual_g", "still_stretches", "notes")


def sensor_label(index: int) -> str:
    """``"left forearm"`` for sensor 3: the body part, as a person says it."""
    return SENSORS[index].replace("_", " ")


def _position_label(axis: str, sign: int) -> str:
    return f"{axis} axis {'up' if sign > 0 else 'down'}"


@dataclass(frozen=True)
class StillStretch:
    """Frames in which one sensor was held still.

    Attributes:
        start, stop: frame indices, [start, stop).
        duration_s: how long, s: its frames times the median frame period of the device
            clock (lost frames aside; a clock that restarts does not upset it).
        mean_counts: (3,) float64 mean ADC counts of x, y, z (half a window at each end
            left out).
        saturated: some count in it read 0 or 4095.
    """

    start: int
    stop: int
    duration_s: float
    mean_counts: np.ndarray
    saturated: bool


@dataclass(frozen=True)
class AccelCalibrationResult:
    """What ``calibrate_accel`` found.

    Attributes:
        calibration: offset (9, 3) and counts_per_g (9, 3), sensor order of
            SENSOR_PROTOCOL.md.
        hold_s: (9, 6) float64 how long each sensor held each position (POSITIONS order)
            in the stretch used, s.
        residual_g: (9,) float64 the largest | |a| - 1 g | over the sensor's still stretches
            after calibration, g.
        residual_rms_g: (9,) float64 the RMS of | |a| - 1 g | over the same, g.
        still_stretches: (9,) int how many still stretches of at least min_hold_s each
            sensor had (the six positions among them).
        frames: frames in the log. duration_s: its length, device clock, s.
    """

    calibration: AccelCalibration
    hold_s: np.ndarray
    residual_g: np.ndarray
    residual_rms_g: np.ndarray
    still_stretches: np.ndarray
    frames: int
    duration_s: float


def still_stretches(counts, device_s, window_s: float = 0.5,
                    still_g: float = 0.02) -> list[StillStretch]:
    """The still stretches of one sensor.

    Args:
        counts: (K, 3) integer ADC counts of one sensor, in frame order.
        device_s: (K,) float64 device clock, s (AccelStream.device_s).
        window_s: length of the window whose standard deviation decides stillness, s.
        still_g: largest standard deviation of any axis over a window that counts as
            still, in g of the default scale (682.67 counts per g).
    Returns:
        The stretches in time order; one frame may belong to one stretch at most.
    """
    x = np.asarray(counts, dtype=np.float64)
    t = np.asarray(device_s, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or t.shape != (x.shape[0],):
        raise ValueError(f"Expected counts (K, 3) and device_s (K,), got {x.shape} and {t.shape}")
    k = x.shape[0]
    dt = _frame_period(t)
    w = max(3, int(round(window_s / dt)))
    if k < w:
        return []
    c1 = np.concatenate([np.zeros((1, 3)), np.cumsum(x, axis=0)])
    c2 = np.concatenate([np.zeros((1, 3)), np.cumsum(x * x, axis=0)])
    mean = (c1[w:] - c1[:-w]) / w
    var = np.maximum((c2[w:] - c2[:-w]) / w - mean**2, 0.0)
    quiet = np.sqrt(var.max(axis=1)) < still_g * DEFAULT_COUNTS_PER_G  # (K - w + 1,) windows
    # the pair of frames (i, i+1) is still when a quiet window holds both: windows starting
    # at i - w + 2 .. i. Stretches are the runs of still pairs (never across a jump).
    starts = np.concatenate([[0], np.cumsum(quiet)])
    lo = np.clip(np.arange(k - 1) - w + 2, 0, quiet.size)
    hi = np.clip(np.arange(k - 1) + 1, 0, quiet.size)
    pair = starts[hi] - starts[lo] > 0
    edges = np.diff(np.concatenate([[0], pair.astype(np.int8), [0]]))
    out = []
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        start, stop = int(a), int(b) + 1  # pairs a .. b-1 -> frames a .. b
        seg = x[start:stop]
        # a window may hold a few frames of the motion before or after: the mean leaves
        # out half a window at each end
        trim = min(w // 2, max(0, (stop - start - w) // 2))
        out.append(StillStretch(start, stop, (stop - start) * dt,
                                seg[trim:len(seg) - trim].mean(axis=0),
                                bool((seg <= 0).any() or (seg >= MAX_COUNT).any())))
    return out


def _frame_period(device_s: np.ndarray) -> float:
    steps = np.diff(device_s)
    steps = steps[steps > 0]
    dt = float(np.median(steps)) if steps.size else 0.0
    return dt if 1e-4 < dt < 10.0 else 1.0 / 30.0


def _axis_centres(stretches) -> tuple[np.ndarray, np.ndarray]:
    """A first guess of (offset, counts per g), (3,) each, from the range of the still
    readings on each axis: the middle of it where the axis was seen both up and down (a
    range of 1.5 g at least), else the default."""
    centre = np.full(3, DEFAULT_OFFSET)
    half = np.full(3, DEFAULT_COUNTS_PER_G)
    if stretches:
        means = np.array([st.mean_counts for st in stretches])
        lo, hi = means.min(axis=0), means.max(axis=0)
        wide = hi - lo > 1.5 * DEFAULT_COUNTS_PER_G
        centre[wide] = (hi[wide] + lo[wide]) / 2.0
        half[wide] = (hi[wide] - lo[wide]) / 2.0
    return centre, half


def _classify(mean_counts: np.ndarray, centre: np.ndarray, half: np.ndarray) -> int | None:
    """Index into POSITIONS of a still stretch's reading (its axis within about 37 degrees
    of the vertical), or None."""
    v = (np.asarray(mean_counts, np.float64) - centre) / half
    j = int(np.argmax(np.abs(v)))
    if abs(v[j]) < 0.5 or abs(v[j]) < 0.8 * np.linalg.norm(v):
        return None
    return 2 * j + (0 if v[j] > 0 else 1)


def _six_position_fit(up: np.ndarray, down: np.ndarray, iterations: int = 5):
    """Offset and counts per g, (3,) each, from the mean counts (3, 3) of the six chosen
    stretches (row j: the stretch with axis j up, resp. down).

    offset = (up + down) / 2 and counts_per_g = (up - down) / 2 on each axis, where up and
    down are corrected for the axis' tilt from the vertical, which the other two axes show:
    an axis tilted by theta reads cos(theta) g. A few rounds settle it.
    """
    offset = (np.diag(up) + np.diag(down)) / 2.0
    cpg = (np.diag(up) - np.diag(down)) / 2.0
    for _ in range(iterations):
        cos = np.ones((2, 3))
        for row, means in enumerate((up, down)):
            a = (means - offset) / cpg  # (3, 3) g, row j: the stretch for axis j
            for j in range(3):
                others = np.delete(a[j], j)
                cos[row, j] = math.sqrt(max(0.64, 1.0 - float(others @ others)))
        cpg = (np.diag(up) - np.diag(down)) / (cos[0] + cos[1])
        offset = np.diag(up) - cpg * cos[0]
    return offset, cpg


def calibrate_accel(stream: AccelStream, source, window_s: float = 0.5,
                    still_g: float = 0.02, min_hold_s: float = 1.0) -> AccelCalibrationResult:
    """Six-position calibration of the nine sensors (module docstring).

    Args:
        stream: the decoded log: counts (K, 9, 3) uint16 ADC counts, device_s (K,) s.
        source: the log's name, for errors.
        window_s, still_g: what counts as still (``still_stretches``).
        min_hold_s: shortest still stretch used, s.
    Raises:
        InputError: naming ``source``, the sensor and the position, when a position is
            missing, held too briefly, or saturated.
    """
    counts = np.asarray(stream.counts)
    if counts.ndim != 3 or counts.shape[1:] != (N_SENSORS, 3):
        raise ValueError(f"Expected counts of shape (K, {N_SENSORS}, 3), got {counts.shape}")
    if counts.shape[0] == 0:
        raise InputError(source, "no frames of the sensor box (protocol v1, 9 sensors) in it")
    device_s = np.asarray(stream.device_s, np.float64)
    offset = np.zeros((N_SENSORS, 3))
    cpg = np.zeros((N_SENSORS, 3))
    hold = np.zeros((N_SENSORS, len(POSITIONS)))
    used = []
    for s in range(N_SENSORS):
        stretches = still_stretches(counts[:, s], device_s, window_s, still_g)
        long_ok = [st for st in stretches if st.duration_s >= min_hold_s and not st.saturated]
        centre, half = _axis_centres(stretches)
        chosen = []
        for p, (axis, sign) in enumerate(POSITIONS):
            j = "xyz".index(axis)
            mine = [st for st in stretches if _classify(st.mean_counts, centre, half) == p]
            good = [st for st in mine if st.duration_s >= min_hold_s and not st.saturated]
            if not good:
                raise InputError(source, _missing(s, axis, sign, mine, min_hold_s))
            best = max(good, key=lambda st, j=j, sign=sign: sign * st.mean_counts[j])
            chosen.append(best)
            hold[s, p] = best.duration_s
        up = np.array([chosen[2 * j].mean_counts for j in range(3)])
        down = np.array([chosen[2 * j + 1].mean_counts for j in range(3)])
        offset[s], cpg[s] = _six_position_fit(up, down)
        used.append(long_ok)
    calibration = AccelCalibration(offset, cpg)
    residual = np.zeros(N_SENSORS)
    residual_rms = np.zeros(N_SENSORS)
    for s, stretches in enumerate(used):
        means = np.array([st.mean_counts for st in stretches])
        dev = np.abs(np.linalg.norm((means - offset[s]) / cpg[s], axis=1) - 1.0)
        residual[s], residual_rms[s] = dev.max(), math.sqrt(float((dev**2).mean()))
    duration = counts.shape[0] * _frame_period(device_s)
    return AccelCalibrationResult(calibration, hold, residual, residual_rms,
                                  np.array([len(u) for u in used]), int(counts.shape[0]),
                                  duration)


def _missing(sensor: int, axis: str, sign: int, candidates, min_hold_s: float) -> str:
    what = f"{sensor_label(sensor)}: the {_position_label(axis, sign)} position"
    how = (f"hold each of the six positions (x, y, z axis up, then down) still for at least "
           f"{min_hold_s:g} s")
    saturated = [st for st in candidates if st.saturated and st.duration_s >= min_hold_s]
    if saturated:
        return (f"{what} reads saturated counts (0 or 4095): the sensor is out of range or "
                "broken")
    if candidates:
        longest = max(st.duration_s for st in candidates)
        return f"{what} is held still for only {longest:.1f} s; {how}"
    return f"{what} is missing (no still stretch with it); {how}"


def calibrate_accel_log(path, window_s: float = 0.5, still_g: float = 0.02,
                        min_hold_s: float = 1.0) -> AccelCalibrationResult:
    """Read a serial log (frames back to back, SENSOR_PROTOCOL.md) and calibrate from it.

    Raises InputError naming ``path`` for a missing or unreadable file, one without frames
    of nine sensors, and every problem ``calibrate_accel`` finds.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "serial log not found" if not path.exists() else "not a file")
    data = path.read_bytes()
    stream = decode_stream(data)
    if len(stream) == 0:
        if stream.other_sizes:
            raise InputError(path, f"its {stream.other_sizes} frames carry another number "
                                   f"of sensors than {N_SENSORS}")
        raise InputError(path, "no frames of the sensor box (protocol v1) in it: is it a "
                               "serial log of the body-sensor box?")
    return calibrate_accel(stream, path, window_s, still_g, min_hold_s)


# -- the file --------------------------------------------------------------------------------
def save_accel_calibration(path, calibration: AccelCalibration, *, source=None,
                           created: _dt.datetime | None = None, residual_g=None,
                           still_stretches=None, overwrite: bool = False) -> None:
    """Write the calibration file (module docstring) atomically.

    Args:
        path: the file to write; an existing one raises OutputError unless ``overwrite``.
        calibration: offset (9, 3) and counts_per_g (9, 3), counts.
        source: the log it came from (metadata).
        created: when (default: now, UTC).
        residual_g: (9,) float g, optional metadata per sensor.
        still_stretches: (9,) int, optional metadata per sensor.
    """
    offset = np.asarray(calibration.offset)
    cpg = np.asarray(calibration.counts_per_g)
    if offset.shape != (N_SENSORS, 3):
        raise ValueError(f"Expected a calibration of {N_SENSORS} sensors, got {offset.shape}")
    if (cpg <= 0).any():
        raise ValueError("Expected positive counts_per_g on every axis")
    created = created or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
    lines = ["# taichitrack accelerometer calibration (docs/calibration.md).",
             "# Per sensor and axis (x, y, z): a [m/s^2] = (count - offset) / counts_per_g "
             "* 9.80665.",
             f"version = {FORMAT_VERSION}", 'method = "six-position"']
    if source is not None:
        lines.append(f"source = {_toml_string(str(source))}")
    lines.append(f"created = {created.isoformat().replace('+00:00', 'Z')}")
    for s, name in enumerate(SENSORS):
        lines += ["", f"[sensors.{name}]",
                  f"offset = {_toml_floats(offset[s])}  # counts at 0 g, x y z",
                  f"counts_per_g = {_toml_floats(cpg[s])}  # counts per g, x y z"]
        if residual_g is not None:
            lines.append(f"residual_g = {float(residual_g[s]):.5f}  "
                         "# largest | |a| - 1 g | when still")
        if still_stretches is not None:
            lines.append(f"still_stretches = {int(still_stretches[s])}")
    text = "\n".join(lines) + "\n"
    with atomic_path(path, overwrite=overwrite) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")


def _toml_floats(values) -> str:
    return "[" + ", ".join(f"{float(v):.4f}" for v in values) + "]"


def _toml_string(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's, DEL and surrogates aside)."""
    text = text.encode("utf-8", "replace").decode("utf-8")
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def load_accel_calibration(path) -> AccelCalibration:
    """Read a calibration file into an AccelCalibration of the nine sensors.

    Raises InputError naming the file and the problem: not found, not TOML, an unknown key
    (named), a missing sensor (named), a non-positive counts_per_g or an offset outside
    0..4095.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "accelerometer calibration file not found")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not a valid TOML file ({exc})") from None
    try:
        return _from_dict(doc)
    except (ValueError, TypeError) as exc:
        raise InputError(path, str(exc)) from None


def _from_dict(doc: dict) -> AccelCalibration:
    _known(doc, _TOP_KEYS, "")
    if "version" in doc and (isinstance(doc["version"], bool) or doc["version"] != FORMAT_VERSION):
        raise ValueError(f"version {doc['version']!r} is not one this taichitrack reads "
                         f"({FORMAT_VERSION})")
    for key in ("method", "source", "notes"):
        if key in doc and not isinstance(doc[key], str):
            raise ValueError(f"{key} must be a string")
    if "created" in doc and not isinstance(doc["created"], (str, _dt.date, _dt.datetime)):
        raise ValueError("created must be a date and time")
    sensors = doc.get("sensors")
    if not isinstance(sensors, dict):
        raise ValueError("lacks the [sensors.<name>] tables (one per sensor: "
                         f"{', '.join(SENSORS)})")
    _known(sensors, SENSORS, "sensors.")
    offset = np.zeros((N_SENSORS, 3))
    cpg = np.zeros((N_SENSORS, 3))
    for s, name in enumerate(SENSORS):
        if name not in sensors:
            raise ValueError(f"lacks the sensor {name!r} (a [sensors.{name}] table)")
        table = sensors[name]
        if not isinstance(table, dict):
            raise ValueError(f"sensors.{name} must be a table")
        _known(table, _SENSOR_KEYS, f"sensors.{name}.")
        for key in ("offset", "counts_per_g"):
            if key not in table:
                raise ValueError(f"sensors.{name} lacks {key!r} (three numbers: x, y, z)")
        offset[s] = _three(table["offset"], f"sensors.{name}.offset")
        cpg[s] = _three(table["counts_per_g"], f"sensors.{name}.counts_per_g")
        if (cpg[s] <= 0).any():
            raise ValueError(f"sensors.{name}.counts_per_g must be positive on every axis, "
                             f"got {table['counts_per_g']}")
        if ((offset[s] < 0) | (offset[s] > MAX_COUNT)).any():
            raise ValueError(f"sensors.{name}.offset must lie in 0..{MAX_COUNT} counts, "
                             f"got {table['offset']}")
        if "residual_g" in table:
            r = table["residual_g"]
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not r >= 0:
                raise ValueError(f"sensors.{name}.residual_g must be a number >= 0, got {r!r}")
        if "still_stretches" in table:
            n = table["still_stretches"]
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise ValueError(f"sensors.{name}.still_stretches must be an integer >= 0, "
                                 f"got {n!r}")
    return AccelCalibration(offset, cpg)


def _known(table: dict, allowed, prefix: str) -> None:
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise ValueError(f"unknown key '{prefix}{unknown[0]}' (allowed: {', '.join(allowed)})")


def _three(value, name: str) -> np.ndarray:
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
    if not ok or not all(math.isfinite(v) for v in value):
        raise ValueError(f"{name} must be three finite numbers (x, y, z), got {value!r}")
    return np.array(value, dtype=np.float64)


def format_report(result: AccelCalibrationResult) -> str:
    """A summary: one line per sensor (the command prints it to stderr)."""
    cal = result.calibration
    lines = [f"{result.frames} frames, {result.duration_s:.1f} s; per sensor: offset x y z "
             "[counts], counts per g x y z, residual [g], shortest hold [s]"]
    for s in range(N_SENSORS):
        o = " ".join(f"{v:7.1f}" for v in cal.offset[s])
        k = " ".join(f"{v:6.1f}" for v in cal.counts_per_g[s])
        lines.append(f"  {sensor_label(s):<16s} {o}   {k}   {result.residual_g[s]:.4f}   "
                     f"{result.hold_s[s].min():.1f}")
    return "\n".join(lines)
