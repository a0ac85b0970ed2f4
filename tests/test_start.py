"""The start's fit of the feet's radius (filter.init.fit_foot_radius) and how a tracking
run carries it: the settings it is filled into, what ``--foot-radius`` and the paper's
method do, and the overlay's model."""

from __future__ import annotations

import numpy as np
import pytest
from naive import _section

from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.geometry import PartGeometry
from taichitrack.filter.init import FOOT_FACTORS, fit_foot_radius
from taichitrack.filter.settings import TrackSettings
from taichitrack.likelihoods.silhouette import SilhouetteScorer

CAM = look_at_camera((3.3, 0.0, 1.15), (0.0, 0.0, 0.95), width=640, height=480,
                     focal_px=600.0)
MODEL = BodyModel(Subject())
BASE = MODEL.subject.shape.foot_radius
CELL = 4


def _model_mask(geom: PartGeometry, state: np.ndarray) -> np.ndarray:
    """(H, W) uint8: the pixels whose centre lies inside one of the body's 15 shapes."""
    sh = geom.body_shapes(state[None])
    mask = np.zeros((CAM.height, CAM.width), np.uint8)
    xs = np.arange(CAM.width)
    for y in range(CAM.height):
        for p in range(sh.ra.shape[0]):
            lo, hi = _section(float(y), sh.a[p, 0], sh.b[p, 0], sh.ra[p, 0], sh.rb[p, 0],
                              sh.round_ends[p])
            mask[y, (xs >= lo) & (xs <= hi)] = 1
    return mask


def _scorer(mask: np.ndarray) -> SilhouetteScorer:
    c = CELL // 2
    return SilhouetteScorer(mask, np.ascontiguousarray(mask[c::CELL, c::CELL]), CELL, 2)


@pytest.mark.parametrize("yaw_deg, factor", [(0.0, 0.875), (0.0, 1.0), (0.0, 1.25),
                                             (30.0, 0.875), (30.0, 1.25), (30.0, 1.4375)])
def test_the_start_finds_the_feet_the_silhouette_shows(yaw_deg, factor):
    """A silhouette drawn with feet of ``factor`` times the subject file's radius: the fit
    finds that radius (one of its candidates) and leaves the geometry with it. Facing the
    camera, the 0.875 times foot scores alike with 0.8125 times (whole pixels and cells):
    the one nearer the file's wins (a 1.4375 times foot ties with 1.375, so that case is
    left out)."""
    assert np.isclose(FOOT_FACTORS, factor).any()
    state = MODEL.reference_state(0.0, 0.0, np.radians(yaw_deg))
    drawn = PartGeometry(MODEL, CAM)
    drawn.set_foot_radius(BASE * factor)
    geom = PartGeometry(MODEL, CAM)
    r = fit_foot_radius(geom, _scorer(_model_mask(drawn, state)), state, BASE)
    assert r == pytest.approx(BASE * factor)
    assert geom.foot_radius == pytest.approx(r)


def test_the_feet_radius_leaves_the_soles_footprint_alone():
    geom = PartGeometry(MODEL, CAM)
    seg_R, _seg_o, seg_end = MODEL.segments(MODEL.reference_state(0.0, 0.0, 0.0)[None])
    before = geom.soles(seg_R, seg_end)
    geom.set_foot_radius(2 * BASE)
    assert geom.foot_radius == 2 * BASE
    np.testing.assert_array_equal(geom.soles(seg_R, seg_end), before)
    with pytest.raises(ValueError, match="positive foot radius"):
        geom.set_foot_radius(0.0)


def test_only_the_default_method_fits_the_feet():
    assert TrackSettings().fit_foot
    assert not TrackSettings(method="paper").fit_foot
    assert not TrackSettings(use_video=False).fit_foot
    assert not TrackSettings(foot_radius_m=0.05).fit_foot
    for bad in (0.0, 0.6):
        with pytest.raises(ValueError, match="foot_radius_m"):
            TrackSettings(foot_radius_m=bad)
