"""Joint limits on the pose: a shoulder's or hip's two sets of angles (body.limits), and
where the filter and the refinement use them."""

import numpy as np
import pytest

from taichitrack.body.limits import (
    LIMB_ANGLES,
    aligned,
    nearer_limits,
    nearest_set,
    other_triple,
    unwrapped,
    within_limits,
)
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Measurements, Subject
from taichitrack.filter.particles import propagate
from taichitrack.filter.run import smooth_states

D = np.pi / 180


@pytest.fixture(scope="module")
def model():
    return BodyModel(Subject(Measurements()))


def _with_triple(model, q, limb=1):
    """The reference state with one limb's shoulder (hip) angles q (3,) rad, its elbow
    (knee) bent 50 degrees (a straight limb would not show its rotation)."""
    s = _bent(model.reference_state())
    s[LIMB_ANGLES[limb]:LIMB_ANGLES[limb] + 3] = q
    return s


def _bent(states):
    """states (..., 38) with every elbow and knee bent 50 degrees."""
    for o in LIMB_ANGLES:
        states[..., o + 3] = 50 * D
    return states


def test_the_other_set_is_the_same_pose_for_every_limb(model):
    rng = np.random.default_rng(0)
    S = np.repeat(model.reference_state()[None], 100, axis=0)
    S[:, 6:26] = rng.uniform(-3, 3, (100, 20))  # elbows and knees bent too
    A = S.copy()
    for o in LIMB_ANGLES:
        A[:, o:o + 3] = other_triple(S[:, o:o + 3])
        # not the same angles: pi apart in the first and the last
        assert np.all(np.abs(np.cos(A[:, o] - S[:, o]) + 1) < 1e-12)
    for a, b in zip(model.segments(S), model.segments(A)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(model.joints(S), model.joints(A), atol=1e-12)
    # twice is the same angles again, up to whole turns
    back = other_triple(other_triple(S[:, 6:9]))
    np.testing.assert_allclose(np.cos(back - S[:, 6:9]), 1.0, atol=1e-12)


def test_within_limits_takes_the_other_set_where_it_is_inside(model):
    # an arm brought down in the second set, pinned at abduction 170 and rotation -90:
    # a step further, to (175, 151, -110), leaves the box, but the same pose is
    # (-5, 29, 70), inside it
    q = np.array([175, 151, -110]) * D
    X = within_limits(_with_triple(model, q), model.limits)
    np.testing.assert_allclose(X[11:14], [-5 * D, 29 * D, 70 * D], atol=1e-12)
    np.testing.assert_allclose(model.joints(X[None]), model.joints(_with_triple(model, q)[None]),
                               atol=1e-12)
    # inside the box: unchanged, bit for bit
    s = _with_triple(model, np.array([160, 150, -80]) * D)
    np.testing.assert_array_equal(within_limits(s, model.limits), s)
    # both sets outside: the nearer one, clipped (here its own set: 100 deg of rotation)
    s = _with_triple(model, np.array([10, 20, 100]) * D)
    np.testing.assert_allclose(within_limits(s, model.limits)[11:14], [10 * D, 20 * D, 90 * D])
    # the legs' boxes hold one set only: never swapped
    s = model.reference_state()
    s[16:19] = [50 * D, 10 * D, 0.0]
    np.testing.assert_allclose(within_limits(s, model.limits)[16:19], [45 * D, 10 * D, 0.0])


def test_nearer_limits_and_aligned():
    lim = np.array([[-30, 170], [-60, 180], [-90, 90]]) * D
    q = np.array([[175, 151, -110], [10, 20, 30]]) * D
    np.testing.assert_allclose(nearer_limits(q, lim), np.array([[-5, 29, 70], [10, 20, 30]]) * D,
                               atol=1e-12)
    ref = np.array([170, 150, -90]) * D
    np.testing.assert_allclose(aligned(np.array([-10, 30, 90]) * D, ref),
                               np.array([170, 150, -90]) * D, atol=1e-12)
    np.testing.assert_array_equal(aligned(q[1], q[1] + 0.1), q[1])


def test_prior_centre_in_the_nearer_set(model):
    c = _with_triple(model, np.array([166, 149, -90]) * D)
    s = _with_triple(model, other_triple(c[11:14]))  # the same pose, the other set
    C = nearest_set(s[None], c)
    np.testing.assert_allclose(C[0, 11:14], s[11:14], atol=1e-12)
    np.testing.assert_array_equal(C[0, 14:], c[14:])
    np.testing.assert_array_equal(nearest_set(c[None], c)[0], c)


def test_smoothing_across_a_change_of_set(model):
    """A trajectory that changes set half way is the same motion: smoothed, it is the
    smoothed motion of one set (before, the angles' jump of pi was averaged into poses
    nobody held)."""
    t = np.linspace(0, 1, 40)
    S = _bent(np.repeat(model.reference_state()[None], 40, axis=0))
    S[:, 11:14] = np.stack([-10 + 5 * t, 30 + 10 * t, 80 + 5 * t], 1) * D
    mixed = S.copy()
    mixed[20:, 11:14] = other_triple(S[20:, 11:14])
    np.testing.assert_allclose(model.joints(mixed), model.joints(S), atol=1e-12)
    np.testing.assert_allclose(unwrapped(mixed)[:, 11:14], S[:, 11:14], atol=1e-12)
    a = smooth_states(S, 2.0, model.limits)
    b = smooth_states(mixed, 2.0, model.limits)
    np.testing.assert_allclose(model.joints(b), model.joints(a), atol=1e-9)
    assert np.all(within_limits(b, model.limits) == b)


def test_propagate_steps_through_the_corner(model):
    """Particles at the corner where the box pins the second set step into the first
    set's same poses instead of being reflected back."""
    lo = np.r_[model.limits[1, :3, 0], [-1.0, -1.0, 0.0]]
    hi = np.r_[model.limits[1, :3, 1], [1.0, 1.0, 1.0]]
    corner = np.r_[np.array([170, 150, -90]) * D, 0.2, 0.0, 0.3]
    P = np.repeat(corner[None], 400, axis=0)
    sigma = np.r_[np.full(3, 3 * D), np.zeros(3)]
    x = propagate(P, sigma, lo, hi, np.random.default_rng(1), triples=True)
    noise = np.random.default_rng(1).standard_normal(P.shape) * sigma  # the same draws
    stepped = P + noise
    assert np.all((x >= lo) & (x <= hi))
    crossed = x[:, 0] < 90 * D
    assert 0.1 < crossed.mean() < 0.9
    # where the other set of a step lies inside the box, the particle holds exactly the
    # pose it stepped to (the others are reflected from the nearer set, as before)
    alt = other_triple(stepped[:, :3])
    exact = crossed & np.all((alt >= lo[:3]) & (alt <= hi[:3]), axis=1)
    assert exact.sum() > 0.8 * crossed.sum()
    s_x = _bent(np.repeat(model.reference_state()[None], exact.sum(), axis=0))
    s_s = s_x.copy()
    s_x[:, 11:14] = x[exact, :3]
    s_s[:, 11:14] = stepped[exact, :3]
    np.testing.assert_allclose(model.joints(s_x), model.joints(s_s), atol=1e-12)
    # without triples the same draws are reflected back into the second set
    y = propagate(P, sigma, lo, hi, np.random.default_rng(1))
    assert np.all(y[:, 0] > 150 * D)


def test_no_crossing_into_the_second_set(model):
    """A hanging arm at rotation +90 that steps past it stays in its set and is reflected:
    its other set lies in the box too, but would let the arm twist past the limit."""
    lo = np.r_[model.limits[0, :3, 0], [-1.0, -1.0, 0.0]]
    hi = np.r_[model.limits[0, :3, 1], [1.0, 1.0, 1.0]]
    P = np.repeat(np.r_[np.array([-20, 10, 90]) * D, 0.2, 0.0, 0.3][None], 400, axis=0)
    sigma = np.r_[np.full(3, 3 * D), np.zeros(3)]
    x = propagate(P, sigma, lo, hi, np.random.default_rng(2), triples=True)
    y = propagate(P, sigma, lo, hi, np.random.default_rng(2))
    np.testing.assert_array_equal(x, y)
    q = np.array([-22, 12, 92]) * D
    assert np.all(other_triple(q)[[0, 2]] > [150 * D, -90 * D])  # its other set is inside
    np.testing.assert_array_equal(nearer_limits(q, model.limits[0, :3]), q)


def test_weighted_mean_over_both_sets(model):
    """The upper filters' weighted mean is the same pose whichever set each particle is
    held in (averaged as they are, the two sets' angles would be pi apart)."""
    from taichitrack.filter.geometry import PartGeometry
    from taichitrack.filter.settings import TrackSettings
    from taichitrack.filter.tracker import Tracker
    from taichitrack.simulate.session import default_camera

    rng = np.random.default_rng(4)
    tracker = Tracker(model, PartGeometry(model, default_camera()), TrackSettings(particles=64),
                      0.1)
    U = np.zeros((4, 64, 6))
    U[:, :, :3] = np.array([-12, 30, 80]) * D + rng.normal(0, 4 * D, (4, 64, 3))
    U[:, :, 3:] = model.default_params().reshape(4, 1, 3)
    U[2:, :, :3] = [0.1, 0.2, 0.0]  # the legs far from any corner
    ll = rng.normal(size=(4, 64))
    mixed = U.copy()
    mixed[:2, ::2, :3] = other_triple(U[:2, ::2, :3])
    a, ba = tracker._upper_estimate(U, ll)
    b, bb = tracker._upper_estimate(mixed, ll)
    np.testing.assert_array_equal(ba, bb)
    for k in range(4):
        sa, sb = _with_triple(model, a[k, :3], k), _with_triple(model, b[k, :3], k)
        np.testing.assert_allclose(model.joints(sb[None]), model.joints(sa[None]), atol=1e-9)
    np.testing.assert_allclose(a[:, 3:], b[:, 3:])


def test_refinement_prior_measures_the_pose(model):
    """The refinement's prior around the filter's estimate is zero for the same pose held
    in the other set (it was 3 x (pi / 0.5 rad)^2 ~ 118 per frame: a wall)."""
    from taichitrack.filter.geometry import PartGeometry
    from taichitrack.refine.residuals import Residuals
    from taichitrack.refine.settings import RefineSettings
    from taichitrack.simulate.session import default_camera

    res = Residuals(model, PartGeometry(model, default_camera()), RefineSettings(), 0.1)
    start = _with_triple(model, np.array([166, 149, -90]) * D)
    same = _with_triple(model, other_triple(start[11:14]))
    np.testing.assert_allclose(res.prior(same[None], start), 0.0, atol=1e-12)
    moved = same.copy()
    moved[13] -= 0.25
    np.testing.assert_allclose(res.prior(moved[None], start)[0, 13], -0.25 / 0.5)


def test_smoothing_out_of_the_corner_keeps_the_poses(model):
    """An arm leaving the corner (rotation 100 -> 80 in the first set: held in the second
    set, inside the box, while past 90): smoothing holds it in the second set, where it
    leaves the box below -90, and puts it back in the first, not clipped at -90."""
    n = 40
    S = _bent(np.repeat(model.reference_state()[None], n, axis=0))
    S[:, 11:14] = np.stack([np.full(n, -12.0), np.full(n, 30.0), np.linspace(100, 80, n)],
                           1) * D
    held = S.copy()
    past = S[:, 13] > 90 * D
    held[past, 11:14] = other_triple(S[past, 11:14])
    assert np.all(within_limits(held, model.limits) == held)  # every frame inside the box
    out = smooth_states(held, 2.0, model.limits)
    assert np.all(within_limits(out, model.limits) == out)
    # a linear motion is its own smoothing away from the ends
    np.testing.assert_allclose(model.joints(out)[8:-8], model.joints(S)[8:-8], atol=1e-9)


def _excess_twin(x, lim):
    return (np.maximum(lim[..., 0] - x, 0) + np.maximum(x - lim[..., 1], 0)).sum(-1)


def _nearer_limits_twin(q, lim):
    """nearer_limits computed for every pose (its definition)."""
    alt = other_triple(q)
    swap = ((_excess_twin(alt, lim) < _excess_twin(q, lim))
            & (np.abs(alt[..., 1]) < np.abs(q[..., 1])))
    return np.where(swap[..., None], alt, q)


def _aligned_twin(q, ref):
    alt = other_triple(q)
    swap = ((alt - ref) ** 2).sum(-1) < ((q - ref) ** 2).sum(-1)
    return np.where(swap[..., None], alt, q)


@pytest.mark.parametrize("spread", [0.1, 1.0, 3.0])
def test_nearer_limits_and_aligned_match_their_definitions(spread):
    """Both compute the other set only where it can matter (outside the limits; far from
    ref): the results are those of computing it everywhere, bit for bit."""
    rng = np.random.default_rng(int(10 * spread))
    lim = np.sort(rng.uniform(-2.5, 2.5, (4, 1, 3, 2)), axis=-1)
    for shape in ((3,), (9, 3), (4, 60, 3)):
        q = rng.uniform(-3.2, 3.2, shape) * spread
        lm = lim[0, 0] if len(shape) < 3 else lim
        got = nearer_limits(q, lm)
        np.testing.assert_array_equal(got, _nearer_limits_twin(q, lm))
        assert got is not q
        ref = (q[..., :1, :] if len(shape) == 3 else q[:1]) + rng.normal(size=3) * spread
        np.testing.assert_array_equal(aligned(q, ref), _aligned_twin(q, ref))
    # a pose in its other set, far from ref in angles but the same pose: swapped back
    ref = np.zeros(3)
    q = other_triple(np.array([[0.1, 0.2, -0.1], [0.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(aligned(q, ref), _aligned_twin(q, ref))
    np.testing.assert_allclose(aligned(q, ref)[1], 0.0, atol=1e-12)
