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
                         GEOM.sole_bottom(seg_R, seg_end), sigma, robust)


def _along_sight(offsets):
    """The true state moved by ``offsets`` (m) along the line of sight (+ = nearer)."""
    x = np.tile(TRUE, (len(offsets), 1))
    x[:, 0] += offsets
    return x


def test_edges_of_a_rendered_silhouette(mask):
    ext = SilhouetteExtent(mask)
    rows = np.flatnonzero(mask.any(axis=1))
    assert ext.bottom == rows[-1] + 0.5 and not ext.bottom_clipped
    assert ext.col_top.min() == rows[0] - 0.5
    assert (ext.col_top[~mask.any(axis=0)] == mask.shape[0] + 0.5).all()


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
    cut = mask.copy()
    rows = np.flatnonzero(mask.any(axis=1))
    cut = cut[: rows[-1] - 3]  # the lowest 4 rows of the body are outside the image
    ext = SilhouetteExtent(cut)
    assert ext.bottom_clipped
    x = _along_sight(np.zeros(1))
    seg_R, seg_o, seg_end = MODEL.segments(x)
    sh = GEOM.segment_shapes(seg_R, seg_o, seg_end)

    def at(row):
        return extent_loglik(ext, sh.a[1], sh.ra[1], np.array([row]), 2.0, 4.0)

    below, above, level = at(ext.bottom + 5.0), at(ext.bottom - 5.0), at(ext.bottom)
    assert below[0] == pytest.approx(level[0])
    assert above[0] < level[0] - 1.0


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


def test_an_empty_silhouette_says_nothing():
    ll = _loglik(np.zeros((CAM.height, CAM.width), np.uint8), _along_sight([0.0, 0.2]))
    np.testing.assert_array_equal(ll, 0.0)
