"""Parameter descriptor table, validation, and the EEPROM image (shared C via cffi)."""

from __future__ import annotations

import binascii
import math
import struct

import numpy as np
import pytest

from tsactl.device import protocol as p
from tsactl.native._tsa_c import ffi, lib

BLOCKS = ["global", "channel", "adaptive", "bend"]


@pytest.mark.parametrize("block", BLOCKS)
def test_descriptor_table_covers_the_struct(block: str) -> None:
    ctype = ffi.typeof(p.param_struct(block))
    fields = p.param_fields(block)
    names = [f.name for f in fields]
    struct_fields = [n for n, _ in ctype.fields if not n.startswith("reserved")]
    assert names == struct_fields
    for f in fields:
        assert f.offset == ffi.offsetof(p.param_struct(block), f.name)
        assert f.min <= f.max


@pytest.mark.parametrize("block", BLOCKS)
def test_defaults_are_valid(block: str) -> None:
    check = p.validate_params(block, p.pack_params(block, {}))
    assert check.ok, (check.status_name, check.field_name)


def _nudge_out(f: p.ParamField) -> list[float | int]:
    if f.type == "f32":
        lo = float(np.nextafter(np.float32(f.min), np.float32(-np.inf)))
        hi = float(np.nextafter(np.float32(f.max), np.float32(np.inf)))
        return [lo, hi]
    bits = {"u8": (0, 255), "i8": (-128, 127), "u16": (0, 65535), "u32": (0, 2**32 - 1)}[f.type]
    return [v for v in (int(f.min) - 1, int(f.max) + 1) if bits[0] <= v <= bits[1]]


@pytest.mark.parametrize("block", BLOCKS)
def test_every_field_rejects_nan_inf_and_just_outside(block: str) -> None:
    for f in p.param_fields(block):
        bad_values: list[tuple[float | int, int]] = [(v, lib.TSA_ERR_RANGE) for v in _nudge_out(f)]
        if f.type == "f32":
            bad_values += [(math.nan, lib.TSA_ERR_NAN), (math.inf, lib.TSA_ERR_NAN), (-math.inf, lib.TSA_ERR_NAN)]
        assert bad_values, f.name
        for value, expected in bad_values:
            check = p.validate_params(block, p.pack_params(block, {f.name: value}))
            assert (check.status_name, check.field_name) == (p.status_name(expected), f.name), (f.name, value)


def test_cross_field_rules() -> None:
    c = p.validate_params("channel", p.pack_params("channel", {"limit_min_rev": 5.0, "limit_max_rev": 5.0}))
    assert (c.status_name, c.field_name) == ("TSA_ERR_PARAM", "limit_max_rev")
    c = p.validate_params("channel", p.pack_params("channel", {"tsa_direction": 0}))
    assert (c.status_name, c.field_name) == ("TSA_ERR_PARAM", "tsa_direction")
    c = p.validate_params("channel", p.pack_params("channel", {"stall_effort_v": 10.0, "max_effort_v": 5.0}))
    assert (c.status_name, c.field_name) == ("TSA_ERR_PARAM", "stall_effort_v")
    c = p.validate_params("channel", p.pack_params("channel", {})[:-1])
    assert c.status_name == "TSA_ERR_SIZE"


def test_every_cross_field_refusal_names_a_field_with_a_rule_text() -> None:
    """Each rule the validator applies (one violation per rule, in the order of the rule table of
    params.c) names the field whose text protocol.PARAM_RULES carries, and no rule is unused."""
    violations = [
        ("channel", {"limit_min_rev": 5.0, "limit_max_rev": 5.0}),
        ("channel", {"stall_effort_v": 10.0, "max_effort_v": 5.0}),
        ("channel", {"tsa_direction": 0}),
        ("channel", {"lease_action": 0, "lease_hold_ms": 0}),
        ("global", {"sps_v_at_0mm": 2.0, "sps_v_at_225mm": 2.05}),
        ("global", {"baud_code": 2, "tick_period_us": 1000, "telemetry_decimation": 1}),
        ("adaptive", {"hx711_pulses": 26}),
        ("bend", {"enabled": 1, "limit_deg": 0.0}),
    ]
    named = []
    for block, values in violations:
        c = p.validate_params(block, p.pack_params(block, values))
        assert c.status_name == "TSA_ERR_PARAM", (block, values)
        named.append(c.field_name)
    assert named == list(p.PARAM_RULES)
    assert p.PARAM_RULES["sps_v_at_225mm"] == "must differ from sps_v_at_0mm by at least 0.1 V"
    c = p.validate_params("global", p.pack_params("global", {"sps_v_at_0mm": 2.0, "sps_v_at_225mm": 2.11}))
    assert c.ok  # 0.1 V is the span the text names


def test_every_model_check_has_a_text() -> None:
    checks = {name: int(getattr(lib, name)) for name in dir(lib) if name.startswith("TSA_MODEL_CHECK_")}
    assert len(checks) == 6 and set(p.MODEL_CHECKS) == set(checks.values())
    assert all(p.MODEL_CHECKS.values())
    assert p.model_check_text(int(lib.TSA_FIELD_MODEL_STAGED))
    assert p.model_check_text(0xFD) is None


def test_telemetry_line_share_is_the_wire_arithmetic() -> None:
    """tsa_params_telemetry_line_percent against bits on the wire: (payload + frame overhead) bytes
    of 10 bits (8N1) per tick_period_us x decimation, over the baud rate."""
    frame_bits = (p.payload_size("telemetry") + p.FRAME_OVERHEAD) * 10
    for code, baud in p.BAUD_RATES.items():
        for tick_us in (1000, 1625, 4000, 8000, 32000):
            for decimation in (1, 2, 7, 10000):
                expected = 100.0 * frame_bits / (tick_us * decimation * 1e-6) / baud
                assert p.telemetry_line_percent(tick_us, decimation, code) == pytest.approx(expected, rel=1e-6)
        assert p.telemetry_line_percent(1000, 0, code) == 0.0  # off
    with pytest.raises(ValueError, match="baud_code=3"):
        p.telemetry_line_percent(1000, 1, 3)


def test_validator_refuses_telemetry_beyond_its_share_of_the_line() -> None:
    """A block whose telemetry would fill more than TSA_TELEMETRY_LINE_PERCENT of the line at its
    baud_code is refused naming telemetry_decimation: at 500 kbaud a 77-byte frame every 1,925 us
    is exactly 80 %, every 1,924 us just over."""
    assert p.param_fields("global")[int(lib.TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION)].name == "telemetry_decimation"

    def check(**values: int) -> tuple[str, str | None]:
        c = p.validate_params("global", p.pack_params("global", values))
        return c.status_name, c.field_name

    assert p.TELEMETRY_LINE_PERCENT == 80
    exact_us = (p.payload_size("telemetry") + p.FRAME_OVERHEAD) * 10 * 1_000_000 * 100 // (80 * 500_000)
    assert exact_us == 1925
    assert check(baud_code=1, tick_period_us=exact_us, telemetry_decimation=1) == ("TSA_OK", None)
    assert check(baud_code=1, tick_period_us=exact_us - 1, telemetry_decimation=1) == ("TSA_ERR_PARAM", "telemetry_decimation")
    assert check(baud_code=2, tick_period_us=1000, telemetry_decimation=1) == ("TSA_ERR_PARAM", "telemetry_decimation")
    assert check(baud_code=2, tick_period_us=1000, telemetry_decimation=4) == ("TSA_OK", None)  # 77 %
    assert check(baud_code=2, tick_period_us=1000, telemetry_decimation=0) == ("TSA_OK", None)  # off
    assert check(baud_code=0, tick_period_us=1000, telemetry_decimation=1) == ("TSA_OK", None)  # 77 %
    nak = {"cmd_type": p.msg_id("set_telemetry"), "error": int(lib.TSA_ERR_PARAM),
           "field": int(lib.TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION), "block": p.block_id("global")}
    text = p.nak_description(nak)
    assert "'telemetry_decimation'" in text and "at most 80 % of the device->host line" in text


def _image(seq: int, kp: float = 0.27) -> bytes:
    return p.build_param_image(
        p.ParamImage(seq, p.param_defaults("global"), [p.param_defaults("channel") | {"kp_v_per_rev": kp}] * 4)
    )


def test_image_crc_matches_reference_and_detects_corruption() -> None:
    img = _image(5)
    size = ffi.sizeof("tsa_param_image_t")
    assert len(img) == size
    (crc,) = struct.unpack_from("<H", img, size - 2)
    assert crc == binascii.crc_hqx(img[: size - 2], 0xFFFF)
    assert p.check_param_image(img) == lib.TSA_OK
    assert p.parse_param_image(img).channels[2]["kp_v_per_rev"] == pytest.approx(0.27)
    for pos in (0, 12, 40, size - 1):
        bad = bytearray(img)
        bad[pos] ^= 0x10
        assert p.check_param_image(bytes(bad)) in (lib.TSA_ERR_CRC, lib.TSA_ERR_FORMAT)


def _select(a: bytes, b: bytes) -> tuple[int, str]:
    ia = ffi.new("tsa_param_image_t *")
    ib = ffi.new("tsa_param_image_t *")
    ffi.memmove(ia, a, len(a))
    ffi.memmove(ib, b, len(b))
    which = ffi.new("int8_t *")
    src = ffi.new("uint8_t *")
    assert lib.tsa_param_image_select(ia, ib, which, src) == lib.TSA_OK
    return which[0], p.PARAM_SOURCES[src[0]]


def test_image_select_newest_valid_with_wrap() -> None:
    size = ffi.sizeof("tsa_param_image_t")
    erased = b"\xff" * size
    assert _select(_image(1), _image(2)) == (1, "slot_b")
    assert _select(_image(9), _image(8)) == (0, "slot_a")
    assert _select(_image(2**32 - 1), _image(0)) == (1, "slot_b")  # wrapped counter is newer
    broken = bytearray(_image(3))
    broken[30] ^= 1
    assert _select(_image(2), bytes(broken)) == (0, "slot_a")
    assert _select(erased, erased) == (-1, "defaults")
    assert _select(bytes(broken), erased) == (-1, "defaults_corrupt")


def test_line_share_counts_the_current_tail() -> None:
    """telemetry_current adds tsa_msg_telemetry_current_t (8 bytes) to every frame: the rule
    counts the wire bytes of the frame as sent. At 1 kHz and 1 Mbaud: 77 % without it (allowed at
    decimation 1), 85 % with it (refused naming telemetry_decimation), 42.5 % at decimation 2."""
    tail = ffi.sizeof("tsa_msg_telemetry_current_t")
    assert tail == 8 and p.telemetry_bytes(1) == p.payload_size("telemetry") + tail
    for current in (0, 1):
        frame_bits = (p.telemetry_bytes(current) + p.FRAME_OVERHEAD) * 10
        for code, baud in p.BAUD_RATES.items():
            for tick_us, decimation in ((1000, 1), (1000, 2), (1625, 3), (8000, 1)):
                expected = 100.0 * frame_bits / (tick_us * decimation * 1e-6) / baud
                assert p.telemetry_line_percent(tick_us, decimation, code, current) == pytest.approx(expected, rel=1e-6)

    def check(**values: int) -> tuple[str, str | None]:
        c = p.validate_params("global", p.pack_params("global", values))
        return c.status_name, c.field_name

    assert p.telemetry_line_percent(1000, 1, 0, 1) == pytest.approx(85.0)
    assert check(baud_code=0, tick_period_us=1000, telemetry_decimation=1) == ("TSA_OK", None)
    assert check(baud_code=0, tick_period_us=1000, telemetry_decimation=1, telemetry_current=1) == \
        ("TSA_ERR_PARAM", "telemetry_decimation")
    assert check(baud_code=0, tick_period_us=1000, telemetry_decimation=2, telemetry_current=1) == ("TSA_OK", None)
    # exactly 80 % with the tail at 500 kbaud: 85 bytes every 2,125 us
    exact_us = (p.telemetry_bytes(1) + p.FRAME_OVERHEAD) * 10 * 1_000_000 * 100 // (80 * 500_000)
    assert exact_us == 2125
    assert check(baud_code=1, tick_period_us=exact_us, telemetry_decimation=1, telemetry_current=1) == ("TSA_OK", None)
    assert check(baud_code=1, tick_period_us=exact_us - 1, telemetry_decimation=1, telemetry_current=1) == \
        ("TSA_ERR_PARAM", "telemetry_decimation")
    assert "telemetry_current" in p.PARAM_RULES["telemetry_decimation"]


def test_cs_gain_range_and_default_from_the_rig() -> None:
    f = {x.name: x for x in p.param_fields("global")}["g2_cs_uv_per_a"]
    assert (f.min, f.max, f.unit) == (5000, 65000, "uV/A")
    assert p.param_defaults("global")["g2_cs_uv_per_a"] == int(lib.TSA_RIG_G2_CS_UV_PER_A) == 20000
    for bad, status in ((4999, "TSA_ERR_RANGE"), (65001, "TSA_ERR_RANGE")):
        c = p.validate_params("global", p.pack_params("global", {"g2_cs_uv_per_a": bad}))
        assert (c.status_name, c.field_name) == (status, "g2_cs_uv_per_a")
    assert p.validate_params("global", p.pack_params("global", {"g2_cs_uv_per_a": 40000})).ok
