"""The firmware's TWI ISR (TWI_vect, hand-written assembly for the per-byte bus events in
firmware/src/twi_bus.cpp, the C state machine twi::step for the rest) on the ATmega2560:
tests/c/avr_twi_isr.cpp, built with the firmware's flags and run in libsimavr, puts each bus event's
status code in TWSR and enters the ISR, then runs the same transactions through twi::step. Both
must write TWDR and TWCR exactly as this file's model of the datasheet's master state machine
(START -> SLA; SLA+W / data ACKed -> the next byte or STOP; SLA+R ACKed and bytes received -> ACK
all but the last; NACKs, arbitration lost, bus error, no state -> STOP and done(false)), call done()
once with the model's (ok, n) and fill the buffers with the received bytes, also across a 256-byte
boundary of the buffer. The per-byte paths must cost about half the compiler's ISR (104-122
cycles CALL to RETI on the same events)."""

from __future__ import annotations


import pytest

from bench.simavr import build_firmware_program, run_in_simavr

GPIOR1, TWDR, TWCR = 0x4A, 0xBB, 0xBC  # data addresses in the runner's TWI record
TWINT, TWEA, TWSTA, TWSTO, TWEN, TWIE = 0x80, 0x40, 0x20, 0x10, 0x04, 0x01
START, NEXT, NEXT_ACK, STOP = TWINT | TWSTA | TWEN | TWIE, TWINT | TWEN | TWIE, TWINT | TWEA | TWEN | TWIE, \
    TWINT | TWEN | TWSTO
RUNS_BOUNDARY = bytes([GPIOR1, 0x01])

Event = tuple[int, int]  # (status, the byte the device sends)
CARGO = [(0x08, 0), (0x40, 0)] + [(0x50, 0xC1 + k) for k in range(27)] + [(0x58, 0xC1 + 27)]
# (7-bit address, read, length, buffer offset in the program's pool, events): tests/c/avr_twi_isr.cpp's
SCENARIOS: list[tuple[int, bool, int, int, list[Event]]] = [
    (0x48, False, 3, 0x10, [(0x08, 0), (0x18, 0), (0x28, 0), (0x28, 0), (0x28, 0)]),
    (0x4B, False, 2, 0x20, [(0x10, 0), (0x18, 0), (0x28, 0), (0x28, 0)]),
    (0x4B, False, 6, 0x30, [(0x08, 0), (0x20, 0)]),
    (0x48, False, 3, 0x40, [(0x08, 0), (0x18, 0), (0x28, 0), (0x30, 0)]),
    (0x48, False, 2, 0x50, [(0x08, 0), (0x18, 0), (0x38, 0)]),
    (0x48, False, 1, 0x60, [(0x08, 0), (0x00, 0)]),
    (0x48, False, 1, 0x60, [(0x08, 0), (0xF8, 0)]),
    (0x4B, True, 4, 0x70, [(0x08, 0), (0x40, 0), (0x50, 0x11), (0x50, 0x22), (0x50, 0x33), (0x58, 0x44)]),
    (0x48, True, 1, 0x80, [(0x08, 0), (0x40, 0), (0x58, 0x5A)]),
    (0x4B, True, 4, 0x90, [(0x08, 0), (0x48, 0)]),
    (0x4B, True, 4, 0x90, [(0x08, 0), (0x40, 0), (0x50, 0x66), (0x38, 0)]),
    (0x48, True, 3, 0xA0, [(0x08, 0), (0x40, 0), (0x50, 0x77), (0x58, 0x88)]),
    (0x48, False, 4, 0xFE, [(0x08, 0), (0x18, 0), (0x28, 0), (0x28, 0), (0x28, 0), (0x28, 0)]),
    (0x4B, True, 4, 0xFE, [(0x08, 0), (0x40, 0), (0x50, 0x91), (0x50, 0x92), (0x50, 0x93), (0x58, 0x94)]),
    (0x4B, True, 28, 0x00, CARGO),
]


def _model(address: int, read: bool, length: int, offset: int, events: list[Event]) -> tuple[list[int], list[int]]:
    """(the register writes as (register, value) pairs flattened, the program's GPIOR2 bytes) of
    one transaction, from the datasheet's master-transmitter and master-receiver tables."""
    pool = [(0xE0 ^ k) & 0xFF for k in range(512)]
    sla = (address << 1) | int(read)
    i, busy, calls, ok, n = 0, True, 0, 0xFF, 0xFF
    regs, out = [TWCR, START], [1]

    def ack_next() -> None:
        regs.extend([TWCR, NEXT_ACK if i + 1 < length else NEXT])

    for status, rx in events:
        if status in (0x50, 0x58):
            regs.extend([TWDR, rx])
        regs.extend([GPIOR1, status])
        finished: bool | None = None
        if status in (0x08, 0x10):
            regs.extend([TWDR, sla, TWCR, NEXT])
        elif status in (0x18, 0x28) and i < length:
            regs.extend([TWDR, pool[offset + i], TWCR, NEXT])
            i += 1
        elif status in (0x18, 0x28):
            finished = True
        elif status == 0x40:
            ack_next()
        elif status == 0x50:
            pool[offset + i] = rx
            i += 1
            ack_next()
        elif status == 0x58:
            pool[offset + i] = rx
            i += 1
            finished = i == length
        else:
            finished = False
        if finished is not None:
            regs.extend([TWCR, STOP])
            busy, calls, ok, n = False, calls + 1, int(finished), i
        out.append(0xD0 | (0x08 if busy else 0) | calls)
    return regs, out + [ok, n] + pool[offset:offset + length]


@pytest.fixture(scope="module")
def isr_run(tmp_path_factory: pytest.TempPathFactory):
    elf = build_firmware_program(tmp_path_factory.mktemp("twi_isr") / "avr_twi_isr.elf", "tests/c/avr_twi_isr.cpp", "firmware/src/twi_bus.cpp")
    return run_in_simavr(elf)


def test_isr_and_c_state_machine_write_what_the_datasheet_model_writes(isr_run) -> None:
    regs: list[int] = []
    out: list[int] = []
    for scenario in SCENARIOS:
        r, o = _model(*scenario)
        regs += r
        out += o
    expected_run = bytes(regs) + RUNS_BOUNDARY
    assert isr_run.twi.count(RUNS_BOUNDARY[1:]) >= 2
    isr_regs, c_regs = isr_run.twi[:len(expected_run)], isr_run.twi[len(expected_run):]
    assert isr_regs == expected_run, "the ISR's TWDR/TWCR writes differ from the model"
    assert c_regs == expected_run, "twi::step's TWDR/TWCR writes differ from the model"
    assert isr_run.data == bytes(out) * 2, "done() calls, busy() or the buffers differ from the model"


def test_per_byte_paths_cost_about_half_the_compiler_isr(isr_run) -> None:
    # marks (tests/c/avr_twi_isr.cpp): CALL to RETI and one CLI; an interrupt costs 2 more
    # (5 cycles of response and the vector's JMP instead of CALL and CLI)
    names = {2: "START", 3: "byte written", 4: "SLA+R ACKed", 5: "byte received", 6: "all written (finish)",
             7: "last byte read (finish)", 8: "error status (finish)"}
    stats = {names[i]: isr_run.stats[i] for i in names}
    print("\nTWI ISR, CALL to RETI + CLI: " + ", ".join(f"{k} {v.mean:.1f} (max {v.max})" for k, v in stats.items()))
    assert stats["byte received"].calls == sum(status == 0x50 for *_, events in SCENARIOS for status, _ in events)
    assert stats["START"].max <= 60  # the compiler's ISR: 104-110
    assert stats["byte written"].max <= 75  # 115-120
    assert stats["SLA+R ACKed"].max <= 60  # 113
    assert stats["byte received"].max <= 70  # 121
    for finish in ("all written (finish)", "last byte read (finish)", "error status (finish)"):
        assert stats[finish].max <= 170  # the compiler's: 127-145 (step() adds its own dispatch)
