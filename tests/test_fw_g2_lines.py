"""The Pololu G2's SLP and FLT lines (docs/wiring.md "Pololu G2 24v13"): the firmware keeps the
driver awake while the channel drives or brakes and puts it to sleep (outputs high impedance)
when the channel coasts; a fault the driver reports on FLT latches DRIVER, brakes the channel
and stays until CLEAR_FAULTS with keep 0. The simulated G2 (host/sim/driver_g2.c) reads SLP from
PC(c) (truth `g2_awake`) and drives FLT on PC(4 + c) from its `flt` parameter."""

from __future__ import annotations

import numpy as np
import pytest

from tsactl.device import protocol as p
from tsactl.simboard.harness import SimulatedBoard

from fwutil import FW_ELF, FwLink, Nak, require_sim

pytestmark = pytest.mark.sim
CH = 2
F = p.FAULT_BITS


def _g2_link(board: SimulatedBoard) -> FwLink:
    board.set_params(CH, driver=1)
    link = FwLink(board, keep_telemetry=False)
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0, "tick_period_us": 1000})
    link.set_params("channel", {"driver_kind": 1, "stall_time_ms": 0, "stall_effort_v": 0.0, "kp_v_per_rev": 2.0,
                                "limit_min_rev": -100.0, "limit_max_rev": 100.0}, channel=CH)
    return link


def _awake(board: SimulatedBoard, n: int = 20) -> np.ndarray:
    return board.truth()["g2_awake"][-n:, CH]


def _drive(link: FwLink) -> str:
    return p.drive_name(link.status()["drive"][CH])


def test_slp_follows_drive_brake_and_coast() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF) as board:
        link = _g2_link(board)
        link.wait_sim(0.05)
        assert np.all(_awake(board) == 1.0)  # the position loop holds at duty 0: braking, awake
        assert np.all(np.isnan(board.truth()["g2_awake"][-5:, 0]))  # a DRV8871 channel has no SLP
        link.call("set_setpoint", value=[0.0, 0.0, 5.0, 0.0], mask=1 << CH)
        link.wait_sim(0.1)
        truth = board.truth()
        assert np.all(_awake(board) == 1.0) and np.all(truth["volts"][-10:, CH] > 1.0)
        link.call("estop")  # braked: the G2 brakes low, awake
        link.wait_sim(0.05)
        assert _drive(link) == "braked" and np.all(_awake(board) == 1.0)
        assert np.all(board.truth()["duty_in1"][-10:, CH] == 0.0)
        link.call("clear_faults", mask=1 << CH)
        link.set_params("channel", {"driver_kind": 1, "enabled": 0}, channel=CH)  # disabled: coasts, asleep
        link.wait_sim(0.05)
        assert _drive(link) == "coasting" and np.all(_awake(board) == 0.0)
        link.set_params("channel", {"driver_kind": 1, "enabled": 1}, channel=CH)
        link.call("set_setpoint", value=[0.0, 0.0, 10.0, 0.0], mask=1 << CH)
        link.wait_sim(0.05)
        assert _drive(link) == "running" and np.all(_awake(board, 10) == 1.0)
        link.close()


def test_flt_latches_driver_fault_that_only_clear_faults_clears() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF) as board:
        link = _g2_link(board)
        link.call("set_setpoint", value=[0.0, 0.0, 20.0, 0.0], mask=1 << CH)
        link.wait_sim(0.1)
        assert link.status()["faults"][CH] == 0 and _drive(link) == "running"
        board.set_params(CH, flt=1)  # the G2 reports a fault: FLT low
        link.wait_sim(0.02)
        board.set_params(CH, flt=0)  # and recovers: the latch stays
        link.wait_sim(0.05)
        st = link.status()
        assert st["faults"][CH] & F["driver"] and p.fault_names(st["faults"][CH]) == ["driver"]
        assert F["driver"] & p.FAULT_BITS["stopping"]  # latched
        assert p.drive_name(st["drive"][CH]) == "braked"
        truth = board.truth()
        assert np.all(truth["duty_in1"][-20:, CH] == 0.0) and np.all(_awake(board) == 1.0)  # PWM low, awake: braking
        assert [f for c, f in enumerate(st["faults"]) if c != CH] == [0, 0, 0]
        with pytest.raises(Nak) as nak:  # refused while latched
            link.call("set_setpoint", value=[0.0, 0.0, 30.0, 0.0], mask=1 << CH)
        assert nak.value.error == "TSA_ERR_STATE"
        # a host taking over (keep LIMIT | STALL | ESTOP) does not clear it
        link.call("clear_faults", mask=1 << CH, keep=F["limit"] | F["stall"] | F["estop"])
        link.wait_sim(0.02)
        assert link.status()["faults"][CH] & F["driver"]
        link.call("clear_faults", mask=1 << CH)  # keep 0: the explicit clear
        link.wait_sim(0.02)
        assert link.status()["faults"][CH] == 0
        link.call("set_setpoint", value=[0.0, 0.0, 30.0, 0.0], mask=1 << CH)
        link.wait_sim(0.05)
        assert _drive(link) == "running" and np.all(board.truth()["volts"][-10:, CH] > 1.0)
        link.close()

