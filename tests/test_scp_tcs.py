"""Compliant SCP TCS (ch. 5.3.4, docs/tcs.md 10.6): the resistance read through the divider on ADC0
against the simulated plant's true resistance; the resistance-strain fit on synthetic data with a
known relation; the sense checks; and the shortened experiment on the simulated board, its strain
per phase, onset and transition against the plant's ground truth (not against the model fitted)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tsactl.cli import main
from tsactl.device.board import Board
from tsactl.experiments import ExperimentError, FullTelemetryBuffer, decode_field
from tsactl.experiments.scp_tcs import (ADC0_SENSE_PARAMS, ADC_V_PER_CODE, SENSE_FIELD, SENSE_UNITS_PER_V, DividerRig,
                                        check_sense_reading, fit_decays, fit_resistance, hold_segments)
from tsactl.simboard.harness import SimulatedBoard

from fwutil import FW_ELF, require_sim

C = 3  # simulator channel (API channel 4, the rig's TCS channel)


def test_fit_recovers_a_known_resistance_strain_relation_with_creep() -> None:
    rng = np.random.default_rng(3)
    strain = np.tile(np.concatenate([np.linspace(0, 55, 300), np.linspace(55, 0, 300)]), 3)
    travel = np.arange(strain.size) * 0.2  # turns travelled
    truth = (70.0, -0.3, 1.2e-3, 0.8)
    r = (truth[0] + truth[1] * strain + truth[2] * strain**2) * (1 + truth[3] * travel / 100)
    fit = fit_resistance(strain, r + rng.normal(0, 0.05, r.size), travel)
    for got, sd, want in zip(fit.coef, fit.coef_std, truth):
        assert abs(got - want) < 5 * sd + 1e-9
        assert got == pytest.approx(want, rel=0.05)
    assert fit.rms_ohm == pytest.approx(0.05, rel=0.1)
    # the inverse gives the strain back from the noise-free resistance
    est = fit.strain_from_resistance(r, travel)
    assert np.max(np.abs(est - strain)) < 0.3


def test_decay_fit_finds_a_known_transient_in_the_holds() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(0, 40, 0.016)
    setpoint = np.interp(t, [0, 5, 15, 20, 30, 40], [0, 30, 30, 0, 0, 0])  # holds 5-15 s and 20-40 s
    r = np.full(t.size, 70.0)
    for start, amp in ((5.0, -2.0), (20.0, 1.5)):
        after = t >= start
        r[after] += amp * np.exp(-(t[after] - start) / 2.5) * (t[after] < start + 10 if start == 5.0 else 1)
    quantised = np.round((r + rng.normal(0, 0.05, t.size)) / 0.27) * 0.27
    holds = hold_segments(t, setpoint)
    assert [round(float(t[h][0]), 1) for h in holds] == [5.0, 20.0]
    decays = fit_decays(t, setpoint, quantised, holds)
    assert [d.amplitude_ohm for d in decays] == pytest.approx([-2.0 * np.exp(-0.1 / 2.5), 1.5 * np.exp(-0.1 / 2.5)],
                                                               abs=0.15)
    assert [d.tau_s for d in decays] == pytest.approx([2.5, 2.5], rel=0.15)


def test_a_missing_open_or_shorted_resistance_sensor_is_a_clear_error() -> None:
    rig = DividerRig(68.0, 1.0, 5.0, 220.0)
    with pytest.raises(ExperimentError, match="no resistance reading"):
        check_sense_reading(np.full(50, np.nan), rig)
    with pytest.raises(ExperimentError, match="divider is open"):
        check_sense_reading(np.zeros(50), rig)
    with pytest.raises(ExperimentError, match="shorted"):
        check_sense_reading(np.full(50, 5.0 - ADC_V_PER_CODE), rig)
    check_sense_reading(np.full(50, 2.5), rig)  # a string of about Rs


def test_the_command_refuses_a_log_whose_resistance_sensor_reads_open(tmp_path: Path) -> None:
    t = np.arange(0, 20, 0.016)
    turns = np.interp(t, [0, 5, 10, 15, 20], [0, 30, 0, 30, 0])
    log = tmp_path / "open.csv"
    cols = [t, turns, 0.5 * turns, turns, np.zeros_like(t), np.zeros_like(t)]  # ADC0 at 0 V: the divider open
    np.savetxt(log, np.column_stack(cols), delimiter=",", comments="",
               header="time_s,turns,contraction_mm,setpoint_turns,effort_V,sense_V")
    (tmp_path / "open.csv.json").write_text(json.dumps({"rig": {"sense_ohm": 68.0, "sense_gain": 1.0,
                                                                 "excitation_V": 5.0, "length_mm": 220.0}}))
    r = CliRunner().invoke(main, ["experiment", "scp-tcs", "--from-log", str(log), "--out", str(tmp_path / "o")])
    assert r.exit_code != 0
    assert "divider is open" in r.output


def _sense_volts(dev: Board) -> np.ndarray:
    raw = dev.telemetry()[SENSE_FIELD]
    return decode_field(SENSE_FIELD, raw) / SENSE_UNITS_PER_V


@pytest.mark.sim
def test_resistance_read_on_adc0_matches_the_plant_within_one_adc_code() -> None:
    require_sim()
    quiet = {"noise_ohm": 0.0, "transient_tau_s": 0.01}  # a static reading to compare at a hold
    with SimulatedBoard(elf=FW_ELF, channel_plants={C: "scp_tcs"}, params={C: quiet}, truth_rate_hz=50,
                        speed=0) as sim, Board.connect(sim.url) as dev:
        dev.tlm = FullTelemetryBuffer()
        rig = DividerRig.from_sim(sim, C + 1)
        dev.set_params("global", {**ADC0_SENSE_PARAMS, "lease_timeout_ms": 0})
        dev.set_params("channel", {"kp_v_per_rev": 8.0, "kff_v_per_rps": 1.9, "limit_max_rev": 45.0}, channel=C + 1)
        dev.set_telemetry(1)
        seen, errors = [], []
        for turns in (0.0, 15.0, 27.0, 33.0, 38.0, 20.0):
            dev.hold({C + 1: turns})
            sim.wait_sim_time(4.0)
            dev.telemetry(clear=True)
            sim.wait_sim_time(0.3)
            read = rig.resistance_ohm(_sense_volts(dev))
            true = float(sim.truth()["resistance_ohm"][-1, C])
            code = rig.resolution_ohm(true)
            assert np.all(np.isfinite(read))
            errors.append((float(np.median(read)) - true) / code)
            assert abs(errors[-1]) <= 1.0, (turns, read, true, code)
            seen.append(true)
        assert max(seen) - min(seen) > 5.0  # the holds span the resistance's range, not one value
        print("read - true in ADC codes:", np.round(errors, 2))


@pytest.mark.sim
def test_experiment_shortened_on_the_simulated_board_finds_the_plants_phases(tmp_path: Path) -> None:
    require_sim()
    out = tmp_path / "scp-tcs"
    r = CliRunner().invoke(main, ["experiment", "scp-tcs", "--sim", "--cycles", "3", "--rate", "4", "--hold-s", "1",
                                  "--max-turns", "36", "--out", str(out), "--quiet"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    s = json.loads((out / "scp_tcs.json").read_text())
    truth = s["truth"]
    step = 4.0 * 0.016  # turns per telemetry row at 4 rev/s, 16 ms tick
    for c in s["cycles"]:
        assert c["onset_turns"] == pytest.approx(truth["coil_onset_turns"], abs=3 * step)
        assert c["transition_turns"] == pytest.approx(truth["transition_turns"], abs=3 * step)
        # the length sensor's 0.14 mm steps on ~220 mm are 0.06 %
        assert c["twisting_strain_pct"] == pytest.approx(truth["onset_strain_pct"], abs=0.3)
        assert c["coiling_strain_pct"] == pytest.approx(truth["peak_strain_pct"] - truth["onset_strain_pct"], abs=0.3)
    # the resistance read on ADC0 follows the plant's: on average within one ADC code (~0.28 ohm), every
    # row within a few (the plant's 0.1 ohm contact noise on top, and the rows taken while moving)
    code = s["resistance_resolution_ohm"]
    assert abs(truth["resistance_read_minus_true_ohm"]["mean"]) < code
    assert truth["resistance_read_minus_true_ohm"]["max_abs"] < 4 * code
    # the strain read (SPS-L225-HALS, 0.14 mm steps) is the plant's at every hold
    log = np.genfromtxt(out / "scp_tcs.csv", delimiter=",", names=True)
    held = np.concatenate([[False], np.abs(np.diff(log["turns"])) < 1e-9])
    read = 100.0 * log["contraction_mm"][held] / s["rig"]["length_mm"]
    assert held.sum() > 100
    assert np.max(np.abs(read - log["truth_strain_pct"][held])) <= 100.0 * 0.14 / s["rig"]["length_mm"] + 0.01
    # self-sensing on the validation cycle: the strain from the resistance within a few % of the truth
    v = s["validation"]
    assert v["vs_truth"]["rms_pct"] < 5.0 and v["vs_measured"]["rms_pct"] < 5.0
    assert s["fit"]["coef"][1] < 0  # the contacts: the resistance falls as the string contracts
    assert "11.25" in r.output or "dissertation" in json.dumps(s)
    # --from-log re-analyses the written log to the same figures
    r2 = CliRunner().invoke(main, ["experiment", "scp-tcs", "--from-log", str(out / "scp_tcs.csv"), "--json",
                                   "--out", str(tmp_path / "again")], catch_exceptions=False)
    assert r2.exit_code == 0, r2.output
    s2 = json.loads(r2.output)
    assert s2["twisting_strain_pct"] == pytest.approx(s["twisting_strain_pct"])
    assert s2["validation"]["vs_measured"]["rms_pct"] == pytest.approx(v["vs_measured"]["rms_pct"])
