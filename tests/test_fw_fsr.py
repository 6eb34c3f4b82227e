"""The arm's FSR-404 inputs in the firmware (sensors.cpp: ADC1-ADC3 round robin with ADC0, force
through the inverse divider and FSR curve, in MODELS) against the simulator's truth.

References written here: the ATmega ADC transfer (code = floor(V 1024 / 5 V), simavr within one
LSB), the divider V = 5 V x 3.3 kOhm / (3.3 kOhm + R_FSR) and the FSR 400 series' typical curve
(docs/simulator.md "FSR-404": 0.2 N 30 kOhm, 1 N 6 kOhm, 10 N 1 kOhm, 100 N 250 Ohm, log-log
straight lines, the last continued), and the plant's true string forces (truth force_N)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsactl.native.rig import RIG
from tsactl.simboard.harness import ARM_PLANTS, SimulatedBoard

from fwutil import FW_ELF, FwLink, require_sim
from test_fw_sensors import get_models

pytestmark = pytest.mark.sim

SENSOR_ADC0, SENSOR_FSR = 0x01, 0x08
# the rig's divider and curve (tsa/rig.h; tests/test_rig.py checks them against the datasheet)
FSR_FORCE_N = np.array(RIG.fsr_curve_n)
FSR_OHM = np.array(RIG.fsr_curve_ohm)
RM_OHM, VREF = RIG.fsr_rm_ohm, 5.0


def force_at_volts(v: float) -> float:
    """The curve inverted: the force whose FSR resistance gives divider voltage v."""
    if v <= 0.0:
        return 0.0
    r = RM_OHM * (VREF / v - 1.0)
    if r >= FSR_OHM[0]:
        return 0.0
    lr, lro, lfo = math.log(r), np.log(FSR_OHM), np.log(FSR_FORCE_N)
    if lr < lro[-1]:  # beyond 100 N: the last segment continued
        return math.exp(lfo[-2] + (lr - lro[-2]) * (lfo[-1] - lfo[-2]) / (lro[-1] - lro[-2]))
    return math.exp(float(np.interp(-lr, -lro, lfo)))


def test_fsr_volts_and_forces_follow_the_true_string_forces() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        link = FwLink(board)
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0, "tick_period_us": 1000,
                                   "sensors_enabled": SENSOR_ADC0 | SENSOR_FSR})
        for ch in (0, 1, 2):
            link.set_params("channel", {"enabled": 0, "stall_time_ms": 0, "limit_min_rev": -1.0,
                                        "limit_max_rev": 45.0}, channel=ch)
        rows = []
        for turns in [(14.0, 0.0, 8.0), (5.0, 18.0, 11.0)]:
            for ch, t in enumerate(turns):
                board.move_to(ch, t, rev_s=4.0)
            link.wait_sim(1.5)
            m = get_models(link)
            rows.append((m, board.truth()["force_N"][-1, :3]))
        link.set_params("global", {"sensors_enabled": SENSOR_ADC0})
        off = get_models(link)
        link.close()
    for m, forces in rows:
        for k in range(3):
            code = m["fsr_code"][k]
            assert m["fsr_volts"][k] == pytest.approx(code * VREF / 1024, abs=1e-6)
            if forces[k] < 0.2:
                assert m["fsr_force_n"][k] == 0.0
                continue
            # The true force lies within the ADC's resolution (one LSB either side of simavr's
            # rounding) of the firmware's conversion of the code it read.
            lo, hi = force_at_volts((code - 1) * VREF / 1024), force_at_volts((code + 2) * VREF / 1024)
            assert lo <= forces[k] <= hi, (k, code, forces[k], lo, hi)
            assert m["fsr_force_n"][k] == pytest.approx(force_at_volts((code + 0.5) * VREF / 1024), rel=1e-4)
            assert abs(m["fsr_force_n"][k] - forces[k]) < 0.25  # ~0.07 N per count at the strings' forces
    assert sum(f > 4.0 for _, fs in rows for f in fs) >= 4  # taut strings were measured
    assert all(math.isnan(v) for v in off["fsr_volts"]) and all(math.isnan(v) for v in off["fsr_force_n"])


def test_telemetry_carries_the_fsr_codes_and_the_host_turns_them_into_forces(tmp_path) -> None:
    """Telemetry's packed FSR codes (protocol 9) decoded by the host (tsactl.device.telemetry) give
    the reference curve's force of each code, and the true string forces within the ADC's
    resolution; the forces are the run log's fsr1_N..fsr3_N columns when the FSRs are on."""
    require_sim()
    from tsactl.commands.run import log_columns, telemetry_rows
    from tsactl.device.board import Board

    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as sim:
        with Board.connect(sim.url, reply_timeout_s=5.0) as board:
            board.set_params("global", {"lease_timeout_ms": 0, "tick_period_us": 8000,
                                        "sensors_enabled": SENSOR_ADC0 | SENSOR_FSR})
            for ch in (1, 2, 3):
                board.set_params("channel", {"enabled": 0, "stall_time_ms": 0}, channel=ch)
            for ch, t in enumerate((14.0, 6.0, 10.0)):
                sim.move_to(ch, t, rev_s=4.0)
            board.set_telemetry(1)
            sim.wait_sim_time(2.0)
            board.telemetry(clear=True)
            sim.wait_sim_time(0.2)
            tlm = board.telemetry()
            forces = sim.truth()["force_N"][-1, :3]
            board.set_params("global", {"sensors_enabled": SENSOR_ADC0})
            board.telemetry(clear=True)
            sim.wait_sim_time(0.1)
            off = board.telemetry()
    got = tlm["fsr_N"][-1]
    assert np.all(np.isnan(off["fsr_N"][-1]))
    for k in range(3):
        assert forces[k] > 2.0
        # the host's curve against the one written here, over the codes that bracket the force
        codes = np.arange(1, 1024)
        ref = np.array([force_at_volts((c + 0.5) * VREF / 1024) for c in codes])
        code = int(np.argmin(np.abs(ref - got[k]))) + 1
        assert got[k] == pytest.approx(ref[code - 1], rel=1e-6)
        lo, hi = force_at_volts((code - 1) * VREF / 1024), force_at_volts((code + 2) * VREF / 1024)
        assert lo <= forces[k] <= hi, (k, code, forces[k], lo, hi)
    cols = log_columns((1, 2, 3), fsr=True)
    rows = telemetry_rows(tlm, (1, 2, 3), int(tlm["tick"][0]), 0.008, fsr=True)
    assert cols[-3:] == ["fsr1_N", "fsr2_N", "fsr3_N"] and rows.shape[1] == len(cols)
    np.testing.assert_array_equal(rows[:, -3:], tlm["fsr_N"])
