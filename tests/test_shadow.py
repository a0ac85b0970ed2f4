"""The shadow threshold chosen from a session's frames (likelihoods.shadow), on the
synthetic scene of test_background with a shadow cast beside and below the subject, as a
lamp casts it: soft, a lamp's deep one, black."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_background import NOISE, RECT, SUBJECT_BGR, iou, smooth_background, subject_mask, to_uint8

from taichitrack.likelihoods import shadow
from taichitrack.likelihoods.background import BackgroundModel, BackgroundSettings


def cast(strength: float, dx: int = 6, dy: int = 3, blur: float = 4.0) -> np.ndarray:
    """(H, W) float64 share of the light the subject's shadow takes away: the subject's
    rectangle moved by (dx, dy) px, blurred (Gaussian, ``blur`` px), times ``strength``."""
    m = np.roll(subject_mask().astype(np.float32), (dy, dx), axis=(0, 1))
    return strength * cv2.GaussianBlur(m, (0, 0), blur).astype(np.float64)


def frames_with(bg, strength: float, count: int = 4, subject: bool = True) -> list:
    """``count`` noisy frames of the subject and its shadow (none when strength is 0)."""
    rng = np.random.default_rng(7)
    out = []
    for _ in range(count):
        img = bg * (1.0 - cast(strength))[..., None]
        if subject:
            img[RECT] = SUBJECT_BGR
        out.append(to_uint8(img + rng.normal(0, NOISE, img.shape)))
    return out


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(42)
    bg = smooth_background(rng)
    model = BackgroundModel.fit(to_uint8(bg + rng.normal(0, NOISE, bg.shape))
                                for _ in range(12))
    return bg, model


def shadow_taken_for_subject(model, frames) -> float:
    """Pixels outside the subject that the model's silhouettes hold, per frame."""
    outside = subject_mask() == 0
    return float(np.mean([model.segment(f)[outside].sum() for f in frames]))


def test_a_soft_shadow_keeps_the_background_models_threshold(scene):
    bg, model = scene
    check = shadow.choose_dark_threshold(model, frames_with(bg, 0.25))
    assert check.threshold == BackgroundSettings().dark_threshold
    assert not check.lowered and check.tried[0][1] < shadow.PILE_UP
    assert not check.unresolved


def test_a_lamps_deep_shadow_lowers_the_threshold_until_it_is_background(scene):
    bg, model = scene
    frames = frames_with(bg, 0.5)
    check = shadow.choose_dark_threshold(model, frames)
    assert check.lowered and check.threshold < model.settings.dark_threshold
    assert check.tried[0][1] > shadow.PILE_UP >= check.tried[-1][1]
    assert not check.unresolved  # the chosen threshold takes it out
    chosen = model.with_dark_threshold(check.threshold)
    # by the model's own threshold the shadow's core along the subject's edge is taken for
    # the subject; by the chosen one it is background, and the subject is whole
    assert shadow_taken_for_subject(model, frames) > 50
    assert shadow_taken_for_subject(chosen, frames) < 5
    assert min(iou(chosen.segment(f), subject_mask()) for f in frames) > 0.97


def test_a_black_shadow_lowers_it_to_the_floor_and_no_further(scene):
    bg, model = scene
    check = shadow.choose_dark_threshold(model, frames_with(bg, 1.0))
    assert check.threshold == pytest.approx(shadow.FLOOR)
    assert check.unresolved  # the floor lets it through: it still piles up there
    steps = [t for t, _ in check.tried]
    assert steps == pytest.approx(np.arange(0.55, shadow.FLOOR - 1e-9, -shadow.STEP))


def test_an_empty_scene_keeps_it(scene):
    bg, model = scene
    check = shadow.choose_dark_threshold(model, frames_with(bg, 0.0, subject=False))
    assert check.tried == ((model.settings.dark_threshold, 0.0),)


def test_a_few_ring_pixels_tell_nothing(scene):
    bg, model = scene
    frames = frames_with(bg, 0.5)
    alphas = [shadow.colour_kept_brightness(model, f, np.ones(f.shape[:2], bool))
              for f in frames]
    masks, kernel = [model.segment(f) for f in frames], shadow.ring_kernel(model)
    t = model.settings.dark_threshold
    assert shadow.pile_up(t, masks, alphas, kernel) > shadow.PILE_UP
    def few(n):  # each frame's alphas unknown but for n pixels just below the subject
        out = []
        for a in alphas:
            a = np.full_like(a, np.nan)
            a[RECT[0].stop + 1, RECT[1].start:RECT[1].start + n] = 0.56
            out.append(a)
        return out

    assert shadow.pile_up(t, masks, few(shadow.MIN_PIXELS // len(frames)), kernel) == 1.0
    assert shadow.pile_up(t, masks, few(shadow.MIN_PIXELS // len(frames) - 1),
                          kernel) == 0.0


def test_a_threshold_at_or_below_the_floor_is_kept(scene):
    bg, model = scene
    low = model.with_dark_threshold(shadow.FLOOR)
    assert shadow.choose_dark_threshold(low, frames_with(bg, 1.0)).threshold == shadow.FLOOR


def test_with_dark_threshold_changes_that_alone(scene):
    _, model = scene
    other = model.with_dark_threshold(0.4)
    assert other.settings == BackgroundSettings(dark_threshold=0.4)
    assert model.settings == BackgroundSettings()
    assert other.mean is model.mean and other.sigma is model.sigma


def test_the_brightness_agrees_with_the_segmentation_kernel(scene):
    """Where ``colour_kept_brightness`` gives an alpha below the dark threshold the
    kernel's raw decision is the subject; between the two thresholds, background (away
    from the thresholds: the kernel works in float32)."""
    bg, model = scene
    frame = frames_with(bg, 0.6, count=1)[0]
    st = model.settings
    alpha = shadow.colour_kept_brightness(model, frame, np.ones(frame.shape[:2], bool))
    raw = model.raw_mask(frame)
    kept = ~np.isnan(alpha)
    dark = kept & (alpha < st.dark_threshold - 1e-3)
    shade = kept & (alpha > st.dark_threshold + 1e-3) & (alpha < st.bright_threshold - 1e-3)
    assert dark.sum() > 100 and shade.sum() > 1000  # the shadow's core and its penumbra
    assert raw[dark].all() and not raw[shade].any()
    assert not kept[RECT].any()  # the green subject changes the colour
    where = np.zeros(frame.shape[:2], bool)
    where[:, :100] = True
    part = shadow.colour_kept_brightness(model, frame, where)
    assert np.isnan(part[~where]).all()
    np.testing.assert_array_equal(part[where], alpha[where])


def test_session_frames_spread_over_the_frames_tracked():
    class Fake:
        def video_frame(self, i):
            return i

    assert shadow.session_frames(Fake(), 100, 8) == [0, 14, 28, 42, 57, 71, 85, 99]
    assert shadow.session_frames(Fake(), 3, 8) == [0, 1, 2]
