"""The predicted silhouette's primitives (likelihoods.shapes) and the per-slot coverage
cells against their NumPy twins (tests/naive.py), and the batched kinematics they use."""

import naive
import numpy as np
import pytest

from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.geometry import PartGeometry
from taichitrack.likelihoods import shapes as S
from taichitrack.likelihoods.silhouette import (
    SilhouetteScorer,
    claim_bits,
    row_prefix,
    unpack_cells,
)

CAM = look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95))
MODEL = BodyModel(Subject())
GEOM = PartGeometry(MODEL, CAM)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _states(rng, n):
    """Random postures inside the joint limits around the origin, facing the camera."""
    x = np.tile(MODEL.reference_state(), (n, 1))
    x[:, 0:2] += rng.normal(0, 0.3, (n, 2))
    x[:, 3] += rng.normal(0, 0.8, n)
    x[:, 4:6] += rng.normal(0, 0.2, (n, 2))
    lim = MODEL.limits.reshape(20, 2)
    x[:, 6:26] = rng.uniform(lim[:, 0], lim[:, 1], (n, 20))
    return x


def _oracle(seg):
    want = naive.body_shapes(*seg, GEOM.dims, CAM.R, CAM.t, CAM.K, CAM.center_world)
    return [np.stack([w[k] for w in want]) for k in range(4)]


def test_segments_batch_matches_one_at_a_time(rng):
    x = _states(rng, 20)
    seg_R, seg_o, seg_end = MODEL.segments(x)
    for i in range(20):
        p = MODEL.forward(x[i])
        np.testing.assert_allclose(seg_R[i], p.seg_R, atol=1e-12)
        np.testing.assert_allclose(seg_o[i], p.seg_o, atol=1e-12)
        np.testing.assert_allclose(seg_end[i], p.seg_end, atol=1e-12)
    np.testing.assert_allclose(MODEL.joints(x)[3], MODEL.forward(x[3]).joints, atol=1e-12)


def test_body_shapes(rng):
    x = _states(rng, 130)
    x[7, 0:3] = CAM.center_world + [0.02, 0.0, -0.9]  # the pelvis at the camera: behind
    seg = MODEL.segments(x)
    got = GEOM.segment_shapes(*seg)
    for g, w in zip((got.a, got.b, got.ra, got.rb), _oracle(seg)):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9)
    assert got.round_ends.tolist() == [False] + [True] * 14
    assert (got.ra[:, 7] == -1).any()


def test_torso_shapes_are_the_body_slots(rng):
    seg_R, seg_o, seg_end = MODEL.segments(_states(rng, 30))
    body = GEOM.segment_shapes(seg_R, seg_o, seg_end)
    torso = GEOM.torso_shapes(seg_R[:, 0], seg_o[:, 0])
    np.testing.assert_array_equal(torso.a, body.a[0:3])
    np.testing.assert_array_equal(torso.ra, body.ra[0:3])


def test_capsules_behind_the_camera(rng):
    p0 = rng.normal(size=(40, 3)) * 0.3 + [0, 0, 1]
    p1 = p0 + rng.normal(size=(40, 3)) * 0.3
    p1[5] = CAM.center_world + CAM.R[2] * 0.02  # an end at the camera plane
    got = [np.zeros((1, 40, 2)), np.zeros((1, 40, 2)), np.zeros((1, 40)), np.zeros((1, 40))]
    S._capsules_into(p0, p1, 0.05, CAM.R, CAM.t, CAM.K, *got, 0)
    want = naive.capsule(p0, p1, 0.05, CAM.R, CAM.t, CAM.K)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g[0], w, rtol=1e-9, atol=1e-9)
    assert got[2][0, 5] == -1.0


def test_carried_body_is_the_rigid_motion_of_the_pose(rng):
    x = _states(rng, 1)[0]
    pose = MODEL.forward(x)
    tor = _states(rng, 25)[:, :6]
    R_T = naive.torso_rotations(tor[:, 3:6])
    got = GEOM.carried_body(R_T, tor[:, :3], pose)
    # the same body, its torso moved: the kinematics of the moved state
    moved = np.tile(x, (25, 1))
    moved[:, :6] = tor
    want = MODEL.segments(moved)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, atol=1e-12)
    Rt0, o0 = pose.seg_R[0], pose.seg_o[0]
    oracle = naive.carry(R_T, tor[:, :3], np.einsum("ji,sjk->sik", Rt0, pose.seg_R),
                         (pose.seg_o - o0) @ Rt0, (pose.seg_end - o0) @ Rt0)
    for g, w in zip(got, oracle):
        np.testing.assert_allclose(g, w, atol=1e-12)


def test_slot_cells_are_each_slots_coverage(rng):
    mask = (rng.random((240, 320)) > 0.5).astype(np.uint8)
    fg = np.ones((60, 80), np.uint8)
    scorer = SilhouetteScorer(mask, fg, 4, 2)
    shapes = GEOM.body_shapes(_states(rng, 1))
    for v in (shapes.a, shapes.b):  # to the right: some slots in the rows' second word
        v[..., 0] += 90.0
    bits = scorer.cells(shapes)
    assert bits.shape == (15, 60, 2) and bits.dtype == np.uint64  # bit rows
    cells = unpack_cells(bits, 80)
    assert cells[:, :, 64:].any() and cells[:, :, :64].any()
    assert not scorer.scratch.any()  # the scorer's scratch bits are left cleared
    for p in range(15):
        covered = np.zeros((60, 80), np.uint8)
        naive.span_score(shapes.a[p:p + 1], shapes.b[p:p + 1], shapes.ra[p:p + 1],
                         shapes.rb[p:p + 1], shapes.round_ends[p:p + 1], mask, 1, fg[None],
                         [0], True, 2, np.zeros((1, 3)), covered=covered)
        np.testing.assert_array_equal(cells[p], covered)
        assert cells[p].sum() > 0
    # scoring every slot at once counts the union of these cells
    np.testing.assert_array_equal(scorer.fg_bits, claim_bits(fg[None])[0])
    out = scorer.score(shapes, scorer.fg_bits[None])
    assert out[0, 2] == (cells.max(axis=0) > 0).sum()
    assert not scorer.scratch.any()
    with pytest.raises(ValueError, match="bit rows"):  # cells, not their bit rows
        scorer.score(shapes, fg[None])
    assert row_prefix(mask)[5, -1] == mask[5].sum()


def test_scoring_takes_strided_claims_and_groups(rng):
    """The span scorer declares its claims and groups C-contiguous (taichitrack.jit): the
    scorer copies strided views of the claims' bit rows and of the groups, rather than
    refuse them."""
    mask = (rng.random((240, 320)) > 0.5).astype(np.uint8)
    wide = np.zeros((2, 60, 4), np.uint64)
    wide[:, :, ::2] = claim_bits((rng.random((2, 60, 80)) > 0.5).astype(np.uint8))
    claims = wide[:, :, ::2]  # (2, 60, 2) bit rows, strided
    scorer = SilhouetteScorer(mask, np.ones((60, 80), np.uint8), 4, 2)
    shapes = GEOM.body_shapes(_states(rng, 6))
    groups = np.array([0, 0, 1, 1] * 3)[::2]  # (6,) 0, 1, 0, 1, ..., strided
    got = scorer.score(shapes, claims, groups)
    want = scorer.score(shapes, claims.copy(), groups.copy())
    np.testing.assert_array_equal(got, want)
    assert got[:, 2].sum() > 0


def test_four_limbs_shapes_side_by_side_are_the_body_slots(rng):
    seg_R, seg_o, seg_end = MODEL.segments(_states(rng, 20))
    body = GEOM.segment_shapes(seg_R, seg_o, seg_end)
    up, lo = [1, 2, 5, 6], [3, 4, 7, 8]
    args = [np.ascontiguousarray(np.moveaxis(v, 1, 0)[idx])  # (4, N, ...) limb by limb
            for v, idx in ((seg_R, lo), (seg_o, up), (seg_o, lo), (seg_end, lo))]
    full = GEOM.limbs_shapes(*args)
    part = GEOM.limbs_shapes(*args, with_upper=False)
    caps = GEOM.limbs_upper_capsules(args[1], args[2])
    for limb in range(4):
        k, h = 3 + 3 * limb, slice(20 * limb, 20 * limb + 20)
        for got, slots in ((full, slice(k, k + 3)), (part, slice(k + 1, k + 3)),
                           (caps, slice(k, k + 1))):
            for g, w in zip((got.a, got.b, got.ra, got.rb),
                            (body.a, body.b, body.ra, body.rb)):
                np.testing.assert_array_equal(g[:, h], w[slots])
    flat = caps.flat()
    assert flat.ra.shape == (80, 1)
    np.testing.assert_array_equal(flat.a[21, 0], caps.a[0, 21])


def test_soles(rng):
    seg_R, _, seg_end = MODEL.segments(_states(rng, 40))
    want = naive.soles(seg_R, seg_end, GEOM._sole, CAM.R, CAM.t, CAM.K)
    np.testing.assert_allclose(GEOM.soles(seg_R, seg_end), want, rtol=1e-12)


def test_the_soles_lowest_points_are_the_toes_on_the_floor():
    """Standing in the reference pose facing the camera, each foot's lowest sole points
    are its front corners, foot_length ahead of the ankle on the floor, and its columns
    span at least theirs."""
    x = MODEL.reference_state(0.0, 0.0, 0.0)
    seg_R, _, seg_end = MODEL.segments(x[None])
    sh = MODEL.subject.shape
    soles = GEOM.soles(seg_R, seg_end)[0]
    for k, ankle in enumerate(seg_end[0, [7, 8]]):
        toes = ankle + np.array([[sh.foot_length, sh.foot_radius, 0.0],
                                 [sh.foot_length, -sh.foot_radius, 0.0]])
        toes[:, 2] = 0.0
        uv, _ = GEOM.project(toes)
        assert soles[k, 0] == pytest.approx(uv[:, 1].max(), abs=1e-9)
        assert soles[k, 1] <= uv[:, 0].min() + 1e-9
        assert uv[:, 0].max() - 1e-9 <= soles[k, 2] < soles[k, 1] + 12.0
    assert soles[0, 1] > soles[1, 2]  # the left foot is right of the right one in the image
