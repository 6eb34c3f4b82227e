"""Fault bits and drive states are declared once, in tsa/messages.h (TSA_FAULTS, TSA_DRIVE_STATES),
and the host decodes them by name from that table (tsactl.protocol); the names in the header
text, the docs' tables and the firmware's own reports agree."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tsactl.device import protocol as p

ROOT = Path(__file__).resolve().parent.parent
HEADER = (ROOT / "shared" / "include" / "tsa" / "messages.h").read_text()
DOC = (ROOT / "docs" / "protocol.md").read_text()


def test_the_fault_table_is_the_header_rows() -> None:
    rows = re.findall(r"X\((\w+),\s*(\w+),\s*(0x[0-9A-Fa-f]+),\s*(FLAG|LATCHED),\s*\"([^\"]+)\"\)", HEADER)
    assert [(name, int(bit, 16), kind == "LATCHED", text) for _, name, bit, kind, text in rows] == [
        (f.name, f.value, f.latched, f.text) for f in p.FAULTS]
    assert [f.value for f in p.FAULTS] == [1 << k for k in range(9)]  # bits 0..8, once each
    assert {f.name for f in p.FAULTS if f.latched} == {"limit", "stall", "lease", "estop", "driver"}
    assert p.FAULT_BITS["stopping"] == 0x13C and p.FAULT_NAMES[0x20] == "estop" and p.FAULT_NAMES[0x100] == "driver"


def test_fault_names_decode_bits_in_bit_order() -> None:
    assert p.fault_names(0) == []
    assert p.fault_names(0x21) == ["sp_clamped", "estop"]
    assert p.fault_names(0x1FF) == [f.name for f in p.FAULTS]
    assert p.fault_names(0x12) == ["underrun", "lease"]
    assert p.fault_names(0x120) == ["estop", "driver"]
    with pytest.raises(ValueError):
        p.fault_names(0x10000)


def test_drive_states_and_their_documentation() -> None:
    assert [(d.value, d.name) for d in p.DRIVE_STATES] == [(0, "running"), (1, "holding"), (2, "braked"),
                                                           (3, "coasting")]
    for d in p.DRIVE_STATES:
        assert d.text and f"| {d.value} | `{d.name}` |" in DOC
    assert p.drive_name(2) == "braked" and p.drive_name(9) == "unknown(9)"
    for f in p.FAULTS:
        assert f"| 0x{f.value:02X} | `{f.name.upper()}` |" in DOC and f.text


def test_the_firmware_reports_faults_and_drive_by_the_table(tmp_path: Path) -> None:
    from fwutil import FW_ELF, FwLink, require_sim
    from tsactl.simboard.harness import SimulatedBoard

    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as board:
        link = FwLink(board, keep_telemetry=False)
        link.set_params("global", {"lease_timeout_ms": 0})
        link.set_params("channel", {"limit_max_rev": 1.0}, channel=2)
        link.call("set_setpoint", value=[0.0, 0.0, 5.0, 0.0], mask=0x4)  # clamped: a flag
        link.call("estop")
        link.wait_sim(0.05)
        st = link.status()
        link.close()
    assert [p.fault_names(f) for f in st["faults"]] == [["estop"], ["estop"], ["sp_clamped", "estop"], ["estop"]]
    assert [p.drive_name(d) for d in st["drive"]] == ["braked"] * 4
