"""The firmware's encoder ISR (PCINT0, hand-written assembly in firmware/src/encoder.cpp) counts
exactly like its C reference (encoder::reference_step, firmware/include/encoder.h) on the
ATmega2560: tests/c/avr_encoder_isr.cpp, built with the firmware's flags and run in libsimavr,
enters the ISR for every (old, new) pair of port values and a seeded walk of Gray-code steps and
jumps, comparing the counters after each entry. The final counters are also checked against this
file's own model of the same sequence (the Gray-code rule, not the firmware's table), and the
ISR's cost per edge against the compiler's version it replaces (131 cycles CALL to RETI)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from bench.simavr import build_firmware_program, run_in_simavr

ROOT = Path(__file__).resolve().parent.parent
PAIRS = 256 * 256
WALK = 20000
UP = {0: 1, 1: 3, 3: 2, 2: 0}  # state A | (B << 1) -> the next counting up


def _model() -> tuple[list[int], list[int]]:
    """Counts (int16, wrapping) and errors after the program's sequence, from the Gray-code rule."""
    counts, errors = [0] * 4, [0] * 4
    prev = 0xFF  # encoder::init reads the lines with their pull-ups on: all high

    def entry(pins: int) -> None:
        nonlocal prev
        for c in range(4):
            old, new = (prev >> (2 * c)) & 3, (pins >> (2 * c)) & 3
            if old == new:
                continue
            if old ^ new == 3:
                errors[c] += 1
            else:
                counts[c] = (counts[c] + (1 if UP[old] == new else -1) + 0x8000) % 0x10000 - 0x8000
        prev = pins

    for old in range(256):
        for now in range(256):
            entry(old)
            entry(now)
    down = {v: k for k, v in UP.items()}
    lcg, pins = 12345, prev
    for _ in range(WALK):
        lcg = (lcg * 1664525 + 1013904223) & 0xFFFFFFFF
        r = lcg >> 24
        channels = 0x0F if (r & 0x0F) == 0 else 1 << ((r >> 4) & 3)
        for c in range(4):
            if channels & (1 << c):
                s = (pins >> (2 * c)) & 3
                n = s ^ 3 if (r & 0x0F) == 1 else (UP[s] if r & 0x40 else down[s])
                pins = (pins & ~(3 << (2 * c)) & 0xFF) | (n << (2 * c))
        entry(pins)
    return counts, errors


@pytest.fixture(scope="module")
def isr_run(tmp_path_factory: pytest.TempPathFactory):
    elf = build_firmware_program(tmp_path_factory.mktemp("encoder_isr") / "avr_encoder_isr.elf", "tests/c/avr_encoder_isr.cpp", "firmware/src/encoder.cpp")
    return run_in_simavr(elf)


def test_asm_isr_equals_the_c_reference_on_every_transition(isr_run) -> None:
    entries, mismatches, first = struct.unpack_from("<3I", isr_run.data, 0)
    assert entries == 2 * PAIRS + WALK
    assert mismatches == 0, f"{mismatches} entries differ from encoder::reference_step, the first at {first}"
    assert first == 0xFFFFFFFF


def test_final_counters_match_an_independent_model_of_the_sequence(isr_run) -> None:
    counts = list(struct.unpack_from("<4h", isr_run.data, 12))
    errors = list(struct.unpack_from("<4I", isr_run.data, 20))
    model_counts, model_errors = _model()
    assert counts == model_counts
    assert errors == model_errors
    assert all(e > 30000 for e in errors)  # the jumps were exercised, and counted in 32 bits


def test_one_edge_costs_about_half_the_compiler_isr(isr_run) -> None:
    one_edge, lost, no_change, four_edges = (isr_run.stats[i] for i in (2, 3, 4, 5))
    print(f"\nencoder ISR, CALL to RETI: one edge {one_edge.mean:.1f} (max {one_edge.max}), both lines "
          f"{lost.mean:.1f}, no change {no_change.mean:.1f}, four edges {four_edges.mean:.1f} cycles")
    assert one_edge.calls > 10000 and four_edges.calls > 1000
    assert one_edge.max <= 75  # the compiler's ISR: 124-145
    assert four_edges.max <= 125  # four edges in one entry: still below one edge of the compiler's


EDGES_PER_S = 40_000  # per channel, all four at once (the compiler's ISR lost counts from ~40,000)


@pytest.mark.sim
def test_firmware_counts_every_edge_of_four_fast_encoders() -> None:
    """The firmware on the simulated board, 1 kHz tick with telemetry every 10th tick, all four
    shafts forced at 40,000 edges/s (forward, then back): its counts are the plant's true counts
    and no channel saw an impossible transition."""
    from tsactl.simboard.harness import SimulatedBoard

    from fwutil import FwLink, require_sim

    require_sim()
    cpr = 2500
    with SimulatedBoard(elf=ROOT / "build" / "firmware" / "tsa_firmware.elf") as board:
        link = FwLink(board, keep_telemetry=False)
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 10, "tick_period_us": 1000})
        for c in range(4):
            link.set_params("channel", {"enabled": 0, "limit_min_rev": -10000.0, "limit_max_rev": 10000.0,
                                        "stall_time_ms": 0}, channel=c)
        link.call("set_telemetry", decimation=10)
        seen = []
        for sign in (1.0, -1.0):
            for c in range(4):
                board.set_speed(c, sign * EDGES_PER_S / cpr * (1 + 0.011 * c))  # edges drift in phase
            board.wait_sim_time(0.2)
            for c in range(4):
                board.set_speed(c, 0.0)
            board.wait_sim_time(0.005)
            truth = board.stats()["counts"]
            status = link.call("get_status")
            seen.append((truth, [round(t * cpr) for t in status["measured_turns"]]))
        diag = link.call("get_diag")
        link.close()
    forward, back = seen
    assert all(n > 0.9 * 0.2 * EDGES_PER_S for n in forward[0]), forward  # the edges came
    for truth, fw in seen:
        assert fw == list(truth)
    assert list(diag["encoder_errors"]) == [0, 0, 0, 0]
