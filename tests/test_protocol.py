"""Tests of the body-sensor wire protocol (taichitrack.capture.protocol)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taichitrack.capture.protocol import (
    DEFAULT_COUNTS_PER_G,
    DEFAULT_OFFSET,
    FRAME_SYNC,
    PROTOCOL_VERSION,
    AccelCalibration,
    Frame,
    FrameParser,
    G,
    counts_to_mps2,
    crc16_ccitt_false,
    encode_frame,
    frame_size,
    frames_to_arrays,
    mps2_to_counts,
    parse_log,
    saturation,
    unwrap_counter,
)

SPEC_EXAMPLE = bytes.fromhex(
    "a5 5a 01 09 34 12 ef cd ab 89 ab 0a 00 08 00 08 55 05 00 08 00 08 55 05 00 08 00 08"
    "55 05 00 08 00 08 55 05 00 08 00 08 55 05 00 08 00 08 55 05 00 08 00 08 55 05 00 08"
    "00 08 55 05 00 08 00 08 fc 85"
)
MAX_FRAME = frame_size(32)


def reference_pose_counts() -> np.ndarray:
    counts = np.full((9, 3), 2048, dtype=np.uint16)
    counts[0, 0] = 2731  # torso x: +1 g
    counts[1:, 0] = 1365  # limbs x: -1 g
    return counts


def make_frames(n_frames, n=9, seq0=0, t0=0, seed=0):
    rng = np.random.default_rng(seed)
    return [Frame((seq0 + i) % 2**16, (t0 + 33_333 * i) % 2**32,
                  rng.integers(0, 4096, size=(n, 3))) for i in range(n_frames)]


def encode(frame: Frame) -> bytes:
    return encode_frame(frame.seq, frame.t_us, frame.counts)


# --- CRC, sizes, the spec's example ---------------------------------------------------------

def test_crc_check_value():
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc16_ccitt_false(b"") == 0xFFFF


def test_constants_and_frame_size():
    assert FRAME_SYNC == b"\xa5\x5a" and PROTOCOL_VERSION == 1
    assert frame_size(9) == 66 and frame_size(1) == 18 and frame_size(32) == 204


def test_spec_example_decodes():
    frames, parser = parse_log(SPEC_EXAMPLE)
    assert len(SPEC_EXAMPLE) == 66 and len(frames) == 1
    (frame,) = frames
    assert frame.seq == 0x1234 and frame.t_us == 0x89ABCDEF
    assert frame.counts.shape == (9, 3) and frame.counts.dtype == np.uint16
    assert frame.counts[0, 0] == 0x0AAB == 2731
    np.testing.assert_array_equal(frame.counts, reference_pose_counts())
    accel = counts_to_mps2(frame.counts, AccelCalibration.default())
    assert accel[0, 0] == pytest.approx(G, abs=0.01)
    np.testing.assert_allclose(accel[1:, 0], -G, atol=0.01)
    np.testing.assert_allclose(accel[:, 1:], 0.0)
    assert (parser.frames_ok, parser.bytes_dropped, parser.crc_failures) == (1, 0, 0)


def test_spec_example_encodes():
    assert encode_frame(0x1234, 0x89ABCDEF, reference_pose_counts()) == SPEC_EXAMPLE
    # seq and t_us are taken modulo 2**16 and 2**32
    assert encode_frame(0x1234 + 2**16, 0x89ABCDEF + 2**32, reference_pose_counts()) == SPEC_EXAMPLE


@pytest.mark.parametrize("counts", [
    np.zeros((9, 2), dtype=int), np.zeros((0, 3), dtype=int), np.zeros((33, 3), dtype=int),
    np.zeros(27, dtype=int), np.full((9, 3), 4096), np.full((9, 3), -1),
    np.full((9, 3), 2048.0),
])
def test_encode_rejects_bad_counts(counts):
    with pytest.raises(ValueError, match="Expected"):
        encode_frame(0, 0, counts)


def test_encode_rejects_non_integer_seq():
    with pytest.raises(ValueError, match="Expected"):
        encode_frame(1.5, 0, reference_pose_counts())


def test_frame_counts_are_readonly_and_frames_compare():
    a, b = Frame(1, 2, reference_pose_counts()), Frame(1, 2, reference_pose_counts())
    assert a == b and hash(a) == hash(b) and a != Frame(2, 2, reference_pose_counts())
    with pytest.raises(ValueError):
        a.counts[0, 0] = 1


# --- streaming parser -------------------------------------------------------------------------

def test_round_trip_encode_parse():
    frames = make_frames(20, seq0=65530, t0=2**32 - 100_000, seed=1)
    got, parser = parse_log(b"".join(map(encode, frames)))
    assert got == frames
    assert (parser.frames_ok, parser.lost_frames, parser.seq_anomalies) == (20, 0, 0)
    assert parser.bytes_dropped == 0 and parser.buffered == 0


def test_round_trip_other_sensor_counts():
    frames = make_frames(3, n=1) + make_frames(3, n=32, seq0=3)
    assert parse_log(b"".join(map(encode, frames)))[0] == frames


def test_byte_by_byte_feed():
    frames = make_frames(3, seed=2)
    stream = b"".join(map(encode, frames))
    parser, got = FrameParser(), []
    for i in range(len(stream)):
        out = parser.feed(stream[i:i + 1])
        assert len(out) == (1 if (i + 1) % 66 == 0 else 0)
        got += out
        assert parser.buffered < MAX_FRAME
    assert got == frames and parser.bytes_dropped == 0


def test_garbage_before_first_sync():
    garbage = bytes([0x00, 0xA5, 0xA5, 0x5A, 0x02, 0x09, 0xA5, 0x5A, 0x01, 0x00, 0xFF, 0xA5])
    frames = make_frames(2, seed=3)
    got, parser = parse_log(garbage + b"".join(map(encode, frames)))
    assert got == frames
    assert parser.bytes_dropped == len(garbage)


def test_sync_pair_inside_payload():
    # seq 0x5AA5 and t_us 0x09015AA5 put "a5 5a" (even "a5 5a 01 09") inside the frame,
    # and the count 0x05A after a t_us ending in 0xA5 does it across the field boundary.
    counts = reference_pose_counts()
    counts[0, 0] = 0x05A
    inner = [Frame(0x5AA5, 0x09015AA5, counts), Frame(0x5AA6, 0xA5000000, counts)]
    for frame in inner:
        assert FRAME_SYNC in encode(frame)[2:]
    frames = make_frames(1, seq0=0x5AA4) + inner + make_frames(1, seq0=0x5AA7)
    got, parser = parse_log(b"".join(map(encode, frames)))
    assert got == frames and parser.bytes_dropped == 0
    # corrupt the frame with the false header inside: the next intact frame still comes out
    stream = bytearray(b"".join(map(encode, frames)))
    stream[66 + 40] ^= 0x10
    got, parser = parse_log(bytes(stream))
    assert got == [frames[0], frames[2], frames[3]]
    assert parser.crc_failures >= 1 and parser.bytes_dropped == 66 and parser.lost_frames == 1


def test_frame_cut_short_then_intact_frames():
    frames = make_frames(4, seed=4)
    raw = [encode(f) for f in frames]
    got, parser = parse_log(raw[0] + raw[1][:30] + raw[2] + raw[3])
    assert got == [frames[0], frames[2], frames[3]]
    assert parser.bytes_dropped == 30 and parser.lost_frames == 1


def test_flipped_byte_drops_one_frame():
    frames = make_frames(3, seed=5)
    stream = bytearray(b"".join(map(encode, frames)))
    stream[66 + 20] ^= 0x01
    got, parser = parse_log(bytes(stream))
    assert got == [frames[0], frames[2]]
    assert parser.crc_failures == 1 and parser.bytes_dropped == 66 and parser.lost_frames == 1


def test_false_header_at_end_hides_last_frame_until_flush():
    # a corrupted n (9 -> 32) waits for 204 bytes; at end of stream flush() looks past it
    frames = make_frames(2, seed=6)
    stream = bytearray(b"".join(map(encode, frames)))
    stream[3] = 32
    parser = FrameParser()
    assert parser.feed(bytes(stream)) == []
    assert parser.flush() == [frames[1]]
    assert parser.bytes_dropped == 66 and parser.buffered == 0


def test_flush_counts_trailing_partial_frame():
    frames = make_frames(2, seed=7)
    parser = FrameParser()
    got = parser.feed(encode(frames[0]) + encode(frames[1])[:40])
    assert got == [frames[0]] and parser.buffered == 40
    assert parser.flush() == []
    assert parser.bytes_dropped == 40 and parser.buffered == 0


def test_seq_wrap_is_no_loss_and_gaps_are_counted():
    frames = make_frames(3, seq0=65534)  # 65534, 65535, 0
    assert [f.seq for f in frames] == [65534, 65535, 0]
    _, parser = parse_log(b"".join(map(encode, frames)))
    assert parser.lost_frames == 0 and parser.seq_anomalies == 0
    seqs = [10, 11, 14, 15, 15, 3, 4]  # gap of 2 lost, a repeat, a step backwards
    stream = b"".join(encode_frame(s, 0, reference_pose_counts()) for s in seqs)
    _, parser = parse_log(stream)
    assert parser.lost_frames == 2 and parser.seq_anomalies == 2 and parser.frames_ok == 7


def test_frames_to_arrays():
    frames = make_frames(5, seq0=65533, t0=7, seed=8)
    counts, t_us, seq = frames_to_arrays(frames)
    assert counts.shape == (5, 9, 3) and counts.dtype == np.uint16
    assert t_us.dtype == np.uint32 and seq.dtype == np.uint16
    np.testing.assert_array_equal(counts[2], frames[2].counts)
    assert seq.tolist() == [65533, 65534, 65535, 0, 1]
    assert frames_to_arrays([])[0].shape == (0, 0, 3)
    with pytest.raises(ValueError, match="Expected"):
        frames_to_arrays(make_frames(1, n=9) + make_frames(1, n=3))


def test_unwrap_counter():
    seq = np.array([65534, 65535, 0, 1, 3], dtype=np.uint16)
    assert unwrap_counter(seq, 2**16).tolist() == [65534, 65535, 65536, 65537, 65539]
    t_us = np.array([2**32 - 40_000, 2**32 - 6_667, 26_666, 59_999, 59_990], dtype=np.uint32)
    out = unwrap_counter(t_us, 2**32)
    assert out.dtype == np.int64
    assert out.tolist() == [2**32 - 40_000, 2**32 - 6_667, 2**32 + 26_666, 2**32 + 59_999,
                            2**32 + 59_990]
    assert unwrap_counter(np.array([], dtype=np.uint32), 2**32).shape == (0,)


# --- counts <-> acceleration ------------------------------------------------------------------

def test_counts_to_mps2_default():
    cal = AccelCalibration.default()
    assert cal.offset.shape == (9, 3) and cal.counts_per_g.dtype == np.float64
    assert DEFAULT_OFFSET == 2048.0 and DEFAULT_COUNTS_PER_G == 682.67 and G == 9.80665
    counts = np.full((4, 9, 3), 2048, dtype=np.uint16)
    counts[1] = 2731
    accel = counts_to_mps2(counts, cal)
    assert accel.shape == (4, 9, 3) and accel.dtype == np.float64
    np.testing.assert_array_equal(accel[0], 0.0)
    np.testing.assert_allclose(accel[1], 683 / 682.67 * G)
    assert accel[1, 0, 0] == pytest.approx(9.81, abs=0.01)


def test_custom_calibration_and_shape_check():
    offset = np.full((9, 3), 2000.0)
    cpg = np.full((9, 3), 500.0)
    cal = AccelCalibration(offset, cpg)
    assert counts_to_mps2(np.full((9, 3), 2500), cal)[0, 0] == pytest.approx(G)
    with pytest.raises(ValueError, match="Expected"):
        counts_to_mps2(np.full((8, 3), 2048), cal)
    with pytest.raises(ValueError, match="Expected"):
        AccelCalibration(offset, np.zeros((9, 3)))
    with pytest.raises(ValueError, match="Expected"):
        AccelCalibration(offset, cpg[:3])


def test_mps2_to_counts_inverts_and_clips():
    cal = AccelCalibration.default(2)
    counts = np.arange(6, dtype=np.uint16).reshape(2, 3) * 800 + 1
    back = mps2_to_counts(counts_to_mps2(counts, cal), cal)
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, counts)
    huge = mps2_to_counts(np.array([[100.0, -100.0, np.inf]] * 2), cal)
    assert huge.tolist() == [[4095, 0, 4095]] * 2
    all_counts = np.arange(4096).reshape(-1, 1, 1).repeat(3, axis=2)
    cal1 = AccelCalibration.default(1)
    np.testing.assert_array_equal(mps2_to_counts(counts_to_mps2(all_counts, cal1), cal1),
                                  all_counts)


def test_saturation():
    counts = np.array([[0, 1, 4094], [4095, 2048, 0]], dtype=np.uint16)
    sat = saturation(counts)
    assert sat.dtype == np.int8 and sat.shape == counts.shape
    assert sat.tolist() == [[-1, 0, 0], [1, 0, -1]]


# --- property tests ---------------------------------------------------------------------------

@st.composite
def frame_streams(draw):
    n_frames = draw(st.integers(1, 8))
    n = draw(st.one_of(st.just(9), st.integers(1, 32)))
    seq0 = draw(st.one_of(st.integers(0, 2**16 - 1), st.sampled_from([0x5AA5, 65533])))
    t0 = draw(st.one_of(st.integers(0, 2**32 - 1),
                        st.sampled_from([0x09015AA5, 0x5AA55AA5, 0xA5000000, 2**32 - 50_000])))
    return make_frames(n_frames, n, seq0, t0, seed=draw(st.integers(0, 2**32 - 1)))


# a sync, version 1 and a plausible n, then a few random bytes
FALSE_HEADER = st.tuples(st.integers(1, 32), st.binary(max_size=8)).map(
    lambda t: b"\xa5\x5a\x01" + bytes([t[0]]) + t[1])
CORRUPTION = st.tuples(
    st.sampled_from(["delete", "flip", "insert", "cut", "truncate"]),
    st.floats(0.0, 1.0),  # where
    st.integers(0, 255),  # how much / which bit / which frame
    st.one_of(st.binary(max_size=16), FALSE_HEADER),  # inserted bytes
)


def corrupt(frames, ops):
    """Apply ops to the encoded stream; return the bytes and the indices of touched frames."""
    data, owner = [], []  # owner: index of the frame each byte came from, -1 if inserted
    for i, frame in enumerate(frames):
        raw = encode(frame)
        data += raw
        owner += [i] * len(raw)
    touched = set()
    for kind, where, amount, extra in ops:
        pos = min(int(where * len(data)), len(data))
        if kind == "insert":
            if 0 < pos < len(data) and owner[pos - 1] == owner[pos] >= 0:
                touched.add(owner[pos])
            data[pos:pos] = extra
            owner[pos:pos] = [-1] * len(extra)
        elif kind == "flip":
            if pos < len(data):
                data[pos] ^= 1 << (amount % 8)
                touched.add(owner[pos])
        else:
            if kind == "delete":
                stop = pos + 1 + amount % 8
            elif kind == "truncate":
                stop = len(data)
            else:  # "cut": a frame cut short, the stream goes on
                mine = [j for j, o in enumerate(owner) if o == amount % len(frames)]
                if not mine:
                    continue
                pos, stop = mine[0] + int(where * (len(mine) - 1)), mine[-1] + 1
            touched.update(owner[pos:stop])
            del data[pos:stop], owner[pos:stop]
    touched.discard(-1)
    return bytes(data), touched


def check_invariants(parser: FrameParser, frames, n_in: int):
    assert parser.frames_ok == len(frames)
    emitted = sum(frame_size(f.counts.shape[0]) for f in frames)
    assert parser.bytes_dropped + emitted + parser.buffered == n_in


# Frames next to a cut or truncation count as untouched too: flush() rescans the tail. A
# corrupt candidate could in principle pass CRC-16 and the 12-bit range check (odds far
# below 2**-16 per candidate); 30 000 examples of this test ran clean.
@settings(max_examples=200, deadline=None)
@given(frames=frame_streams(), ops=st.lists(CORRUPTION, max_size=6),
       cuts=st.lists(st.integers(0, 400), max_size=6))
def test_parser_survives_corruption(frames, ops, cuts):
    stream, touched = corrupt(frames, ops)
    got, parser = parse_log(stream)
    check_invariants(parser, got, len(stream))
    assert parser.buffered == 0
    originals = [encode(f) for f in frames]
    # every emitted frame re-encodes to one of the originals (so its CRC was good), in order
    j, matched = 0, []
    for frame in got:
        raw = encode(frame)
        while j < len(originals) and originals[j] != raw:
            j += 1
        assert j < len(originals), "emitted a frame that was never sent"
        matched.append(j)
        j += 1
    # every untouched frame is recovered
    assert set(range(len(frames))) - touched <= set(matched)
    if matched:
        assert parser.lost_frames == matched[-1] - matched[0] + 1 - len(matched)
        assert parser.seq_anomalies == 0
    # feeding the same bytes in arbitrary pieces gives the same result
    chunked, total = FrameParser(), []
    bounds = sorted({min(c, len(stream)) for c in cuts} | {0, len(stream)})
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        total += chunked.feed(stream[a:b])
        assert chunked.buffered < MAX_FRAME
    total += chunked.flush()
    assert total == got
    assert vars(chunked) == vars(parser)


@settings(max_examples=200, deadline=None)
@given(chunks=st.lists(st.one_of(st.binary(max_size=80), FALSE_HEADER), max_size=8))
def test_parser_never_raises_on_garbage(chunks):
    parser, got = FrameParser(), []
    for chunk in chunks:
        got += parser.feed(chunk)
        assert parser.buffered < MAX_FRAME
    got += parser.flush()
    stream = b"".join(chunks)
    check_invariants(parser, got, len(stream))
    for frame in got:
        assert encode(frame) in stream
