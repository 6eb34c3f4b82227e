"""docs/protocol.md documents every message, field and parameter that the headers declare."""

from __future__ import annotations

from pathlib import Path

from tsactl.device import protocol as p
from tsactl.native._tsa_c import ffi

DOC = (Path(__file__).resolve().parent.parent / "docs" / "protocol.md").read_text()


def test_every_message_and_field_is_documented() -> None:
    for name, mid in p.MSG_IDS.items():
        assert f"0x{mid:02X} {name.upper()}" in DOC, name
        s = p.struct_name(name)
        if s is not None:
            assert f"`{s}`, {ffi.sizeof(s)} bytes" in DOC, s
            for field, t in ffi.typeof(s).fields:
                assert f"| {t.offset} | `{field}` |" in DOC, (s, field)


def test_every_parameter_field_and_range_is_documented() -> None:
    for block in ("global", "channel", "adaptive", "bend"):
        for f in p.param_fields(block):
            assert f"| {f.index} | `{f.name}` | {f.type} | {f.min:g} | {f.max:g} |" in DOC, f.name


def test_fault_bits_and_frame_constants_documented() -> None:
    for name, bit in p.FAULT_BITS.items():
        if name != "stopping":
            assert f"| 0x{bit:02X} | `{name.upper()}` |" in DOC, name
    assert f"0..{p.MAX_PAYLOAD}" in DOC and f"= **{p.LINK_WINDOW}**" in DOC
