"""The rig description (shared/include/tsa/rig.h, read through tsactl.native.rig) and its readers
agree: the parameter file and the firmware's compiled defaults, the simulated plants' sensors and
their wiring, the simulator's truth-record layout, the experiments' channels.

References: params/default.toml read with tomllib (not through the package), the firmware's
defaults through cffi (tsa_params_*_default), the simulator's own reports (plant_params, info)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from tsactl import experiments as ex
from tsactl.device import protocol as p
from tsactl.native.rig import RIG
from tsactl.simboard.harness import RIG_PLANTS, SimulatedBoard, SimulatorError, selftest_elf, truth_channel_fields

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_FILE = ROOT / "params" / "default.toml"


def _f32(x: float) -> np.float32:
    return np.float32(x)


def test_roles_are_distinct_channels_of_the_board():
    channels = range(4)
    assert RIG.finger_channel in channels and RIG.tcs_channel in channels
    assert len(RIG.arm_channels) == 3 and set(RIG.arm_channels) <= set(channels)
    assert RIG.tcs_channel not in RIG.arm_channels  # the gripper motor is the fourth
    assert RIG_PLANTS == {RIG.finger_channel: "finger", RIG.tcs_channel: "tcs"}


def test_the_parameter_file_and_the_firmware_defaults_are_the_rigs():
    with DEFAULT_FILE.open("rb") as fh:
        doc = tomllib.load(fh)
    g, c = p.param_defaults("global"), p.param_defaults("channel")
    # the device's defaults are the rig's sensor transfers ...
    assert g["adc0_offset_v"] == _f32(RIG.finger_v_at_0deg)
    assert g["adc0_units_per_v"] == _f32(1.0 / RIG.finger_v_per_deg)  # 22.5 deg/V
    assert g["sps_v_at_0mm"] == _f32(RIG.sps_v_at_0mm) and g["sps_v_at_225mm"] == _f32(RIG.sps_v_at_range)
    assert RIG.sps_range_mm == 225.0  # the parameter's name holds the sensor's stroke
    # ... and the file pushes the same values for every field, except the TCS channel's maximum turns
    for name, value in doc["global"].items():
        assert _f32(value) == _f32(g[name]), f"[global] {name}"
    assert sorted(doc["channel"]) == ["1", "2", "3", "4"]
    for key, fields in doc["channel"].items():
        for name, value in fields.items():
            if int(key) == RIG.tcs_channel + 1 and name == "limit_max_rev":
                assert value == RIG.tcs_max_turns, f"[channel.{key}] limit_max_rev: the rig's TCS maximum turns"
            elif name == "kp_v_per_rev" and _f32(value) != _f32(c[name]):
                # the file tunes the motors' P loop for the 8 ms tick (Fig. 2.2(a)); the firmware keeps
                # the dissertation's printed 0.27 V/rev, the ch. 2.5.3 setting of params/dynamic_test.toml
                assert _f32(value) == _f32(3.6), f"[channel.{key}] {name}"
                assert _f32(c[name]) == _f32(0.27)
            else:
                assert _f32(value) == _f32(c[name]), f"[channel.{key}] {name}"


def test_the_experiments_use_the_rigs_channels_and_limit():
    assert ex.TCS_CHANNEL == RIG.tcs_channel + 1 and ex.FINGER_CHANNEL == RIG.finger_channel + 1  # API: 1..4
    assert ex.TCS_CHANNEL_PARAMS["limit_max_rev"] == RIG.tcs_max_turns
    assert ex.finger_sensor_field() == f"sensor_adc{RIG.finger_adc_pin}_centi"


def test_truth_layout_is_read_from_the_harness_report():
    fields = ["t_s", "ch0.turns", "ch0.coils", "ch1.turns", "ch1.coils"]
    assert truth_channel_fields(fields, 2) == ("turns", "coils")
    for bad in (["t_s", "ch0.turns", "ch1.coils"], ["t_s", "ch0.turns", "ch0.turns", "ch1.turns", "ch1.turns"],
                ["t_s", "ch0.turns", "ch1.turns", "ch1.x"], ["turns"]):
        with pytest.raises(SimulatorError, match="truth record layout"):
            truth_channel_fields(bad, 2)


@pytest.mark.sim
def test_the_simulated_rig_wires_the_rigs_sensors_and_reports_its_truth_layout():
    elf = selftest_elf()
    if not elf.is_file():
        pytest.fail(f"{elf} missing: run `make sim`")
    with SimulatedBoard(elf=elf, channel_plants=RIG_PLANTS, truth_rate_hz=1000) as board:
        plants = board.info["plants"]
        finger, tcs = board.plant_params(RIG.finger_channel), board.plant_params(RIG.tcs_channel)
        board.wait_sim_time(0.01)
        names = board.truth_channel_fields
        truth = board.truth()
    assert plants[RIG.finger_channel] == "finger" and plants[RIG.tcs_channel] == "tcs"
    # the plants' sensors are the rig's, on the inputs the firmware reads (ADC pin, ADS1115 input)
    assert finger["adc_pin"] == RIG.finger_adc_pin and tcs["ads_input"] == RIG.tcs_ads_input
    assert finger["sensor_V_at_zero"] == RIG.finger_v_at_0deg and finger["sensor_max_deg"] == RIG.finger_max_deg
    assert finger["sensor_V_per_deg"] == pytest.approx(RIG.finger_v_per_deg, rel=1e-8)  # printed to 9 digits
    assert tcs["sensor_V_at_zero"] == RIG.sps_v_at_0mm and tcs["sensor_range_mm"] == RIG.sps_range_mm
    assert tcs["sensor_V_per_mm"] == pytest.approx(RIG.sps_v_per_mm, rel=1e-8)
    # the device's default ADC0 transfer inverts the simulated sensor's
    assert p.param_defaults("global")["adc0_units_per_v"] * finger["sensor_V_per_deg"] == pytest.approx(1.0, rel=1e-7)
    # the truth record: the harness's names, each once, every one an (n, 4) column
    assert len(set(names)) == len(names) and {"turns", "count", "sensor_V"} <= set(names)
    assert set(truth) == {"t_s", *names}
    n = truth["t_s"].size
    assert n > 5 and all(truth[k].shape == (n, 4) for k in names)
    assert truth["count"].dtype == np.int64
    assert np.all(np.isfinite(truth["angle_deg"][:, RIG.finger_channel]))
    assert np.all(np.isfinite(truth["length_mm"][:, RIG.tcs_channel]))


# The datasheets' and the dissertation's figures, the independent reference of the rig's newer
# constants: the FSR 400 series' typical curve (Interlink data sheet, as the Adafruit FSR guide
# tabulates it), the SparkFun BNO080 breakout's default address (SA0 high); the bicep's cam
# against ch. 5.4's three (length, angle) pairs: tests/test_bicep_geometry.py.
FSR_DATASHEET_N = (0.2, 1.0, 10.0, 100.0)
FSR_DATASHEET_OHM = (30e3, 6e3, 1e3, 250.0)


def test_the_arm_sensors_are_the_datasheets():
    assert RIG.imu_address == 0x4B
    assert RIG.fsr_adc_pins == (1, 2, 3) and RIG.finger_adc_pin not in RIG.fsr_adc_pins
    assert RIG.fsr_curve_n == FSR_DATASHEET_N and RIG.fsr_curve_ohm == FSR_DATASHEET_OHM
    assert RIG.fsr_rm_ohm == 3300.0


def test_the_device_defaults_and_the_cli_read_the_rig():
    from click.testing import CliRunner

    from tsactl.cli import main

    assert p.param_defaults("adaptive")["hx711_n_per_count"] == _f32(1.0 / RIG.hx711_counts_per_n)
    helptext = CliRunner().invoke(main, ["experiment", "scp-identify", "--help"], terminal_width=200).output
    assert f"[default: {RIG.scp_sense_ohm}]" in helptext and f"[default: {RIG.scp_sense_gain}]" in helptext


@pytest.mark.sim
def test_the_simulated_plants_default_to_the_rig():
    elf = selftest_elf()
    if not elf.is_file():
        pytest.fail(f"{elf} missing: run `make sim`")
    from tsactl.simboard.harness import ARM_PLANTS

    with SimulatedBoard(elf=elf, channel_plants=ARM_PLANTS) as board:
        arm = [board.plant_params(c) for c in RIG.arm_channels]
    with SimulatedBoard(elf=elf, channel_plants={0: "compliant", 1: "scp", 2: "bicep"}) as board:
        compliant, scp, bicep = (board.plant_params(c) for c in range(3))
    assert arm[0]["imu_address"] == RIG.imu_address and arm[0]["fsr_rm_ohm"] == RIG.fsr_rm_ohm
    assert tuple(a["fsr_adc_pin"] for a in arm) == RIG.fsr_adc_pins
    assert compliant["hx711_counts_per_N"] == RIG.hx711_counts_per_n
    assert (scp["sense_ohm"], scp["sense_gain"]) == (RIG.scp_sense_ohm, RIG.scp_sense_gain)
    assert (bicep["cam_L0_mm"], bicep["cam_L1_mm_per_rad"], bicep["cam_L2_mm_per_rad2"]) == RIG.bicep_cam_mm
    assert bicep["pot_V_at_0deg"] == RIG.bicep_pot_v_at_0deg
    assert bicep["pot_V_per_deg"] == pytest.approx((RIG.bicep_pot_v_at_180deg - RIG.bicep_pot_v_at_0deg) / 180, rel=1e-8)
