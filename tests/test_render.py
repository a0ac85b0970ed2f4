"""The synthetic webcam: silhouettes, segmentation by the tracker's background model,
shadows, determinism and speed."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from taichitrack.body.camera import look_at_camera
from taichitrack.body.model import BodyModel
from taichitrack.body.subject import Subject
from taichitrack.likelihoods.background import BackgroundModel
from taichitrack.simulate.render import Renderer, SceneStyle, make_background

W, H = 320, 240


def camera():
    # a webcam 3 m in front of the subject, with barrel distortion
    return look_at_camera((3, 0, 1.1), (0, 0, 1), width=W, height=H,
                          dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


@pytest.fixture(scope="module")
def model():
    return BodyModel(Subject())


@pytest.fixture(scope="module")
def renderer(model):
    return Renderer(model, camera())


@pytest.fixture(scope="module")
def background_model(renderer):
    rng = np.random.default_rng(11)
    return BackgroundModel.fit([renderer.render_background(i / 30, rng) for i in range(15)])


def moving_state(model):
    st = model.reference_state(x=0.1, y=-0.1, yaw=0.4)
    st[7] = 1.0    # left shoulder flexion
    st[11] = 0.5   # right shoulder abduction
    st[14] = 1.2   # right elbow flexion
    st[17] = 0.6   # left hip flexion
    st[19] = 0.8   # left knee flexion
    st[4] = 0.15   # torso pitch
    return st


def iou(a, b):
    a, b = a.astype(bool), b.astype(bool)
    return (a & b).sum() / (a | b).sum()


def test_reference_mask_covers_the_joints_and_nothing_far(model, renderer):
    st = model.reference_state()
    mask = renderer.model_mask(st)
    assert mask.shape == (H, W) and mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 1}
    uv = camera().project(model.forward(st).joints, distort=True)
    near = cv2.dilate(mask, np.ones((3, 3), np.uint8))
    for u, v in uv:
        assert near[int(round(v)), int(round(u))] == 1
    full = renderer.model_mask(st, include_extras=True)
    assert np.all(full >= mask) and full.sum() > mask.sum()  # hands and feet added
    lo = np.floor(uv.min(axis=0)).astype(int) - 25
    hi = np.ceil(uv.max(axis=0)).astype(int) + 25
    far = np.ones_like(full, bool)
    far[max(lo[1], 0):hi[1], max(lo[0], 0):hi[0]] = False
    assert full[far].sum() == 0


def test_body_behind_the_camera_renders_the_empty_scene(model, renderer):
    st = model.reference_state(x=10.0)  # behind the camera at x = 3
    assert renderer.model_mask(st, include_extras=True).sum() == 0
    img = renderer.render(st, 0.0, np.random.default_rng(0))
    bg = make_background(camera())
    assert np.abs(img.astype(float) - bg).mean() < 6.0


@pytest.mark.parametrize("which", ["reference", "moving"])
def test_background_model_segments_the_rendered_body(model, renderer, background_model,
                                                     which):
    # Default shadow and flicker. The segmentation sees hands and feet too, which the model
    # mask lacks: the 0.85 bound is against the full silhouette (model_mask with extras);
    # against the ten model shapes alone we accept 0.8 (measured ~0.90 / ~0.85).
    st = model.reference_state() if which == "reference" else moving_state(model)
    frame = renderer.render(st, 1.7, np.random.default_rng(5))
    seg = background_model.segment(frame)
    full = renderer.model_mask(st, include_extras=True)
    assert iou(seg, full) > 0.85
    assert iou(seg, renderer.model_mask(st)) > 0.8


def test_shadow_darkens_only_the_background_and_stays_background(model, renderer,
                                                                 background_model):
    st = moving_state(model)
    clean = Renderer(model, camera(), renderer.style.replace(noise_sigma=0.0,
                                                             flicker_amplitude=0.0))
    img = clean.render(st, 0.0, np.random.default_rng(0)).astype(float)
    bg = clean.render_background(0.0, np.random.default_rng(0)).astype(float)
    full = clean.model_mask(st, include_extras=True)
    body_zone = cv2.dilate(full, np.ones((5, 5), np.uint8)).astype(bool)
    ratio = img.mean(axis=2) / bg.mean(axis=2)
    shadow = (ratio < 0.95) & ~body_zone
    assert shadow.sum() > 50  # the shadow is there
    assert ratio[shadow].min() > 1 - renderer.style.shadow_strength - 0.02
    assert ratio[~body_zone].max() < 1.02  # darkened, never lit
    seg = background_model.segment(renderer.render(st, 0.9, np.random.default_rng(8)))
    assert seg[shadow].mean() < 0.02


def test_flicker_is_absorbed_and_noise_has_its_sigma(renderer, background_model):
    rng = np.random.default_rng(3)
    frames = [renderer.render_background(t, rng).astype(float) for t in (0.0, 0.2, 0.4)]
    means = [f.mean() for f in frames]
    assert max(means) / min(means) > 1.005  # the gain moves
    for t in (0.0, 0.2, 0.4):
        assert background_model.segment(renderer.render_background(t, rng)).sum() == 0
    d = frames[1] / means[1] * means[0] - frames[0]
    assert 1.5 < d.std() / np.sqrt(2) < 3.5  # sigma 2 per frame (plus gain residue)


def test_background_is_deterministic_plausible_and_seeded():
    cam = camera()
    a, b = make_background(cam), make_background(cam)
    assert a.shape == (H, W, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, make_background(cam, SceneStyle(seed=3)))
    hsv = cv2.cvtColor(a, cv2.COLOR_BGR2HSV)
    assert hsv[..., 1].mean() < 60  # not too saturated
    assert a.std() > 10  # texture, objects, edges
    ideal = make_background(cam, distort=False).astype(float)
    assert np.abs(ideal[-20:].mean(axis=(0, 1)) - ideal[:60].mean(axis=(0, 1))).max() > 15


def test_scene_style_scale_replace_and_validation():
    st = SceneStyle()
    s2 = st.scale(shadow=2.0, flicker=3.0, noise=0.5)
    assert s2.shadow_strength == pytest.approx(0.5)
    assert s2.flicker_amplitude == pytest.approx(0.09)
    assert s2.noise_sigma == pytest.approx(1.0)
    assert st.scale(shadow=10).shadow_strength == 1.0
    assert st.replace(shadow_offset=(1, 2)).shadow_offset == (1.0, 2.0)
    with pytest.raises(ValueError, match="shadow_strength"):
        SceneStyle(shadow_strength=1.5)
    with pytest.raises(ValueError, match="skin_bgr"):
        SceneStyle(skin_bgr=(0, 0, 300))
    with pytest.raises(ValueError, match="flicker_amplitude"):
        st.scale(flicker=-1)


def test_stronger_shadow_and_flicker_still_segment(model):
    style = SceneStyle().scale(shadow=1.4, flicker=2.0)
    r = Renderer(model, camera(), style)
    rng = np.random.default_rng(2)
    bm = BackgroundModel.fit([r.render_background(i / 30, rng) for i in range(15)])
    st = moving_state(model)
    assert iou(bm.segment(r.render(st, 2.2, rng)), r.model_mask(st, include_extras=True)) > 0.85


def test_render_is_fast_and_seeded(model, renderer, capsys):
    st = moving_state(model)
    a = renderer.render(st, 0.5, np.random.default_rng(9))
    assert a.shape == (H, W, 3) and a.dtype == np.uint8
    assert np.array_equal(a, renderer.render(st, 0.5, np.random.default_rng(9)))
    rng = np.random.default_rng(1)
    n = 40
    t0 = time.perf_counter()
    for i in range(n):
        renderer.render(st, i / 30, rng)
    ms = (time.perf_counter() - t0) / n * 1e3
    with capsys.disabled():
        print(f"\nrender: {ms:.2f} ms per {W}x{H} frame")
    assert ms < 30.0  # ~6 ms on a desktop core; loose for busy CI machines
