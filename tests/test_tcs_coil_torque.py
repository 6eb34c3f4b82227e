"""The TCS plant's coiling torque (host/sim/plant_tcs.c, parameter coil_torque): with it the
motor's load is the weight's whole quasi-static demand m g dC/dtheta (virtual work, coiling
included), so the motor current a G2 senses shows the dissertation's "coiling required more
torque than twisting". The references: the plant's own contraction trace (its slope through
the virtual-work formula) and the same run without the coiling torque."""

from __future__ import annotations

import numpy as np
import pytest

from tsactl.simboard.harness import SimulatedBoard

from fwutil import FW_ELF, FwLink, require_sim

pytestmark = pytest.mark.sim
CH = 3
GRAVITY = 9.80665
LOAD_G = 2900.0


def _twist(coil_torque: int) -> tuple[dict, dict, list[dict]]:
    """0 -> 37 turns at 6 V on a G2 channel (coils form from ~31.4 turns at 2900 g)."""
    with SimulatedBoard(elf=FW_ELF, channel_plants={CH: "tcs"}) as board:
        board.set_params(CH, driver=1, load_g=LOAD_G, coil_torque=coil_torque)
        plant = board.plant_params(CH)
        link = FwLink(board)
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 4, "tick_period_us": 2000,
                                   "telemetry_current": 1})
        link.set_params("channel", {"driver_kind": 1, "stall_time_ms": 0, "kp_v_per_rev": 10.0, "max_effort_v": 6.0,
                                    "limit_min_rev": -1.0, "limit_max_rev": 45.0}, channel=CH)
        link.call("set_setpoint", value=[0.0, 0.0, 0.0, 37.0], mask=1 << CH)
        link.wait_sim(40.0)
        truth = board.truth()
        frames = list(link.telemetry)
        link.close()
    return plant, truth, frames


def _phases(plant: dict, turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    onset = plant["coil_onset_turns"]
    return (turns > 5.0) & (turns < onset - 1.0), (turns > onset + 0.5) & (turns < 36.5)


def test_coiling_torque_is_in_the_motor_current() -> None:
    require_sim()
    runs = {ct: _twist(ct) for ct in (0, 1)}
    medians = {}
    for ct, (plant, truth, frames) in runs.items():
        turns, amps = truth["turns"][:, CH], truth["current_A"][:, CH]
        assert turns[-1] == pytest.approx(37.0, abs=0.2) and plant["broken"] == 0.0
        twisting, coiling = _phases(plant, turns)
        assert twisting.sum() > 100 and coiling.sum() > 100
        medians[ct] = (np.median(amps[twisting]), np.median(amps[coiling]))
        if ct == 1:
            # the plant's true current against the virtual-work torque of its own contraction trace
            c = truth["contraction_m"][:, CH]
            with np.errstate(divide="ignore", invalid="ignore"):  # rows at rest: no slope
                slope = np.gradient(c, turns * 2 * np.pi, edge_order=1)
            vw_A = LOAD_G * 1e-3 * GRAVITY * slope / plant["kt_Nm_per_A"]
            assert np.median(amps[coiling]) == pytest.approx(np.median(vw_A[coiling]), rel=0.25)
            # the firmware's current (telemetry tail) finds it: coiling well above twisting
            ft = np.array([f["measured_turns"][CH] for f in frames])
            fa = np.array([f["current_ma"][CH] for f in frames], dtype=float)
            tw, co = _phases(plant, ft)
            assert np.nanmean(fa[co]) > 2.0 * np.nanmean(fa[tw]) > 0.0, (np.nanmean(fa[co]), np.nanmean(fa[tw]))
    # the twisting part is the same model either way; the coiling part is what coil_torque adds
    assert medians[1][0] == pytest.approx(medians[0][0], rel=0.2)
    assert medians[1][1] > 2.5 * medians[0][1]
