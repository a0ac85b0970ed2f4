"""The background model (taichitrack/likelihoods/background.py): its Numba kernels against a
plain NumPy twin (the original float32 NumPy implementation, kept here as the oracle), and
its decisions on a synthetic scene under noise, flicker and soft shadows."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from taichitrack.errors import TaichitrackError
from taichitrack.likelihoods.background import (
    GAIN_STRIDE,
    BackgroundModel,
    BackgroundSettings,
    _gain,
    _segment_pixels,
)

H, W = 240, 320
NOISE = 2.0  # grey levels, sensor noise of the synthetic frames
SUBJECT_BGR = (40.0, 190.0, 70.0)  # a green shirt: far in colour from the grey-ish scene
RECT = (slice(60, 190), slice(120, 200))  # the subject's rectangle (rows, columns)


# ---------------------------------------------------------------------------- NumPy twin

def naive_gain(frame, mean):
    """Gain of the original code: exact median over all pixels, clamped to [0.5, 2]."""
    gray = frame.astype(np.float32).mean(axis=2) + 1.0
    g = float(np.median(gray / (mean.astype(np.float32).mean(axis=2) + 1.0)))
    return min(max(g, 0.5), 2.0)


def naive_raw_mask(frame, mean, sigma, gain, st, dtype=np.float64):
    """The original NumPy per-pixel decision for a given gain, in ``dtype``.

    frame (H, W, 3) uint8; mean, sigma (H, W, 3) grey levels. Returns the (H, W) uint8 mask
    and, per pixel, the smallest relative distance of a tested quantity (CD, alpha, max
    |I - mu| / sigma) to its threshold: a kernel that rounds differently can only disagree
    where this is tiny.
    """
    mean = mean.astype(dtype)
    sigma = np.maximum(sigma.astype(dtype), dtype(st.min_sigma))
    w = mean / sigma**2
    den = np.maximum((mean**2 / sigma**2).sum(axis=2), 1e-6)
    img = frame.astype(dtype)
    mu = mean * dtype(gain)
    sig = sigma * dtype(gain)
    alpha = (img * w).sum(axis=2) / den / dtype(gain)
    resid = (img - alpha[..., None] * mu) / sig
    cd = np.sqrt((resid**2).sum(axis=2))
    diff = (np.abs(img - mu) / sig).max(axis=2)
    near = diff < st.diff_threshold
    fg = (cd > st.chroma_threshold) | (alpha < st.dark_threshold) | (
        alpha > st.bright_threshold)
    fg &= ~near
    margin = np.minimum.reduce([
        np.abs(cd / st.chroma_threshold - 1), np.abs(alpha / st.dark_threshold - 1),
        np.abs(alpha / st.bright_threshold - 1), np.abs(diff / st.diff_threshold - 1)])
    return fg.astype(np.uint8), margin.astype(np.float64)


def naive_segment(frame, mean, sigma, st):
    """The original BackgroundModel.segment, all of it."""
    mask, _ = naive_raw_mask(frame, mean, sigma, naive_gain(frame, mean), st, np.float32)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = np.zeros(n, np.uint8)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= st.min_blob_px
    return keep[labels]


# ---------------------------------------------------------------------------- the scene

def smooth_background(rng, h=H, w=W):
    """(h, w, 3) float64 BGR, a random smooth grey-ish scene, grey levels 60..200."""
    base = rng.uniform(0, 1, (h, w, 3)).astype(np.float32)
    base = cv2.GaussianBlur(base, (0, 0), 6).astype(np.float64)
    base = (base - base.min()) / (base.max() - base.min())
    grey = cv2.GaussianBlur(rng.uniform(0, 1, (h, w)).astype(np.float32), (0, 0), 10)
    grey = (grey - grey.min()) / (grey.max() - grey.min())
    return 60 + 100 * grey[..., None] + 40 * base  # texture plus a little colour


def to_uint8(x):
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def shot(rng, bg, gain=1.0, subject=False, shadow=None):
    """One camera frame: bg (H, W, 3) grey levels under a global gain, with sensor noise,
    optionally the subject rectangle and a soft shadow (a bool (H, W) zone darkened by
    25 %, chromaticity kept)."""
    img = bg.copy()
    if shadow is not None:
        img[shadow] *= 0.75
    if subject:
        img[RECT] = SUBJECT_BGR
    return to_uint8(gain * img + rng.normal(0, NOISE, img.shape))


def subject_mask():
    m = np.zeros((H, W), np.uint8)
    m[RECT] = 1
    return m


def shadow_zone():
    """A soft shadow at the subject's feet, reaching well away from the body."""
    z = np.zeros((H, W), np.uint8)
    cv2.ellipse(z, (150, 200), (110, 30), 0, 0, 360, 1, -1)
    z[RECT] = 0
    return z.astype(bool)


def iou(a, b):
    a, b = a.astype(bool), b.astype(bool)
    return (a & b).sum() / (a | b).sum()


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(42)
    bg = smooth_background(rng)
    model = BackgroundModel.fit(shot(rng, bg) for _ in range(12))
    return bg, model


def random_frames(rng, model, gain):
    """Frames that put many pixels on every side of every threshold: per pixel a brightness
    factor 0.3..1.6, a colour error of 0..12 spreads, and 10 % of pixels uniformly random."""
    mean, sigma = model.mean.astype(np.float64), model.sigma.astype(np.float64)
    out = []
    for _ in range(4):
        a = rng.uniform(0.3, 1.6, (H, W, 1))
        k = rng.uniform(0, 12, (H, W, 1))
        img = gain * (a * mean + k * sigma * rng.normal(0, 1, mean.shape) / np.sqrt(3))
        wild = rng.random((H, W)) < 0.1
        img[wild] = rng.uniform(0, 255, (wild.sum(), 3))
        out.append(to_uint8(img))
    return out


# ---------------------------------------------------------------------------- kernels

def _pixels(model, frame, gain, chroma_threshold):
    """``_segment_pixels`` of a frame into a fresh (H, W) uint8 array."""
    st = model.settings
    out = np.full((H, W), 7, np.uint8)
    _segment_pixels(frame, model._planes, gain, chroma_threshold, st.dark_threshold,
                    st.bright_threshold, st.diff_threshold, out)
    return out


@pytest.mark.parametrize("gain", [1.0, 0.91, 1.13])
def test_segment_pixels_equals_the_numpy_twin(scene, gain):
    # The kernel computes in float32 with the gain folded into the thresholds and
    # constants (1 / sigma, 1 / den) precomputed; the twin follows the original formulas.
    # They can only disagree where a tested quantity lies within float32 rounding
    # (~1e-6 relative) of its threshold: we allow a handful of such pixels in 4 x 76800,
    # and check that every disagreement is one.
    _, model = scene
    st = model.settings
    rng = np.random.default_rng(7)
    for frame in random_frames(rng, model, gain):
        got = _pixels(model, frame, gain, st.chroma_threshold)
        fg = got.mean()
        assert 0.2 < fg < 0.8  # both decisions well represented
        for dtype in (np.float64, np.float32):  # float32: the original code, literally
            want, margin = naive_raw_mask(frame, model.mean, model.sigma, gain, st, dtype)
            bad = got != want
            assert bad.sum() <= 3
            assert np.all(margin[bad] < 1e-5)
        mask = model.raw_mask(frame, gain)
        assert mask.shape == (H, W) and mask.dtype == np.uint8
        assert np.array_equal(mask, got)


def test_near_threshold_margins_are_rare_so_the_check_has_teeth(scene):
    # The random frames do straddle the thresholds (else equality would be trivial) ...
    _, model = scene
    frame = random_frames(np.random.default_rng(3), model, 1.0)[0]
    _, margin = naive_raw_mask(frame, model.mean, model.sigma, 1.0, model.settings)
    assert (margin < 0.02).sum() > 500
    # ... and the kernel is sensitive to them: a 1 % change of a threshold flips pixels.
    st = model.settings
    a = _pixels(model, frame, 1.0, st.chroma_threshold)
    b = _pixels(model, frame, 1.0, st.chroma_threshold * 1.01)
    assert (a != b).sum() > 20


def test_gain_is_the_median_of_the_subsample(scene):
    bg, model = scene
    rng = np.random.default_rng(5)
    bin_width = 1.5 / 3072
    for g in (0.6, 0.9, 1.0, 1.1, 1.7):
        frame = shot(rng, bg, g, subject=True)
        gray = frame.astype(np.float64).mean(axis=2).ravel()[::GAIN_STRIDE] + 1.0
        ref = gray / (model.mean.astype(np.float64).mean(axis=2).ravel()[::GAIN_STRIDE]
                      + 1.0)
        hist = np.full(3072, -1, np.int64)  # scratch: the kernel zeroes it
        got = _gain(frame, model._inv_gray_mean, GAIN_STRIDE, 0.5, 2.0, hist)
        assert abs(got - np.median(ref)) <= bin_width
        # and close to the original: the exact median over every pixel
        assert model.gain(frame) == pytest.approx(naive_gain(frame, model.mean), abs=2e-3)
    assert model.gain(to_uint8(0.3 * bg)) == 0.5  # clamped like the original
    assert model.gain(to_uint8(np.full_like(bg, 255))) == 2.0


def test_gain_ignores_the_subject_while_it_covers_less_than_half(scene):
    bg, model = scene
    frame = shot(np.random.default_rng(6), bg, 1.07, subject=True)
    assert model.gain(frame) == pytest.approx(1.07, abs=0.01)


# ---------------------------------------------------------------------------- decisions

def test_segment_equals_the_original_numpy_code(scene):
    bg, model = scene
    rng = np.random.default_rng(9)
    for g in (0.9, 1.0, 1.1):
        frame = shot(rng, bg, g, subject=True, shadow=shadow_zone())
        got = model.segment(frame)
        assert got.dtype == np.uint8 and got.shape == (H, W)
        assert np.array_equal(got, naive_segment(frame, model.mean, model.sigma,
                                                 model.settings))


def test_subject_is_segmented(scene):
    bg, model = scene
    seg = model.segment(shot(np.random.default_rng(10), bg, subject=True))
    assert set(np.unique(seg)) == {0, 1}
    assert iou(seg, subject_mask()) > 0.95


@pytest.mark.parametrize("gain", [0.9, 1.1])
def test_flicker_stays_background(scene, gain):
    bg, model = scene
    rng = np.random.default_rng(11)
    for _ in range(3):
        assert model.segment(shot(rng, bg, gain)).sum() == 0
    assert iou(model.segment(shot(rng, bg, gain, subject=True)), subject_mask()) > 0.95


def test_soft_shadow_stays_background(scene):
    bg, model = scene
    rng = np.random.default_rng(12)
    zone = shadow_zone()
    assert zone.sum() > 5000
    assert model.segment(shot(rng, bg, shadow=zone)).sum() == 0
    for g in (0.9, 1.1):  # shadow and flicker together, subject present
        seg = model.segment(shot(rng, bg, g, subject=True, shadow=zone))
        assert seg[zone].mean() < 0.01
        assert iou(seg, subject_mask()) > 0.95


def test_a_lamps_deep_shadow_needs_the_lower_shadow_threshold(scene):
    # a shadow that keeps just over half of the light, as a lamp's may (the simulator's
    # shadow x2 keeps half): the subject by the default dark_threshold, background with
    # ``track --shadow-threshold 0.5``
    bg, default = scene
    assert default.settings == BackgroundSettings()
    lamp = BackgroundModel.fit((shot(np.random.default_rng(42), bg) for _ in range(12)),
                               BackgroundSettings(dark_threshold=0.5))
    rng = np.random.default_rng(14)
    zone = shadow_zone()
    img = bg.copy()
    img[zone] *= 0.52
    img[RECT] = SUBJECT_BGR
    frame = to_uint8(img + rng.normal(0, NOISE, img.shape))
    assert default.segment(frame)[zone].mean() > 0.9
    seg = lamp.segment(frame)
    assert seg[zone].mean() < 0.01
    assert iou(seg, subject_mask()) > 0.95


def test_a_real_dark_or_bright_change_is_foreground(scene):
    # the shadow rule has limits: darker than dark_threshold, or brighter than
    # bright_threshold, is a change of the scene
    bg, model = scene
    rng = np.random.default_rng(13)
    zone = np.zeros((H, W), bool)
    zone[20:60, 20:100] = True
    for factor in (0.4, 1.5):
        img = bg.copy()
        img[zone] *= factor
        seg = model.segment(to_uint8(img + rng.normal(0, NOISE, img.shape)))
        assert seg[zone].mean() > 0.95 and seg[~zone].sum() == 0


def test_small_blobs_are_dropped_and_large_ones_kept(scene):
    bg, model = scene
    img = bg.copy()
    img[10:15, 10:15] = SUBJECT_BGR   # 25 px < min_blob_px = 40
    img[10:18, 40:48] = SUBJECT_BGR   # 64 px
    img[100, 250] = SUBJECT_BGR       # a single pixel, removed by the opening
    seg = model.segment(to_uint8(img + np.random.default_rng(14).normal(0, NOISE, img.shape)))
    assert seg[10:15, 10:15].sum() == 0
    assert seg[10:18, 40:48].all()
    assert seg.sum() == 64


def test_views_and_bad_frames(scene):
    bg, model = scene
    frame = shot(np.random.default_rng(15), bg, subject=True)
    wide = np.zeros((H, W + 8, 3), np.uint8)
    wide[:, 4:W + 4] = frame
    view = wide[:, 4:W + 4]  # a non-contiguous view of the same pixels
    assert not view.flags.c_contiguous
    assert np.array_equal(model.segment(view), model.segment(frame))
    with pytest.raises(TaichitrackError, match="uint8"):
        model.segment(frame.astype(np.float32))
    with pytest.raises(TaichitrackError, match=r"\(240, 320, 3\)"):
        model.segment(frame[:100])


def test_fit_needs_two_frames_of_one_shape():
    rng = np.random.default_rng(16)
    f = to_uint8(smooth_background(rng, 24, 32))
    f[0, 0] = 10  # a dark pixel: the floor of 2 grey levels (elsewhere 2.2 % of the mean)
    with pytest.raises(TaichitrackError, match="at least 2"):
        BackgroundModel.fit([])
    with pytest.raises(TaichitrackError, match="at least 2"):
        BackgroundModel.fit([f])
    with pytest.raises(TaichitrackError, match="differ in shape"):
        BackgroundModel.fit([f, f[:10]])
    with pytest.raises(TaichitrackError, match="min_sigma"):
        BackgroundModel.fit([f, f], BackgroundSettings(min_sigma=0.0))
    with pytest.raises(TaichitrackError, match="uint8"):
        BackgroundModel.fit([f, f.astype(np.float32)])
    with pytest.raises(TaichitrackError, match="relative_sigma"):
        BackgroundModel.fit([f, f], BackgroundSettings(relative_sigma=-0.1))
    m = BackgroundModel.fit(iter([f, f]))  # any iterable; a tiny image uses every pixel
    assert m.mean.dtype == np.float32 and m.mean.shape == (24, 32, 3)
    assert np.array_equal(m.mean, f.astype(np.float32))
    # identical frames: 2.2 % of the mean, at least 2 grey levels
    np.testing.assert_allclose(m.sigma, np.maximum(2.0, 0.022 * m.mean), rtol=1e-6)
    assert np.all(m.sigma[0, 0] == 2.0) and (m.sigma > 2.0).mean() > 0.9
    assert m.segment(f).sum() == 0
    m = BackgroundModel.fit([f, f], BackgroundSettings(relative_sigma=0.0))
    assert np.all(m.sigma == 2.0)


def steady_and_flickering_fits(rng, bg, amplitude=0.12, frames=20):
    """Fits of the same scene on background frames under a steady light and under a
    flickering one (global gains 1 + amplitude sin(...), as the simulator draws them)."""
    gains = 1.0 + amplitude * np.sin(np.linspace(0.0, 3 * np.pi, frames))
    steady = BackgroundModel.fit(shot(rng, bg) for _ in range(frames))
    flicker = BackgroundModel.fit(shot(rng, bg, g) for g in gains)
    return steady, flicker, gains


def test_fit_divides_out_the_flicker_of_the_background_frames():
    rng = np.random.default_rng(18)
    bg = smooth_background(rng)
    steady, flicker, gains = steady_and_flickering_fits(rng, bg)
    # the mean at the frames' average gain, the spread that of the noise alone
    # (the noise of a mean of 20 frames alone is 0.36 grey levels on average)
    err_steady = np.abs(steady.mean - bg).mean()
    g = gains.mean()
    assert np.abs(flicker.mean - g * bg).mean() < 1.1 * g * err_steady
    assert np.median(flicker.sigma) < 1.05 * np.median(steady.sigma)
    # without the normalisation every pixel's spread takes the lighting's: 12 % of the
    # grey levels' 60..200, sin's RMS 0.7, about 10 grey levels against noise's 2
    plain = np.std([shot(rng, bg, g).astype(np.float64) for g in gains], axis=0, ddof=1)
    assert np.median(plain) > 2.5 * np.median(flicker.sigma)


@pytest.mark.parametrize("first", [0.3, 0.45])
def test_fit_survives_a_first_frame_still_settling_its_exposure(first):
    # a webcam's first frames are often dark while its exposure settles; every other
    # frame's gain is taken against the first: 1 / 0.3 and 1 / 0.45 are outside the gain
    # range of segmentation (0.5 to 2), inside the fit's (1/4 to 4)
    rng = np.random.default_rng(20)
    bg = smooth_background(rng)
    steady = BackgroundModel.fit(shot(rng, bg) for _ in range(20))
    settling = BackgroundModel.fit(shot(rng, bg, g) for g in [first] + [1.0] * 19)
    # the first frame's noise and rounding, scaled by 1 / first, widen the spread a little;
    # the mean is the scene's at the frames' average gain (the first frame's counts)
    assert np.median(settling.sigma) < 1.1 * np.median(steady.sigma)
    g = (first + 19.0) / 20.0
    assert np.abs(settling.mean - g * bg).mean() < 1.5 * g * np.abs(steady.mean - bg).mean()


@pytest.mark.parametrize("gain", [0.88, 1.0, 1.12])
def test_a_subject_near_the_background_survives_its_flicker(gain):
    # a shirt 30 grey levels off the background in two channels: some 8 spreads of noise
    # and floor, and within 5 of the spreads a flicker-widened model would have (before
    # the fit divided out the background frames' gains the subject was lost: IoU 0.0)
    rng = np.random.default_rng(19)
    bg = smooth_background(rng)
    steady, flicker, _ = steady_and_flickering_fits(rng, bg)
    img = bg.copy()
    img[RECT] += (0.0, 30.0, -30.0)
    frame = to_uint8(gain * img + rng.normal(0, NOISE, img.shape))
    for model in (steady, flicker):
        assert iou(model.segment(frame), subject_mask()) > 0.95


def test_segment_is_fast(scene, capsys):
    bg, model = scene
    frame = shot(np.random.default_rng(17), bg, 1.05, subject=True, shadow=shadow_zone())
    for _ in range(5):  # warm-up (compilation, caches)
        model.segment(frame)
    def best_ms(fn, n, batches):  # best batch: robust to a busy machine
        best = np.inf
        for _ in range(batches):
            t0 = time.perf_counter()
            for _ in range(n):
                fn(frame)
            best = min(best, (time.perf_counter() - t0) / n * 1e3)
        return best

    ms = best_ms(model.segment, 50, 7)
    ms_naive = best_ms(lambda f: naive_segment(f, model.mean, model.sigma, model.settings),
                       3, 3)
    with capsys.disabled():
        print(f"\nBackgroundModel.segment: {ms:.3f} ms per {W}x{H} frame "
              f"(original NumPy code: {ms_naive:.1f} ms)")
    # The tracker's budget is 1.5 ms (~0.6 ms measured on an idle core); asserted loosely
    # for busy CI machines, and relative to the NumPy code timed alongside (~20x).
    assert ms < 5.0
    assert ms < ms_naive / 8
