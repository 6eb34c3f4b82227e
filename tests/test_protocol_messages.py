"""Message layouts: learnt from tsa/messages.h, checked against the header text and struct packing."""

from __future__ import annotations

import math
import random
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from tsactl.device import protocol as p
from tsactl.device import telemetry
from tsactl.native._tsa_c import ffi

HEADER = Path(__file__).resolve().parent.parent / "shared" / "include" / "tsa" / "messages.h"


def test_every_payload_struct_has_a_message_and_the_table_gives_its_size() -> None:
    text = HEADER.read_text()
    tails = {t.removeprefix("tsa_msg_").removesuffix("_t") for t in p.OPTIONAL_TAILS.values()}
    structs = set(re.findall(r"\btsa_msg_([a-z0-9_]+)_t;", text)) - {"desc"} - tails
    assert structs, "no payload structs found in messages.h"
    assert structs <= set(p.MESSAGES), "a payload struct has no row in TSA_MESSAGES"
    for name, m in p.MESSAGES.items():
        # the table's PAYLOAD / EMPTY column agrees with the struct the host finds by name
        assert m.payload_size == p.payload_size(name), name
        assert m.payload_size <= p.MAX_PAYLOAD, name
    # Commands below 0x80, IDs 1, 2, 3... in table order; device messages from 0x80.
    commands = [m for m in p.MESSAGES.values() if m.to_device]
    assert [m.id for m in commands] == list(range(1, len(commands) + 1))
    assert all(m.id >= 0x80 for m in p.MESSAGES.values() if not m.to_device)
    for name in ("ack", "nak", "telemetry", "boot", "status"):
        assert p.msg_id(name) >= 0x80


def test_every_command_has_a_reply_rule_and_a_kind() -> None:
    """Each command is answered by its reply (or a NAK), which the host maps back to it; queries
    are the commands that only read (a repeated SEQ runs them again) and answer with data."""
    from tsactl.device.board import _REPLY_TO

    for name, m in p.MESSAGES.items():
        if not m.to_device:
            assert m.kind in ("reply", "event") and m.reply is None, name
            continue
        assert m.kind in ("session", "query", "effect"), name
        assert m.reply is not None and not p.MESSAGES[m.reply].to_device, name
        assert p.MESSAGES[m.reply].kind == "reply", name
        if m.reply == "ack":
            assert m.kind == "effect", name  # a command with an effect answers with an ACK, cached
        else:
            assert _REPLY_TO[p.msg_id(m.reply)] == m.id, name
    assert {n for n, m in p.MESSAGES.items() if m.is_query} == {"get_status", "get_params", "get_diag", "get_models", "get_adaptive", "get_bend_loop"}
    assert p.MESSAGES["ping"].kind == "session" and p.MESSAGES["ping"].reply == "hello"


def test_telemetry_layout_matches_documented_struct_format() -> None:
    # docs/protocol.md (protocol 4): u32 tick, i32 setpoint_counts[4], i32 measured_counts[4],
    # i16 effort_mv[4], u8 faults[4], then the compact sensor/model fields: i16, u16, 2 x i16;
    # (protocol 8) the IMU's five angles i16, its report age u8, and the four drive states in
    # one byte, 2 bits per channel, channel 1 lowest.
    # Counts beyond 16 bits (25 rev x 2,500 counts) and negative ones must survive.
    values = dict(
        tick=123456,
        setpoint_counts=[62_500, -5_625, 7_500, 312],
        measured_counts=[70_000, -5_000, 6_250, 0],
        effort_mv=[1200, -3400, 0, 12000],
        faults=[0, 1, 8, 0x20],
        sensor_adc0_centi=4550,
        length_centi_mm=12025,
        hyst_desired_centi=3000,
        hyst_predicted_centi=-2950,
        imu_roll_centideg=-1390,
        imu_pitch_centideg=250,
        imu_yaw_centideg=-18000,
        fsr_codes=[0x01, 0x28, 0xF0, 0x3F],
        imu_age_ms=9,
        drive=[0, 1, 2, 3],
    )
    ref = struct.pack(
        "<I4i4i4h4BhHhh3h4BBB",
        values["tick"],
        *values["setpoint_counts"],
        *values["measured_counts"],
        *values["effort_mv"],
        *values["faults"],
        4550, 12025, 3000, -2950,
        -1390, 250, -18000, 0x01, 0x28, 0xF0, 0x3F, 9,
        0b11_10_01_00,  # drive: channel 4 coasting (3), 3 braked (2), 2 holding (1), 1 running (0)
    )
    assert len(ref) == 68 == p.payload_size("telemetry")
    rec = np.frombuffer(telemetry.full_payload(ref) * 2, dtype=telemetry.TELEMETRY_DTYPE)
    assert telemetry.drive_states(rec).tolist() == [values["drive"]] * 2
    assert p.pack("telemetry", **values) == ref
    assert p.unpack("telemetry", ref) == values | {"current_ma": [-32768] * 4}  # no current tail
    assert rec["current_ma"].tolist() == [[-32768] * 4] * 2
    # the current tail (telemetry_current): four int16 mA right after the 68 bytes
    tail = struct.pack("<4h", -32768, 1234, -250, 7)
    with_tail = p.pack("telemetry", **values, current_ma=[-32768, 1234, -250, 7])
    assert with_tail == ref + tail and len(with_tail) == p.telemetry_bytes(1) == 76
    assert p.unpack("telemetry", with_tail)["current_ma"] == [-32768, 1234, -250, 7]
    assert np.frombuffer(telemetry.full_payload(with_tail), dtype=telemetry.TELEMETRY_DTYPE)["current_ma"].tolist() == \
        [[-32768, 1234, -250, 7]]
    assert telemetry.full_payload(ref[:-1]) is None
    # fsr_codes: 10 bits each, little-endian: 0x3FF02801 -> FSR1 1, FSR2 10, FSR3 1023, bit 31 clear
    codes, valid = telemetry.fsr_codes(rec["fsr_codes"])
    assert codes.tolist() == [[1, 10, 1023]] * 2 and valid.tolist() == [True, True]


def test_telemetry_turns_are_counts_over_counts_per_rev() -> None:
    """The host's bulk decoding (TelemetryBuffer) and the single-frame one agree with counts /
    counts_per_rev computed here, per channel, with each frame's own counts_per_rev."""
    from tsactl.device import telemetry
    from tsactl.device.board import TelemetryBuffer
    from tsactl.device.link import Telemetry

    cpr_a, cpr_b = (2500.0, 2500.0, 1000.0, 4096.0), (2500.0, 500.0, 1000.0, 4096.0)
    frames = [dict(tick=10 + k, setpoint_counts=[62_500 + k, -7, 1000 * k, 3],
                   measured_counts=[70_001, -5_000 - k, 0, 4096 * k], effort_mv=[1, -2, 3, -4], faults=[0, 2, 0, 0])
              for k in range(3)]
    buf = TelemetryBuffer()
    buf.counts_per_rev = cpr_a
    buf.add(Telemetry(1, p.pack("telemetry", **frames[0])))
    buf.add(Telemetry(2, p.pack("telemetry", **frames[1])))
    buf.counts_per_rev = cpr_b  # channel 2's block changed: later frames use the new value
    buf.add(Telemetry(3, p.pack("telemetry", **frames[2])))
    out = buf.take()
    cprs = [cpr_a, cpr_a, cpr_b]
    for k, f in enumerate(frames):
        for c in range(4):
            assert out["setpoint_rev"][k, c] == f["setpoint_counts"][c] / cprs[k][c]
            assert out["measured_rev"][k, c] == f["measured_counts"][c] / cprs[k][c]
            assert out["effort_V"][k, c] == f["effort_mv"][c] / 1000.0
        single = telemetry.frame_in_units(p.unpack("telemetry", p.pack("telemetry", **f)), cprs[k])
        assert single["setpoint_turns"] == [f["setpoint_counts"][c] / cprs[k][c] for c in range(4)]
        assert single["measured_turns"] == [f["measured_counts"][c] / cprs[k][c] for c in range(4)]
    assert out["tick"].tolist() == [10, 11, 12] and out["seq"].tolist() == [1, 2, 3]
    with pytest.raises(ValueError, match="counts_per_rev"):
        telemetry.frame_in_units(p.unpack("telemetry", p.pack("telemetry", **frames[0])), [2500.0, 0.0, 1.0, 1.0])


def test_stream_setpoints_layout() -> None:
    rows = [[float(r * 4 + c) for c in range(p.NUM_CHANNELS)] for r in range(p.STREAM_MAX_TICKS)]
    payload = p.pack("stream_setpoints", rows=3, mask=0x5, value=rows)
    ref = struct.pack("<BB2x", 3, 5) + struct.pack(f"<{p.STREAM_MAX_TICKS * p.NUM_CHANNELS}f", *sum(rows, []))
    assert payload == ref


def test_stream_bend_layout() -> None:
    """STREAM_BEND (docs/protocol.md): u8 rows, u8 mask, u16 first_row, then 10 rows of f32 beta_d,
    f32 alpha_d; rows given as pairs or as dicts pack alike."""
    most = int(p.lib.TSA_STREAM_BEND_MAX_ROWS)
    pairs = [[0.01 * r, -0.5 * r] for r in range(3)]
    payload = p.pack("stream_bend", rows=3, mask=0x7, first_row=0xABCD, row=pairs)
    flat = [v for pair in pairs for v in pair] + [0.0] * (2 * (most - 3))
    ref = struct.pack("<BBH", 3, 7, 0xABCD) + struct.pack(f"<{2 * most}f", *flat)
    assert most == 10 and payload == ref and len(ref) <= p.MAX_PAYLOAD
    as_dicts = [{"beta_rad": b, "alpha_rad": a} for b, a in pairs]
    assert p.pack("stream_bend", rows=3, mask=0x7, first_row=0xABCD, row=as_dicts) == ref


def _random_value(ctype, rng: random.Random):
    if ctype.kind == "array":
        return [_random_value(ctype.item, rng) for _ in range(ctype.length)]
    if ctype.kind == "struct":  # a row of a payload's array (STREAM_BEND's rows)
        return {f: _random_value(t.type, rng) for f, t in ctype.fields}
    if ctype.kind == "primitive":
        if ctype.cname == "float":
            return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e4, 1e4)))[0]
        size = ffi.sizeof(ctype)
        signed = ctype.cname.startswith("int")
        lo, hi = (-(1 << (8 * size - 1)), (1 << (8 * size - 1)) - 1) if signed else (0, (1 << (8 * size)) - 1)
        return rng.randint(lo, hi)
    raise AssertionError(f"unexpected field type {ctype}")


@pytest.mark.parametrize("name", sorted(p.MSG_IDS))
def test_pack_unpack_round_trip(name: str) -> None:
    sname = p.struct_name(name)
    if sname is None:
        assert p.pack(name) == b"" and p.unpack(name, b"") == {}
        return
    rng = random.Random(name)
    values = {f: _random_value(t.type, rng) for f, t in ffi.typeof(sname).fields}
    # packed bytes of four 2-bit states (telemetry drive, status drive and mode): the host gives lists
    for packed in p._PACKED_DRIVE.get(sname, ()):
        values[packed] = [rng.randrange(4) for _ in range(p.NUM_CHANNELS)]
    payload = p.pack(name, **values)
    assert len(payload) == ffi.sizeof(sname)
    back = p.unpack(name, payload)
    if sname in p.OPTIONAL_TAILS:  # the tail's fields, absent from the payload: NONE
        values |= {f: [-32768] * t.type.length for f, t in ffi.typeof(p.OPTIONAL_TAILS[sname]).fields}
    assert back == values
    frame = p.FrameDecoder().feed(p.encode_frame(9, name, payload))
    assert len(frame) == 1 and frame[0].name == name and frame[0].fields() == values


def test_clear_errors() -> None:
    with pytest.raises(p.ProtocolError, match="no field"):
        p.pack("set_telemetry", decimation=1, bogus=2)
    with pytest.raises(p.ProtocolError, match="needs 2"):
        p.unpack("set_telemetry", b"\x01")
    with pytest.raises(p.ProtocolError, match="unknown message"):
        p.msg_id("nope")
    with pytest.raises(p.ProtocolError, match="empty payload"):
        p.pack("ping", x=1)
    assert math.isnan(p.unpack("set_setpoint", p.pack("set_setpoint", value=[math.nan, 0, 0, 0]))["value"][0])
