"""The silhouette's vertical extent (likelihoods.extent): depth from the head's top and
the soles, on silhouettes rendered by the simulator."""

import numpy as np
import pytest

from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.geometry import PartGeometry
from taichitrack.likelihoods.extent import SilhouetteExtent, extent_loglik
from taichitrack.simulate.render import Renderer

CAM = look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95))
MODEL = BodyModel(Subject())
GEOM = PartGeometry(MODEL, CAM)
TRUE = MODEL.reference_state(0.0, 0.0, 0.0)  # facing the camera, 3.3 m away


@pytest.fixture(scope="module")
def mask():
    return Renderer(MODEL, CAM).model_mask(TRUE, include_extras=True)


def _loglik(mask, states, sigma=2.0, robust=4.0):
    seg_R, seg_o, seg_end = MODEL.segments(states)
    shapes = GEOM.segment_shapes(seg_R, seg_o, seg_end)
    return extent_loglik(SilhouetteExtent(mask), shapes.a[1], shapes.ra[1],
                         GEOM.soles(seg_R, seg_end), sigma, robust)


def _along_sight(offsets):
    """The true state moved by ``offsets`` (m) along the line of sight (+ = nearer)."""
    x = np.tile(TRUE, (len(offsets), 1))
    x[:, 0] += offsets
    return x


def test_edges_of_a_rendered_silhouette(mask):
    ext = SilhouetteExtent(mask)
    rows = np.flatnonzero(mask.any(axis=1))
    assert ext.col_bottom.max() == rows[-1] + 0.5
    assert ext.col_top.min() == rows[0] - 0.5
    empty = ~mask.any(axis=0)
    assert (ext.col_top[empty] == mask.shape[0] + 0.5).all()
    assert (ext.col_bottom[empty] == -0.5).all()


def test_the_extent_finds_the_depth(mask):
    """The term peaks within 4 cm of the true distance and drops by more than half a nat
    10 cm either way (where eq 16 and coverage change by a few hundredths of a nat). The
    renderer's silhouette is about a pixel taller than the model's outline (its polygons
    keep their boundary pixels), which puts the peak 3 cm nearer."""
    d = np.linspace(-0.3, 0.3, 61)
    ll = _loglik(mask, _along_sight(d))
    assert abs(d[np.argmax(ll)]) <= 0.04
    for k in (np.argmin(np.abs(d - 0.1)), np.argmin(np.abs(d + 0.1))):
        assert ll.max() - ll[k] > 0.5


def test_a_cut_off_edge_counts_one_way(mask):
    """The image ends at the soles: a body whose soles are predicted below the border is
    not penalised; one whose soles end inside the image is."""
    rows = np.flatnonzero(mask.any(axis=1))
    cut = mask[: rows[-1] - 3]  # the lowest 4 rows of the body are outside the image
    ext = SilhouetteExtent(cut)
    border = cut.shape[0] - 0.5
    assert ext.col_bottom.max() == border
    x = _along_sight(np.zeros(1))
    seg_R, seg_o, seg_end = MODEL.segments(x)
    sh = GEOM.segment_shapes(seg_R, seg_o, seg_end)
    soles = GEOM.soles(seg_R, seg_end)

    def at(row):
        s = soles.copy()
        s[..., 0] = row
        return extent_loglik(ext, sh.a[1], sh.ra[1], s, 2.0, 4.0)

    below, above, level = at(border + 5.0), at(border - 5.0), at(border)
    assert below[0] == pytest.approx(level[0])
    assert above[0] < level[0] - 2.0  # both feet


def test_a_hand_above_the_head_costs_a_bounded_amount(mask):
    """A raised hand over the head's columns moves the observed upper edge 30 px: the
    Cauchy loss makes that an outlier. It costs c^2 log(1 + 30^2 / c^2) / (2 sigma^2) =
    8.1 nats, where the squared misfit would cost 30^2 / (2 sigma^2) = 112.5."""
    hand = mask.copy()
    ext = SilhouetteExtent(mask)
    cols = np.flatnonzero(ext.col_top < ext.col_top.min() + 3)
    top = int(ext.col_top.min() + 0.5)
    hand[top - 30:top, cols.min():cols.max() + 1] = 1
    x = _along_sight(np.zeros(1))
    clean, raised = _loglik(mask, x)[0], _loglik(hand, x)[0]
    cauchy = 16.0 * np.log1p(30.0**2 / 16.0) / (2 * 2.0**2)
    assert clean - raised == pytest.approx(cauchy, abs=1.0)


def test_the_hypothesis_s_own_hand_over_the_head_leaves_its_columns_out(mask):
    """A hand raised over one side of the head's window: where the hypothesis puts its own
    hand there (reaching above the head's top), those columns are left out and the head's
    top is read from the rest, as on the clean silhouette; where it does not, the hand's
    edge is an outlier (about the Cauchy cost of its 30 px), as where the hypothesis puts
    its hand over the head higher than the edge (nothing of it was seen there)."""
    x = _along_sight(np.zeros(1))
    seg_R, seg_o, seg_end = MODEL.segments(x)
    sh = GEOM.segment_shapes(seg_R, seg_o, seg_end)
    u, v, r = sh.a[1, 0, 0], sh.a[1, 0, 1], sh.ra[1, 0]
    c0 = int(np.rint(u)) + 2  # the window's right side: columns u + 2 .. u + 4
    top = int(np.floor(v - r))
    hand = mask.copy()
    hand[top - 30:top + 3, c0:c0 + 3] = 1
    ext, soles = SilhouetteExtent(hand), GEOM.soles(seg_R, seg_end)
    over = (np.array([[[c0 + 1.0, top - 28.0]]]), np.array([[[c0 + 1.0, top + 2.0]]]),
            np.array([[1.6]]), np.array([[1.6]]))
    own = extent_loglik(ext, sh.a[1], sh.ra[1], soles, 2.0, 4.0, over)
    clean = extent_loglik(SilhouetteExtent(mask), sh.a[1], sh.ra[1], soles, 2.0, 4.0)
    np.testing.assert_allclose(own, clean, atol=1e-12)
    unpredicted = extent_loglik(ext, sh.a[1], sh.ra[1], soles, 2.0, 4.0)
    assert clean[0] - unpredicted[0] == pytest.approx(
        16.0 * np.log1p(30.0**2 / 16.0) / (2 * 2.0**2), abs=1.0)
    # a shape lower than 2 px under the head's top leaves every column in
    low = tuple(np.array(o) for o in over[:2])
    low[0][..., 1] = low[1][..., 1] = v - r + 4.0
    kept = extent_loglik(ext, sh.a[1], sh.ra[1], soles, 2.0, 4.0, (*low, *over[2:]))
    np.testing.assert_array_equal(kept, unpredicted)
    # a hand put 10 px higher than the observed edge (not seen there) leaves them in too
    high = tuple(np.array(o) for o in over[:2])
    high[0][..., 1] -= 10.0
    kept = extent_loglik(ext, sh.a[1], sh.ra[1], soles, 2.0, 4.0, (*high, *over[2:]))
    np.testing.assert_array_equal(kept, unpredicted)
    # one whose top is 10 px under the observed edge (the seen hand is larger) does not
    short = tuple(np.array(o) for o in over[:2])
    short[0][..., 1] += 10.0
    kept = extent_loglik(ext, sh.a[1], sh.ra[1], soles, 2.0, 4.0, (*short, *over[2:]))
    np.testing.assert_allclose(kept, clean, atol=1e-12)


def test_an_empty_silhouette_says_nothing():
    ll = _loglik(np.zeros((CAM.height, CAM.width), np.uint8), _along_sight([0.0, 0.2]))
    np.testing.assert_array_equal(ll, 0.0)


def test_each_foot_is_measured_under_its_own_columns():
    """Two feet whose lower edges differ by 4 px (the nearer foot lower): a hypothesis
    with the higher foot 4 px too low pays for it, though the lowest of its soles is
    right; the higher foot's columns leave out the lower foot's (widened by a quarter of
    its width), where the silhouette's lowest pixels are that foot's."""
    mask = np.zeros((60, 80), np.uint8)
    mask[40:50, 10:21] = 1  # lower edge 49.5
    mask[36:46, 40:51] = 1  # lower edge 45.5
    ext = SilhouetteExtent(mask)
    head, head_r = np.array([[70.0, 10.0]] * 4), np.full(4, 3.0)  # over empty columns
    soles = np.array([[[49.5, 10.0, 20.0], [45.5, 40.0, 50.0]],  # both right
                      [[49.5, 10.0, 20.0], [49.5, 40.0, 50.0]],  # the higher one too low
                      [[49.5, 10.0, 20.0], [45.5, 15.0, 50.0]],  # spans overlapping
                      [[49.5, 10.0, 20.0], [45.5, 12.0, 21.0]]])  # within the lower's
    ll = extent_loglik(ext, head, head_r, soles, 2.0, 4.0)
    cauchy_4px = 16.0 * np.log1p(4.0**2 / 16.0) / (2 * 2.0**2)
    np.testing.assert_allclose(ll, [0.0, -cauchy_4px, 0.0, 0.0], atol=1e-12)


def test_a_turned_subject_s_feet_tell_its_heading_from_its_mirror():
    """Turned 20 degrees from the camera, one foot stands nearer, so lower in the image.
    The mirror heading (-20 degrees: the same outline, the other foot nearer) puts the
    feet's edges the other way round and costs more than half a nat; the lowest sole
    alone is the same for both."""
    true = MODEL.reference_state(0.0, 0.0, np.radians(20.0))
    mirror = MODEL.reference_state(0.0, 0.0, np.radians(-20.0))
    mask = Renderer(MODEL, CAM).model_mask(true, include_extras=True)
    ll = _loglik(mask, np.stack([true, mirror]))
    assert ll[0] - ll[1] > 0.5
    seg_R, _, seg_end = MODEL.segments(np.stack([true, mirror]))
    lowest = GEOM.soles(seg_R, seg_end)[:, :, 0].max(axis=1)
    assert abs(lowest[0] - lowest[1]) < 0.05
