"""Frame codec (shared C through cffi) against independent Python references."""

from __future__ import annotations

import binascii
import random
import zlib

import pytest

from tsactl.device import protocol as p
from tsactl.native._tsa_c import ffi, lib


def ref_crc(data: bytes) -> int:
    # binascii.crc_hqx is CRC-CCITT (poly 0x1021, MSB first); with init 0xFFFF it is CCITT-FALSE.
    return binascii.crc_hqx(data, 0xFFFF)


def ref_frame(seq: int, type_id: int, payload: bytes) -> bytes:
    body = bytes([len(payload), seq, type_id]) + payload
    return bytes([0xA5, 0x5A]) + body + zlib.crc32(body).to_bytes(4, "little")


def test_crc32_check_value_chaining_and_random_buffers() -> None:
    assert lib.tsa_crc32(0, b"123456789", 9) == 0xCBF43926
    assert lib.tsa_crc32(0x1234, ffi.NULL, 0) == 0x1234
    rng = random.Random(6)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))
        assert lib.tsa_crc32(0, data, len(data)) == zlib.crc32(data)
        k = rng.randrange(0, len(data) + 1)
        assert lib.tsa_crc32(lib.tsa_crc32(0, data[:k], k), data[k:], len(data) - k) == zlib.crc32(data)


def test_crc16_check_value_and_random_buffers() -> None:  # the EEPROM parameter image's check
    assert lib.tsa_crc16(0xFFFF, b"123456789", 9) == 0x29B1
    rng = random.Random(1)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 120)))
        assert lib.tsa_crc16(0xFFFF, data, len(data)) == ref_crc(data)


def test_encode_matches_reference_layout() -> None:
    rng = random.Random(2)
    for n in (0, 1, 17, p.MAX_PAYLOAD):
        payload = bytes(rng.randrange(256) for _ in range(n))
        assert p.encode_frame(200, 0x42, payload) == ref_frame(200, 0x42, payload)


def test_damaged_frames_through_one_percent_faults_are_never_accepted() -> None:
    # The link tests' traffic (29-byte setpoints, every 100th a 93-byte stream frame) through the
    # fault channel at 1 % each of drop, flip, duplicate and delay: about half the frames arrive
    # damaged. A CRC-16 would let one damaged frame in ~65,000 through as valid, a command never
    # sent (10 in 1,000,000 sends here; 400,000 would pass with it 2 % of the time).
    from tsactl.device.transport import FaultChannel, FaultRates

    channel = FaultChannel(FaultRates.uniform(0.01, delay_s=0.002), random.Random(11))
    dec = p.FrameDecoder()
    sent: set[bytes] = set()
    accepted = foreign = 0
    t = 0.0
    for i in range(400_000):
        value = (i % 10_000) / 10_000
        if i % 100 == 99:
            frame = p.encode_frame(i & 0xFF, "stream_setpoints", p.pack(
                "stream_setpoints", rows=1, mask=2, first_row=i & 0xFFFF, value=[[0.0, value, 0, 0]] + [[0.0] * 4] * 4))
        else:
            frame = p.encode_frame(i & 0xFF, "set_setpoint", p.pack("set_setpoint", value=[value, 0, 0, 0], mask=1))
        sent.add(frame)
        channel.inject(frame, t)
        t += 0.004
        for f in dec.feed(channel.take_due(t, 1 << 30)):
            accepted += 1
            foreign += p.encode_frame(f.seq, f.type, f.payload) not in sent
    stats = dec.stats
    assert foreign == 0, (foreign, stats)
    assert 150_000 < accepted < 250_000 and stats["crc_errors"] > 100_000, (accepted, stats)


def test_encode_rejects_oversize_and_bad_seq() -> None:
    with pytest.raises(p.ProtocolError, match="exceeds the maximum"):
        p.encode_frame(1, 1, bytes(p.MAX_PAYLOAD + 1))
    with pytest.raises(p.ProtocolError, match="sequence number"):
        p.encode_frame(256, 1, b"")
    out = ffi.new("uint8_t[]", 11)
    n = ffi.new("size_t *")
    assert lib.tsa_frame_encode(0, 1, b"abc", 3, out, 11, n) == lib.TSA_ERR_SIZE


def _random_frames(rng: random.Random, count: int) -> list[tuple[int, int, bytes]]:
    return [
        (rng.randrange(256), rng.randrange(256), bytes(rng.randrange(256) for _ in range(rng.randrange(0, p.MAX_PAYLOAD + 1))))
        for _ in range(count)
    ]


def test_decoder_recovers_every_frame_between_garbage() -> None:
    rng = random.Random(3)
    frames = _random_frames(rng, 300)
    stream = bytearray()
    for seq, t, payload in frames:
        # Garbage, sometimes with sync bytes and big fake lengths in it.
        garbage = bytes(rng.choice([0xA5, 0x5A, rng.randrange(256)]) for _ in range(rng.randrange(0, 12)))
        stream += garbage + ref_frame(seq, t, payload)
    dec = p.FrameDecoder()
    got = []
    # Feed in random chunk sizes: the decoder is byte-at-a-time, chunking must not matter.
    i = 0
    while i < len(stream):
        k = rng.randrange(1, 64)
        got += dec.feed(bytes(stream[i : i + k]))
        i += k
    got += dec.timeout()
    assert [(f.seq, f.type, f.payload) for f in got] == frames
    assert dec.stats["frames_ok"] == len(frames)


def test_truncated_frame_then_valid_frame() -> None:
    good = ref_frame(7, 0x01, b"hello")
    cut = ref_frame(6, 0x02, bytes(range(60)))[:20]
    dec = p.FrameDecoder()
    got = dec.feed(cut + good)
    got += dec.feed(b"")  # nothing new
    # The truncated frame claimed 60 payload bytes and swallowed `good`; only a timeout or more
    # bytes complete its claimed length. Either way `good` must come out.
    if not got:
        got = dec.timeout()
    assert [(f.seq, f.type, f.payload) for f in got] == [(7, 1, b"hello")]
    assert dec.stats["truncated"] + dec.stats["crc_errors"] == 1


def test_truncated_frame_followed_by_stream_resyncs_without_timeout() -> None:
    frames = [ref_frame(i, 0x10, bytes([i]) * 30) for i in range(10)]
    cut = ref_frame(99, 0x02, bytes(range(90)))[:10]
    dec = p.FrameDecoder()
    got = dec.feed(cut + b"".join(frames))
    assert [f.seq for f in got] == list(range(10))
    assert dec.stats["crc_errors"] == 1


def test_counters_for_crc_and_length_errors() -> None:
    good = ref_frame(1, 2, b"abc")
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    too_long = bytes([0xA5, 0x5A, p.MAX_PAYLOAD + 1, 0, 0])
    dec = p.FrameDecoder()
    got = dec.feed(bytes(bad_crc) + too_long + good)
    assert [(f.seq, f.type, f.payload) for f in got] == [(1, 2, b"abc")]
    s = dec.stats
    assert s["crc_errors"] == 1 and s["length_errors"] == 1 and s["frames_ok"] == 1


def test_decoder_never_holds_more_than_a_frame() -> None:
    rng = random.Random(4)
    dec = p.FrameDecoder()
    for _ in range(20000):
        dec.feed(bytes([rng.choice([0xA5, 0x5A, rng.randrange(256)])]))
        assert dec.pending <= p.MAX_PAYLOAD + p.FRAME_OVERHEAD


def test_bulk_feed_equals_byte_by_byte_push() -> None:
    rng = random.Random(5)
    stream = bytearray()
    for seq, t, payload in _random_frames(rng, 200):
        frame = bytearray(ref_frame(seq, t, payload))
        if rng.random() < 0.2:
            frame[rng.randrange(len(frame))] ^= 0x10  # some corrupt frames
        if rng.random() < 0.1:
            frame = frame[: rng.randrange(1, len(frame))]  # some truncated ones
        stream += bytes(rng.randrange(256) for _ in range(rng.randrange(0, 5))) + frame
    # Byte by byte through tsa_frame_decoder_push.
    dec = ffi.new("tsa_frame_decoder_t *")
    out = ffi.new("tsa_frame_t *")
    ready = ffi.new("int *")
    lib.tsa_frame_decoder_init(dec)
    by_push = []
    for b in stream:
        lib.tsa_frame_decoder_push(dec, b, out, ready)
        while ready[0]:
            by_push.append((out.seq, out.type, bytes(ffi.buffer(out.payload, out.len))))
            lib.tsa_frame_decoder_poll(dec, out, ready)
    # In bulk (FrameDecoder.feed uses tsa_frame_decoder_feed), random chunk sizes.
    bulk = p.FrameDecoder()
    got = []
    i = 0
    while i < len(stream):
        k = rng.randrange(1, 300)
        got += [(f.seq, f.type, f.payload) for f in bulk.feed(bytes(stream[i : i + k]))]
        i += k
    assert got == by_push and len(got) > 100
    assert bulk.stats == p.cdata_to_dict(dec.stats)


def ref_decode(stream: bytes) -> tuple[list[tuple[int, int, bytes]], dict[str, int], int]:
    """The decoding rules of docs/protocol.md on a whole stream: frames, counters, bytes left held.
    Hunt for 0xA5 0x5A; LEN > 96 is a length error; a complete frame with a wrong CRC-32 a CRC
    error; after an error the search restarts at the next 0xA5 after the failed frame's first
    byte (the bytes between are skipped; the first byte is the failed frame's)."""
    frames: list[tuple[int, int, bytes]] = []
    stats = {"frames_ok": 0, "crc_errors": 0, "length_errors": 0, "truncated": 0, "bytes_skipped": 0}
    n, i = len(stream), 0

    def next_sync(after: int) -> int:
        j = stream.find(b"\xa5", after + 1)
        return n if j < 0 else j

    while i < n:
        if stream[i] != 0xA5 or (i + 1 < n and stream[i + 1] != 0x5A):
            stats["bytes_skipped"] += 1
            i += 1
            continue
        if i + 2 >= n:
            break
        length = stream[i + 2]
        if length > p.MAX_PAYLOAD:
            stats["length_errors"] += 1
        elif i + length + 9 > n:
            break
        else:
            body = stream[i + 2 : i + 5 + length]
            if zlib.crc32(body).to_bytes(4, "little") == stream[i + 5 + length : i + 9 + length]:
                frames.append((body[1], body[2], bytes(body[3:])))
                stats["frames_ok"] += 1
                i += length + 9
                continue
            stats["crc_errors"] += 1
        j = next_sync(i)
        stats["bytes_skipped"] += j - i - 1
        i = j
    return frames, stats, n - i


def _noise(rng: random.Random, kind: str, size: int) -> bytes:
    if kind == "random":
        return bytes(rng.randrange(256) for _ in range(size))
    if kind == "zeros":
        return bytes(size)
    if kind == "sync0":
        return b"\xa5" * size
    if kind == "sync01":
        return (b"\xa5\x5a" * size)[:size]
    if kind == "headers":  # SYNC0 SYNC1 and a LEN that fits, every 3 bytes: each one a frame to check
        return (b"\xa5\x5a" + bytes([rng.randrange(p.MAX_PAYLOAD + 1)])) * (size // 3)
    # nested: headers whose LENs fall by 3, so that all of them end together
    return b"".join(b"\xa5\x5a" + bytes([p.MAX_PAYLOAD - 3 * j]) for j in range(32)) * (size // 96 + 1)


@pytest.mark.parametrize("kind", ["random", "zeros", "sync0", "sync01", "headers", "nested"])
def test_decoder_follows_the_reference_through_noise_floods(kind: str) -> None:
    # Floods of each kind (the decoder's shortcuts while hunting, and the jump to a frame's last
    # byte) between valid frames, fed in random chunk sizes, against the reference decoder.
    rng = random.Random(hash(kind) & 0xFFFF)
    stream = bytearray()
    sent = []
    for seq, t, payload in _random_frames(rng, 60):
        stream += _noise(rng, kind, rng.randrange(0, 400))
        if rng.random() < 0.3:
            stream += bytes([0xA5, 0x5A, rng.randrange(256)])  # a header cut short
        stream += ref_frame(seq, t, payload)
        sent.append((seq, t, payload))
    stream += _noise(rng, kind, 300)
    want, want_stats, held = ref_decode(bytes(stream))
    dec = p.FrameDecoder()
    got = []
    i = 0
    while i < len(stream):
        k = rng.randrange(1, 200)
        got += [(f.seq, f.type, f.payload) for f in dec.feed(bytes(stream[i : i + k]))]
        i += k
    assert got == want
    assert dec.stats == want_stats and dec.pending == held
    assert set(sent) <= set(got) or kind in ("headers", "nested")  # a fake header may swallow a frame
    assert len(got) >= 0.8 * len(sent)


def _held_decode(stream: bytes, rng: random.Random) -> tuple[list[tuple[int, int, bytes]], object]:
    """The firmware's pattern (firmware/src/hostlink.cpp service_one): held bytes first, else feed a
    chunk; a complete frame is read in place at the start of the decoder's buffer, then released."""
    dec = ffi.new("tsa_frame_decoder_t *")
    ready = ffi.new("int *")
    used = ffi.new("size_t *")
    lib.tsa_frame_decoder_init(dec)
    frames = []
    i = 0
    while True:
        if dec.scan < dec.n:
            assert lib.tsa_frame_decoder_poll_held(dec, ready) == lib.TSA_OK
        else:
            if i >= len(stream):
                break
            chunk = bytes(stream[i : i + rng.randrange(1, 200)])
            assert lib.tsa_frame_decoder_feed_held(dec, chunk, len(chunk), used, ready) == lib.TSA_OK
            i += used[0]
        if ready[0]:
            raw = bytes(ffi.buffer(dec.buf, 9 + dec.buf[2]))
            assert dec.held == 1 and lib.tsa_frame_decoder_needed(dec) == 0
            assert zlib.crc32(raw[2:-4]).to_bytes(4, "little") == raw[-4:]  # the CRC stays behind it
            frames.append((raw[3], raw[4], raw[5:-4]))
            before = lib.tsa_frame_decoder_pending(dec)
            assert lib.tsa_frame_decoder_release(dec) == lib.TSA_OK
            assert dec.held == 0 and lib.tsa_frame_decoder_pending(dec) == before  # only the frame goes
    return frames, dec


@pytest.mark.parametrize("kind", ["random", "sync0", "headers", "nested"])
def test_in_place_decoding_follows_the_reference(kind: str) -> None:
    # The same floods as above through feed_held / poll_held / release: the same frames, counters
    # and held bytes as the reference decoder (and so as the copying decoder).
    rng = random.Random(hash(kind) & 0xFFF)
    stream = bytearray()
    for seq, t, payload in _random_frames(rng, 60):
        stream += _noise(rng, kind, rng.randrange(0, 300))
        frame = bytearray(ref_frame(seq, t, payload))
        if rng.random() < 0.2:
            frame[rng.randrange(len(frame))] ^= 0x10  # a corrupt frame: resynchronise inside it
        stream += frame
    want, want_stats, held = ref_decode(bytes(stream))
    got, dec = _held_decode(bytes(stream), rng)
    assert got == want and len(got) > 20
    assert p.cdata_to_dict(dec.stats) == want_stats and lib.tsa_frame_decoder_pending(dec) == held


def test_a_held_frame_is_dropped_by_the_next_call() -> None:
    # Without release, the next feed (or timeout) drops the held frame first: nothing of it is
    # parsed again, and the bytes after it decode as usual.
    a, b = ref_frame(1, 2, b"abc"), ref_frame(3, 4, b"")
    dec = ffi.new("tsa_frame_decoder_t *")
    ready = ffi.new("int *")
    used = ffi.new("size_t *")
    lib.tsa_frame_decoder_init(dec)
    lib.tsa_frame_decoder_feed_held(dec, a + b, len(a + b), used, ready)
    assert ready[0] == 1 and used[0] == len(a) and dec.buf[3] == 1
    lib.tsa_frame_decoder_feed_held(dec, b, len(b), used, ready)
    assert ready[0] == 1 and dec.buf[3] == 3 and dec.n == len(b)
    assert lib.tsa_frame_decoder_timeout(dec) == lib.TSA_OK
    assert dec.n == 0 and dec.held == 0 and dec.stats.frames_ok == 2 and dec.stats.truncated == 0
    assert lib.tsa_frame_decoder_feed_held(ffi.NULL, b, 1, used, ready) == lib.TSA_ERR_NULL
    assert lib.tsa_frame_decoder_release(ffi.NULL) == lib.TSA_ERR_NULL
