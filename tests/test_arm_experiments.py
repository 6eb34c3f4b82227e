"""The chapter-2 experiments (tsactl experiment arm-*) shortened on the simulated board with the
arm plant, each figure checked against the simulator's ground truth (the plant's true turns,
bend, direction, force and bridge volts), never against the model the figure tests: what the
board measured (encoder turns, the IMU's bend and direction, the recorded volts) agrees with the
truth within the sensors' stated errors, so the figure computed from the measurement is the
figure of the plant; and the plant differs from the model (the model's error against the truth
is not zero). The records come from the library (ArmSession + tsactl.experiments.arm), one CLI
run per command family checks the command's own path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tsactl import models
from tsactl.device.board import Board
from tsactl.experiments import arm
from tsactl.experiments import arm_analysis as an
from tsactl.experiments.arm_session import ARM_CHANNELS, ArmRecording, ArmSession
from tsactl.runs import trajectory as tj
from tsactl.simboard.harness import ARM_PLANTS, scripted_board

from fwutil import require_sim

pytestmark = pytest.mark.sim

#: the BNO080's stated accuracy (the simulator's default seeded error, docs/simulator.md)
IMU_DEG = 3.5
ONE_COUNT = 1.0 / 2500


def arm_session(tick_us: int, **session_kw):
    """A simulated board with the arm plant and an ArmSession on it: ``with arm_session(us) as (sim, s)``."""
    import contextlib

    @contextlib.contextmanager
    def cm():
        require_sim()
        with scripted_board(tick_period_s=tick_us * 1e-6, channel_plants=ARM_PLANTS, truth_rate_hz=200.0) as sim:
            with Board.connect(sim.url, reset=False, reply_timeout_s=5.0) as board:
                yield sim, ArmSession(board, sim=sim, tick_period_us=tick_us, **session_kw)
    return cm()


def check_measurement(rec: ArmRecording, channels=ARM_CHANNELS) -> None:
    """The encoder turns are the plant's within a count (and the clock alignment right); the IMU's
    bend is the true bend at its sample time within the stated accuracy."""
    for c in channels:
        assert np.max(np.abs(rec[f"ch{c}_turns"] - rec[f"true_ch{c}_turns"])) < 3 * ONE_COUNT + 2e-3, c
    e = rec["imu_bend_deg"] - rec["true_bend_at_imu_deg"]
    assert np.isfinite(e).mean() > 0.95
    assert np.sqrt(np.nanmean(e ** 2)) < IMU_DEG


@pytest.fixture(scope="module")
def characterisation_log(tmp_path_factory) -> Path:
    """Steps 3 -> 8 -> 3 (1 rev, 2 s pauses) on TSA 1: the record of arm-characterisation,
    arm-single-tsa and arm-force."""
    traj = arm.characterisation_trajectory(3.0, 8.0, 1.0, 2.0)
    with arm_session(16000) as (_sim, s):
        rec = arm.run_characterisation(s, traj)
        assert s.underran() == []
    return rec.write(tmp_path_factory.mktemp("arm") / "arm-characterisation.csv")


def test_characterisation_settling_against_the_true_motor_and_bend(characterisation_log: Path) -> None:
    rec = ArmRecording.read(characterisation_log)
    check_measurement(rec, (1,))
    r = arm.characterisation_summary(rec)
    s = r.summary
    assert s["steps"] == 10 and s["levels_turns"] == [3, 4, 5, 6, 7, 8, 7, 6, 5, 4, 3]
    starts, _ = an.step_times(rec.time_s, rec["ch1_setpoint_turns"], 0.01)
    true_ts = an.step_settling(rec.time_s, rec["true_ch1_turns"], starts)
    # the motor angle's settling from the encoder is the true shaft's within two ticks
    np.testing.assert_allclose(s["theta_settling_s"][1:], true_ts[1:], atol=2 * 0.016 + 1e-9)
    assert 0.5 < s["theta_settling_median_s"] < 2.0  # settled inside the 2 s pauses, not instantly
    # the bend at rest from the IMU is the true bend at rest within the IMU's accuracy
    true_hold = an.hold_values(rec.time_s, rec["true_bend_deg"], starts, arm.HOLD_WINDOW_S)
    assert np.max(np.abs(np.asarray(s["beta_hold_deg"]) - true_hold)) < 2 * IMU_DEG
    assert np.all(np.diff(true_hold[:6]) > 0)  # twisting bends the arm further
    # the true bend rings after a step at low angles: settling takes longer than the motor's
    assert s["true_beta_settling_median_s"] > s["theta_settling_median_s"] - 0.1


def test_single_tsa_errors_against_the_true_bend(characterisation_log: Path) -> None:
    rec = ArmRecording.read(characterisation_log)
    s = arm.single_tsa_summary(rec).summary
    # the IMU's figure is the true-bend figure within the IMU's accuracy
    assert abs(s["error_2_7_deg"] - s["true_error_2_7_deg"]) < IMU_DEG
    assert abs(s["error_2_9_deg"] - s["true_error_2_9_deg"]) < IMU_DEG
    # the plant is not the model (friction, stretch): (2.7) misses the true bend at rest, a little
    assert 0.02 < s["true_error_2_7_deg"] < 3.0
    # and the alternative (2.8)-(2.9) misses it by more (it doubles the outer arc's contraction)
    assert s["true_error_2_9_deg"] > 2 * s["true_error_2_7_deg"]
    # the reference of (2.7): beta = (C - s)/R on the true turns at rest, in numpy
    starts, _ = an.step_times(rec.time_s, rec["ch1_setpoint_turns"], 0.01)
    th = an.hold_values(rec.time_s, rec["true_ch1_turns"], starts, arm.HOLD_WINDOW_S) * 2 * math.pi
    P = models.TABLE_2_2
    beta = np.degrees(np.clip((P.L0_m - np.sqrt(P.L0_m ** 2 - (th * P.r0_m) ** 2) - P.slack_m) / P.R_m, 0, None))
    np.testing.assert_allclose(s["model_2_7_deg"], beta, atol=0.05)


def test_cli_analyses_a_log_without_a_board(characterisation_log: Path, tmp_path: Path) -> None:
    from tsactl.cli import main

    out = tmp_path / "single"
    res = CliRunner().invoke(main, ["experiment", "arm-single-tsa", "--from-log", str(characterisation_log), "--out",
                                    str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "arm-single-tsa.json").read_text())
    assert summary["figures"][0][2] == "1.82 deg" and (out / "arm-single-tsa.png").is_file()
    assert summary["error_2_7_deg"] == pytest.approx(arm.single_tsa_summary(ArmRecording.read(characterisation_log))
                                                     .summary["error_2_7_deg"])


def test_force_fit_against_the_true_string_force(characterisation_log: Path) -> None:
    """The FSR forces from the telemetry's FSR codes (fsr1_N .. fsr3_N)."""
    rec = ArmRecording.read(characterisation_log)
    assert rec.meta["fsr_source"] == "telemetry"
    s = arm.force_summary(rec).summary
    # the FSR's forces at rest are the plant's within the sensor's resolution (~0.07 N a count)
    assert s["fsr_error_mean_N"] < 0.5
    assert s["a_N_per_m"] == pytest.approx(s["true_a_N_per_m"], rel=0.1)
    assert s["intercept_N"] == pytest.approx(s["true_intercept_N"], abs=1.0)
    assert abs(s["mean_error_N"] - s["true_mean_error_N"]) < 0.5
    # the plant's force loop: twisting above untwisting (a width the linear law has none of)
    assert s["true_hysteresis_max_N"] > 0.2 and s["hysteresis_max_N"] > 0.1


def test_force_columns_come_from_the_telemetry_every_frame(characterisation_log: Path) -> None:
    rec = ArmRecording.read(characterisation_log)
    assert rec.meta["fsr_source"] == "telemetry"
    f, tf = rec["fsr1_N"], rec["true_force1_N"]
    assert np.isfinite(f).mean() > 0.95
    taut = tf > 1.0  # the FSR-404 reads from 0.2 N; the slack string presses it less
    assert np.median(np.abs(f[taut] - tf[taut])) < 0.3


def test_multi_tsa_against_the_true_bend_and_direction() -> None:
    traj = arm.multi_tsa_trajectory(count=3, hold_s=3.0, seed=2)
    with arm_session(16000) as (_sim, s):
        rec = arm.run_multi_tsa(s, traj)
        assert s.underran() == []
    check_measurement(rec)
    assert np.max(np.abs(rec["ch2_turns"])) < 0.05  # TSA 2 stays untwisted
    r = arm.multi_tsa_summary(rec).summary
    assert abs(r["beta_error_deg"] - r["true_beta_error_deg"]) < IMU_DEG
    assert abs(r["alpha_error_deg"] - r["true_alpha_error_deg"]) < 3 * IMU_DEG
    # the plant differs from the forward model (dynamics in the moves, friction at rest)
    assert r["true_beta_error_deg"] > 0.1
    # the IMU's direction is the true direction where the arm is bent
    bent = rec["true_bend_deg"] > 10
    assert bent.sum() > 50
    assert np.mean(np.abs(an.wrap_deg(rec["imu_direction_deg"][bent] - rec["true_direction_deg"][bent]))) < 3 * IMU_DEG


def test_open_loop_through_the_bending_space_against_the_true_bend() -> None:
    traj = tj.random_bends(3.0, 3, seed=5)
    with arm_session(8000) as (_sim, s):
        rec = arm.run_open_loop(s, traj)
        assert s.underran() == []
        spaces = [s.board.get_params("channel", c)["setpoint_space"] for c in ARM_CHANNELS]
    assert spaces == [0, 0, 0]  # back in the turns space after the run
    check_measurement(rec)
    # the device played the bending rows: its turns setpoints are the inverse of the desired rows
    want = models.three_tsa_inverse(np.radians(rec["desired_bend_deg"]), np.radians(rec["desired_direction_deg"]))
    sp = np.column_stack([rec[f"ch{c}_setpoint_turns"] for c in ARM_CHANNELS])
    agree = np.all(np.abs(sp - want) < ONE_COUNT + 1e-3, axis=1)
    assert agree.mean() > 0.95  # all but the ticks where a new row and the telemetry cross
    r = arm.open_loop_summary(rec).summary
    assert r["targets"] == 4
    assert abs(r["beta_error_deg"] - r["true_beta_error_deg"]) < IMU_DEG
    assert abs(r["alpha_error_deg"] - r["true_alpha_error_deg"]) < 3 * IMU_DEG
    assert r["true_beta_error_deg"] > 0.2  # open loop on a plant with dynamics and friction misses


def velocity_record() -> ArmRecording:
    traj = arm.velocity_trajectory(3.6, 5.0, 1.0)
    with arm_session(16000) as (_sim, s):
        rec = arm.run_velocity(s, traj)
        after = s.board.get_params("channel", 1)
    assert after["kp_v_per_rev"] == pytest.approx(3.6) and after["max_effort_v"] == pytest.approx(12.0)
    return rec


def test_velocity_step_against_the_true_motor_and_bend() -> None:
    """The 3.6 V step, open loop in the voltage setpoint space."""
    rec = velocity_record()
    check_measurement(rec, (1,))
    on = rec["ch1_effort_V"] > 1.0
    np.testing.assert_allclose(rec["true_ch1_volts"][on][5:-5], 3.6, atol=0.1)
    r = arm.velocity_summary(rec, window_s=1.0).summary
    true_speed = np.polyfit(rec.time_s[on][-60:], rec["true_ch1_turns"][on][-60:], 1)[0]
    assert r["speed_rev_s"] == pytest.approx(true_speed, abs=0.02)
    assert 1.6 < r["speed_rev_s"] < 2.0  # the 3.6 V step's 1.90 rev/s less the string load
    for name in ("complete", "conventional", "linearised"):
        assert abs(r[f"{name}_deg_s"] - r[f"true_{name}_deg_s"]) < 2 * r["imu_rate_error_mean_deg_s"] + 0.5


def test_velocity_step_streams_the_voltage_space() -> None:
    rec = velocity_record()
    assert rec.meta["space"] == "volts" and "step" not in rec.meta
    on = rec.time_s < 5.0
    np.testing.assert_allclose(rec["true_ch1_volts"][on][5:], 3.6, atol=0.1)
    np.testing.assert_allclose(rec["true_ch1_volts"][rec.time_s > 5.2], 0.0, atol=0.05)


def test_dynamics_replay_uses_the_applied_volts() -> None:
    traj = arm.dynamics_trajectory((3.0, 4.0, 6.0, 4.0), hold_s=4.0)
    with arm_session(40000, channel_params={"kp_v_per_rev": 0.27}) as (_sim, s):  # ch. 2.5.3's period
        rec = arm.run_dynamics(s, traj)
        assert s.underran() == []
    check_measurement(rec, (1,))
    # the recorded effort is the voltage the bridge applied (the replay's input)
    # (but at the ticks of a setpoint step, where the frame's instant and the bridge's change meet)
    diff = np.abs(rec["ch1_effort_V"] - rec["true_ch1_volts"])
    assert np.median(diff) < 0.02 and np.mean(diff < 0.05) > 0.9
    r = arm.dynamics_summary(rec)
    s = r.summary
    # the replay is (2.35) itself: the scipy reference of test_arm_analysis integrated under the same volts
    np.testing.assert_allclose(r.summary["_replay"]["complete"][0], rec["ch1_turns"][0])
    assert s["complete_rev"] > 0.01  # the plant (its J, the stiffening, the friction loop) is not the model
    assert s["complete_rev"] < 0.2 * s["theta_range_rev"] + 0.5
    assert s["linearised_rev"] != s["complete_rev"]


def test_cli_open_loop_on_the_simulated_board_writes_log_summary_plot(tmp_path: Path) -> None:
    require_sim()
    from tsactl.cli import main

    out = tmp_path / "ol"
    res = CliRunner().invoke(main, ["experiment", "arm-open-loop", "--sim", "--count", "2", "--hold-s", "2.5",
                                    "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert "2.21 deg" in res.output and "5.15 deg" in res.output
    summary = json.loads((out / "arm-open-loop.json").read_text())
    assert summary["where"] == "simulated board" and summary["underruns_total"] == 0
    rec = ArmRecording.read(out / "arm-open-loop.csv")
    assert abs(summary["beta_error_deg"] - summary["true_beta_error_deg"]) < IMU_DEG
    assert rec.time_s[-1] > 7.0 and (out / "arm-open-loop.png").is_file()


def test_an_interrupted_run_keeps_what_it_recorded_and_holds() -> None:
    import threading

    from tsactl.experiments import ExperimentInterrupted

    traj = arm.multi_tsa_trajectory(count=20, hold_s=3.0, seed=3)
    with arm_session(16000) as (sim, s):
        s.move_to({1: 3.0, 3: 3.0}, hold_s=0.5)
        t0 = sim.sim_time_s()
        watcher = threading.Thread(target=lambda: (sim.wait_until(t0 + 4.0), s.stop.set()), daemon=True)
        watcher.start()
        with pytest.raises(ExperimentInterrupted) as info:
            s.run(traj, "arm-multi-tsa", move_first=False)
        watcher.join(timeout=10)
        held = np.asarray(s.board.status()["setpoint_turns"])[:3]
        sim.wait_sim_time(2.0)
        st = s.board.status()
        later, measured = np.asarray(st["setpoint_turns"])[:3], np.asarray(st["measured_turns"])[:3]
    rec = info.value.recording
    assert rec is not None and rec.meta["status"] == "interrupted"
    assert 2.0 < rec.time_s[-1] < traj.duration_s / 2  # what played before the stop, not the whole run
    # the channels hold where they were stopped, and the motors stay there
    np.testing.assert_array_equal(later, held)
    np.testing.assert_allclose(measured, held, atol=0.1)
    assert not np.allclose(held[[0, 2]], 3.0, atol=0.2)  # stopped mid-run, not at the start


def test_cli_open_loop_compare_runs_the_same_trajectory_with_the_imu_loop(tmp_path: Path) -> None:
    """--compare: the trajectory open loop, then with the device's IMU loop on ([bend] of
    --loop-params); both logs, the two summaries, the loop's state from the device; the loop's
    targets differ from the open loop's inverse by its bounded correction only."""
    require_sim()
    from tsactl.cli import main

    params = tmp_path / "loop.toml"
    params.write_text("[bend]\nki_per_s = 2.0\nlimit_deg = 5.0\nsettle_ms = 500\n")
    out = tmp_path / "cmp"
    res = CliRunner().invoke(main, ["experiment", "arm-open-loop", "--sim", "--count", "2", "--hold-s", "4",
                                    "--compare", "--loop-params", str(params), "--imu-noise-deg", "0",
                                    "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert "open loop / IMU loop" in res.output and "2.21 deg" in res.output
    summary = json.loads((out / "arm-open-loop.json").read_text())
    assert set(summary) >= {"open_loop", "imu_loop", "imu_loop_device"}
    device = summary["imu_loop_device"]
    assert device["params"]["limit_deg"] == 5.0 and device["params"]["enabled"] == 1
    assert device["updates"] > 100 and math.hypot(*device["correction_deg"]) <= 5.0 + 0.02
    open_rec = ArmRecording.read(out / "arm-open-loop.csv")
    loop_rec = ArmRecording.read(out / f"{arm.IMU_LOOP_RUN}.csv")
    for rec in (open_rec, loop_rec):
        check_measurement(rec)
    np.testing.assert_array_equal(open_rec["desired_bend_deg"][:100], loop_rec["desired_bend_deg"][:100])
    want = models.three_tsa_inverse(np.radians(loop_rec["desired_bend_deg"]),
                                    np.radians(loop_rec["desired_direction_deg"]))
    sp = np.column_stack([loop_rec[f"ch{c}_setpoint_turns"] for c in ARM_CHANNELS])
    moved = np.abs(sp - want).max(axis=1)
    assert 2 * ONE_COUNT < np.quantile(moved, 0.99) < 2.5  # corrected, by a few degrees' worth of turns
    for run in ("open_loop", "imu_loop"):
        assert summary[run]["true_beta_error_at_rest_deg"] is not None


def test_imu_loop_removes_the_steady_error_of_a_wrong_model_on_the_same_trajectory() -> None:
    """The device's string radius 6 % above the plant's (the open loop under-twists) and a
    noise-free IMU: the same random bends open loop and with the IMU loop; at the end of each
    hold the loop's true bend is much nearer the target than the open loop's."""
    import contextlib

    require_sim()
    from tsactl.device import protocol as p

    wrong = {"tsa_r0_m": p.param_defaults("channel")["tsa_r0_m"] * 1.06}
    traj = tj.random_bends(8.0, 3, seed=3)
    with contextlib.ExitStack() as stack:
        sim = stack.enter_context(scripted_board(tick_period_s=8e-3, channel_plants=ARM_PLANTS, truth_rate_hz=200.0,
                                                 params={0: {"imu_noise_deg": 0.0}}))
        board = stack.enter_context(Board.connect(sim.url, reset=False, reply_timeout_s=5.0))
        s = ArmSession(board, sim=sim, tick_period_us=8000, channel_params=wrong)
        rec_open, rec_loop = arm.run_open_loop_compare(s, traj, imu_loop={"ki_per_s": 1.5})
        assert s.underran() == []
    r = arm.open_loop_compare_summary(rec_open, rec_loop).summary
    off, on = r["open_loop"], r["imu_loop"]
    assert off["true_beta_error_at_rest_deg"] > 1.0, off  # the wrong model's steady error
    assert on["true_beta_error_at_rest_deg"] < 0.4 * off["true_beta_error_at_rest_deg"], (off, on)
    assert r["imu_loop_device"]["updates"] > 1000
