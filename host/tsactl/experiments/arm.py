"""The soft manipulator's experiments of dissertation ch. 2 on an ``ArmSession`` (docs/manipulator.md):
each protocol streams its input, and each summary computes the chapter's figure from what the
board recorded (encoder turns, IMU bend and direction, FSR forces, applied volts) beside the
dissertation's number. On the simulated board a summary also gives the same figure against the
plant's ground truth (``true_*`` columns), which the model under test never sees.

| command (tsactl experiment) | figure | protocol |
|---|---|---|
| arm-characterisation | Fig. 2.2 | 1-rev steps 3 -> 18 -> 3 on TSA 1, 2 s pauses |
| arm-single-tsa | Fig. 2.8 | the same steps; (2.7) and (2.8)-(2.9) on the measured turns |
| arm-force | Figs. 2.3, 2.9 | the same steps; FSR force against contraction |
| arm-multi-tsa | Fig. 2.11 | random setpoints in [3, 18] rev on TSAs 1 and 3; forward model (2.30)-(2.33) |
| arm-open-loop | Fig. 2.13 | random (beta_d, alpha_d) through the device's bending space, 8 ms |
| arm-velocity | Fig. 2.10 | 3.6 V open-loop step on TSA 1 for 9 s; velocity models (2.10), (2.12), (2.17) |
| arm-dynamics | Fig. 2.12 | P loop Kp 0.27 V/rev, setpoints 4, 6, 9, 13 rev; (2.35) replayed on the volts |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tsactl import models
from tsactl.experiments import arm_analysis as an
from tsactl.experiments.arm_session import (ARM_CHANNEL_PARAMS, ARM_CHANNELS, VOLTS_SPACE, ArmRecording, ArmSession,
                                            FloatArray)
from tsactl.experiments.session import ExperimentError
from tsactl.runs import trajectory as tj

#: the dissertation's figures (ch. 2.2, 2.5), printed beside ours
SEED: dict[str, dict[str, float]] = {
    "characterisation": {"theta_settling_s": 2.61, "beta_settling_s": 2.67, "max_bend_deg": 97.4},
    "single_tsa": {"model_2_7_deg": 1.82, "model_2_9_deg": 12.35, "bend_range_deg": 60.4},
    "force": {"a_N_per_m": 884.91, "mean_error_N": 0.612, "hysteresis_N": 1.37, "preload_N": 4.57},
    "multi_tsa": {"beta_deg": 1.60, "alpha_deg": 4.65},
    "open_loop": {"beta_deg": 2.21, "alpha_deg": 5.15},
    "velocity": {"complete_deg_s": 0.523, "conventional_deg_s": 0.346, "linearised_deg_s": 0.356,
                 "complete_median_deg_s": 0.187, "conventional_median_deg_s": 0.266,
                 "linearised_median_deg_s": 0.308, "speed_rev_s": 1.90},
    "dynamics": {"complete_rev": 0.203, "linearised_rev": 0.248},
}
#: below this bend (deg) the direction is undefined (the straight arm): left out of direction errors
DIRECTION_MIN_BEND_DEG = 2.0
#: steady state of a hold: the median over its last this many seconds
HOLD_WINDOW_S = 0.5


@dataclass
class ArmResult:
    """One experiment's outcome: ``rows`` (figure, ours, dissertation's), ``summary`` (JSON),
    the recordings it analysed."""

    name: str
    rows: list[tuple[str, str, str]]
    summary: dict[str, Any]
    recordings: list[ArmRecording] = field(default_factory=list)


def _fmt(v: float | None, unit: str, digits: int = 2) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f} {unit}".strip()


def _f(v: Any) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def _nan_stat(fn: Any, values: FloatArray) -> float | None:
    """``fn`` (np.nanmedian, np.nanmax) of the finite values; None when there are none."""
    v = np.asarray(values, float)
    return _f(fn(v)) if np.isfinite(v).any() else None


# ----------------------------------------------------------------------------- protocols


def characterisation_trajectory(start: float = 3.0, stop: float = 18.0, step: float = 1.0, pause_s: float = 2.0,
                                cycles: int = 1, channel: int = 1) -> tj.Trajectory:
    """ch. 2.2: 1-rev steps start -> stop -> start, ``pause_s`` each, on one TSA."""
    return tj.steps(start, stop, step, pause_s, cycles, channels=(channel,))


def run_characterisation(session: ArmSession, traj: tj.Trajectory, progress: Any = None) -> ArmRecording:
    """The steps, the other arm channels held where they are (the untwisted strings slack)."""
    session.move_to({traj.channels[0]: float(traj.setpoints[0, 0])}, hold_s=2.0)
    return session.run(traj, "arm-characterisation", progress, move_first=False)


def multi_tsa_trajectory(count: int = 15, hold_s: float = 4.0, seed: int = 1, low: float = 3.0,
                         high: float = 18.0) -> tj.Trajectory:
    """ch. 2.5.2: random motor setpoints in [3, 18] rev on TSAs 1 and 3 (3-rev pre-twist first)."""
    return tj.random_levels(low, high, hold_s, count, channels=(1, 3), seed=seed, start=low)


def run_multi_tsa(session: ArmSession, traj: tj.Trajectory, progress: Any = None) -> ArmRecording:
    session.move_to({1: float(traj.setpoints[0, 0]), 3: float(traj.setpoints[0, 1]), 2: 0.0}, hold_s=2.0)
    return session.run(traj, "arm-multi-tsa", progress, move_first=False)


#: the recording's name with the device's IMU loop on (arm-open-loop --imu-loop / --compare)
IMU_LOOP_RUN = "arm-open-loop-imu-loop"


def run_open_loop(session: ArmSession, traj: tj.Trajectory, progress: Any = None,
                  imu_loop: dict[str, Any] | None = None) -> ArmRecording:
    """The random bends through the device's bending space from the straight arm; with
    ``imu_loop`` (the ``bend`` block's values over the board's) the device's IMU loop is on."""
    session.move_to({1: 0.0, 2: 0.0, 3: 0.0}, hold_s=1.0)
    session.set_bend_loop(imu_loop)
    try:
        return session.run(traj, IMU_LOOP_RUN if imu_loop is not None else "arm-open-loop", progress)
    finally:
        if imu_loop is not None:
            session.set_bend_loop(None)


def run_open_loop_compare(session: ArmSession, traj: tj.Trajectory, progress: Any = None,
                          imu_loop: dict[str, Any] | None = None) -> tuple[ArmRecording, ArmRecording]:
    """The same random bends twice in one session: open loop, then with the IMU loop on."""
    return (run_open_loop(session, traj, progress),
            run_open_loop(session, traj, progress, imu_loop=imu_loop if imu_loop is not None else {}))


def velocity_trajectory(volts: float = 3.6, step_s: float = 9.0, after_s: float = 2.0, channel: int = 1) -> tj.Trajectory:
    """ch. 2.5.1: ``volts`` on one motor for ``step_s``, then 0 V (the voltage space)."""
    t = np.array([0.0, step_s, step_s + after_s])
    return tj.Trajectory(t, np.array([[volts], [0.0], [0.0]]), (channel,), VOLTS_SPACE, "hold",
                         f"{volts:g} V step for {step_s:g} s, then 0 V for {after_s:g} s")


def run_velocity(session: ArmSession, traj: tj.Trajectory, pretwist_turns: float = 3.0,
                 progress: Any = None) -> ArmRecording:
    """The pre-twist by P control, then the voltage step streamed in the device's open-loop voltage
    setpoint space (``drive`` in the sidecar names it)."""
    if traj.space != VOLTS_SPACE:
        raise ExperimentError(f"arm-velocity streams the {VOLTS_SPACE} space; got {traj.space}")
    session.move_to({traj.channels[0]: pretwist_turns}, hold_s=2.0)
    rec = session.run(traj, "arm-velocity", progress)
    rec.meta["drive"] = f"open loop, the device's voltage setpoint space ({VOLTS_SPACE})"
    return rec


def dynamics_trajectory(levels: tuple[float, ...] = (3.0, 4.0, 6.0, 9.0, 13.0, 9.0, 6.0, 4.0, 3.0),
                        hold_s: float = 10.0, channel: int = 1) -> tj.Trajectory:
    """ch. 2.5.3: setpoints 4, 6, 9, 13 rev after the 3-rev pre-twist, and back down."""
    lv = np.asarray(levels, float)[:, None]
    t = np.arange(lv.shape[0] + 1) * hold_s
    return tj.Trajectory(t, np.vstack([lv, lv[-1:]]), (channel,), "motor_rev", "hold",
                         f"levels {', '.join(f'{v:g}' for v in levels)} rev, {hold_s:g} s each")


def run_dynamics(session: ArmSession, traj: tj.Trajectory, progress: Any = None) -> ArmRecording:
    """The pre-twist at the protocols' stiff Kp (ARM_CHANNEL_PARAMS: at 0.27 V/rev the motor takes
    ~20 s to get there), then the levels at the session's Kp."""
    ch = traj.channels[0]
    kp = session.channel_params["kp_v_per_rev"]
    session.board.set_params("channel", {"kp_v_per_rev": ARM_CHANNEL_PARAMS["kp_v_per_rev"]}, channel=ch)
    try:
        session.move_to({ch: float(traj.setpoints[0, 0])}, hold_s=2.0)
    finally:
        session.board.set_params("channel", {"kp_v_per_rev": kp}, channel=ch)
    return session.run(traj, "arm-dynamics", progress, move_first=False)



#: `tsactl demo`'s manipulator part: (beta_d, alpha_d) targets, degrees
DEMO_BENDS_DEG: tuple[tuple[float, float], ...] = ((20.0, 90.0), (35.0, 30.0), (45.0, -20.0), (25.0, 60.0))


def bend_targets(session: ArmSession, targets_deg: tuple[tuple[float, float], ...] = DEMO_BENDS_DEG,
                 hold_s: float = 4.0) -> list[dict[str, float]]:
    """Hold each (beta_d, alpha_d) through the device's bending space for ``hold_s``; per target
    the IMU's bend and direction at rest (median / circular mean of the hold's last 0.5 s)."""
    rows = np.array([[math.radians(b), math.radians(a), 0.0] for b, a in targets_deg])
    t = np.arange(rows.shape[0] + 1) * hold_s
    traj = tj.Trajectory(t, np.vstack([rows, rows[-1:]]), ARM_CHANNELS, tj.BEND_SPACE, "hold", "demo bends")
    session.move_to({1: 0.0, 2: 0.0, 3: 0.0}, hold_s=0.5)
    rec = session.run(traj, "demo-bends")
    starts = t[:-1]
    beta = an.hold_values(rec.time_s, rec["imu_bend_deg"], starts, HOLD_WINDOW_S)
    a = np.radians(rec["imu_direction_deg"])
    alpha = np.degrees(np.arctan2(an.hold_values(rec.time_s, np.sin(a), starts, HOLD_WINDOW_S),
                                  an.hold_values(rec.time_s, np.cos(a), starts, HOLD_WINDOW_S)))
    return [{"bend_d_deg": b, "direction_d_deg": ad, "bend_deg": float(bm), "direction_deg": float(am)}
            for (b, ad), bm, am in zip(targets_deg, beta, alpha)]


# ----------------------------------------------------------------------------- summaries


def _holds(rec: ArmRecording, channel: int) -> tuple[FloatArray, FloatArray]:
    return an.step_times(rec.time_s, rec[f"ch{channel}_setpoint_turns"], min_change=0.01)


def characterisation_summary(rec: ArmRecording, channel: int = 1) -> ArmResult:
    """Fig. 2.2: settling (5 %) of the motor angle and of the IMU's bend after each step, the
    bend against the motor angle at the end of each hold, the largest bend."""
    t = rec.time_s
    starts, levels = _holds(rec, channel)
    theta = rec[f"ch{channel}_turns"]
    ts_theta = an.step_settling(t, theta, starts)
    ts_beta = an.step_settling(t, rec["imu_bend_deg"], starts)
    beta_hold = an.hold_values(t, rec["imu_bend_deg"], starts, HOLD_WINDOW_S)
    theta_hold = an.hold_values(t, theta, starts, HOLD_WINDOW_S)
    s: dict[str, Any] = {
        "steps": int(starts.size - 1), "levels_turns": levels.tolist(), "theta_hold_turns": theta_hold.tolist(),
        "beta_hold_deg": beta_hold.tolist(), "theta_settling_s": ts_theta.tolist(), "beta_settling_s": ts_beta.tolist(),
        "theta_settling_median_s": _nan_stat(np.nanmedian, ts_theta[1:]),
        "theta_settling_max_s": _nan_stat(np.nanmax, ts_theta[1:]),
        "beta_settling_median_s": _nan_stat(np.nanmedian, ts_beta[1:]),
        "theta_unsettled_steps": int(np.isnan(ts_theta[1:]).sum()),
        "beta_unsettled_steps": int(np.isnan(ts_beta[1:]).sum()),
        "max_bend_deg": _nan_stat(np.nanmax, rec["imu_bend_deg"]),
        "dissertation": SEED["characterisation"],
    }
    first_up = [k for k in range(1, levels.size) if levels[k] > levels[k - 1]][:1]
    s["first_step"] = None if not first_up else f"{levels[first_up[0] - 1]:g} -> {levels[first_up[0]]:g} rev"
    if first_up:
        s["theta_settling_first_step_s"] = _f(ts_theta[first_up[0]])
        s["beta_settling_first_step_s"] = _f(ts_beta[first_up[0]])
    if "true_bend_deg" in rec:
        ts_true = an.step_settling(t, rec["true_bend_deg"], starts)
        s["true_beta_settling_s"] = ts_true.tolist()
        s["true_beta_settling_median_s"] = _nan_stat(np.nanmedian, ts_true[1:])
        s["true_beta_settling_max_s"] = _nan_stat(np.nanmax, ts_true[1:])
        if first_up:
            s["true_beta_settling_first_step_s"] = _f(ts_true[first_up[0]])
        s["imu_bend_error_rms_deg"] = _f(np.sqrt(np.nanmean((rec["imu_bend_deg"] - rec["true_bend_at_imu_deg"]) ** 2)))
    seed = SEED["characterisation"]
    n = s["steps"]
    rows = [("motor angle settling (5 %), median / max of the steps",
             f"{_fmt(s['theta_settling_median_s'], '')} / {_fmt(s['theta_settling_max_s'], 's')}",
             f"{seed['theta_settling_s']:g} s"),
            (f"bend settling (5 %, IMU), median of the {n - s['beta_unsettled_steps']} of {n} steps settled",
             _fmt(s["beta_settling_median_s"], "s"), f"{seed['beta_settling_s']:g} s")]
    if s.get("first_step"):
        rows.append((f"  first step up ({s['first_step']}): motor / bend (IMU)",
                     f"{_fmt(s['theta_settling_first_step_s'], '')} / {_fmt(s['beta_settling_first_step_s'], 's')}", "-"))
    if "true_beta_settling_median_s" in s:
        rows.append(("  true bend: median / max of the steps", f"{_fmt(s['true_beta_settling_median_s'], '')} / "
                     f"{_fmt(s['true_beta_settling_max_s'], 's')}", "-"))
        if s.get("true_beta_settling_first_step_s") is not None:
            rows.append(("  true bend, first step up", _fmt(s["true_beta_settling_first_step_s"], "s"), "-"))
    rows.append(("largest bend (IMU)", _fmt(s["max_bend_deg"], "deg", 1), "97.4 deg (21 rev)"))
    return ArmResult("arm-characterisation", rows, s, [rec])


def single_tsa_summary(rec: ArmRecording, channel: int = 1) -> ArmResult:
    """Fig. 2.8: the steady bend at each hold against (2.7) and the alternative (2.8)-(2.9) on the
    measured turns; mean errors (2.41)."""
    t = rec.time_s
    starts, _ = _holds(rec, channel)
    theta = an.hold_values(t, rec[f"ch{channel}_turns"], starts, HOLD_WINDOW_S)
    beta = an.hold_values(t, rec["imu_bend_deg"], starts, HOLD_WINDOW_S)
    ok = np.isfinite(theta) & np.isfinite(beta)
    m27 = np.degrees(models.bend_angle(theta[ok]))
    m29 = np.degrees(models.bend_angle_alt(theta[ok]))
    s: dict[str, Any] = {
        "holds": int(ok.sum()), "theta_turns": theta[ok].tolist(), "beta_deg": beta[ok].tolist(),
        "model_2_7_deg": m27.tolist(), "model_2_9_deg": m29.tolist(),
        "error_2_7_deg": an.mean_abs_error(beta[ok], m27), "error_2_9_deg": an.mean_abs_error(beta[ok], m29),
        "bend_range_deg": _f(np.ptp(beta[ok])) if ok.any() else None, "dissertation": SEED["single_tsa"],
    }
    if "true_bend_deg" in rec:
        tb = an.hold_values(t, rec["true_bend_deg"], starts, HOLD_WINDOW_S)[ok]
        s["true_beta_deg"] = tb.tolist()
        s["true_error_2_7_deg"] = an.mean_abs_error(tb, m27)
        s["true_error_2_9_deg"] = an.mean_abs_error(tb, m29)
    seed = SEED["single_tsa"]
    rows = [("mean error of (2.7), IMU bend at rest", _fmt(s["error_2_7_deg"], "deg"), f"{seed['model_2_7_deg']:g} deg"),
            ("mean error of (2.8)-(2.9)", _fmt(s["error_2_9_deg"], "deg"), f"{seed['model_2_9_deg']:g} deg")]
    if "true_error_2_7_deg" in s:
        rows += [("  the same against the true bend: (2.7)", _fmt(s["true_error_2_7_deg"], "deg"), "-"),
                 ("  (2.8)-(2.9)", _fmt(s["true_error_2_9_deg"], "deg"), "-")]
    rows.append(("range of the bend", _fmt(s["bend_range_deg"], "deg", 1), f"{seed['bend_range_deg']:g} deg"))
    return ArmResult("arm-single-tsa", rows, s, [rec])


def force_summary(rec: ArmRecording, channel: int = 1) -> ArmResult:
    """Figs. 2.3, 2.9: the FSR force at the end of each hold against the contraction (2.4) of the
    measured turns; the least-squares line Fz = a C + F0, its mean error, the twist/untwist
    hysteresis width (largest difference at one level)."""
    forces = rec.forces()
    if forces is None:
        raise ExperimentError("the recording has no FSR force columns (fsr1_N .. fsr3_N)")
    t = rec.time_s
    starts, levels = _holds(rec, channel)
    theta = an.hold_values(t, rec[f"ch{channel}_turns"], starts, HOLD_WINDOW_S)
    fz = an.hold_values(t, forces[:, channel - 1], starts, HOLD_WINDOW_S)
    ok = np.isfinite(theta) & np.isfinite(fz)
    c = models.contraction(theta[ok])
    fit = an.linear_fit(c, fz[ok])
    rising = np.concatenate([[True], np.diff(levels) > 0])[ok]
    lv, width = an.hysteresis_width(levels[ok], fz[ok], rising)
    s: dict[str, Any] = {
        "holds": int(ok.sum()), "contraction_m": c.tolist(), "force_N": fz[ok].tolist(), "levels_turns": levels[ok].tolist(),
        "a_N_per_m": fit.slope, "intercept_N": fit.intercept, "mean_error_N": fit.mean_error, "max_error_N": fit.max_error,
        "hysteresis_levels_turns": lv.tolist(), "hysteresis_N": width.tolist(),
        "hysteresis_max_N": _f(np.max(np.abs(width))) if width.size else None, "dissertation": SEED["force"],
    }
    if f"true_force{channel}_N" in rec:
        tf = an.hold_values(t, rec[f"true_force{channel}_N"], starts, HOLD_WINDOW_S)[ok]
        tfit = an.linear_fit(c, tf)
        _, tw = an.hysteresis_width(levels[ok], tf, rising)
        s.update({"true_force_N": tf.tolist(), "true_a_N_per_m": tfit.slope, "true_intercept_N": tfit.intercept,
                  "true_mean_error_N": tfit.mean_error,
                  "true_hysteresis_max_N": _f(np.max(np.abs(tw))) if tw.size else None,
                  "fsr_error_mean_N": an.mean_abs_error(fz[ok], tf)})
    seed = SEED["force"]
    rows = [("a in Fz = a C + F0 (FSR, least squares)", _fmt(fit.slope, "N/m", 1), f"{seed['a_N_per_m']:g} N/m"),
            ("F0 (pre-tension)", _fmt(fit.intercept, "N"), f"{seed['preload_N']:g} N"),
            ("mean error of the line", _fmt(fit.mean_error, "N", 3), f"{seed['mean_error_N']:g} N"),
            ("hysteresis width (largest twist - untwist)", _fmt(s["hysteresis_max_N"], "N"), f"{seed['hysteresis_N']:g} N")]
    if "true_a_N_per_m" in s:
        rows += [("  the same on the true force: a", _fmt(s["true_a_N_per_m"], "N/m", 1), "-"),
                 ("  mean error", _fmt(s["true_mean_error_N"], "N", 3), "-"),
                 ("  hysteresis width", _fmt(s["true_hysteresis_max_N"], "N"), "-")]
    return ArmResult("arm-force", rows, s, [rec])


def multi_tsa_summary(rec: ArmRecording) -> ArmResult:
    """Fig. 2.11: the IMU's bend and direction against the forward model (2.30)-(2.33) on the
    measured turns of the three motors, every sample; the direction where the model's bend is at
    least DIRECTION_MIN_BEND_DEG."""
    turns = rec.turns()
    alpha_m, _, beta_m = models.three_tsa_forward(turns)
    beta_m, alpha_m = np.degrees(beta_m), np.degrees(alpha_m)
    bent = beta_m >= DIRECTION_MIN_BEND_DEG
    b, a = rec["imu_bend_deg"], rec["imu_direction_deg"]
    s: dict[str, Any] = {
        "samples": int(b.size), "direction_samples": int(bent.sum()),
        "beta_error_deg": an.mean_abs_error(b, beta_m),
        "alpha_error_deg": an.mean_abs_error(a[bent], alpha_m[bent], angle=True),
        "beta_range_deg": [_nan_stat(np.nanmin, b), _nan_stat(np.nanmax, b)],
        "alpha_range_deg": [_nan_stat(np.nanmin, a[bent]), _nan_stat(np.nanmax, a[bent])],
        "dissertation": SEED["multi_tsa"],
    }
    if "true_bend_deg" in rec:
        s["true_beta_error_deg"] = an.mean_abs_error(rec["true_bend_deg"], beta_m)
        s["true_alpha_error_deg"] = an.mean_abs_error(rec["true_direction_deg"][bent], alpha_m[bent], angle=True)
    seed = SEED["multi_tsa"]
    rows = [("mean error in beta (IMU vs forward model)", _fmt(s["beta_error_deg"], "deg"), f"{seed['beta_deg']:g} deg"),
            ("mean error in alpha", _fmt(s["alpha_error_deg"], "deg"), f"{seed['alpha_deg']:g} deg")]
    if "true_beta_error_deg" in s:
        rows += [("  against the true bend: beta", _fmt(s["true_beta_error_deg"], "deg"), "-"),
                 ("  alpha", _fmt(s["true_alpha_error_deg"], "deg"), "-")]
    return ArmResult("arm-multi-tsa", rows, s, [rec])


def open_loop_summary(rec: ArmRecording) -> ArmResult:
    """Fig. 2.13: the IMU's bend and direction against the desired ones streamed (2.41 with
    y_des), every sample; the direction where beta_d >= DIRECTION_MIN_BEND_DEG. Also at rest (the
    end of each hold)."""
    bd, ad = rec["desired_bend_deg"], rec["desired_direction_deg"]
    b, a = rec["imu_bend_deg"], rec["imu_direction_deg"]
    bent = (bd >= DIRECTION_MIN_BEND_DEG) & (b >= DIRECTION_MIN_BEND_DEG)
    starts, _ = an.step_times(rec.time_s, bd + 1e3 * ad, min_change=1e-6)
    end_b = an.hold_values(rec.time_s, b, starts, HOLD_WINDOW_S)
    end_bd = an.hold_values(rec.time_s, bd, starts, HOLD_WINDOW_S)
    # the direction at rest: the circular mean of the hold's last samples
    end_a = np.degrees(np.arctan2(an.hold_values(rec.time_s, np.sin(np.radians(a)), starts, HOLD_WINDOW_S),
                                  an.hold_values(rec.time_s, np.cos(np.radians(a)), starts, HOLD_WINDOW_S)))
    end_ad = an.hold_values(rec.time_s, ad, starts, HOLD_WINDOW_S)
    end_bent = end_bd >= DIRECTION_MIN_BEND_DEG
    s: dict[str, Any] = {
        "samples": int(b.size), "targets": int(starts.size),
        "beta_error_deg": an.mean_abs_error(b, bd), "alpha_error_deg": an.mean_abs_error(a[bent], ad[bent], angle=True),
        "beta_error_at_rest_deg": an.mean_abs_error(end_b, end_bd),
        "alpha_error_at_rest_deg": an.mean_abs_error(end_a[end_bent], end_ad[end_bent], angle=True),
        "dissertation": SEED["open_loop"],
    }
    if "true_bend_deg" in rec:
        s["true_beta_error_deg"] = an.mean_abs_error(rec["true_bend_deg"], bd)
        s["true_alpha_error_deg"] = an.mean_abs_error(rec["true_direction_deg"][bent], ad[bent], angle=True)
    seed = SEED["open_loop"]
    rows = [("mean error in beta (IMU vs beta_d)", _fmt(s["beta_error_deg"], "deg"), f"{seed['beta_deg']:g} deg"),
            ("mean error in alpha (IMU vs alpha_d)", _fmt(s["alpha_error_deg"], "deg"), f"{seed['alpha_deg']:g} deg"),
            ("  at the end of each hold: beta / alpha", f"{_fmt(s['beta_error_at_rest_deg'], '')} / "
             f"{_fmt(s['alpha_error_at_rest_deg'], 'deg')}", "-")]
    if "true_beta_error_deg" in s:
        rows += [("  against the true bend: beta", _fmt(s["true_beta_error_deg"], "deg"), "-"),
                 ("  alpha", _fmt(s["true_alpha_error_deg"], "deg"), "-")]
    return ArmResult("arm-open-loop", rows, s, [rec])


def open_loop_compare_summary(rec_open: ArmRecording, rec_loop: ArmRecording) -> ArmResult:
    """The open-loop figures of Fig. 2.13 for the same trajectory without and with the device's
    IMU loop, beside the dissertation's (open loop only: it suggests the loop, ch. 2.2)."""
    off, on = open_loop_summary(rec_open).summary, open_loop_summary(rec_loop).summary
    seed = SEED["open_loop"]
    s: dict[str, Any] = {"open_loop": off, "imu_loop": on, "dissertation": seed,
                         "imu_loop_device": rec_loop.meta.get("bend_loop")}

    def pair(key: str, unit: str = "deg") -> str:
        return f"{_fmt(off.get(key), '')} / {_fmt(on.get(key), unit)}"

    rows = [("mean error in beta, open loop / IMU loop (IMU vs beta_d)", pair("beta_error_deg"), f"{seed['beta_deg']:g} deg"),
            ("mean error in alpha, open loop / IMU loop", pair("alpha_error_deg"), f"{seed['alpha_deg']:g} deg"),
            ("  at the end of each hold: beta", pair("beta_error_at_rest_deg"), "-"),
            ("  at the end of each hold: alpha", pair("alpha_error_at_rest_deg"), "-")]
    if "true_beta_error_deg" in off and "true_beta_error_deg" in on:
        for rec, d in ((rec_open, off), (rec_loop, on)):
            d.update(_true_at_rest(rec))
        rows += [("  against the true bend: beta", pair("true_beta_error_deg"), "-"),
                 ("  alpha", pair("true_alpha_error_deg"), "-"),
                 ("  true, end of each hold: beta", pair("true_beta_error_at_rest_deg"), "-"),
                 ("  true, end of each hold: alpha", pair("true_alpha_error_at_rest_deg"), "-")]
    return ArmResult("arm-open-loop", rows, s, [rec_open, rec_loop])


def _true_at_rest(rec: ArmRecording) -> dict[str, float | None]:
    """The plant's true bend and direction against the desired ones at the end of each hold."""
    bd, ad = rec["desired_bend_deg"], rec["desired_direction_deg"]
    starts, _ = an.step_times(rec.time_s, bd + 1e3 * ad, min_change=1e-6)
    tb, ta = rec["true_bend_deg"], rec["true_direction_deg"]
    end_b = an.hold_values(rec.time_s, tb, starts, HOLD_WINDOW_S)
    end_a = np.degrees(np.arctan2(an.hold_values(rec.time_s, np.sin(np.radians(ta)), starts, HOLD_WINDOW_S),
                                  an.hold_values(rec.time_s, np.cos(np.radians(ta)), starts, HOLD_WINDOW_S)))
    end_bd = an.hold_values(rec.time_s, bd, starts, HOLD_WINDOW_S)
    end_ad = an.hold_values(rec.time_s, ad, starts, HOLD_WINDOW_S)
    bent = end_bd >= DIRECTION_MIN_BEND_DEG
    return {"true_beta_error_at_rest_deg": an.mean_abs_error(end_b, end_bd),
            "true_alpha_error_at_rest_deg": an.mean_abs_error(end_a[bent], end_ad[bent], angle=True)}


def velocity_summary(rec: ArmRecording, channel: int = 1, window_s: float = 151 / 53.9,
                     robot: models.RobotParams = models.TABLE_2_2) -> ArmResult:
    """Fig. 2.10: the bending velocity from the IMU's bend (Savitzky-Golay derivative, 3rd order,
    the seed's 2.8 s window) against the three models on the motor angle, while the bend is above
    zero (the string taut); mean and median |error|; the steady motor speed of the step's last 3 s."""
    t = rec.time_s
    turns = rec[f"ch{channel}_turns"]
    _, beta_rate = an.savgol_rate(t, np.radians(rec["imu_bend_deg"]), window_s)
    rates = an.bend_rate_models(t, turns, robot.L0_m, robot.r0_m, robot.R_m, window_s)
    volts = rec[f"ch{channel}_effort_V"]
    on = np.abs(volts) > 0.1
    taut = models.bend_angle(turns) > 0
    use = taut & np.isfinite(beta_rate)
    s: dict[str, Any] = {"samples": int(use.sum()), "dissertation": SEED["velocity"]}
    for name, r in rates.items():
        e = np.degrees(np.abs(beta_rate[use] - r[use]))
        s[f"{name}_deg_s"] = _f(e.mean()) if e.size else None
        s[f"{name}_median_deg_s"] = _f(np.median(e)) if e.size else None
    if on.any():
        t_on = t[on]
        last = on & (t >= t_on[-1] - 3.0)
        s["speed_rev_s"] = _f(np.polyfit(t[last], turns[last], 1)[0]) if last.sum() > 2 else None
        s["step_volts"] = _f(np.median(volts[on]))
    if "true_bend_deg" in rec:
        _, true_rate = an.savgol_rate(t, np.radians(rec["true_bend_deg"]), window_s)
        s["imu_rate_error_mean_deg_s"] = _f(np.degrees(np.mean(np.abs(beta_rate[use] - true_rate[use]))))
        for name, r in rates.items():
            s[f"true_{name}_deg_s"] = _f(np.degrees(np.mean(np.abs(true_rate[use] - r[use]))))
    seed = SEED["velocity"]
    rows = [(f"{name} model: mean / median |error| in beta'",
             f"{_fmt(s[f'{name}_deg_s'], '')} / {_fmt(s[f'{name}_median_deg_s'], 'deg/s')}",
             f"{seed[f'{name}_deg_s']:g} / {seed[f'{name}_median_deg_s']:g} deg/s")
            for name in ("complete", "conventional", "linearised")]
    if "true_complete_deg_s" in s:
        rows.append(("  against the true bend's rate: complete / conv. / lin.",
                     " / ".join(_fmt(s[f"true_{n}_deg_s"], "") for n in ("complete", "conventional", "linearised"))
                     + " deg/s", "-"))
    rows.append(("steady motor speed at the step", _fmt(s.get("speed_rev_s"), "rev/s"), f"{seed['speed_rev_s']:g} rev/s"))
    return ArmResult("arm-velocity", rows, s, [rec])


#: the reduced model (2.35) the replay uses by default: Table 2.2's J0 and string, the identified
#: force law of ch. 2, and the motor's two measured facts for Km^ and nu (stall torque 7.8 kg cm at
#: 12 V; 3.6 V -> 1.90 rev/s), since Table 2.2's Km^ and nu give 0.037 rev/s at 3.6 V (docs/simulator.md)
DEFAULT_REPLAY_MODEL = an.ReducedModel(J_kgm2=models.TABLE_2_2.J0_kgm2, Km_NmV=0.765 / 12.0,
                                       nu_Nms=(0.765 / 12.0) * 3.6 / (2 * math.pi * 1.90),
                                       L0_m=models.TABLE_2_2.L0_m, r0_m=models.TABLE_2_2.r0_m,
                                       preload_N=models.TABLE_2_2.preload_N,
                                       stiffness_N_per_m=models.TABLE_2_2.stiffness_N_per_m)


def dynamics_summary(rec: ArmRecording, channel: int = 1, model: an.ReducedModel = DEFAULT_REPLAY_MODEL) -> ArmResult:
    """Fig. 2.12: (2.35) integrated from the first sample's measured angle under the recorded
    voltages (each held to the next sample), with the complete h(theta) and the linearised h~;
    mean |theta - theta_sim| over the run."""
    t = rec.time_s
    theta = rec[f"ch{channel}_turns"]
    volts = rec[f"ch{channel}_effort_V"]
    sim_c = an.replay_reduced(model, t, volts, float(theta[0]), linearised=False)
    sim_l = an.replay_reduced(model, t, volts, float(theta[0]), linearised=True)
    s: dict[str, Any] = {
        "samples": int(t.size), "complete_rev": an.mean_abs_error(theta, sim_c),
        "linearised_rev": an.mean_abs_error(theta, sim_l), "theta_range_rev": _f(np.ptp(theta)),
        "model": model.__dict__, "dissertation": SEED["dynamics"],
    }
    s["complete_pct_of_range"] = _f(100 * s["complete_rev"] / s["theta_range_rev"]) if s["theta_range_rev"] else None
    if f"true_ch{channel}_turns" in rec:
        s["encoder_error_max_rev"] = _f(np.max(np.abs(theta - rec[f"true_ch{channel}_turns"])))
    seed = SEED["dynamics"]
    rows = [("mean |theta - theta_sim|, complete h", _fmt(s["complete_rev"], "rev", 3), f"{seed['complete_rev']:g} rev"),
            ("mean |theta - theta_sim|, linearised h~", _fmt(s["linearised_rev"], "rev", 3),
             f"{seed['linearised_rev']:g} rev"),
            ("range of the motor angle", _fmt(s["theta_range_rev"], "rev", 1), "15 rev")]
    res = ArmResult("arm-dynamics", rows, s, [rec])
    res.summary["_replay"] = {"complete": sim_c, "linearised": sim_l}
    return res


# ----------------------------------------------------------------------------- plots


def plot_result(result: ArmResult, path: Path) -> Path:
    """A figure in the manner of the dissertation's for one experiment."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    rec = result.recordings[0]
    t = rec.time_s
    s = result.summary
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes.ravel()
    name = result.name
    if name in ("arm-characterisation", "arm-single-tsa", "arm-force"):
        ax[0].plot(t, rec["ch1_turns"], lw=0.8, label="measured")
        ax[0].plot(t, rec["ch1_setpoint_turns"], lw=0.6, ls="--", label="setpoint")
        ax[0].set(xlabel="time [s]", ylabel="motor angle [rev]")
        ax[1].plot(rec["ch1_turns"], rec["imu_bend_deg"], lw=0.6, label="IMU")
        if "true_bend_deg" in rec:
            ax[1].plot(rec["ch1_turns"], rec["true_bend_deg"], lw=0.6, label="true (simulator)")
        ax[1].set(xlabel="motor angle [rev]", ylabel="bend beta [deg]")
        ax[2].plot(t, rec["imu_bend_deg"], lw=0.6, label="IMU")
        ax[2].set(xlabel="time [s]", ylabel="bend beta [deg]")
        if name == "arm-single-tsa":
            th = np.asarray(s["theta_turns"])
            ax[3].plot(th, s["beta_deg"], "o", ms=3, label="measured at rest")
            ax[3].plot(th, s["model_2_7_deg"], "-", label="(2.7)")
            ax[3].plot(th, s["model_2_9_deg"], "-", label="(2.8)-(2.9)")
            ax[3].set(xlabel="motor angle [rev]", ylabel="bend [deg]")
        elif name == "arm-force":
            c = np.asarray(s["contraction_m"]) * 1e3
            ax[3].plot(c, s["force_N"], "o", ms=3, label="FSR at rest")
            ax[3].plot(c, s["a_N_per_m"] * c * 1e-3 + s["intercept_N"], "-", label="linear fit")
            ax[3].set(xlabel="contraction [mm]", ylabel="Fz [N]")
        else:
            st = np.asarray(s["theta_settling_s"])
            ax[3].plot(st, "o", ms=3, label="motor angle")
            ax[3].plot(np.asarray(s["beta_settling_s"]), "s", ms=3, label="bend (IMU)")
            ax[3].set(xlabel="step", ylabel="5 % settling [s]")
    elif name in ("arm-multi-tsa", "arm-open-loop"):
        if name == "arm-multi-tsa":
            alpha_m, _, beta_m = models.three_tsa_forward(rec.turns())
            ref_b, ref_a, label = np.degrees(beta_m), np.degrees(alpha_m), "forward model"
        else:
            ref_b, ref_a, label = rec["desired_bend_deg"], rec["desired_direction_deg"], "desired"
        ax[0].plot(t, rec["imu_bend_deg"], lw=0.6, label="IMU")
        ax[0].plot(t, ref_b, lw=0.8, label=label)
        ax[0].set(xlabel="time [s]", ylabel="beta [deg]")
        ax[1].plot(t, np.abs(rec["imu_bend_deg"] - ref_b), lw=0.6)
        ax[1].set(xlabel="time [s]", ylabel="|error| in beta [deg]")
        ax[2].plot(t, rec["imu_direction_deg"], lw=0.6, label="IMU")
        ax[2].plot(t, an.wrap_deg(ref_a), lw=0.8, label=label)
        ax[2].set(xlabel="time [s]", ylabel="alpha [deg]")
        ax[3].plot(t, np.abs(an.wrap_deg(rec["imu_direction_deg"] - ref_a)), lw=0.6)
        ax[3].set(xlabel="time [s]", ylabel="|error| in alpha [deg]")
        if len(result.recordings) > 1:  # --compare: the same trajectory with the IMU loop on
            lp = result.recordings[1]
            for k, (col, ref) in enumerate((("imu_bend_deg", "desired_bend_deg"),
                                            ("imu_direction_deg", "desired_direction_deg"))):
                err = np.abs(an.wrap_deg(lp[col] - lp[ref])) if k else np.abs(lp[col] - lp[ref])
                ax[1 + 2 * k].plot(lp.time_s, err, lw=0.6, label="IMU loop on")
                ax[1 + 2 * k].lines[0].set_label("open loop")
    elif name == "arm-velocity":
        _, br = an.savgol_rate(t, np.radians(rec["imu_bend_deg"]))
        ax[0].plot(t, np.degrees(br), label="IMU (Savitzky-Golay)")
        for k, r in an.bend_rate_models(t, rec["ch1_turns"], models.TABLE_2_2.L0_m, models.TABLE_2_2.r0_m,
                                        models.TABLE_2_2.R_m).items():
            ax[0].plot(t, np.degrees(r), lw=0.8, label=k)
            ax[1].plot(t, np.degrees(np.abs(br - r)), lw=0.6, label=k)
        ax[0].set(xlabel="time [s]", ylabel="beta' [deg/s]")
        ax[1].set(xlabel="time [s]", ylabel="|error| [deg/s]")
        ax[2].plot(t, rec["ch1_turns"])
        ax[2].set(xlabel="time [s]", ylabel="motor angle [rev]")
        ax[3].plot(t, rec["ch1_effort_V"])
        ax[3].set(xlabel="time [s]", ylabel="volts [V]")
    elif name == "arm-dynamics":
        rep = s.get("_replay", {})
        ax[0].plot(t, rec["ch1_effort_V"])
        ax[0].set(xlabel="time [s]", ylabel="volts [V]")
        ax[1].plot(t, rec["ch1_turns"], label="measured")
        for k, v in rep.items():
            ax[1].plot(t, v, lw=0.8, label=f"(2.35), {k}")
            ax[2].plot(t, np.abs(rec["ch1_turns"] - v), lw=0.8, label=k)
        ax[1].set(xlabel="time [s]", ylabel="motor angle [rev]")
        ax[2].set(xlabel="time [s]", ylabel="|theta - theta_sim| [rev]")
        ax[3].axis("off")
    for a in ax:
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    fig.suptitle(f"{name}: " + "; ".join(f"{r[0]} {r[1]}" for r in result.rows[:2]), fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def table_lines(result: ArmResult, where: str) -> list[str]:
    lines = [f"{'figure':<64} {where:>20} {'dissertation':>16}"]
    lines += [f"{a:<64} {b:>20} {c:>16}" for a, b, c in result.rows]
    return lines


def _finite_or_none(v: Any) -> Any:
    """NaN and infinities as None (strict JSON), in lists and dicts too."""
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite_or_none(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    return v


def json_summary(result: ArmResult) -> dict[str, Any]:
    """The summary without its private arrays, NaN as null."""
    return _finite_or_none({k: v for k, v in result.summary.items() if not k.startswith("_")})

