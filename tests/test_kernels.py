"""Every Numba kernel against its plain NumPy twin (tests/naive.py)."""

import itertools

import naive
import numpy as np
import pytest

from taichitrack import threads
from taichitrack.body.kernels import (
    _chain_rotations,
    _lower_frames,
    _segments,
    _torso_rotations,
    _upper_frames,
)
from taichitrack.body.model import SIGNS, BodyModel
from taichitrack.body.subject import Subject
from taichitrack.filter.particles import _reflect_into, _systematic_resample
from taichitrack.likelihoods.accel import _accel_loglik
from taichitrack.likelihoods.extent import (
    SilhouetteExtent,
    _column_edges,
    _over_arrays,
    extent_loglik,
)
from taichitrack.likelihoods.silhouette import (
    _claimable_cells,
    _popcount,
    _project,
    _row_prefix,
    _set_cells,
    _span_score,
    _span_score_threads,
    claim_bits,
    row_prefix,
    unpack_cells,
)

ZERO = np.zeros(1, np.int64)  # the claim group of a single hypothesis
NOT_KEPT = np.zeros((0, 1, 1), np.uint64)  # no particle's cells kept
ROWS = np.zeros((2, 64), np.int64)  # the span scorer's rows' sections, 64 rows at a time


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def _rot(rng, n):
    return naive.torso_rotations(rng.uniform(-1, 1, (n, 3)))


def test_torso_rotations(rng):
    e = rng.uniform(-3, 3, (50, 3))
    out = np.full((50, 3, 3), np.nan)
    _torso_rotations(e, out)
    np.testing.assert_allclose(out, naive.torso_rotations(e), atol=1e-12)


def test_chain_rotations(rng):
    m = BodyModel(Subject())
    q = rng.uniform(-2, 2, (40, 3))
    Rb = _rot(rng, 1)[0]
    out = np.full((40, 3, 3), np.nan)
    _chain_rotations(Rb, m.upper_consts, SIGNS[1, :3], q, out, np.full((2, 3, 3), np.nan))
    np.testing.assert_allclose(out, naive.chain_rotations(Rb, m.upper_consts, SIGNS[1, :3], q),
                               atol=1e-12)


def test_segments(rng):
    m = BodyModel(Subject())
    x = np.tile(m.reference_state(), (25, 1))
    x[:, :6] += rng.normal(0, 0.5, (25, 6))
    x[:, 6:26] = rng.uniform(-2, 2, (25, 20))
    x[:, 26:] *= rng.uniform(0.8, 1.2, (25, 12))
    want = naive.segments(m, x)
    for g, w in zip(m.segments(x), want):
        np.testing.assert_allclose(g, w, atol=1e-12)
    # the kernel itself: it writes every output and reads no scratch before writing it
    got = np.full((25, 9, 3, 3), np.nan), np.full((25, 9, 3), np.nan), np.full((25, 9, 3), np.nan)
    _segments(x, m.R0, m.upper_consts, m.lower_base, m.lower_consts, SIGNS, m.lower_length,
              float(m.m.torso_length), *got, np.full((5, 3, 3), np.nan))
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, atol=1e-12)


def _frames(kernel, *args):
    """A frames kernel's outputs R (..., N, 3, 3), o, end (..., N, 3), args[-1] of shape
    (..., N, d) (one limb's or L limbs')."""
    lead = args[-1].shape[:-1]
    out = (np.full(lead + (3, 3), np.nan), np.full(lead + (3,), np.nan),
           np.full(lead + (3,), np.nan))
    kernel(*args, *out, np.full((3, 3, 3), np.nan))
    return out


def test_upper_and_lower_frames(rng):
    m = BodyModel(Subject())
    Rb = _rot(rng, 1)[0]
    o = rng.normal(size=3)
    x = np.c_[rng.uniform(-2, 2, (30, 3)), rng.uniform(0.05, 0.5, (30, 3))]
    R, oo, end = _frames(_upper_frames, Rb, o, -1.0, m.upper_consts, SIGNS[1, :3], x)
    np.testing.assert_allclose(R, naive.chain_rotations(Rb, m.upper_consts, SIGNS[1, :3],
                                                        x[:, :3]), atol=1e-12)
    np.testing.assert_allclose(oo, naive.limb_origins(o, Rb, -1.0, x[:, 3:5]), atol=1e-12)
    np.testing.assert_allclose(end, naive.segment_ends(oo, R, x[:, 5]), atol=1e-12)
    q = rng.uniform(-2, 2, (30, 2))
    R, oo, end = _frames(_lower_frames, Rb, m.lower_base, m.lower_consts, SIGNS[2, 3:], o,
                         0.4, q)
    np.testing.assert_allclose(R, naive.chain_rotations(Rb @ m.lower_base, m.lower_consts,
                                                        SIGNS[2, 3:], q), atol=1e-12)
    np.testing.assert_array_equal(oo, np.tile(o, (30, 1)))
    np.testing.assert_allclose(end, naive.segment_ends(oo, R, np.full(30, 0.4)), atol=1e-12)


@pytest.mark.parametrize("dynamics", [True, False])
def test_accel_loglik(rng, dynamics):
    n = 64
    R = _rot(rng, n)
    o = rng.normal(size=(n, 3))
    mp = rng.normal(size=3) * 0.1
    mR = _rot(rng, 1)[0]
    p1, p2 = rng.normal(size=3), rng.normal(size=3)
    f = rng.normal(size=3) * 9
    sat = np.array([1, 0, -1], np.int8)
    sv = np.array([29.4, 0.0, -29.4])
    args = (R, o, mp, mR, p1, p2, 100.0, f, sat, sv, 0.7, dynamics)
    out = np.full(n, np.nan)
    _accel_loglik(*args, out, np.full((4, 3), np.nan))
    np.testing.assert_allclose(out, naive.accel_loglik(*args), rtol=1e-10)


def test_accel_loglik_limbs_are_each_sensor_alone(rng):
    from taichitrack.likelihoods.accel import _accel_loglik_limbs

    R = _rot(rng, 120).reshape(4, 30, 3, 3)
    o = rng.normal(size=(4, 30, 3))
    parts = np.array([3, 4, 7, 8])
    mp, mR = rng.normal(size=(9, 3)) * 0.1, _rot(rng, 9)
    hist = rng.normal(size=(2, 9, 3))
    f, sv = rng.normal(size=(9, 3)) * 9, np.full((9, 3), 29.4)
    sat = rng.integers(-1, 2, (9, 3)).astype(np.int8)
    valid = np.ones(9, bool)
    valid[7] = False
    got = np.full((4, 30), np.nan)
    _accel_loglik_limbs(R, o, parts, mp, mR, hist, 100.0, f, sat, sv, valid, np.full(9, 0.7),
                        True, got, np.full((4, 3), np.nan))
    for k, s in enumerate(parts):
        want = 0.0 if s == 7 else naive.accel_loglik(R[k], o[k], mp[s], mR[s], hist[0, s],
                                                     hist[1, s], 100.0, f[s], sat[s], sv[s],
                                                     0.7, True)
        np.testing.assert_allclose(got[k], want, rtol=1e-10)


def test_project(rng):
    pts = rng.normal(size=(100, 3)) + [0, 0, 4]
    R = _rot(rng, 1)[0] * 0 + np.eye(3)
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    t = np.array([0.1, -0.2, 0.3])
    uv, z = np.full((100, 2), np.nan), np.full(100, np.nan)
    _project(pts, R, t, K, uv, z)
    uv2, z2 = naive.project(pts, R, t, K)
    np.testing.assert_allclose(uv, uv2, atol=1e-9)
    np.testing.assert_allclose(z, z2)


def test_row_prefix(rng):
    mask = (rng.random((13, 17)) > 0.5).astype(np.uint8) * rng.integers(1, 255, (13, 17),
                                                                         dtype=np.uint8)
    np.testing.assert_array_equal(row_prefix(mask), naive.row_prefix(mask))
    out = np.full((13, 18), -1, np.int32)
    _row_prefix(mask, out)
    np.testing.assert_array_equal(out, naive.row_prefix(mask))


def _random_primitives(rng, height, P, n, lo, hi, spread, width=80):
    """A random (height, width) mask, P x n random primitives with ends in [lo, hi) px and
    lengths ~ spread px, and claims of P groups (cells of 4 px)."""
    mask = (rng.random((height, width)) > 0.4).astype(np.uint8) * 255
    claims = (rng.random((P, -(-height // 4), -(-width // 4))) > 0.3).astype(np.uint8)
    claim_of = rng.integers(0, P, n)
    a = rng.uniform(lo, hi, (P, n, 2))
    b = a + rng.normal(size=(P, n, 2)) * spread
    ra = rng.uniform(0.2, 8, (P, n))
    rb = rng.uniform(0.2, 8, (P, n))
    return mask, claims, claim_of, a, b, ra, rb


def _span_score_matches_naive(a, b, ra, rb, rnd, mask, claims, claim_of, cases, censor):
    """The kernel against its naive twin for each (row_step, cover) of ``cases``, its rows'
    sections made 1, 5 and 64 rows at a time (a primitive's rows in several chunks)."""
    n, bits = ra.shape[1], claim_bits(claims)
    for (row_step, cover), chunk in itertools.product(cases, (1, 5, 64)):
        got, want = np.zeros((n, 3)), np.zeros((n, 3))
        scratch = np.zeros(bits.shape[1:], np.uint64)
        _span_score(a, b, ra, rb, rnd, row_prefix(mask), row_step, bits, claim_of, cover,
                    2, scratch, got, censor, NOT_KEPT, np.zeros((2, chunk), np.int64))
        naive.span_score(a, b, ra, rb, rnd, mask, row_step, claims, claim_of, cover, 2, want,
                         censor=censor)
        np.testing.assert_allclose(got, want)
        assert not scratch.any()  # cleared after each particle


@pytest.mark.parametrize("height", [60, 62])  # 62: a last row of cells cut by the border
def test_span_score(rng, height):
    mask, claims, claim_of, a, b, ra, rb = _random_primitives(rng, height, 3, 40, -10, 90, 15)
    b[0, 0] = a[0, 0]  # degenerate: a disc
    b[1, 2] = a[1, 2] + 0.1  # smaller than one pixel row
    ra[1, 2] = rb[1, 2] = 0.3
    ra[1, 3] = -1.0  # behind the camera
    rnd = np.array([True, False, True])
    # row steps 1, 2, 4 hold the cells' rows (cells of 4 px); with 3 every row is visited,
    # with 6 every second, with 8 every fourth (the rows of both terms)
    _span_score_matches_naive(a, b, ra, rb, rnd, mask, claims, claim_of,
                              ((1, True), (2, True), (3, False), (3, True), (4, True),
                               (6, True), (8, True)), False)


@pytest.mark.parametrize("width", [600, 256])
def test_span_score_counts_cells_across_words(rng, width):
    """Cells 64 and more to the right of the first live in further words of a bit row:
    a 600 px wide image has 150 cells a row (three words), and long primitives span the
    words' boundaries; a 256 px one has 64, one whole word, its last cell the word's last
    bit."""
    mask, claims, claim_of, a, b, ra, rb = _random_primitives(rng, 40, 3, 30, -20,
                                                              width + 20, width // 2,
                                                              width=width)
    a[0, 0], b[0, 0], ra[0, 0], rb[0, 0] = [-30, 21.5], [width + 40, 22.5], 6.0, 6.0  # all
    rnd = np.array([True, False, True])
    _span_score_matches_naive(a, b, ra, rb, rnd, mask, claims, claim_of,
                              ((1, True), (2, True)), False)
    out = np.zeros((1, 3))
    whole = np.ones((1,) + claims.shape[1:], np.uint8)
    wc = claims.shape[2]
    _span_score(a[:1, :1], b[:1, :1], ra[:1, :1], rb[:1, :1], rnd[:1], row_prefix(mask), 1,
                claim_bits(whole), ZERO, True, 2, np.zeros((10, -(-wc // 64)), np.uint64), out,
                False, NOT_KEPT, ROWS)
    assert out[0, 2] == 3 * wc  # the cell rows of centres 18, 22, 26, every column


def test_span_score_keeps_each_particles_cells(rng):
    """With ``kept``, each particle's covered cells are left in bit rows of its own (the
    naive twin's covered cells, whatever its claims; 75 cells a row, two words), the
    counts are those without, and the scratch is cleared after each particle all the
    same."""
    mask, claims, claim_of, a, b, ra, rb = _random_primitives(rng, 60, 3, 12, -10, 310, 60,
                                                              width=300)
    b[..., 1] += rng.uniform(-5, 65, a.shape[:2]) - a[..., 1]  # within the rows, mostly
    a[..., 1] = b[..., 1] + rng.normal(size=a.shape[:2]) * 20
    rnd = np.array([True, False, True])
    bits = claim_bits(claims)
    hc, wc = claims.shape[1:]
    kept = np.zeros((12,) + bits.shape[1:], np.uint64)
    scratch = np.zeros(bits.shape[1:], np.uint64)
    got, want = np.zeros((12, 3)), np.zeros((12, 3))
    _span_score(a, b, ra, rb, rnd, row_prefix(mask), 2, bits, claim_of, True, 2, scratch,
                got, False, kept, ROWS)
    naive.span_score(a, b, ra, rb, rnd, mask, 2, claims, claim_of, True, 2, want)
    np.testing.assert_allclose(got, want)
    assert not scratch.any()
    cells = unpack_cells(kept, wc)
    assert cells[..., 64:].any()
    for i in range(12):
        covered = np.zeros((hc, wc), np.uint8)
        naive.span_score(a[:, i:i + 1], b[:, i:i + 1], ra[:, i:i + 1], rb[:, i:i + 1], rnd,
                         mask, 2, np.ones((1, hc, wc), np.uint8), [0], True, 2,
                         np.zeros((1, 3)), covered=covered)
        np.testing.assert_array_equal(cells[i], covered)


def test_claim_bits_and_cell_words(rng):
    """The bit rows' layout (``claim_bits``), the cells' bits set word by word
    (``_set_cells``) and their count (``_popcount``) against plain Python."""
    cells = (rng.random((2, 5, 150)) > 0.5).astype(np.uint8)
    bits = claim_bits(cells)
    assert bits.shape == (2, 5, 3) and bits.dtype == np.uint64
    for g, y, x in np.ndindex(cells.shape):
        assert (int(bits[g, y, x // 64]) >> (x % 64)) & 1 == cells[g, y, x]
    for w in bits.reshape(-1):
        assert _popcount(w) == bin(int(w)).count("1")
    assert _popcount(np.uint64(2**64 - 1)) == 64 and _popcount(np.uint64(0)) == 0
    for cx0, cx1 in ((0, 0), (3, 63), (63, 64), (0, 149), (60, 130), (128, 149), (70, 70)):
        row = np.zeros((1, 3), np.uint64)
        _set_cells(row, 0, cx0, cx1)
        want = np.zeros((1, 1, 150), np.uint8)
        want[0, 0, cx0:cx1 + 1] = 1
        np.testing.assert_array_equal(row, claim_bits(want)[0])


@pytest.mark.parametrize("height", [60, 62])
def test_span_score_censored_border(rng, height):
    """With a censoring border, a pixel beyond the image reads the border pixel nearest it
    along its row or column, as the naive twin's clamped look-up does."""
    mask, claims, claim_of, a, b, ra, rb = _random_primitives(rng, height, 2, 60, -25, 105, 20)
    mask[-3:, 20:50] = 255  # a body part that leaves the image at the bottom
    hc = claims.shape[1]
    b[1, 2] = a[1, 2] + 0.1  # smaller than one pixel row
    a[1, 3] = b[1, 3] = [-5.2, height + 3.1]  # ... and beyond the corner
    ra[1, 2:4] = rb[1, 2:4] = 0.3
    rnd = np.array([True, False])
    _span_score_matches_naive(a, b, ra, rb, rnd, mask, claims, claim_of,
                              ((1, True), (2, True), (3, False)), True)
    # a capsule hanging off the bottom below the full band counts as inside
    out = np.zeros((1, 3))
    seg = (np.array([[[35.0, height - 10.0]]]), np.array([[[35.0, height + 20.0]]]),
           np.array([[3.0]]), np.array([[3.0]]), np.array([True]))
    bits = claim_bits(claims[:1])
    _span_score(*seg, row_prefix(mask), 1, bits, ZERO, False, 2, np.zeros((hc, 1), np.uint64),
                out, True, NOT_KEPT, ROWS)
    below = np.zeros((1, 3))
    _span_score(*seg, row_prefix(mask), 1, bits, ZERO, False, 2, np.zeros((hc, 1), np.uint64),
                below, False, NOT_KEPT, ROWS)
    assert out[0, 1] == below[0, 1] and out[0, 0] < below[0, 0]


def test_span_score_threads_match_the_serial_kernel(rng):
    mask = (rng.random((60, 80)) > 0.4).astype(np.uint8)
    claims = (rng.random((4, 15, 20)) > 0.3).astype(np.uint8)
    P, n = 4, 301
    claim_of = np.repeat(np.arange(4), 76)[:n]
    a = rng.uniform(-10, 90, (P, n, 2))
    b = a + rng.normal(size=(P, n, 2)) * 15
    ra = rng.uniform(0.2, 8, (P, n))
    rb = rng.uniform(0.2, 8, (P, n))
    rnd = np.array([True, False, True, True])
    want = np.zeros((n, 3))
    bits = claim_bits(claims)
    _span_score(a, b, ra, rb, rnd, row_prefix(mask), 2, bits, claim_of, True, 2,
                np.zeros((15, 1), np.uint64), want, False, NOT_KEPT, ROWS)
    for n_threads, n_scratch in ((1, 1), (2, 2), (3, 3), (7, 7), (3, 2)):
        got = np.zeros((n, 3))
        scratch = np.zeros((n_scratch, 15, 1), np.uint64)
        with threads.using(n_threads):
            _span_score_threads(a, b, ra, rb, rnd, row_prefix(mask), 2, bits, claim_of,
                                True, 2, scratch, got, False,
                                np.zeros((n_scratch, 2, 64), np.int64))
        np.testing.assert_array_equal(got, want)
        assert not scratch.any()


def test_span_score_counts_pixels_and_cells():
    """A 20 x 10 px quad fully inside the mask: 21 x 11 pixel centres, none outside, and
    the 4 x 4 px cells it spans counted once each, however many primitives of the same
    hypothesis reach them."""
    mask = np.ones((48, 48), np.uint8)
    claim = claim_bits(np.ones((1, 12, 12), np.uint8))
    cells = np.zeros((12, 1), np.uint64)
    quad = (np.array([[[8.0, 20.0]]]), np.array([[[28.0, 20.0]]]), np.array([[5.0]]),
            np.array([[5.0]]), np.array([False]))
    out = np.zeros((1, 3))
    kept = np.zeros((1, 12, 1), np.uint64)
    _span_score(*quad, row_prefix(mask), 1, claim, ZERO, True, 2, cells, out, False, kept, ROWS)
    assert out[0, 0] == 0 and out[0, 1] == 21 * 11
    # cell centres at 4k + 2: x in 10..26 (5 columns), y in 18..22 (2 rows) -> 10 cells
    assert out[0, 2] == sum(_popcount(w) for w in kept[0, :, 0]) == 10  # the kept cells
    assert not cells.any()  # the scratch cleared all the same
    twice = tuple(np.concatenate([q, q]) for q in quad)
    out2 = np.zeros((1, 3))
    _span_score(*twice, row_prefix(mask), 1, claim, ZERO, True, 2, cells, out2, False,
                NOT_KEPT, ROWS)
    assert out2[0, 2] == out[0, 2] and out2[0, 1] == 2 * out[0, 1]
    mask[:, 18:] = 0  # the right half (11 of its 21 columns) now outside
    out = np.zeros((1, 3))
    _span_score(*quad, row_prefix(mask), 1, claim, ZERO, True, 2, cells, out, False, NOT_KEPT, ROWS)
    assert out[0, 0] == 11 * 11
    out = np.zeros((1, 3))  # rows 0 mod 2 (cells of 4 px): 5 of its rows 15..25: 16, ..., 24
    _span_score(*quad, row_prefix(mask), 2, claim, ZERO, False, 2, cells, out, False, NOT_KEPT,
                ROWS)
    assert out[0, 1] == 21 * 5


def test_span_score_counts_the_pixels_of_a_rotated_capsule(rng):
    """At any angle a capsule covers the pixel centres within r of its axis segment (counted
    by brute force), up to the pixels on its boundary; a disc those within r of its
    centre."""
    mask = np.ones((200, 200), np.uint8)
    claim = claim_bits(np.zeros((1, 50, 50), np.uint8))
    yy, xx = np.mgrid[0:200, 0:200]
    pix = np.stack([xx, yy], -1).astype(float)
    for th in np.linspace(0, np.pi, 13):
        c = np.array([100.0, 100.0]) + rng.uniform(-1, 1, 2)
        r = 6.3
        for half in (30.0, 0.0):
            d = half * np.array([np.cos(th), np.sin(th)])
            out = np.zeros((1, 3))
            _span_score((c - d)[None, None], (c + d)[None, None], np.array([[r]]),
                        np.array([[r]]), np.array([True]), row_prefix(mask), 1, claim,
                        ZERO, False, 2, np.zeros((50, 1), np.uint64), out, False, NOT_KEPT, ROWS)
            q = pix - (c - d)
            t = np.clip(q @ (2 * d) / max(4 * d @ d, 1e-12), 0, 1)
            want = (np.linalg.norm(q - t[..., None] * (2 * d), axis=-1) <= r).sum()
            assert abs(out[0, 1] - want) <= 0.015 * want


def test_claimable_cells(rng):
    """As bit rows, against the naive twin on cells; 75 cells a row (two words)."""
    fg = (rng.random((15, 75)) > 0.3).astype(np.uint8)
    cells = (rng.random((6, 15, 75)) > 0.8).astype(np.int16)
    ys, xs = np.mgrid[0:15, 0:75]
    centres = np.stack([xs * 4 + 2, ys * 4 + 2], axis=-1).astype(float)
    fg_bits, cell_bits = claim_bits(fg[None])[0], claim_bits(cells)
    cell_bits[:, :, 1] |= np.uint64(1) << np.uint64(63)  # beyond Wc: left out by fg's bits
    for lo, hi, r2, cx in ((0, 6, -1.0, 30.0), (2, 4, -1.0, 30.0), (1, 2, 300.0, 30.0),
                           (1, 2, 900.0, 250.0), (3, 6, 0.0, 30.0)):
        got = np.empty((15, 2), np.uint64)
        n = _claimable_cells(fg_bits, cell_bits, lo, hi, centres, cx, 21.0, r2, got)
        want = naive.claimable_cells(fg, cells, cells.sum(axis=0), lo, hi, centres, cx, 21.0,
                                     r2)
        np.testing.assert_array_equal(unpack_cells(got, 75), want)
        assert n == want.sum() and not (got[:, 1] >> np.uint64(11)).any()
    assert n == 0  # r2 = 0: only a cell exactly at the centre


def _resampled(lw, u0):
    idx = np.full(lw.shape[0], -1, np.int64)
    _systematic_resample(lw, u0, np.empty(lw.shape[0]), idx)
    return idx


def test_systematic_resample(rng):
    for _ in range(5):
        lw = rng.normal(size=100) * 3
        u0 = rng.random()
        np.testing.assert_array_equal(_resampled(lw, u0), naive.systematic_resample(lw, u0))
    lw = np.full(10, -np.inf)
    lw[7] = 0.0
    assert set(_resampled(lw, 0.3)) == {7}


def test_reflect_into(rng):
    x = rng.normal(size=(100, 3)) * 5
    lo = np.array([-1.0, -np.inf, 0.0])
    hi = np.array([1.0, np.inf, 2.0])
    want = naive.reflect_into(x, lo, hi)
    _reflect_into(x, lo, hi)
    np.testing.assert_allclose(x, want)
    assert np.all((x[:, 0] >= -1) & (x[:, 0] <= 1) & (x[:, 2] >= 0) & (x[:, 2] <= 2))


def test_four_limbs_at_once_are_each_limb_alone(rng):
    from taichitrack.body.kernels import _lower_frames_limbs, _upper_frames_limbs

    m = BodyModel(Subject())
    Rb, o = _rot(rng, 1)[0], rng.normal(size=3)
    x = np.c_[rng.uniform(-2, 2, (4, 30, 3)).reshape(120, 3),
              rng.uniform(0.05, 0.5, (120, 3))].reshape(4, 30, 6)
    sides = np.array([1.0, -1.0, 1.0, -1.0])
    signs = np.ascontiguousarray(SIGNS[:, :3])
    got = _frames(_upper_frames_limbs, Rb, o, sides, m.upper_consts, signs, x)
    for k in range(4):
        want = _frames(_upper_frames, Rb, o, sides[k], m.upper_consts, signs[k], x[k])
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g[k], w)
    R_up, o_lo = _rot(rng, 4), rng.normal(size=(4, 3))
    q = rng.uniform(-2, 2, (4, 30, 2))
    lengths = np.array([0.25, 0.26, 0.4, 0.41])
    signs = np.ascontiguousarray(SIGNS[:, 3:])
    got = _frames(_lower_frames_limbs, R_up, m.lower_base, m.lower_consts, signs, o_lo,
                  lengths, q)
    for k in range(4):
        want = _frames(_lower_frames, R_up[k], m.lower_base, m.lower_consts, signs[k],
                       o_lo[k], lengths[k], q[k])
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g[k], w)


def test_carry_lower(rng):
    from taichitrack.body.kernels import _carry_lower

    R_up = _rot(rng, 80).reshape(4, 20, 3, 3)
    o_lo = rng.normal(size=(4, 20, 3))
    M = _rot(rng, 4)
    lengths = rng.uniform(0.2, 0.5, 4)
    got = np.full((4, 20, 3, 3), np.nan), np.full((4, 20, 3), np.nan)
    _carry_lower(R_up, o_lo, M, lengths, *got)
    for g, w in zip(got, naive.carry_lower(R_up, o_lo, M, lengths)):
        np.testing.assert_allclose(g, w, atol=1e-12)


def test_resample_groups_are_each_group_alone(rng):
    from taichitrack.filter.particles import _systematic_resample_groups, resample

    lw = rng.normal(size=(4, 50)) * 3
    u0 = rng.random(4)
    got = np.full((4, 50), -1, np.int64)
    _systematic_resample_groups(lw, u0, got, np.full(50, np.nan))
    np.testing.assert_array_equal(resample(lw, u0), got)
    for k in range(4):
        np.testing.assert_array_equal(got[k], naive.systematic_resample(lw[k], u0[k]))


@pytest.mark.parametrize("how", ["map", "mean"])
def test_estimate_and_propagate_side_by_side(rng, how):
    from taichitrack.filter.particles import estimate, propagate

    X = rng.normal(size=(4, 50, 3))
    lw = rng.normal(size=(4, 50))
    est, best = estimate(X, lw, how)
    for k in range(4):
        e, b = estimate(X[k], lw[k], how)
        np.testing.assert_allclose(est[k], e, atol=1e-12)
        assert best[k] == b
    lo = np.array([[-1.0, -0.5, 0.0]] * 4) * (1 + np.arange(4))[:, None]
    hi = -lo + 0.1
    Y = propagate(X, np.ones(3), lo, hi, rng)
    assert Y.shape == X.shape
    assert np.all((Y >= lo[:, None]) & (Y <= hi[:, None]))


def test_column_edges(rng):
    for shape, p in [((40, 30), 0.02), ((12, 9), 0.0), ((20, 25), 0.5)]:
        mask = (rng.random(shape) < p).astype(np.uint8) * rng.integers(1, 255, shape,
                                                                          dtype=np.uint8)
        top, bottom = np.empty(shape[1]), np.empty(shape[1])
        _column_edges(mask, top, bottom)
        want_top, want_bottom = naive.column_edges(mask)
        np.testing.assert_array_equal(top, want_top)
        np.testing.assert_array_equal(bottom, want_bottom)


def test_extent_loglik(rng):
    w, h = 50, 40.0
    col_top = rng.uniform(-0.5, 30, w)
    empty = rng.random(w) < 0.2
    col_top[empty] = h + 0.5
    col_top[:3] = -0.5  # the silhouette reaches the top border there
    col_bottom = rng.uniform(20, h - 0.5, w)
    col_bottom[empty] = -0.5
    col_bottom[40:44] = h - 0.5  # and the bottom border there
    n = 300
    head = np.stack([rng.uniform(-5, 55, n), rng.uniform(-5, 40, n)], axis=1)
    head_r = rng.uniform(0, 8, n)
    left = rng.uniform(-10, 55, (n, 2))
    soles = np.stack([rng.uniform(20, 50, (n, 2)), left, left + rng.uniform(0, 12, (n, 2))],
                     axis=2)
    soles[:5, 0, 1:] = [-20.0, -0.6]  # a foot left of the image
    soles[5:10, 1, 1:] = [w - 0.5, w + 9.0]  # right of it
    soles[10, 0, 1:] = [-0.5, -0.5]  # touching column 0's pixel
    ext = SilhouetteExtent(np.zeros((int(h), w), np.uint8))
    ext.col_top, ext.col_bottom = col_top, col_bottom
    over = naive.shapes_over_head(rng, head, col_top)
    got = extent_loglik(ext, head, head_r, soles, 2.0, 4.0, over)
    want = -16.0 / (2 * 2.0**2) * naive.extent_cost(head, head_r, *over, soles, col_top,
                                                     col_bottom, h, 16.0)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    alone = extent_loglik(ext, head, head_r, soles, 2.0, 4.0)
    want = naive.extent_cost(head, head_r, *_over_arrays(None, n), soles, col_top,
                             col_bottom, h, 16.0)
    np.testing.assert_allclose(alone, -16.0 / (2 * 2.0**2) * want, rtol=1e-12, atol=1e-12)
    changed = alone != got  # the shapes over the head leave some columns out
    assert 10 < changed.sum() < n - 10



def test_tracking_never_starts_numbas_thread_team(tmp_path):
    """No kernel is a Numba parallel one (each cost 1-1.6 s of compile on a cold start):
    the kernels share a batch among Python threads (taichitrack.threads), and tracking a
    session never starts Numba's threading layer."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    path = tmp_path / "s.h5"
    shutil.copy(Path(__file__).parents[1] / "sample_data" / "tai-chi.h5", path)
    code = ("import sys; from numba.np.ufunc import parallel; "
            "from taichitrack.cli import main\n"
            "try:\n    main(['track', sys.argv[1], '--quiet', '--max-frames', '20'])\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "print(parallel._is_initialized)")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out.splitlines()[-1] == "False"
