"""bench.hold_profile's parts name functions of the firmware as it is (a renamed function would
move its cycles to another part unnoticed), and on the simulated board the tick windows it cuts
hold the tick's cycles: their sum but the telemetry frame (queued after the tick's timing) is the
firmware's own tick mean to within the ISR's exit."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import hold_profile


def test_every_part_function_is_in_the_profiling_elf(prof_elf: Path) -> None:
    assert hold_profile.missing_parts(prof_elf) == {}


@pytest.mark.sim
def test_the_parts_add_up_to_the_measured_tick(prof_elf: Path) -> None:
    diag, samples, c0, c1 = hold_profile.measure(prof_elf, seconds=0.2)
    parts = hold_profile.tick_parts(prof_elf, samples, c0, c1)
    mean = diag["tick_cycles_sum"] / diag["tick_count"]
    total = hold_profile.tick_sum(parts)
    assert parts[hold_profile.TELEMETRY_PART] > 0  # in the windows, out of the figure
    assert mean <= total <= 1.15 * mean + 100, (mean, parts)
    assert parts["control law (control_channel, P term, outputs)"] > 0.3 * mean
    assert parts.get("other (the window's edges)", 0.0) < 0.05 * mean


@pytest.mark.sim
def test_the_twi_bus_events_wait_for_the_tick_to_end(prof_elf: Path) -> None:
    """The ADS1115's reads (860 SPS, started from the tick) put a bus event every 22.5 us on the
    TWI while they run; held during the control work (twi::hold_events), their ISR does not nest
    in it: at most one event already pending when the tick starts (nested, the events took ~37
    cycles a tick)."""
    diag, samples, c0, c1 = hold_profile.measure(prof_elf, seconds=0.2)
    parts = hold_profile.tick_parts(prof_elf, samples, c0, c1)
    assert parts.get("TWI ISR (nested)", 0.0) < 15.0, parts
    assert parts["sensors, heater, model feed"] > 0  # the tick did run its sensors
