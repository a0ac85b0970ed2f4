"""Silhouette measurement model (paper eq 16) on the ideal pinhole image.

The observed mask is undistorted once per frame (``Camera.undistort_maps``), so the kernels
project with the pinhole model alone. Each body part's predicted silhouette is a set of 2-D
primitives: a limb cylinder is a capsule between its projected ends, the torso cuboid a
flat-ended quad, the head a disc. The kernel walks each primitive's image rows and counts
|s_M| and |(s XOR s_M) AND s_M| of eq 16 in pixels, exactly along each row, from row
prefix sums of the observed mask (two look-ups per row instead of a test per pixel).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import threads
from ..jit import B1, C2, F2, F3, I4_2, I8_1, I8_2, INLINE, JIT, U8_2, U8_3, b1, eager, i8


@njit(**JIT)
def _project(points, R_cw, t_cw, K, uv, z):
    """Pinhole projection. points: (N, 3) world m; R_cw (3, 3), t_cw (3,) world -> camera;
    K (3, 3) pixels. Writes uv (N, 2) pixels and depth z (N,) m (camera z), float64 (the
    kernels write into arrays their callers make: taichitrack.jit)."""
    n = points.shape[0]
    for i in range(n):
        x = R_cw[0, 0] * points[i, 0] + R_cw[0, 1] * points[i, 1] + R_cw[0, 2] * points[i, 2]
        y = R_cw[1, 0] * points[i, 0] + R_cw[1, 1] * points[i, 1] + R_cw[1, 2] * points[i, 2]
        d = R_cw[2, 0] * points[i, 0] + R_cw[2, 1] * points[i, 1] + R_cw[2, 2] * points[i, 2]
        x += t_cw[0]
        y += t_cw[1]
        d += t_cw[2]
        z[i] = d
        if d < 1e-3:
            d = 1e-3
        uv[i, 0] = K[0, 0] * x / d + K[0, 1] * y / d + K[0, 2]
        uv[i, 1] = K[1, 1] * y / d + K[1, 2]


@njit(**INLINE)
def _edge(xa, ya, xb, yb):
    """Scan-line form of the edge from (xa, ya) to (xb, yb), px: it spans rows ylo..yhi
    and crosses row y at x0 + (y - y0) * sl; a horizontal edge gets an empty range (its
    end points belong to the neighbouring edges). Returns (ylo, yhi, x0, y0, sl)."""
    if ya == yb:
        return 1.0, -1.0, xa, ya, 0.0
    return (yb if yb < ya else ya), (yb if yb > ya else ya), xa, ya, (xb - xa) / (yb - ya)


@njit(**INLINE)
def _cross(y, ylo, yhi, x0, y0, sl, lo, hi):
    """[lo, hi] widened by where the edge (``_edge``) crosses row y, if it does (without a
    branch: the row loops it is in are vectorised)."""
    x = x0 + (y - y0) * sl
    on = (ylo <= y) & (y <= yhi)
    return (x if on & (x < lo) else lo), (x if on & (x > hi) else hi)


@njit(**INLINE)
def _with_disc(y, rnd, cx, cy, r, lo, hi):
    """[lo, hi] widened, when rnd, by the section of the disc (centre cx, cy; radius r px)
    at row y, without a branch (here and in the other kernels min and max are written
    out: taichitrack.jit)."""
    d = y - cy
    h2 = r * r - d * d
    h = np.sqrt(h2 if h2 > 0.0 else 0.0)
    on = rnd & (h2 >= 0.0)
    return (cx - h if on & (cx - h < lo) else lo), (cx + h if on & (cx + h > hi) else hi)


@njit(**INLINE)
def _clamp(v, lo, hi):
    """The int v within [lo, hi] (lo <= hi), without min and max."""
    return lo if v < lo else (hi if v > hi else v)


#: 64 one bits: a row of cells is a bit row, 64 cells a word (``claim_bits``)
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)


@njit(**INLINE)
def _set_cells(bits, cy, cx0, cx1):
    """Set the bits of cells cx0..cx1 (0 <= cx0 <= cx1) of row cy of ``bits`` (Hc, NW)
    uint64 (``claim_bits``'s layout)."""
    w0 = cx0 >> 6
    w1 = cx1 >> 6
    s0 = np.uint64(cx0 & 63)
    s1 = np.uint64(cx1 & 63)
    if w0 == w1:
        bits[cy, w0] |= (_ALL >> (np.uint64(63) - (s1 - s0))) << s0
        return
    bits[cy, w0] |= _ALL << s0
    for w in range(w0 + 1, w1):
        bits[cy, w] = _ALL
    bits[cy, w1] |= _ALL >> (np.uint64(63) - s1)


@njit(**INLINE)
def _popcount(x):
    """The number of one bits of the uint64 x (LLVM makes one instruction of it)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2))
                                              & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return np.int64((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


def claim_bits(cells: np.ndarray) -> np.ndarray:
    """(..., Hc, Wc) uint8 cells (nonzero = set) -> (..., Hc, NW) uint64 bit rows, NW =
    ceil(Wc / 64): cell (cy, cx) is bit cx % 64 of word cx // 64 of row cy; the bits beyond
    Wc are 0."""
    c = np.asarray(cells)
    nw = -(-c.shape[-1] // 64)
    packed = np.zeros(c.shape[:-1] + (8 * nw,), np.uint8)
    packed[..., :-(-c.shape[-1] // 8)] = np.packbits(c != 0, axis=-1, bitorder="little")
    # 8 little-endian bytes are a word whose bit k is cell 64 w + k, then in native order
    return packed.view("<u8").astype(np.uint64, copy=False)


@eager((F3, F3, F2, F2, B1, I4_2, i8, U8_3, I8_1, b1, i8, U8_2, C2, b1, U8_3, I8_2))
def _span_score(a, b, ra, rb, round_ends, prefix, row_step, claims, claim_of, cover,
                cell_shift, cells, out, censor, kept, rows):
    """Score every particle's 2-D primitives by row spans, for both silhouette terms.

    A primitive is the quad with corners a +- n ra, b +- n rb (n the unit normal of b - a)
    and, with round ends, the discs of radius ra at a and rb at b; on each image row it
    covers the hull of its pieces' sections. Counts, per particle, the pixels it covers
    outside the observed mask and all pixels it covers (eq 16: |(s XOR s_M) AND s_M| and
    |s_M|) on the rows y = c // 2 (mod row_step), and the coverage of the observed
    silhouette: the claimable cells of a coarse grid whose centre lies inside any of its
    primitives (each cell counted once per particle: the union, gathered as bit rows and
    counted against the claims' bits once per particle). Pixel (ix, iy) has its centre at
    (ix, iy).

    Args:
        a, b: (P, N, 2) projected ends of P primitives of N particles, pixels.
        ra, rb: (P, N) half-widths at a and b, pixels; a negative ra marks a primitive
            behind the camera (it counts as one pixel, outside).
        round_ends: (P,) bool, round caps (limbs, head disc) or flat ends (torso).
        prefix: (H, W + 1) int32 row prefix sums of the observed mask (ideal image):
            prefix[y, x] = foreground pixels of row y left of column x.
        row_step: int, rows counted (1 = every row).
        claims: (G, Hc, NW) uint64 bit rows (``claim_bits``), a set bit = an observed
            foreground cell the part may explain, none set beyond Wc; particle i uses
            claims[claim_of[i]] (claim_of: (N,) int64).
        cover: bool, count the coverage (False: claims[0] stands for every particle's set
            and neither it nor cells is read or written).
        cell_shift: log2 of the cell size in pixels (cells of c = 2**cell_shift px, cell
            (cy, cx) centred on pixel (cx * c + c // 2, cy * c + c // 2)).
        cells: (Hc, NW) uint64 scratch, all 0 on entry: the cells a particle covers, as
            bit rows (up to bit 64 NW - 1 of a row: the claims have none set beyond their
            Wc); cleared after each particle, so all 0 again on return.
        out: (N, 3) float64, in place += (outside, covered, claimable cells covered).
        censor: the image's border censors the silhouette, it does not end it: a pixel
            beyond the border counts as the border pixel nearest it along its row or
            column (the mask continues as it leaves the image). False: every pixel
            beyond the border is outside the silhouette.
        kept: (N, Hc, NW) uint64, all 0 on entry: each particle's covered cells, as
            ``cells`` held them before clearing (bits up to 64 NW - 1 of a row, beyond
            Wc too); of shape (0, ...): not kept. Not checked (a raise in the kernel
            costs 0.2 s of its compile): the only caller, ``SilhouetteScorer.cells``,
            makes it.
        rows: (2, K) int64 scratch, C-contiguous: the sections (first and last pixel) of
            up to K rows at a time (``ROW_CHUNK``).
    """
    P, n = ra.shape
    keep = kept.shape[0] > 0
    H = prefix.shape[0]
    W = prefix.shape[1] - 1
    Hc = cells.shape[0]
    last_cx = 64 * cells.shape[1] - 1  # cells beyond the claims' Wc have no bit set in them
    cs = 1 << cell_shift
    half = cs // 2
    # the rows counted are y = (cs // 2) mod row_step; with the coverage, the cell centres'
    # rows y = (cs // 2) mod cs are visited too. Both lie on y = (cs // 2) mod g, g the
    # greatest common divisor of row_step and cs (a power of 2): the rows visited, one
    # loop and one span per row for both terms (g = row_step when it divides cs: 2 for a
    # 240-row image; 6 for a 720-row one visits every second row)
    off = half % row_step
    step = row_step
    if cover:
        step = cs
        while row_step % step != 0:
            step //= 2
    chunk = rows.shape[1]
    for i in range(n):
        cy_lo = Hc  # the cell rows this particle covers: cy_lo..cy_hi
        cy_hi = -1
        for p in range(P):
            r0 = ra[p, i]
            if r0 < 0.0:
                out[i, 0] += 1.0
                out[i, 1] += 1.0
                continue
            r1 = rb[p, i]
            rnd = round_ends[p]
            ax, ay = a[p, i, 0], a[p, i, 1]
            bx, by = b[p, i, 0], b[p, i, 1]
            dx, dy = bx - ax, by - ay
            L = np.sqrt(dx * dx + dy * dy)
            if L > 1e-9:
                nx, ny = -dy / L, dx / L
            else:
                nx, ny = 0.0, 1.0
            qx0, qy0 = ax + nx * r0, ay + ny * r0
            qx1, qy1 = bx + nx * r1, by + ny * r1
            qx2, qy2 = bx - nx * r1, by - ny * r1
            qx3, qy3 = ax - nx * r0, ay - ny * r0
            # the quad's edges 0-3 in scan-line form (``_edge``); with round ends, the end
            # edges (1 and 3) are diameters of the end discs: inside them, left out
            l0, h0, x00, y00, s0 = _edge(qx0, qy0, qx1, qy1)
            l1, h1, x01, y01, s1 = _edge(qx1, qy1, qx2, qy2)
            l2, h2, x02, y02, s2 = _edge(qx2, qy2, qx3, qy3)
            l3, h3, x03, y03, s3 = _edge(qx3, qy3, qx0, qy0)
            if rnd:
                l1, h1, l3, h3 = 1.0, -1.0, 1.0, -1.0
            # min(min(q0, q1), min(q2, q3)) and the max alike, written out (taichitrack.jit)
            lo01 = qy1 if qy1 < qy0 else qy0
            lo23 = qy3 if qy3 < qy2 else qy2
            ymin = lo23 if lo23 < lo01 else lo01
            hi01 = qy1 if qy1 > qy0 else qy0
            hi23 = qy3 if qy3 > qy2 else qy2
            ymax = hi23 if hi23 > hi01 else hi01
            if rnd:
                ymin = ay - r0 if ay - r0 < ymin else ymin
                ymin = by - r1 if by - r1 < ymin else ymin
                ymax = ay + r0 if ay + r0 > ymax else ymax
                ymax = by + r1 if by + r1 > ymax else ymax
            # whole numbers: counted in int64 (exact), added to out as float64 at the end
            cnt = 0
            bad = 0
            y = np.int64(np.ceil(ymin))
            y += (half - y) % step
            ylast = np.int64(np.floor(ymax))
            while y <= ylast:
                # the sections of the next rows visited, up to a chunk of them, in a loop
                # without a branch (vectorised); then what each row counts
                m = (ylast - y) // step + 1
                m = m if m < chunk else chunk
                for k in range(m):
                    fy = float(y + k * step)
                    lo, hi = _cross(fy, l0, h0, x00, y00, s0, np.inf, -np.inf)
                    lo, hi = _cross(fy, l1, h1, x01, y01, s1, lo, hi)
                    lo, hi = _cross(fy, l2, h2, x02, y02, s2, lo, hi)
                    lo, hi = _cross(fy, l3, h3, x03, y03, s3, lo, hi)
                    lo, hi = _with_disc(fy, rnd, ax, ay, r0, lo, hi)
                    lo, hi = _with_disc(fy, rnd, bx, by, r1, lo, hi)
                    # the pixels whose centres lie on the section
                    rows[0, k] = np.int64(np.ceil(lo))
                    rows[1, k] = np.int64(np.floor(hi))
                for k in range(m):
                    yk = y + k * step
                    x0, x1 = rows[0, k], rows[1, k]
                    counted = step == row_step or (yk - off) % row_step == 0
                    centres = cover and ((yk - half) & (cs - 1)) == 0
                    if counted and x1 >= x0:
                        npx = x1 - x0 + 1
                        cnt += npx
                        yy = _clamp(yk, 0, H - 1) if censor else yk
                        if yy < 0 or yy >= H:
                            bad += npx
                        else:
                            c0 = x0 if x0 > 0 else 0
                            c1 = x1 if x1 < W - 1 else W - 1
                            inside = prefix[yy, c1 + 1] - prefix[yy, c0] if c1 >= c0 else 0
                            if censor:
                                if x0 < 0:
                                    inside += (((x1 if x1 < -1 else -1) - x0 + 1)
                                               * (prefix[yy, 1] - prefix[yy, 0]))
                                if x1 >= W:
                                    inside += ((x1 - (x0 if x0 > W else W) + 1)
                                               * (prefix[yy, W] - prefix[yy, W - 1]))
                            bad += npx - inside
                    # a cell centre is a pixel: the row's pixels x0..x1 hold the centres
                    # cx * cs + half of cells -((half - x0) // cs) .. (x1 - half) // cs
                    cy = (yk - half) >> cell_shift
                    if centres and x1 >= x0 and 0 <= cy < Hc:
                        cx0 = -((half - x0) >> cell_shift)
                        cx1 = (x1 - half) >> cell_shift
                        cx0 = cx0 if cx0 > 0 else 0
                        cx1 = cx1 if cx1 < last_cx else last_cx
                        if cx1 >= cx0:
                            _set_cells(cells, cy, cx0, cx1)
                            cy_lo = cy if cy < cy_lo else cy_lo
                            cy_hi = cy if cy > cy_hi else cy_hi
                y += m * step
            if cnt == 0:  # smaller than one pixel row: test the pixel at its centre
                ix = np.int64(np.floor(ax + 0.5 * dx + 0.5))
                iy = np.int64(np.floor(ay + 0.5 * dy + 0.5))
                cnt = 1
                if censor:
                    ix = _clamp(ix, 0, W - 1)
                    iy = _clamp(iy, 0, H - 1)
                if ix < 0 or iy < 0 or ix >= W or iy >= H:
                    bad = 1
                elif prefix[iy, ix + 1] == prefix[iy, ix]:
                    bad = 1
            out[i, 0] += bad
            out[i, 1] += cnt
        if cy_hi >= 0:  # the union of the particle's cells against its claims, then cleared
            claim = claims[claim_of[i]]
            hit = 0
            for cy in range(cy_lo, cy_hi + 1):
                for w in range(cells.shape[1]):
                    v = cells[cy, w]
                    if v != 0:
                        hit += _popcount(v & claim[cy, w])
                        if keep:
                            kept[i, cy, w] = v
                        cells[cy, w] = 0
            out[i, 2] += hit


def _span_score_threads(a, b, ra, rb, round_ends, prefix, row_step, claims, claim_of, cover,
                        cell_shift, cells, out, censor, rows):
    """``_span_score`` over contiguous slices of the particles side by side
    (taichitrack.threads), at most one per scratch: cells (T, Hc, NW) uint64, all 0, and
    rows (T, 2, K) int64, slice k using cells[k] and rows[k]. The slices are of about
    equal work: each particle's is taken as the rows its primitives span (the four limbs'
    particles side by side: the legs' cost half as much again as the arms'). Every
    particle's result is that of the serial kernel on all of them, whatever the number of
    slices."""
    def part(k, i0, i1):
        _span_score(a[:, i0:i1], b[:, i0:i1], ra[:, i0:i1], rb[:, i0:i1], round_ends, prefix,
                    row_step, claims, claim_of[i0:i1], cover, cell_shift, cells[k], out[i0:i1],
                    censor, _NOT_KEPT, rows[k])

    spans = (np.abs(a[:, :, 1] - b[:, :, 1]) + ra + rb).sum(axis=0)
    threads.split(ra.shape[1], part, _THREADED_FROM // 2, cells.shape[0], spans)


@njit(**JIT)
def _claimable_cells(fg, cells, lo, hi, centres, cx, cy, r2, out):
    """The cells a part may explain, as bit rows: observed foreground that no shape
    outside the part's own slots covers, optionally near where the part can reach.

    Args:
        fg: (Hc, NW) uint64 bit rows (``claim_bits``) of the observed foreground cells, none
            set beyond Wc (so none of the output is either).
        cells: (P, Hc, NW) uint64 the cells each slot of the current estimate covers
            (``SilhouetteScorer.cells``).
        lo, hi: the part's own slots lo..hi-1. centres: (Hc, Wc, 2) cell centres, px.
        cx, cy, r2: keep only cells within sqrt(r2) px of (cx, cy); r2 < 0: everywhere.
        out: (Hc, NW) uint64 output, a set bit = claimable.
    Returns:
        the number of claimable cells.
    """
    Hc, nw = fg.shape
    n = 0
    for y in range(Hc):
        for w in range(nw):
            v = fg[y, w]
            if v != 0:
                for k in range(cells.shape[0]):
                    if k < lo or k >= hi:
                        v &= ~cells[k, y, w]
            if v != 0 and r2 >= 0.0:
                for j in range(64):
                    bit = np.uint64(1) << np.uint64(j)
                    if v & bit:
                        dx = centres[y, 64 * w + j, 0] - cx
                        dy = centres[y, 64 * w + j, 1] - cy
                        if dx * dx + dy * dy > r2:
                            v &= ~bit
            out[y, w] = v
            n += _popcount(v)
    return n


def unpack_cells(bits: np.ndarray, wc: int) -> np.ndarray:
    """(..., Hc, NW) uint64 bit rows (``claim_bits``'s layout) -> (..., Hc, wc) uint8 cells,
    1 = set (``claim_bits`` undone)."""
    b = np.ascontiguousarray(bits).astype("<u8", copy=False)
    flat = np.unpackbits(b.view(np.uint8).reshape(-1), bitorder="little")  # flat: faster
    return flat.reshape(b.shape[:-1] + (64 * b.shape[-1],))[..., :wc]


class SilhouetteScorer:
    """One frame's silhouette terms for many hypotheses.

    Args:
        mask: (H, W) uint8 observed silhouette, ideal image.
        fg_cells: (Hc, Wc) uint8, 1 = cell whose centre is inside the (eroded) silhouette.
        cell: cell size, pixels, a power of 2. row_step: rows counted by eq 16 (every
            row_step-th image row).
        censor: eq 16 reads the mask as continuing beyond the image's border
            (``_span_score``), so a body part that leaves the image is not penalised.
    """

    def __init__(self, mask: np.ndarray, fg_cells: np.ndarray, cell: int, row_step: int,
                 censor: bool = False):
        self.mask = mask
        self.censor = bool(censor)
        self.prefix = row_prefix(mask)
        self.fg = fg_cells
        #: (Hc, NW) uint64 the foreground cells as bit rows (``claim_bits``)
        self.fg_bits = claim_bits(fg_cells[None])[0]
        self.shift = int(np.log2(cell))
        if 1 << self.shift != cell:
            raise ValueError(f"Expected a power-of-2 cell size, got {cell}")
        if int(row_step) != row_step or row_step < 1:
            raise ValueError(f"Expected a whole number of rows >= 1, got {row_step}")
        self.row_step = int(row_step)
        hc, wc = fg_cells.shape
        #: (T, Hc, NW) uint64 the kernels' scratch bit rows, one per thread, all 0
        nw = -(-wc // 64)
        self.scratch = np.zeros((threads.count(), hc, nw), np.uint64)
        #: (T, 2, ROW_CHUNK) int64 the kernels' rows' sections, one per thread
        self.rows = np.empty((threads.count(), 2, ROW_CHUNK), np.int64)
        #: (1, Hc, NW) every bit set: the claims where none are read (no coverage) or only
        #: the covered bits are (``cells``); made on the observations' worker thread, so
        #: with one NumPy call
        self._ones = np.full((1, hc, nw), _ALL)

    def cells(self, shapes) -> np.ndarray:
        """(P, Hc, NW) uint64 bit rows (``claim_bits``'s layout; bits beyond Wc may be set):
        the cells each slot of one hypothesis (N = 1) covers.

        The P slots are scored as P hypotheses of one round-ended primitive each, then the
        flat-ended ones again one by one (round_ends is per primitive), their covered cells
        kept (a kernel of its own would compile the whole scorer into it again: 0.7 s of
        compile work on a cold start)."""
        kept = np.zeros((shapes.ra.shape[0],) + self.scratch.shape[1:], np.uint64)
        self._keep(shapes, slice(None), _ROUND, kept)
        for p in np.flatnonzero(~np.asarray(shapes.round_ends, bool)):
            kept[p] = 0
            self._keep(shapes, slice(p, p + 1), _FLAT, kept[p:p + 1])
        return kept

    def _keep(self, shapes, slots, ends, kept):
        """Hypothesis 0's slots ``slots`` (a slice) as hypotheses of one primitive each, of
        round or flat ``ends`` (1,): their covered cells into ``kept`` (k, Hc, NW), all 0."""
        k = kept.shape[0]
        _span_score(shapes.a[slots, :1].transpose(1, 0, 2),
                    shapes.b[slots, :1].transpose(1, 0, 2), shapes.ra[slots, :1].T,
                    shapes.rb[slots, :1].T, ends, self.prefix, 1, self._ones,
                    np.zeros(k, np.int64), True, self.shift, self.scratch[0], np.zeros((k, 3)),
                    False, kept, self.rows[0])

    def score(self, shapes, claims: np.ndarray | None = None,
              claim_of: np.ndarray | None = None) -> np.ndarray:
        """(N, 3): pixels outside, pixels, claimable cells covered, over every slot of
        ``shapes`` (filter.geometry.Shapes).

        claims: (G, Hc, NW) uint64 bit rows (``claim_bits``, as ``_claimable_cells`` makes
        them; none set beyond Wc, unlike ``cells``'s), the cells each group of hypotheses
        may claim, with claim_of (N,) int64 the group of each (None with one group);
        None: no coverage."""
        n = shapes.ra.shape[1]
        out = np.zeros((n, 3))
        cover = claims is not None
        if not cover:
            claims, claim_of = self._ones, None
        elif claims.dtype != np.uint64 or claims.shape[1:] != self.fg_bits.shape:
            raise ValueError(f"Expected claims as (G, {', '.join(map(str, self.fg_bits.shape))})"
                             f" uint64 bit rows, got {claims.shape} {claims.dtype}")
        else:  # C-contiguous, as the kernel takes them (taichitrack.jit)
            claims = np.ascontiguousarray(claims)
        if claim_of is None and claims.shape[0] == 1:
            claim_of = np.zeros(n, np.int64)
        elif claim_of is None or claim_of.shape != (n,):
            raise ValueError(f"Expected claim_of of shape ({n},) with {claims.shape[0]} claims")
        claim_of = np.ascontiguousarray(claim_of)
        args = (shapes.a, shapes.b, shapes.ra, shapes.rb, shapes.round_ends, self.prefix,
                self.row_step, claims, claim_of, cover, self.shift)
        if n >= _THREADED_FROM and self.scratch.shape[0] > 1:
            _span_score_threads(*args, self.scratch, out, self.censor, self.rows)
        else:
            _span_score(*args, self.scratch[0], out, self.censor, _NOT_KEPT, self.rows[0])
        return out


#: rows whose sections ``_span_score`` computes at a time, in one vectorised loop (a
#: primitive's rows visited: 10-30 at 320x240)
ROW_CHUNK = 64
#: ``_span_score``'s kept cells when none are kept
_NOT_KEPT = np.zeros((0, 1, 1), np.uint64)
#: round_ends of one round-ended or flat-ended primitive (``SilhouetteScorer.cells``)
_ROUND, _FLAT = np.array([True]), np.array([False])

#: hypotheses per call from which the scoring is split across threads (below, handing a
#: slice to another thread costs more than it saves)
_THREADED_FROM = 64


def row_prefix(mask: np.ndarray) -> np.ndarray:
    """(H, W) uint8 mask -> (H, W + 1) int32 prefix sums of its nonzero pixels along each
    row: out[y, x] = count of mask[y, :x] != 0."""
    out = np.empty((mask.shape[0], mask.shape[1] + 1), np.int32)
    _row_prefix(mask, out)
    return out


@njit(**JIT)
def _row_prefix(mask, out):
    """``row_prefix`` of the (H, W) uint8 mask into out (H, W + 1) int32."""
    h, w = mask.shape
    for y in range(h):
        c = 0
        out[y, 0] = 0
        for x in range(w):
            if mask[y, x] != 0:
                c += 1
            out[y, x + 1] = c
