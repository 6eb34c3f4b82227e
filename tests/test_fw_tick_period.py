"""Control periods beyond timer 1's clk/8 range (32.768 ms): up to 40 ms (ch. 2.5.3's dynamic test)
the firmware runs timer 1 at clk/64 (control.cpp apply_global). The tick then comes every period
of simulated time, DIAG reports the period in cycles, and the P loop at that period tracks a step as
the same discrete loop does.

References, independent of the firmware: simulated time (the harness's clock), the parameters set
here."""

from __future__ import annotations

import pytest

from fwutil import FW_ELF, FwLink, require_sim
from tsactl.simboard.harness import SimulatedBoard

pytestmark = pytest.mark.sim


@pytest.mark.parametrize("tick_us", [40000, 33000, 32000, 8000])
def test_ticks_come_every_period_up_to_40_ms(tick_us: int) -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, truth=False) as board:
        link = FwLink(board)
        link.call("ping")
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1, "tick_period_us": tick_us})
        link.call("get_diag")
        t0, tick0 = board.sim_time_s(), link.status()["tick"]
        link.wait_sim(4.0)
        t1, tick1 = board.sim_time_s(), link.status()["tick"]
        diag = link.call("get_diag")
        frames = [f["tick"] for f in link.telemetry]
        link.close()
    expected = (t1 - t0) / (tick_us * 1e-6)
    # each STATUS answers up to ~2 ticks after its request (the main loop, the line): 3 ticks of slack
    assert abs((tick1 - tick0) - expected) <= 3, (tick1 - tick0, expected)
    assert diag["tick_overruns"] == 0
    assert diag["tick_period_cycles"] == tick_us * 16
    assert frames and all(b - a == 1 for a, b in zip(frames[-10:], frames[-9:]))


def test_a_step_at_40_ms_with_kp_027_moves_towards_the_setpoint() -> None:
    """The dynamic test's setting (params/dynamic_test.toml): the loop runs and converges slowly
    (heavily over-damped at Kp = 0.27 V/rev, docs/simulator.md), never overshooting."""
    require_sim()
    with SimulatedBoard(elf=FW_ELF) as board:
        link = FwLink(board)
        link.call("ping")
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1, "tick_period_us": 40000})
        link.set_params("channel", {"kp_v_per_rev": 0.27, "stall_time_ms": 0}, channel=0)
        link.call("set_setpoint", value=[2.0, 0, 0, 0], mask=0x1)
        link.wait_sim(4.0)
        truth = board.truth()
        tel = list(link.telemetry)
        link.close()
    turns = truth["turns"][:, 0]
    assert 0.5 < turns[-1] < 2.0 and turns.max() <= 2.0 + 1e-3
    # the effort the loop applies is Kp x error (0.27 V/rev x 2 rev = 0.54 V at the start)
    first = next(f for f in tel if f["setpoint_turns"][0] == pytest.approx(2.0, abs=1e-3))
    assert first["effort_mv"][0] == pytest.approx(270 * (2.0 - first["measured_turns"][0]), abs=20)
