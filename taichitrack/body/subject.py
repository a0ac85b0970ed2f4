"""Subject measurements, sensor mounting and the subject file (TOML).

See CONVENTIONS.md "Subject measurements" and "Accelerometer mounting", and
docs/subject-file.md. All lengths in metres.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Sensor order of the wire protocol (SENSOR_PROTOCOL.md) and of every (9, ...) array.
SENSORS = ("torso", "left_upper_arm", "right_upper_arm", "left_forearm", "right_forearm",
           "left_thigh", "right_thigh", "left_shank", "right_shank")


#: The six measurements that are hard to take on a person (CONVENTIONS.md): the tracker
#: fits them to the recording (BodyModel.fitted_subject)
HARD = ("shoulder_width", "shoulder_drop", "hip_width", "hip_drop", "upper_arm_length",
        "thigh_length")


@dataclass(frozen=True)
class Measurements:
    """What a tape measure gives, in metres, in the reference pose (CONVENTIONS.md)."""

    height: float = 1.75
    torso_length: float = 0.52
    shoulder_width: float = 0.38
    shoulder_drop: float = 0.06
    hip_width: float = 0.20
    hip_drop: float = 0.08
    neck_length: float = 0.15
    head_radius: float = 0.10
    upper_arm_length: float = 0.30
    forearm_length: float = 0.26
    thigh_length: float = 0.42
    shank_length: float = 0.40
    ankle_height: float = 0.08

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not np.isfinite(v) or v <= 0 or v > 3.0:
                raise ValueError(f"measurement {f.name} must be a length in metres in (0, 3], "
                                 f"got {getattr(self, f.name)!r}")
            object.__setattr__(self, f.name, v)

    @property
    def pelvis_height(self) -> float:
        """Height of the L5 pivot above the floor in the reference pose, metres."""
        return self.ankle_height + self.shank_length + self.thigh_length + self.hip_drop

    def scaled(self, **factors) -> Measurements:
        """A copy with some measurements multiplied, e.g. ``scaled(thigh_length=1.1)``."""
        return dataclasses.replace(self, **{k: getattr(self, k) * v for k, v in factors.items()})


#: Segment radii of the geometry (cylinders), metres; torso cuboid half-depth.
@dataclass(frozen=True)
class Shape:
    upper_arm_radius: float = 0.045
    forearm_radius: float = 0.035
    thigh_radius: float = 0.07
    shank_radius: float = 0.05
    torso_depth: float = 0.20
    torso_width_ratio: float = 0.80  # torso cuboid width / shoulder_width
    # Hands and feet are not segments of the model (CONVENTIONS.md), but a camera sees
    # them: the silhouette model carries them as rigid appendages of forearms and shanks.
    hand_length: float = 0.09
    hand_radius: float = 0.035
    foot_length: float = 0.20
    foot_radius: float = 0.04
    neck_radius: float = 0.05

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"shape {f.name} must be positive, got {v!r}")
            object.__setattr__(self, f.name, v)


def _rot_from_xz(x_axis, z_axis) -> np.ndarray:
    x = np.asarray(x_axis, float)
    z = np.asarray(z_axis, float)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


#: Default mounting (CONVENTIONS.md): position factor on L for limbs, sensor x and z axes.
_DEFAULT_MOUNT = {
    "torso": ((-0.08, 0.0, 0.30), False, (0, 0, 1), (-1, 0, 0)),
    "left_upper_arm": ((0.0, 0.045, -0.5), True, (0, 0, -1), (0, 1, 0)),
    "right_upper_arm": ((0.0, -0.045, -0.5), True, (0, 0, -1), (0, -1, 0)),
    "left_forearm": ((0.0, 0.035, -0.5), True, (0, 0, -1), (0, 1, 0)),
    "right_forearm": ((0.0, -0.035, -0.5), True, (0, 0, -1), (0, -1, 0)),
    "left_thigh": ((0.0, 0.07, -0.5), True, (0, 0, -1), (0, 1, 0)),
    "right_thigh": ((0.0, -0.07, -0.5), True, (0, 0, -1), (0, -1, 0)),
    "left_shank": ((0.0, 0.05, -0.5), True, (0, 0, -1), (0, 1, 0)),
    "right_shank": ((0.0, -0.05, -0.5), True, (0, 0, -1), (0, -1, 0)),
}


def segment_length(m: Measurements, sensor: str) -> float:
    """Length of the segment a sensor sits on (torso: torso_length), metres."""
    key = {"torso": "torso_length", "upper_arm": "upper_arm_length",
           "forearm": "forearm_length", "thigh": "thigh_length", "shank": "shank_length"}
    return getattr(m, key[sensor.split("_", 1)[1] if sensor != "torso" else "torso"])


@dataclass(frozen=True)
class Mounting:
    """Where each of the nine sensors sits on its segment.

    Attributes:
        position: (9, 3) float64 metres, in the segment's anatomical frame.
        rotation: (9, 3, 3) float64; columns are the sensor's x, y, z axes in the
            segment's anatomical frame.
    """

    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self):
        p = np.asarray(self.position, float).reshape(9, 3)
        r = np.asarray(self.rotation, float).reshape(9, 3, 3)
        for i in range(9):
            if not np.allclose(r[i].T @ r[i], np.eye(3), atol=1e-6) or np.linalg.det(r[i]) < 0:
                raise ValueError(f"mounting of {SENSORS[i]}: axes are not a right-handed "
                                 "orthonormal frame")
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "rotation", r)

    @classmethod
    def default(cls, m: Measurements, overrides: dict | None = None) -> Mounting:
        pos = np.zeros((9, 3))
        rot = np.zeros((9, 3, 3))
        for i, name in enumerate(SENSORS):
            p, scaled, x, z = _DEFAULT_MOUNT[name]
            p = np.array(p, float)
            if scaled:
                p[2] *= segment_length(m, name)
            pos[i] = p
            rot[i] = _rot_from_xz(x, z)
            o = (overrides or {}).get(name)
            if o:
                if "position" in o:
                    pos[i] = np.asarray(o["position"], float)
                if "x_axis" in o or "z_axis" in o:
                    rot[i] = _rot_from_xz(o.get("x_axis", rot[i][:, 0]),
                                          o.get("z_axis", rot[i][:, 2]))
        return cls(pos, rot)


@dataclass(frozen=True)
class Subject:
    """A subject: measurements, geometry and sensor mounting."""

    measurements: Measurements = field(default_factory=Measurements)
    shape: Shape = field(default_factory=Shape)
    mounting: Mounting | None = None
    name: str = ""

    def __post_init__(self):
        if self.mounting is None:
            object.__setattr__(self, "mounting", Mounting.default(self.measurements))

    def with_measurements(self, m: Measurements) -> Subject:
        """Same subject with other measurements; default mounting positions follow."""
        return Subject(m, self.shape, Mounting.default(m), self.name)

    # -- TOML -----------------------------------------------------------------------------
    @classmethod
    def load(cls, path) -> Subject:
        """Read a subject file; raise :class:`InputError` naming the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise InputError(path, "subject file not found")
        try:
            doc = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(path, f"not a valid TOML file ({exc})") from None
        try:
            return cls.from_dict(doc)
        except (ValueError, TypeError) as exc:
            raise InputError(path, str(exc)) from None

    @classmethod
    def from_dict(cls, doc: dict) -> Subject:
        allowed = {"name", "notes", "measurements", "shape", "mounting"}
        unknown = set(doc) - allowed
        if unknown:
            raise ValueError(f"unknown key '{sorted(unknown)[0]}' (allowed: {sorted(allowed)})")
        if "measurements" not in doc:
            raise ValueError("missing table [measurements]")
        meas = doc["measurements"]
        names = {f.name for f in fields(Measurements)}
        for k in meas:
            if k not in names:
                raise ValueError(f"unknown measurement '{k}'")
        for k in sorted(names):
            if k not in meas:
                raise ValueError(f"missing measurement '{k}'")
        m = Measurements(**{k: _number("measurements", k, v) for k, v in meas.items()})
        shape_d = doc.get("shape", {})
        snames = {f.name for f in fields(Shape)}
        for k in shape_d:
            if k not in snames:
                raise ValueError(f"unknown shape key '{k}'")
        shape = Shape(**shape_d)
        mnt = doc.get("mounting", {})
        for sensor, o in mnt.items():
            if sensor not in SENSORS:
                raise ValueError(f"unknown sensor '{sensor}' in [mounting] (one of {SENSORS})")
            for k in o:
                if k not in ("position", "x_axis", "z_axis"):
                    raise ValueError(f"unknown key '{k}' in [mounting.{sensor}]")
        mounting = Mounting.default(m, mnt)
        return cls(m, shape, mounting, str(doc.get("name", "")))

    def to_toml(self) -> str:
        """The subject as TOML text (measurements, shape, full mounting)."""
        lines = []
        if self.name:
            lines.append(f'name = "{self.name}"\n')
        lines.append("[measurements]")
        for f in fields(Measurements):
            lines.append(f"{f.name} = {getattr(self.measurements, f.name):.4f}")
        lines.append("\n[shape]")
        for f in fields(Shape):
            lines.append(f"{f.name} = {getattr(self.shape, f.name):.4f}")
        for i, s in enumerate(SENSORS):
            p = self.mounting.position[i]
            r = self.mounting.rotation[i]
            fmt = lambda v: "[" + ", ".join(f"{x:.6g}" for x in v) + "]"  # noqa: E731
            lines.append(f"\n[mounting.{s}]")
            lines.append(f"position = {fmt(p)}")
            lines.append(f"x_axis = {fmt(r[:, 0])}")
            lines.append(f"z_axis = {fmt(r[:, 2])}")
        return "\n".join(lines) + "\n"


def _number(table: str, key: str, value) -> float:
    """A subject file's number ``[table] key = value``; ValueError naming it otherwise."""
    try:
        if isinstance(value, bool):
            raise TypeError
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"[{table}] {key} must be a number, got {value!r}") from None
