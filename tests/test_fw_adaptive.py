"""The adaptive setpoint space on the simulated board (firmware/src/adaptive.cpp, docs/adaptive.md
"On the device"): the compliant TSA plant of ch. 4 on channel 1 (host/sim/plant_compliant.c) with
its length sensor on the ADS1115 and its load cell on the HX711 (host/sim/hx711.c).

References, independent of the firmware: the HX711 datasheet (24-bit two's complement, 10 or 80
conversions a second, gain 128 with 25 pulses and 64 with 27, DOUT high while no data), the
plant's true force, length and psi2 (its read-only parameters), and the desired lengths sent."""

from __future__ import annotations

import numpy as np
import pytest

from tsactl.device import protocol as p
from tsactl.device.board import Board, DeviceRefused
from tsactl.experiments.adaptive import AdaptiveRig, PSI_NAMES, run_one, setup, sim_plant_params
from tsactl.runs.trajectory import Trajectory
from tsactl.simboard.harness import SimulatedBoard

from fwutil import FW_ELF, require_sim

pytestmark = pytest.mark.sim
RIG = AdaptiveRig()
CH = RIG.channel
lib = p.lib


def _board(**plant: float) -> SimulatedBoard:
    return SimulatedBoard(elf=FW_ELF, channel_plants={CH - 1: "compliant"},
                          params={CH - 1: {**sim_plant_params(RIG), **plant}}, truth_rate_hz=200.0)


def _connect(sim: SimulatedBoard) -> Board:
    b = Board.connect(sim.url, reset=False)
    b.sim = sim
    return b


def _true_length(sim: SimulatedBoard, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    truth = sim.truth()
    keep = (truth["t_s"] >= t0) & (truth["t_s"] <= t1)
    return truth["t_s"][keep], truth["length_mm"][keep, CH - 1] * 1e-3


def test_hx711_conversions_follow_the_datasheet_protocol() -> None:
    """80 conversions a second (RATE high), each read in full (25 pulses: no short read), the code
    the plant's force x its counts per N at gain 128; 27 pulses select gain 64 (the code halves); at
    10 Hz the rate drops eightfold; an absent chip keeps DOUT high and is never read."""
    require_sim()
    with _board(hx711_noise_counts=0.0, load_amp_N=0.0, load_mean_N=5.0) as sim:
        b = _connect(sim)
        # the harness runs on between a command and the next time read: windows of 2 s, +-2 conversions
        sim.wait_sim_time(0.2)  # past the boot
        s0 = sim.command("hx711")
        sim.wait_sim_time(2.0)
        s1 = sim.command("hx711")
        assert s1["conversions"] - s0["conversions"] == pytest.approx(160, abs=2), (s0, s1)
        assert s1["reads"] - s0["reads"] >= s1["conversions"] - s0["conversions"] - 1  # every conversion read
        assert s1["short_reads"] == 0 and s1["gain"] == 128
        counts_per_n = sim.plant_params(CH - 1)["hx711_counts_per_N"]
        a = b.adaptive()
        assert a["hx711_code"] == pytest.approx(5.0 * counts_per_n, abs=1)  # 24-bit code through the firmware
        b.set_params("adaptive", {"hx711_pulses": 27})
        sim.wait_sim_time(0.1)
        assert sim.command("hx711")["gain"] == 64
        assert b.adaptive()["hx711_code"] == pytest.approx(5.0 * counts_per_n / 2, abs=1)
        sim.set_params(CH - 1, hx711_offset_counts=-200000.0)  # a negative code: two's complement
        sim.wait_sim_time(0.1)
        assert b.adaptive()["hx711_code"] == pytest.approx((5.0 * counts_per_n - 200000.0) / 2, abs=1)
        sim.set_params(CH - 1, hx711_rate_hz=10.0)
        s0 = sim.command("hx711")
        sim.wait_sim_time(2.0)
        s1 = sim.command("hx711")
        assert s1["conversions"] - s0["conversions"] == pytest.approx(20, abs=2)
        sim.set_params(CH - 1, hx711_present=0.0)
        sim.wait_sim_time(0.2)
        n = b.adaptive()["hx711_samples"]
        sim.wait_sim_time(0.5)
        assert b.adaptive()["hx711_samples"] == n and sim.command("hx711")["dout"] == 1
        b.close()


def _refusal(b: Board, value: float) -> dict:
    with pytest.raises(DeviceRefused) as exc:
        b.hold({CH: value})
    return exc.value.nak


def test_the_mode_refuses_to_start_without_a_force_or_a_length_reading_and_says_why() -> None:
    require_sim()
    with _board(hx711_present=0.0) as sim:
        b = _connect(sim)
        setup(b, RIG)
        nak = _refusal(b, 0.175)
        assert (nak["error"], nak["block"], nak["field"]) == (lib.TSA_ERR_STATE, lib.TSA_NAK_BLOCK_ADAPTIVE,
                                                              lib.TSA_ADAPTIVE_CHECK_NO_FORCE)
        assert "HX711" in p.nak_description(nak)
        sim.set_params(CH - 1, hx711_present=1.0)
        b.set_params("global", {"sensors_enabled": 0})  # the length sensor off
        sim.wait_sim_time(0.4)
        nak = _refusal(b, 0.175)
        assert nak["field"] == lib.TSA_ADAPTIVE_CHECK_NO_LENGTH
        assert "length" in p.nak_description(nak)
        b.set_params("global", {"sensors_enabled": int(lib.TSA_SENSOR_ADS1115)})
        sim.wait_sim_time(0.4)
        b.hold({CH: 0.175})  # both readings: it starts
        assert b.adaptive()["state"] == lib.TSA_ADAPTIVE_RUNNING
        b.close()


def test_a_sensor_that_stops_answering_brakes_the_channel_and_latches() -> None:
    require_sim()
    with _board() as sim:
        b = _connect(sim)
        setup(b, RIG)
        b.hold({CH: 0.175})
        sim.wait_sim_time(0.5)
        assert b.adaptive()["state"] == lib.TSA_ADAPTIVE_RUNNING
        sim.set_params(CH - 1, hx711_present=0.0)
        sim.wait_sim_time(0.5)  # > sensor_timeout_ms (300)
        a, st = b.adaptive(), b.status()
        assert (a["state"], a["check"]) == (lib.TSA_ADAPTIVE_STOPPED, lib.TSA_ADAPTIVE_CHECK_FORCE_LOST)
        assert p.DRIVE_NAMES[st["drive"][CH - 1]] == "braked" and st["faults"][CH - 1] & p.FAULT_BITS["model"]
        sim.set_params(CH - 1, hx711_present=1.0)
        sim.wait_sim_time(0.3)
        assert b.adaptive()["state"] == lib.TSA_ADAPTIVE_STOPPED  # latched: the sensor back is not enough
        assert _refusal(b, 0.175)["field"] == lib.TSA_ADAPTIVE_CHECK_FAULTED
        b.clear_faults([CH])
        assert b.adaptive()["state"] == lib.TSA_ADAPTIVE_IDLE
        b.hold({CH: 0.175})
        assert b.adaptive()["state"] == lib.TSA_ADAPTIVE_RUNNING
        b.close()


def test_mrac_discrete_form_tracks_a_step_and_a_sine_on_the_board() -> None:
    """Step 0.175 -> 0.179 m held: within 0.2 mm of it 1.5 s later (true length). Sine 0.175 +
    0.005 sin(2 t): true mean |X - Xd| below 0.3 mm after the first 0.5 s (PC and PCFF on the
    same reference: about 0.45 and 0.35 mm, docs/adaptive.md)."""
    require_sim()
    with _board(load_amp_N=0.0) as sim:
        b = _connect(sim)
        setup(b, RIG)
        b.hold({CH: 0.175})
        sim.wait_sim_time(1.0)
        b.hold({CH: 0.179})
        t0 = sim.sim_time_s()
        sim.wait_sim_time(2.0)
        t, x = _true_length(sim, t0 + 1.5, t0 + 2.0)
        assert t.size and np.max(np.abs(x - 0.179)) < 2e-4, np.max(np.abs(x - 0.179))
        b.diag()  # a new measurement window
        res = run_one(b, sim, RIG, "MRAC", 4.0, name="sine")
        diag = b.diag()
        assert res.true_err_mean_m < 3e-4, res.true_err_mean_m
        assert res.err_mean_m < 3e-4  # the device's own figure (length sensor)
        # the tick holds its 8 ms period: no period lost, the longest whole tick (the MRAC part,
        # about 107,000-115,000 cycles, and the nested interrupts) shorter than it
        assert diag["tick_period_cycles"] == RIG.tick_period_us * 16
        assert diag["tick_overruns"] == 0
        assert res.cycles_max <= diag["tick_cycles_max"] < diag["tick_period_cycles"], (res.cycles_max, diag)
        b.close()


def test_the_estimator_on_the_board_moves_the_dominant_term_to_the_plant() -> None:
    """From initial estimates 1.5x the plant's, 12 s of PCFF on two sines (12 mm): psi22 (the voltage
    per rad/s, back-EMF included: the term that carries the regression at these speeds) ends within
    20 % of the simulator's true value (it starts 50 % off; the Coulomb friction the model leaves out
    biases it by about +12 %). The others are not identified on the
    board (psi21, and psi23/psi24 behind regressors of 1e-7 m, nearly collinear): docs/adaptive.md,
    "On the device"."""
    require_sim()
    with _board() as sim:
        b = _connect(sim)
        defaults = p.param_defaults("adaptive")
        setup(b, RIG, psi2={k: float(defaults[k]) * 1.5 for k in PSI_NAMES})
        res = run_one(b, sim, RIG, "PCFF", 12.0, name="estimation", estimation=True)
        truth = sim.plant_params(CH - 1)["psi22"]
        assert abs(res.psi2[1] / truth - 1.0) < 0.20, (res.psi2[1], truth)
        assert b.adaptive()["updates"] > 12.0 / (4 * RIG.tick_period_us * 1e-6) * 0.9  # every 4th tick
        b.close()
