"""simulate -> track -> evaluate -> export, through the command line, as a user runs it.

The session: ``simulate --motion tai-chi --seconds 20 --seed 0`` (201 frames at 10 fps, the
whole form slightly faster than its natural 24 s), tracked with the default settings but
200 particles instead of 500.

Accuracy bounds, and why they sit where they do (measured on this session, MPJPE /
root-relative MPJPE in mm):

- trackers that do nothing: the reference pose held at the true starting place and heading
  121.8 / 110.5; the true first frame held 116.1 / 103.6; the true torso pose in every
  frame with the limbs in the reference pose 99.0 / 106.1;
- the tracker of commit 5630d99, seeds 0, 1, 2 at 200 particles: 72.8 / 57.2,
  92.9 / 68.9, 72.9 / 43.4;
- the tracker of commit bda3a21, seeds 0, 1, 2, 3 at 200 particles: 45.9 / 31.7,
  48.5 / 33.2, 44.9 / 30.9, 48.6 / 35.3;
- the tracker with the extent term, the drift and two-frame smoothing (2026-12-13),
  seeds 0-3: 33.0 / 28.1, 48.5 / 45.0, 44.2 / 39.2, 34.6 / 31.1;
- with the passes over a frame (2026-12-14), seeds 0-3: 30.3 / 26.8, 42.4 / 39.9,
  30.1 / 27.6, 32.5 / 28.6; with mirror headings as well: 26.5 / 20.6, 27.7 / 23.9,
  29.2 / 22.3, 28.4 / 24.4 (this test runs seed 0).

So MPJPE < 65 mm rules out the trackers that do nothing and a tracker that has lost a good
part of its accuracy, and root-relative MPJPE < 50 mm also the one handed the true torso (a
tracker that moves no limb). (The 10 s
hands-on-hips clip is no use here: its subject barely moves, and holding the reference
pose scores 29 mm there, better than the tracker's 40-50 mm.)
"""

from __future__ import annotations

import csv
import json

import bvh_reader
import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from taichitrack.body.model import BodyModel
from taichitrack.body.state import JOINTS
from taichitrack.cli import main
from taichitrack.evaluate import evaluate
from taichitrack.session import Session

SECONDS = 20
N_FRAMES = 201
PARTICLES = 200
MPJPE_BOUND_MM = 65.0
ROOT_RELATIVE_BOUND_MM = 50.0
#: Where each named joint is in the BVH file, written out here rather than taken from the
#: exporter (docs/bvh.md): a joint, or the End Site of a joint.
BVH_SOURCE = {"pelvis": "Hips", "neck": "Neck", "head": "Head",
              "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm",
              "l_wrist": "LeftForeArm/End Site",
              "r_shoulder": "RightArm", "r_elbow": "RightForeArm",
              "r_wrist": "RightForeArm/End Site",
              "l_hip": "LeftUpLeg", "l_knee": "LeftLeg", "l_ankle": "LeftLeg/End Site",
              "r_hip": "RightUpLeg", "r_knee": "RightLeg", "r_ankle": "RightLeg/End Site"}


def cli(*args) -> str:
    try:
        runner = CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 keeps stderr apart anyway
        runner = CliRunner()
    result = runner.invoke(main, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    return result.stdout


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("e2e")
    session = folder / "tai-chi.h5"
    cli("simulate", "--motion", "tai-chi", "--seconds", SECONDS, "--seed", 0, "-o", session,
        "--quiet")
    cli("track", session, "--particles", PARTICLES, "--quiet")
    report = json.loads(cli("evaluate", session, "--json"))
    cli("export", session, "--csv", folder / "tai-chi.csv", "--bvh", folder / "tai-chi.bvh")
    with open(folder / "tai-chi.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {"session": session, "report": report, "csv": rows,
            "bvh": bvh_reader.read(folder / "tai-chi.bvh")}


def test_tracking_beats_a_tracker_that_does_nothing(run):
    r = run["report"]
    print(f"MPJPE {r['mpjpe_mm']:.1f} mm, root-relative {r['root_relative_mpjpe_mm']:.1f} mm, "
          f"joint angles {r['angle_error_deg']:.1f} deg")
    assert r["frames"] == N_FRAMES
    assert r["settings"]["particles"] == PARTICLES and r["settings"]["method"] == "default"
    assert r["mpjpe_mm"] < MPJPE_BOUND_MM
    assert r["root_relative_mpjpe_mm"] < ROOT_RELATIVE_BOUND_MM


def test_the_bounds_rule_out_doing_nothing(run):
    """The do-nothing trackers of the module docstring, scored on this very session."""
    with Session.open(run["session"]) as s:
        model = BodyModel(s.subject)  # the subject as measured: what the tracker knows
        gt = s.ground_truth
    gt_state, gt_joints = gt["state"], gt["joints"]
    n = gt_state.shape[0]
    ref = np.tile(model.reference_state(gt_state[0, 0], gt_state[0, 1], gt_state[0, 3]), (n, 1))
    torso = ref.copy()
    torso[:, 0:6] = gt_state[:, 0:6]
    first = np.tile(gt_state[0], (n, 1))
    scores = {"reference pose held": evaluate(model.joints(ref), gt_joints, ref, gt_state),
              "true torso, reference limbs": evaluate(model.joints(torso), gt_joints, torso,
                                                      gt_state),
              "first frame held": evaluate(BodyModel(gt["subject"]).joints(first),
                                           gt_joints, first, gt_state)}
    for name, s in scores.items():
        print(f"{name}: {s['mpjpe_mm']:.1f} / {s['root_relative_mpjpe_mm']:.1f} mm")
        # with a margin: this is what a do-nothing tracker scores, not a near miss
        assert s["root_relative_mpjpe_mm"] > ROOT_RELATIVE_BOUND_MM + 15, name
        if name != "true torso, reference limbs":
            assert s["mpjpe_mm"] > MPJPE_BOUND_MM + 10, name


def test_csv_holds_the_tracked_joints(run):
    rows = run["csv"]
    assert len(rows) == N_FRAMES
    assert [int(r["frame"]) for r in rows] == list(range(N_FRAMES))
    np.testing.assert_allclose([float(r["time_s"]) for r in rows], np.arange(N_FRAMES) / 10,
                               atol=1e-4)
    with h5py.File(run["session"], "r") as f:
        joints = f["tracking/joints"][()]
    got = np.array([[[float(r[f"{j}_{a}"]) for a in "xyz"] for j in JOINTS] for r in rows])
    np.testing.assert_allclose(got, joints, atol=1e-5)


def test_bvh_lands_every_joint_on_the_csv_position(run):
    """Read back by tests/bvh_reader.py and imported as Blender does (Y up, -Z forward,
    scale 0.01): every named joint within 1 cm of the CSV's world position, every frame."""
    bvh, rows = run["bvh"], run["csv"]
    assert bvh.n_frames == len(rows) == N_FRAMES
    assert bvh.frame_time == pytest.approx(0.1)
    world = bvh_reader.blender_world(bvh_reader.global_positions(bvh), 0.01)
    got = world[:, [bvh.index(BVH_SOURCE[j]) for j in JOINTS]]
    want = np.array([[[float(r[f"{j}_{a}"]) for a in "xyz"] for j in JOINTS] for r in rows])
    err = np.linalg.norm(got - want, axis=2)  # (frames, 15) metres
    print(f"BVH vs CSV: largest joint distance {1000 * err.max():.3f} mm")
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() < 0.01, f"frame {worst[0]}, {JOINTS[worst[1]]}: {err.max():.4f} m"
