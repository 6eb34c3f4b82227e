"""Motor current through a Pololu G2 driver (docs/firmware.md "Motor current"): the simulated G2
(host/sim/driver_g2.c) puts offset + k max(0, I dir) D on its RC-filtered CS line with noise and
PWM ripple, the ATmega's ADC quantises it, the firmware estimates (V - offset) / (k D) and filters.

The reference is the simulator's true motor current (truth `current_A` = (Km^ V - nu omega) / Kt),
on a stalled shaft, where it is Km^ V / Kt exactly. One ADC code is 5 V / 1024 / (20 mV/A) =
244 mA at full duty, 244 mA / D at duty D: the firmware's reading must lie within one code of it."""

from __future__ import annotations

import numpy as np
import pytest

from tsactl.simboard.harness import SimulatedBoard

from fwutil import FW_ELF, FwLink, Nak, require_sim
from test_fw_sensors import get_models

pytestmark = pytest.mark.sim
CH = 3
SUPPLY_V = 12.0
MA_PER_CODE = 5.0 / 1024 / 0.020 * 1000.0  # 244.14 mA per ADC code at full duty


def _g2_link(board: SimulatedBoard, **channel: float) -> FwLink:
    board.set_params(CH, driver=1)
    link = FwLink(board)
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1, "tick_period_us": 1000})
    link.set_params("channel", {"driver_kind": 1, "stall_time_ms": 0, "stall_effort_v": 0.0, "kp_v_per_rev": 10.0,
                                "limit_min_rev": -100.0, "limit_max_rev": 100.0, **channel}, channel=CH)
    return link


def test_current_reading_matches_the_true_current_within_one_adc_code() -> None:
    require_sim()
    rows = []
    with SimulatedBoard(elf=FW_ELF) as board:
        link = _g2_link(board)
        link.set_params("global", {"telemetry_current": 1, "telemetry_decimation": 2})  # the current in telemetry
        board.stall(CH, True)
        for volts in (4.0, 8.0, 12.0, -8.0):
            link.set_params("channel", {"driver_kind": 1, "max_effort_v": abs(volts)}, channel=CH)
            link.call("set_setpoint", value=[0.0, 0.0, 0.0, 50.0 if volts > 0 else -50.0], mask=1 << CH)
            link.wait_sim(0.15)  # 75 CS samples (ADC0 shares the ADC): the filter has settled
            link.telemetry.clear()
            link.wait_sim(0.1)
            frames = [f["current_ma"][CH] for f in link.telemetry]
            models = get_models(link)
            truth = board.truth()
            rows.append((volts, models, truth["current_A"][-1, CH], truth["volts"][-1, CH], frames))
        link.close()
    for volts, models, true_a, bridge_v, frames in rows:
        assert bridge_v == pytest.approx(volts, abs=0.02)  # the G2 bridge: D x supply, sign from DIR
        duty = abs(volts) / SUPPLY_V
        fw_ma = models["current_ma"][CH]
        assert abs(fw_ma - true_a * 1000.0) <= MA_PER_CODE / duty, (volts, fw_ma, true_a)
        if abs(volts) >= 8.0:
            # the CS line's mean is k I D: without the division by D this would read a third low.
            # Within 20 %: the offset the firmware tracked while braking carries ~0.8 mV of the
            # 3 mV CS noise (its 1/8 IIR) and stays while the channel drives: ~60 mA at D = 2/3,
            # a different draw each run (measured -137..+96 mA over 16 runs); the mean over 100 ms
            # of telemetry removes most of the reading's own noise.
            assert len(frames) >= 25  # 50 sent at 500 Hz; a loaded host may lose some
            assert np.mean(frames) == pytest.approx(true_a * 1000.0, rel=0.2), (volts, np.mean(frames), true_a)
        # the other channels have DRV8871s: no reading
        assert [models["current_ma"][c] for c in range(4) if c != CH] == [-32768] * 3
    # the reference spans 0.5..1.6 A: a reading that ignored the current would fail above
    true_ma = np.array([r[2] for r in rows]) * 1000.0
    assert true_ma.max() > 1500.0 and true_ma.min() < -1000.0


def test_braking_tracks_the_cs_offset_and_a_drv8871_channel_reports_none() -> None:
    """While the G2 brakes (PWM low) its CS line is the offset alone: the firmware's zero level
    follows a unit whose offset is 62 mV instead of the nominal 50 mV, and the current read after
    it is still within one code at full duty."""
    require_sim()
    with SimulatedBoard(elf=FW_ELF) as board:
        board.set_params(CH, cs_offset_V=0.062)
        link = _g2_link(board, max_effort_v=12.0)
        board.stall(CH, True)
        link.wait_sim(0.3)  # setpoint 0, shaft at 0: duty 0, the bridge brakes
        braked = get_models(link)
        link.call("set_setpoint", value=[0.0, 0.0, 0.0, 50.0], mask=1 << CH)
        link.wait_sim(0.25)
        driving = get_models(link)
        true_a = board.truth()["current_A"][-1, CH]
        link.close()
    offset_codes = braked["cs_offset_code_q4"][CH] / 16.0
    assert abs(offset_codes - 0.062 * 1024 / 5.0) <= 1.0  # simavr truncates: within one code
    assert braked["current_ma"][CH] == -32768  # no drive yet: nothing sensed
    assert abs(driving["current_ma"][CH] - true_a * 1000.0) <= MA_PER_CODE
    assert true_a > 1.5


def test_telemetry_current_tail_follows_the_true_current() -> None:
    """With telemetry_current the TELEMETRY frame carries the G2 currents (76 bytes): the stalled
    shaft's reading in every frame of the last 100 ms within one ADC code / D of the simulator's
    true current, and TSA_TELEMETRY_NONE for the DRV8871 channels. At 1 kHz and 1 Mbaud the tail
    needs decimation 2 (85 % of the line at decimation 1: refused naming telemetry_decimation)."""
    require_sim()
    with SimulatedBoard(elf=FW_ELF) as board:
        link = _g2_link(board, max_effort_v=8.0)
        with pytest.raises(Nak) as refused:
            link.set_params("global", {"telemetry_current": 1})  # decimation 1 at 1 kHz: 85 %
        assert refused.value.fields["field"] == 2  # telemetry_decimation
        link.set_params("global", {"telemetry_current": 1, "telemetry_decimation": 2})
        board.stall(CH, True)
        link.call("set_setpoint", value=[0.0, 0.0, 0.0, 50.0], mask=1 << CH)
        link.wait_sim(0.25)
        link.telemetry.clear()
        link.wait_sim(0.1)
        frames = list(link.telemetry)
        true_a = board.truth()["current_A"][-1, CH]
        link.set_params("global", {"telemetry_current": 0})
        link.telemetry.clear()
        link.wait_sim(0.02)
        without = list(link.telemetry)
        link.close()
    assert len(frames) >= 25  # 500 Hz for 100 ms; a loaded host may lose some
    duty = 8.0 / SUPPLY_V
    readings = np.array([f["current_ma"][CH] for f in frames], dtype=float)
    assert np.all(np.abs(readings - true_a * 1000.0) <= MA_PER_CODE / duty), (readings, true_a)
    assert readings.mean() == pytest.approx(true_a * 1000.0, rel=0.2)  # the tracked offset's noise: above
    assert all(f["current_ma"][c] == -32768 for f in frames for c in range(4) if c != CH)
    assert without and all(f["current_ma"] == [-32768] * 4 for f in without)  # no tail: NONE on the host


def test_cs_gain_parameter_scales_the_reading_and_a_wrong_gain_shows() -> None:
    """The simulated G2 senses 40 mV/A (a reseller's figure) while the firmware assumes its default
    20 mV/A: the reading is twice the true current. With g2_cs_uv_per_a = 40000 it is right again.
    A gain outside 5..65 mV/A is refused and the block before it stays."""
    require_sim()
    with SimulatedBoard(elf=FW_ELF) as board:
        board.set_params(CH, cs_V_per_A=0.040)
        link = _g2_link(board, max_effort_v=8.0)
        board.stall(CH, True)
        link.call("set_setpoint", value=[0.0, 0.0, 0.0, 50.0], mask=1 << CH)
        link.wait_sim(0.25)
        wrong = get_models(link)["current_ma"][CH]
        link.set_params("global", {"g2_cs_uv_per_a": 40000})
        link.wait_sim(0.25)
        right = get_models(link)["current_ma"][CH]
        true_a = board.truth()["current_A"][-1, CH]
        for bad in (4999, 65001):
            with pytest.raises(Nak) as refused:
                link.set_params("global", {"g2_cs_uv_per_a": bad})
            assert refused.value.fields["field"] == 16  # g2_cs_uv_per_a
        kept = link.get_params("global")["g2_cs_uv_per_a"]
        link.close()
    duty = 8.0 / SUPPLY_V
    assert wrong == pytest.approx(2000.0 * true_a, rel=0.2), (wrong, true_a)  # twice: 100 % off, not 20 %
    assert abs(right - true_a * 1000.0) <= MA_PER_CODE / 2 / duty, (right, true_a)  # one code is 122 mA at 40 mV/A
    assert kept == 40000
