"""The bending space's IMU loop on the device (firmware/src/bend_loop.cpp, parameter block bend):
off, the targets are the open loop's (the host's three-TSA inverse); on, it brings the plant's
true bend (the simulator's ground truth, which the firmware never sees) to the desired one where
the device's model is off; its correction stays within limit_deg; the loop running without IMU
reports latches a fault that only an explicit CLEAR_FAULTS (keep 0) clears; an out-of-range or
rule-breaking block is refused and the old one kept."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsactl import models
from tsactl.device import protocol as p
from tsactl.simboard.harness import ARM_PLANTS, SimulatedBoard

from fwutil import FW_ELF, FwLink, Nak, require_sim

pytestmark = pytest.mark.sim

CPR = 2500
SENSOR_IMU = 0x04
FAULT_MODEL = 0x80
LOOP = {name: int(getattr(p.lib, f"TSA_BEND_LOOP_{name.upper()}"))
        for name in ("enabled", "active", "integrating", "saturated", "fault_stale", "fault_absent")}
NAK_BLOCK_BEND_LOOP = int(p.lib.TSA_NAK_BLOCK_BEND_LOOP)
TARGET = (math.radians(30.0), math.radians(40.0))  # beta_d, alpha_d


def loop_link(board: SimulatedBoard, *, sensors: int = SENSOR_IMU, r0_scale: float = 1.0) -> FwLink:
    """8 ms ticks (the open-loop experiment's), the arm's motors under P control (Kp 3.6 V/rev) in
    the bending space; ``r0_scale`` puts the device's string radius off the plant's."""
    link = FwLink(board)
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0, "tick_period_us": 8000,
                               "sensors_enabled": sensors})
    r0 = p.param_defaults("channel")["tsa_r0_m"] * r0_scale
    for ch in (0, 1, 2):
        link.set_params("channel", {"stall_time_ms": 0, "kp_v_per_rev": 3.6, "kff_v_per_rps": 0.0,
                                    "limit_min_rev": -1.0, "limit_max_rev": 21.0, "tsa_r0_m": r0,
                                    "setpoint_space": p.SETPOINT_SPACES["bend"]}, channel=ch)
    link.wait_sim(0.5)  # the IMU's first reports
    return link


def true_error_deg(board: SimulatedBoard) -> float:
    """|true bend-plane vector - desired| of the plant now, deg."""
    t = board.truth()
    b, a = math.radians(float(t["bend_deg"][-1, 0])), math.radians(float(t["direction_deg"][-1, 0]))
    bd, ad = TARGET
    return math.degrees(math.hypot(b * math.cos(a) - bd * math.cos(ad), b * math.sin(a) - bd * math.sin(ad)))


def hold_target(link: FwLink, settle_s: float) -> None:
    link.call("set_setpoint", value=[TARGET[0], TARGET[1], 0.0, 0.0], mask=0x7)
    link.wait_sim(settle_s)


def test_loop_off_or_without_gain_gives_the_open_loop_targets() -> None:
    """Off (the default), and on with zero gains, the targets are the host's inverse of the
    desired bend, the straight arm at a sector boundary of the inverse included."""
    require_sim()
    targets = [TARGET, (0.0, math.pi / 2), (0.4, 2.0)]
    got: dict[str, list[list[float]]] = {"off": [], "zero gains": []}
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS, params={"imu_noise_deg": 0.0}) as board:
        link = loop_link(board)
        assert link.get_params("bend")["enabled"] == 0  # off by default
        for label in got:
            if label == "zero gains":
                link.set_params("bend", {"enabled": 1, "ki_per_s": 0.0, "kp": 0.0})
            for beta, alpha in targets:
                link.call("set_setpoint", value=[beta, alpha, 0.0, 0.0], mask=0x7)
                link.wait_sim(2.0)
                got[label].append(link.status()["setpoint_turns"][:3])
            state = link.call("get_bend_loop")
            if label == "off":
                assert state["state"] == 0 and state["updates"] == 0 and state["correction_centideg"] == [0, 0]
        link.close()
    assert state["state"] & LOOP["active"] and state["updates"] > 100  # it ran, and changed nothing
    want = [models.three_tsa_inverse(b, a) for b, a in targets]
    for label, rows in got.items():
        np.testing.assert_allclose(rows, want, atol=0.5 / CPR + 1e-4, err_msg=label)


def test_loop_on_removes_the_steady_error_of_a_wrong_model_within_its_limit() -> None:
    """The device's string radius 6 % above the plant's: the open loop under-twists and bends
    short at rest; the loop, fed by a noise-free IMU, brings the true bend to the target, and
    with a 1-deg limit it corrects by 1 deg at most."""
    require_sim()
    errors, states, setpoints, stack = {}, {}, {}, {}
    for label, loop in (("off", None), ("on", {"enabled": 1, "ki_per_s": 1.0, "limit_deg": 10.0}),
                        ("clamped", {"enabled": 1, "ki_per_s": 1.0, "limit_deg": 1.0})):
        with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS, params={"imu_noise_deg": 0.0}) as board:
            link = loop_link(board, r0_scale=1.06)
            if loop is not None:
                link.set_params("bend", loop)
            hold_target(link, 8.0)
            errors[label] = true_error_deg(board)
            states[label] = link.call("get_bend_loop")
            setpoints[label] = np.array(link.status()["setpoint_turns"][:3])
            stack[label] = int(link.call("get_diag")["stack_free_min"])
            link.close()
    assert errors["off"] > 2.0, errors  # the wrong model's steady error
    assert errors["on"] < 0.35 * errors["off"], errors
    on = states["on"]
    assert on["state"] & LOOP["active"] and on["state"] & LOOP["integrating"] and on["updates"] > 300
    assert not on["state"] & LOOP["saturated"]
    assert math.hypot(*on["correction_centideg"]) / 100.0 > 1.5  # a real correction
    clamped = states["clamped"]
    assert math.hypot(*clamped["correction_centideg"]) / 100.0 <= 1.0 + 0.02
    assert clamped["state"] & LOOP["saturated"]
    assert errors["off"] - 1.3 < errors["clamped"] < errors["off"] - 0.5, errors
    assert min(stack.values()) >= 256  # the stack-margin rule with the loop's inverses in the main loop
    # the corrections are turns on top of the open loop's targets
    assert np.abs(setpoints["on"] - setpoints["off"]).max() > 0.2


def test_silent_imu_latches_a_fault_only_clear_faults_clears() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS, params={"imu_noise_deg": 0.0}) as board:
        link = loop_link(board)
        link.set_params("bend", {"enabled": 1, "stale_ms": 200})
        hold_target(link, 1.0)
        running = link.call("get_bend_loop")
        board.imu(sleep=True)  # acknowledges, reports nothing
        link.wait_sim(0.6)
        latched = link.call("get_bend_loop")
        faults = link.status()["faults"][:3]
        board.imu(sleep=False)
        link.wait_sim(0.5)  # reports again: the fault stays
        with pytest.raises(Nak) as refused:
            link.call("set_setpoint", value=[0.3, 0.5, 0.0, 0.0], mask=0x7)
        link.set_params("bend", {"enabled": 0})  # nor does switching the loop off clear it
        with pytest.raises(Nak):
            link.call("set_setpoint", value=[0.3, 0.5, 0.0, 0.0], mask=0x7)
        link.call("clear_faults", mask=0x7, keep=0x3C)  # keeping the latched stops: not explicit
        with pytest.raises(Nak):
            link.call("set_setpoint", value=[0.3, 0.5, 0.0, 0.0], mask=0x7)
        link.call("clear_faults", mask=0x7, keep=0)
        link.call("set_setpoint", value=[0.3, 0.5, 0.0, 0.0], mask=0x7)
        cleared = link.call("get_bend_loop")
        link.close()
    assert running["state"] & LOOP["active"] and not running["state"] & LOOP["fault_stale"]
    assert latched["state"] & LOOP["fault_stale"] and not latched["state"] & LOOP["active"]
    assert all(f & FAULT_MODEL for f in faults), faults
    nak = refused.value.fields
    assert nak["error"] == int(p.lib.TSA_ERR_STATE) and nak["block"] == NAK_BLOCK_BEND_LOOP
    assert nak["field"] & LOOP["fault_stale"]
    assert not cleared["state"] & (LOOP["fault_stale"] | LOOP["fault_absent"])


def test_loop_on_with_the_imu_off_latches_absent() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        link = loop_link(board, sensors=0)
        link.set_params("bend", {"enabled": 1})
        hold_target(link, 0.2)
        state = link.call("get_bend_loop")
        with pytest.raises(Nak) as refused:
            link.call("set_setpoint", value=[0.3, 0.5, 0.0, 0.0], mask=0x7)
        row = int(link.status()["stream_next_row"])
        with pytest.raises(Nak) as refused_stream:  # the compact bending stream too, nothing appended
            link.call("stream_bend", rows=2, mask=0x7, first_row=row, row=[[0.3, 0.5], [0.31, 0.5]])
        after = link.status()
        link.close()
    assert state["state"] & LOOP["fault_absent"]
    assert refused.value.fields["field"] & LOOP["fault_absent"]
    nak = refused_stream.value.fields
    assert nak["error"] == int(p.lib.TSA_ERR_STATE) and nak["block"] == NAK_BLOCK_BEND_LOOP
    assert nak["field"] & LOOP["fault_absent"]
    assert after["stream_next_row"] == row and after["stream_rows"] == 0


def test_out_of_range_or_rule_breaking_block_is_refused_and_the_old_one_kept() -> None:
    require_sim()
    with SimulatedBoard(elf=FW_ELF, channel_plants=ARM_PLANTS) as board:
        link = loop_link(board)
        link.set_params("bend", {"ki_per_s": 2.5, "limit_deg": 4.0})
        before = link.get_params("bend")
        refusals = []
        for values in ({"ki_per_s": 25.0}, {"limit_deg": 31.0}, {"stale_ms": 10}, {"enabled": 2},
                       {"enabled": 1, "limit_deg": 0.0}, {"ki_per_s": math.nan}):
            with pytest.raises(Nak) as nak:
                link.set_params("bend", values)
            refusals.append(nak.value.fields)
        after = link.get_params("bend")
        link.close()
    assert before["ki_per_s"] == 2.5 and before["limit_deg"] == 4.0
    assert after == before
    block = int(p.lib.TSA_PARAM_BLOCK_BEND)
    assert all(r["block"] == block for r in refusals)
    errors = [p.status_name(int(r["error"])) for r in refusals]
    assert errors == ["TSA_ERR_RANGE"] * 4 + ["TSA_ERR_PARAM", "TSA_ERR_NAN"]
