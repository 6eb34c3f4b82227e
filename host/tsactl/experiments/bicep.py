"""The robotic bicep (dissertation ch. 5.4, Fig. 5.9): a forearm on an elbow lifted by a 1.3 mm TCS
actuator, its bending angle read by a potentiometer at the joint (ADC0 through the device's
``adc0_*`` transfer, in degrees), docs/tcs.md "The robotic bicep".

* **phases**: one stroke 0 -> ``max_turns`` -> 0 turns; the actuator's contraction from the
  measured angle through the arm's geometry (``BicepGeometry``: the elbow cam fitted to the
  dissertation's three length/angle pairs), the coiling onset from that trace's slope change
  (``maxturns.coiling_onset``); reported: the angle untwisted, at the end of the twisting phase and
  at the peak (ch. 5.4: 13.1, 73.4 and 147.1 deg);
* **lookup**: the forward stroke's coiling part identified (``tcs.identify``, Model 2), the stroke
  model's lookup table built from 0 turns and uploaded (``Board.upload_tcs_lut``);
* **tracking**: a desired elbow-angle trajectory (triangles of rising amplitude between
  ``low_deg`` and ``high_deg``) turned into the actuator contraction by the geometry on the host,
  streamed in the device's TCS contraction space: the device looks up the turns every tick
  (open loop in the angle: the position loop holds the turns, nothing closes on the angle). Errors
  measured angle - desired, on the forward strokes and over the whole run; on the simulated board
  also the true angle - desired and the sensor's own error.

The lookup knows a constant-load TCS; the arm changes the string's tension with its angle and its
joint has friction and damping: what the tracking errors show."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tsactl.experiments.maxturns import coiling_onset
from tsactl.native.rig import RIG
from tsactl.experiments.session import MODEL_SPACES, ExperimentError, FloatArray, TcsSession, Trajectory, \
    ramp_trajectory

#: ch. 5.4: angle untwisted, at the end of twisting, at the end of coiling (deg); lengths (mm)
DISSERTATION = {"angle_untwisted_deg": 13.1, "angle_twisted_deg": 73.4, "angle_coiled_deg": 147.1,
                "length_untwisted_mm": 215.0, "length_twisted_mm": 135.0, "length_coiled_mm": 68.0,
                "payload_g": 700.0}
#: the joint potentiometer (tsa/rig.h): volts at 0 deg and per degree (ADC0 against AVCC = 5 V)
POT_V_AT_0DEG = RIG.bicep_pot_v_at_0deg
POT_V_PER_DEG = (RIG.bicep_pot_v_at_180deg - RIG.bicep_pot_v_at_0deg) / 180.0


@dataclass(frozen=True)
class BicepGeometry:
    """Actuator length L(phi) = L0 - L1 phi + L2 phi^2 (mm, phi in rad from the forearm hanging):
    an elbow cam whose moment arm L1 - 2 L2 phi falls linearly, through the dissertation's three
    (length, angle) pairs (host/sim/plant_bicep.h says why not a straight string)."""

    L0_mm: float = RIG.bicep_cam_mm[0]
    L1_mm_per_rad: float = RIG.bicep_cam_mm[1]
    L2_mm_per_rad2: float = RIG.bicep_cam_mm[2]

    @classmethod
    def from_dissertation(cls) -> BicepGeometry:
        d = DISSERTATION
        phi = np.radians([d["angle_untwisted_deg"], d["angle_twisted_deg"], d["angle_coiled_deg"]])
        c2, c1, c0 = np.polyfit(phi, [d["length_untwisted_mm"], d["length_twisted_mm"], d["length_coiled_mm"]], 2)
        return cls(float(c0), float(-c1), float(c2))

    def length_mm(self, angle_deg: FloatArray) -> FloatArray:
        phi = np.radians(np.asarray(angle_deg, float))
        return self.L0_mm - self.L1_mm_per_rad * phi + self.L2_mm_per_rad2 * phi * phi

    def angle_deg(self, length_mm: FloatArray) -> FloatArray:
        """The inverse on the branch where the length falls with the angle (moment arm > 0)."""
        a, b, c = self.L2_mm_per_rad2, -self.L1_mm_per_rad, self.L0_mm - np.asarray(length_mm, float)
        disc = np.maximum(b * b - 4 * a * c, 0.0)
        return np.degrees((-b - np.sqrt(disc)) / (2 * a))


@dataclass
class BicepResult:
    angles_deg: dict[str, float]            # untwisted, end of twisting, peak (measured)
    onset_turns: float | None
    max_turns: float
    tracking: dict[str, float]
    lut_points: int
    lut_range_deg: tuple[float, float]
    logs: dict[str, str] = field(default_factory=dict)
    truth: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return asdict(self) | {"dissertation": DISSERTATION}


def pot_params() -> dict[str, float]:
    """The device's ADC0 transfer for the joint potentiometer: output in degrees."""
    return {"adc0_offset_v": POT_V_AT_0DEG, "adc0_units_per_v": 1.0 / POT_V_PER_DEG}


def _true_angle(session: TcsSession, rec: Any) -> FloatArray | None:
    """The simulator's true bending angle at the recording's ticks (None on a rig)."""
    if session.sim is None:
        return None
    truth = session.sim.truth()
    c = session.channel - 1
    t_dev = rec.time_s + (rec.meta["first_push_tick"] + 1) * session.board.tick_period_s
    off = session._clock_offset(t_dev, rec.turns, truth["t_s"], truth["turns"][:, c])
    return np.interp(t_dev + off, truth["t_s"], truth["angle_deg"][:, c])


def _stats(err: FloatArray) -> tuple[float, float]:
    e = np.asarray(err, float)
    e = e[np.isfinite(e)]
    return (float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e)))) if e.size else (float("nan"), float("nan"))


def angle_trajectory(low_deg: float, high_deg: float, cycles: int, rate_deg_s: float, period_s: float) -> tuple[
        FloatArray, FloatArray]:
    """Triangles low -> peak -> low of rising amplitude (peaks at 55/70/85/100 % of high - low for
    four cycles), at ``rate_deg_s``; sampled every ``period_s``."""
    amps = np.linspace(0.55, 1.0, cycles) if cycles > 1 else np.array([1.0])
    points = np.empty(2 * cycles + 1)
    points[0::2] = low_deg
    points[1::2] = low_deg + amps * (high_deg - low_deg)
    knots = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(points)) / rate_deg_s)])
    t = np.arange(0.0, knots[-1] + period_s / 2, period_s)
    return t, np.interp(t, knots, points)


def bicep(session: TcsSession, out_dir: str | Path, *, max_turns: float = 38.5, rate_rev_s: float = 1.0,
          cycles: int = 4, rate_deg_s: float = 10.0, low_fraction: float = 0.1, high_fraction: float = 0.9,
          geometry: BicepGeometry | None = None, progress: Any = None) -> BicepResult:
    """The phases stroke, the lookup, the tracking (module doc). ``low_fraction`` / ``high_fraction``
    place the tracked range inside the lookup's angle range."""
    from tsactl.models import tcs  # noqa: PLC0415

    say = progress or (lambda _m: None)
    geo = geometry or BicepGeometry.from_dissertation()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    board, ch = session.board, session.channel
    logs: dict[str, str] = {}

    # ---- phases: 0 -> max -> 0, the angle measured by the joint potentiometer
    session.move_to(0.0)
    angle0 = float(np.nanmedian(session._reading_now().get("telemetry", np.nan)))
    up = ramp_trajectory(0.0, max_turns, rate_rev_s, hold_s=1.0, channel=ch)
    down = ramp_trajectory(max_turns, 0.0, rate_rev_s, hold_s=1.0, channel=ch)
    traj = Trajectory(np.concatenate([up.time_s, up.time_s[-1] + down.time_s[1:]]),
                      np.concatenate([up.setpoints, down.setpoints[1:]]), (ch,), "motor_rev", "linear",
                      f"0 -> {max_turns:g} -> 0 turns at {rate_rev_s:g} rev/s")
    say(f"phases: {traj.description}")
    rec = session.run(traj, "bicep phases")
    angle = rec.contraction_mm  # the sensor field in its unit: degrees (relative=False)
    if not np.isfinite(angle).any():
        raise ExperimentError("no joint angle in telemetry (sensor_adc0_centi): is the potentiometer on ADC0 enabled?")
    rest_len = float(geo.length_mm(angle0))
    contraction = rest_len - geo.length_mm(angle)
    true = _true_angle(session, rec)
    extra = {"angle_deg": angle, "contraction_from_angle_mm": contraction}
    if true is not None:
        extra["true_angle_deg"] = true
    rec.extra.update(extra)
    logs["phases"] = str(rec.write(out / "bicep_phases.csv"))
    peak_i = int(np.argmax(rec.turns))
    fwd = slice(0, peak_i + 1)
    onset = coiling_onset(rec.turns[fwd], contraction[fwd])
    twisted = (float(np.interp(onset.turns, rec.turns[fwd], angle[fwd])) if onset is not None else float("nan"))
    settle = rec.time_s >= rec.time_s[peak_i]
    angles = {"untwisted": angle0, "end_of_twisting": twisted,
              "peak": float(np.nanmedian(angle[settle & (rec.time_s <= up.time_s[-1])]))}
    say(f"phases: {angles['untwisted']:.1f} deg untwisted, {twisted:.1f} deg at the coiling onset "
        f"({onset.turns if onset else float('nan'):.2f} turns), {angles['peak']:.1f} deg at {max_turns:g} turns")

    # ---- the lookup: Model 2 on the forward stroke's coiling part, the stroke from 0 turns
    low_turns = max((onset.turns if onset is not None else 0.8 * max_turns) - 1.5, 0.0)
    sel = (np.arange(rec.turns.size) <= peak_i) & (rec.turns >= low_turns)
    t, th, c = rec.time_s[sel], rec.turns[sel], contraction[sel] * 1e-3
    period = board.tick_period_s
    grid = t[0] + period * np.arange(int(round((t[-1] - t[0]) / period)) + 1)
    ident = tcs.identify(tcs.StrokeData(grid, np.interp(grid, t, th), np.interp(grid, t, c)))
    stroke = tcs.stroke_model(ident.fits[2], string_length_m=rest_len * 1e-3)
    lut = tcs.build_lut(stroke, tcs.LUT_MAX_POINTS, theta_start_turns=0.0)
    c_bp, t_bp = tcs.lut_breakpoints(lut)
    lut_deg = (float(geo.angle_deg(rest_len - c_bp[0] * 1e3)), float(geo.angle_deg(rest_len - c_bp[-1] * 1e3)))
    say(f"lookup: Model 2 ({ident.fits[2].rms_m * 1e3:.2f} mm RMS), {int(lut.n_points)} points, "
        f"{lut_deg[0]:.1f}..{lut_deg[1]:.1f} deg")

    # ---- tracking: desired angle -> contraction (geometry) -> device lookup -> turns
    lo = lut_deg[0] + low_fraction * (lut_deg[1] - lut_deg[0])
    hi = lut_deg[0] + high_fraction * (lut_deg[1] - lut_deg[0])
    t_grid, desired_deg = angle_trajectory(lo, hi, cycles, rate_deg_s, period)
    desired_m = (rest_len - geo.length_mm(desired_deg)) * 1e-3
    start_turns, status = tcs.lut_turns(lut, desired_m[:1])
    if np.any(status != 0):
        raise ExperimentError("the desired angle's first contraction falls outside the lookup table")
    board.upload_tcs_lut(lut, ch)
    trk_traj = Trajectory(t_grid, desired_m[:, None], (ch,), "tcs_contraction", "linear",
                          f"elbow angle {lo:.1f} -> {hi:.1f} deg, {cycles} triangles of rising amplitude at "
                          f"{rate_deg_s:g} deg/s, device lookup")
    say(f"tracking: {trk_traj.description}")
    session.move_to(0.0)
    session.move_to(float(start_turns[0]))
    turns_space = int(session.channel_params["setpoint_space"])
    board.set_params("channel", {"setpoint_space": MODEL_SPACES["tcs_contraction"]}, channel=ch)
    try:
        trk = session.run(trk_traj, "bicep tracking")
    finally:
        board.set_params("channel", {"setpoint_space": turns_space}, channel=ch)
        board.hold({ch: session.measured_turns()})
    measured = trk.contraction_mm
    want = np.interp(trk.time_s, t_grid, desired_deg)
    inside = trk.time_s <= t_grid[-1]
    rising = np.zeros(trk.time_s.size, bool)
    rising[1:] = np.diff(want) > 0
    true_trk = _true_angle(session, trk)
    trk.extra.update({"desired_angle_deg": want, "angle_deg": measured})
    if true_trk is not None:
        trk.extra["true_angle_deg"] = true_trk
    logs["tracking"] = str(trk.write(out / "bicep_tracking.csv"))
    tracking: dict[str, float] = {}
    for name, sel_ in (("all", inside), ("forward", inside & rising)):
        tracking[f"measured_rms_deg_{name}"], tracking[f"measured_max_deg_{name}"] = _stats((measured - want)[sel_])
        if true_trk is not None:
            tracking[f"true_rms_deg_{name}"], tracking[f"true_max_deg_{name}"] = _stats((true_trk - want)[sel_])
    if true_trk is not None:
        tracking["sensor_rms_deg"], tracking["sensor_max_deg"] = _stats((measured - true_trk)[inside])
    tracking["range_deg"] = hi - lo
    session.move_to(0.0)
    result = BicepResult(angles, onset.turns if onset else None, max_turns, tracking, int(lut.n_points), lut_deg, logs)
    if session.sim is not None:
        p = session.sim.plant_params(ch - 1)
        result.truth = {k: float(p[k]) for k in ("payload_g", "forearm_mass_g", "forearm_length_m", "joint_damping_Nms",
                                                 "joint_friction_Nm", "coil_load_g", "coil_onset_turns",
                                                 "full_coiling_turns", "break_turns") if k in p}
        if true is not None:
            result.truth["true_angle_peak_deg"] = float(np.nanmax(true))
            hold = settle & (rec.time_s <= up.time_s[-1])
            result.truth["true_angle_peak_hold_deg"] = float(np.nanmedian(true[hold]))  # as angles_deg["peak"]
            result.truth["true_angle_untwisted_deg"] = float(true[0])
    plot_bicep(rec, trk, out / "bicep.png")
    result.logs["plot"] = str(out / "bicep.png")
    (out / "bicep.json").write_text(json.dumps(result.summary(), indent=1, default=float) + "\n")
    return result


def table_lines(r: BicepResult) -> list[str]:
    d = DISSERTATION
    rows = [("angle untwisted, deg", r.angles_deg["untwisted"], d["angle_untwisted_deg"]),
            ("angle at the end of twisting, deg", r.angles_deg["end_of_twisting"], d["angle_twisted_deg"]),
            (f"angle at {r.max_turns:g} turns (coiled), deg", r.angles_deg["peak"], d["angle_coiled_deg"])]
    lines = [f"{'figure':<44} {'measured':>10} {'dissertation':>13}"]
    lines += [f"{name:<44} {ours:>10.1f} {seed:>13.1f}" for name, ours, seed in rows]
    tr = r.tracking
    lines.append(f"tracking over {tr['range_deg']:.1f} deg (device lookup, open loop in the angle):")
    for key in ("measured_rms_deg_forward", "measured_max_deg_forward", "measured_rms_deg_all", "measured_max_deg_all",
                "true_rms_deg_forward", "true_rms_deg_all", "sensor_rms_deg"):
        if key in tr:
            lines.append(f"  {key:<40} {tr[key]:>10.2f}")
    return lines


def plot_bicep(phases: Any, tracking: Any, path: Path) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    ax.plot(phases.turns, phases.extra["angle_deg"], lw=0.8, label="potentiometer")
    if "true_angle_deg" in phases.extra:
        ax.plot(phases.turns, phases.extra["true_angle_deg"], lw=0.6, ls="--", label="true (simulator)")
    ax.set_xlabel("motor turns")
    ax.set_ylabel("bending angle [deg]")
    ax.set_title("Fig. 5.9(d)-like: angle vs motor turns")
    ax.legend(fontsize=7)
    ax = axes[1]
    ax.plot(tracking.time_s, tracking.extra["desired_angle_deg"], lw=0.8, label="desired")
    ax.plot(tracking.time_s, tracking.extra["angle_deg"], lw=0.8, label="potentiometer")
    if "true_angle_deg" in tracking.extra:
        ax.plot(tracking.time_s, tracking.extra["true_angle_deg"], lw=0.6, ls="--", label="true (simulator)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("bending angle [deg]")
    ax.set_title("elbow-angle tracking through the device's TCS lookup")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
