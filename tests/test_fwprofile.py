"""bench.fwprofile's categories name functions of the firmware as it is: every name is a function
(or inlined function) the profiling ELF has, and a sample goes to the innermost frame's category."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import fwprofile


def test_every_category_function_is_in_the_profiling_elf(prof_elf: Path) -> None:
    assert fwprofile.missing_functions(prof_elf) == {}
    fwprofile.check_categories(prof_elf)


def test_a_category_naming_a_function_the_elf_lacks_is_an_error(prof_elf: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    # uart::read is in firmware/src/uart.cpp but nothing calls it: the linker drops it.
    gone = [("telemetry send", ("control::internal::send_telemetry", "send_unsolicited")),
            ("rx", ("uart::read", "uart::rx_peek"))]
    monkeypatch.setattr(fwprofile, "CATEGORIES", fwprofile.CATEGORIES + gone)
    assert fwprofile.missing_functions(prof_elf) == {"telemetry send": ["send_unsolicited"], "rx": ["uart::read"]}
    with pytest.raises(ValueError, match="send_unsolicited"):
        fwprofile.check_categories(prof_elf)
    with pytest.raises(ValueError, match="uart::read"):
        fwprofile.profile(prof_elf, fwprofile.load_samples(Path("/dev/null")), 0.0)


def test_inlined_functions_are_named_unqualified(prof_elf: Path) -> None:
    names = fwprofile.elf_functions(prof_elf)
    assert {"handle_frame", "service_one", "idle", "uart::write_frame", "__vector_17"} <= names
    assert "uart::read" not in names


@pytest.mark.parametrize(("chain", "category"), [
    (["uart::put_frame", "uart::write_unsolicited", "control::internal::send_telemetry", "__vector_17"],
     "TX ring copy (uart::write*, put_frame)"),
    (["centi", "build_telemetry", "control::internal::send_telemetry", "__vector_17"],
     "tick: telemetry frame (build_telemetry)"),
    (["tsa_crc32", "uart::put_frame"], "CRC"),
    (["commands::cmd_set_params", "handle_frame", "service_one"], "other commands (handle_frame, replies)"),
    (["tsa_kin_turns_from_contraction", "commands::to_turns", "commands::cmd_stream_setpoints", "handle_frame"],
     "stream command (cmd_stream, to_turns, stream_push)"),
    (["tsa_frame_decoder_feed", "service_one", "hostlink::service_link", "main"],
     "stream parse (frame decoder)"),
    (["memcpy", "__mulsf3"], fwprofile.UNKNOWN),
])
def test_the_innermost_category_function_decides(chain: list[str], category: str) -> None:
    assert fwprofile.categorise(chain) == category
