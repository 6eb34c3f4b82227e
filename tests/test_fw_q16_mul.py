"""The P term's product on the ATmega2560 (firmware/include/q16_mul.h): the assembly form of
q16_mul_round gives the bits of its C form, q16_mul_round_c, on edge cases of its domain, seeded
random gains and errors of every magnitude, and the rounding's ties (tests/c/avr_q16_mul.cpp,
built with the firmware's flags, run in libsimavr); every result is also checked here against
Python's integer arithmetic, and the cost against the library call it replaces."""

from __future__ import annotations

import struct

import pytest

from bench.simavr import build_firmware_program, run_in_simavr

CASE = struct.Struct("<iHi")


@pytest.fixture(scope="module")
def q16_run(tmp_path_factory: pytest.TempPathFactory):
    elf = build_firmware_program(tmp_path_factory.mktemp("q16_mul") / "avr_q16_mul.elf", "tests/c/avr_q16_mul.cpp")
    return run_in_simavr(elf)


def test_asm_equals_the_c_form_and_python(q16_run) -> None:
    data = q16_run.data
    cases, mismatches = struct.unpack_from("<2I", data, len(data) - 8)
    assert cases == (len(data) - 8) // CASE.size and cases > 6000
    assert mismatches == 0
    ties = 0
    for off in range(0, cases * CASE.size, CASE.size):
        err, k, got = CASE.unpack_from(data, off)
        product = err * k
        assert abs(product) + 0x8000 < 2**31, (err, k)  # the inputs stay in the domain
        assert got == (product + 0x8000) >> 16, (err, k, got)  # Python's >> floors, as GCC's does
        ties += (product & 0xFFFF) == 0x8000
    assert ties >= 400


def test_costs_less_than_the_library_multiply(q16_run) -> None:
    st = q16_run.stats[2]
    print(f"\nq16_mul_round: {st.mean:.1f} cycles (max {st.max})")
    assert st.max <= 50  # __mulsi3 with its call: ~60 cycles, and the registers it takes
