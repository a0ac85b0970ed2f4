"""A minimal, independent BVH reader for the tests (written from the format definition).

Deliberately imports nothing from taichitrack, so that the exporter is checked against
an outside reading of the file:

- HIERARCHY: ``ROOT``/``JOINT`` name ``{ OFFSET x y z  CHANNELS n ch... children }``,
  ``End Site { OFFSET x y z }``; any channel order on any joint.
- MOTION: ``Frames: N``, ``Frame Time: dt``, then N lines of all channels in file order.
- A joint's local transform: translation = its OFFSET, or its position channels where it
  has them (they replace the OFFSET); rotation = product of the elementary rotations in
  the order the channels are listed (intrinsic Euler angles, degrees).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Joint:
    name: str
    parent: int  # index into BVH.joints, -1 for the root
    offset: np.ndarray  # (3,) file units
    channels: list[str] = field(default_factory=list)
    first_column: int = 0
    is_end: bool = False


@dataclass
class BVH:
    joints: list[Joint]
    frame_time: float
    values: np.ndarray  # (frames, channels)

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    def index(self, name: str) -> int:
        return [j.name for j in self.joints].index(name)


def parse(text: str) -> BVH:
    tokens = text.split()
    pos = 0

    def take() -> str:
        nonlocal pos
        tok = tokens[pos]
        pos += 1
        return tok

    assert take() == "HIERARCHY"
    joints: list[Joint] = []
    stack: list[int] = []
    column = 0
    while True:
        tok = take()
        if tok in ("ROOT", "JOINT"):
            name = take()
            joints.append(Joint(name, stack[-1] if stack else -1, np.zeros(3)))
        elif tok == "End":
            assert take() == "Site"
            joints.append(Joint(joints[stack[-1]].name + "/End Site", stack[-1], np.zeros(3),
                                is_end=True))
        elif tok == "{":
            stack.append(len(joints) - 1)
        elif tok == "}":
            stack.pop()
            if not stack:
                break
        elif tok == "OFFSET":
            joints[stack[-1]].offset = np.array([float(take()) for _ in range(3)])
        elif tok == "CHANNELS":
            j = joints[stack[-1]]
            j.channels = [take() for _ in range(int(take()))]
            j.first_column = column
            column += len(j.channels)
        else:
            raise ValueError(f"unexpected token {tok!r} in HIERARCHY")
    assert take() == "MOTION"
    assert take() == "Frames:"
    n = int(take())
    assert (take(), take()) == ("Frame", "Time:")
    frame_time = float(take())
    numbers = np.array([float(t) for t in tokens[pos:]])
    assert numbers.size == n * column, (numbers.size, n, column)
    return BVH(joints, frame_time, numbers.reshape(n, column))


def read(path) -> BVH:
    with open(path) as fh:
        return parse(fh.read())


def _axis_rotation(axis: str, deg: np.ndarray) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def global_positions(bvh: BVH) -> np.ndarray:
    """(frames, joints incl. End Sites, 3) positions in file units and axes."""
    return global_transforms(bvh)[0]


def global_transforms(bvh: BVH) -> tuple[np.ndarray, np.ndarray]:
    """Positions (frames, joints, 3) and orientations (frames, joints, 3, 3) of every joint
    (End Sites included) in file units and axes."""
    n = bvh.n_frames
    P = np.zeros((n, len(bvh.joints), 3))
    G = np.zeros((n, len(bvh.joints), 3, 3))
    for k, j in enumerate(bvh.joints):
        trans = np.tile(j.offset, (n, 1))
        R = np.tile(np.eye(3), (n, 1, 1))
        for c, ch in enumerate(j.channels):
            col = bvh.values[:, j.first_column + c]
            kind = ch[1:].lower()
            if kind == "position":
                trans[:, "XYZ".index(ch[0])] = col
            elif kind == "rotation":
                R = R @ _axis_rotation(ch[0], col)
            else:
                raise ValueError(f"unknown channel {ch!r}")
        if j.parent < 0:
            P[:, k], G[:, k] = trans, R
        else:
            Gp = G[:, j.parent]
            P[:, k] = P[:, j.parent] + np.einsum("nij,nj->ni", Gp, trans)
            G[:, k] = Gp @ R
    return P, G


def blender_world(points_bvh: np.ndarray, scale: float = 0.01) -> np.ndarray:
    """Blender's default BVH import (Y up, -Z forward): (x, y, z) -> scale * (x, -z, y)."""
    p = np.asarray(points_bvh, dtype=np.float64)
    return scale * np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)
