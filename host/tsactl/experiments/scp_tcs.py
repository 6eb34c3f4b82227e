"""Compliant SCP TCS (dissertation ch. 5.3.4, Fig. 5.7): a 6-ply SCP string pair twisted by the
motor under 200 g through its twisting and coiling phases, its strain per phase and the
resistance-strain relation for self-sensing (docs/tcs.md section 10.6).

The resistance is read on a motor channel through the heater channel's sense input (ADC0,
telemetry ``sensor_adc0_centi`` through ``adc0_units_per_v``, docs/wiring.md): a divider from the
excitation voltage through the string and the sense resistor Rs to GND, the node x ``sense_gain``
on ADC0, so R = Rs (V_exc gain / V - 1) (the heater's formula with the duty at 1).

Analysis, from the traces alone (no plant parameter): per cycle the coiling onset of the twisting
stroke (``maxturns.coiling_onset``), the strain there (the twisting phase) and the further strain
to the peak (the coiling phase); the transition of each untwisting stroke
(``transitions.extract_transitions``); the resistance-strain relation fitted on the first cycles
(``scipy.optimize.curve_fit``: R = (a0 + a1 s + a2 s^2)(1 + k D / 100), s the strain in %, D the
turns travelled, measured by the encoder, for the creep), and the strain estimated from the
resistance alone on the last (validation) cycles against the measured strain."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tsactl.experiments.maxturns import coiling_onset
from tsactl.experiments.session import ExperimentError, FloatArray, Recording, TcsSession
from tsactl.experiments.transitions import extract_transitions, strokes
from tsactl.runs.trajectory import Trajectory

#: the telemetry field of ADC0 and its transfer (the heater's: 0 V offset, 50 units per volt)
SENSE_FIELD = "sensor_adc0_centi"
SENSE_UNITS_PER_V = 50.0
ADC_V_PER_CODE = 5.0 / 1024.0
#: ch. 5.3.4: 6-ply SCP under 200 g, 11.25 % in the twisting phase, a further 46.89 % in the coiling phase
SEED_SCP_TCS = {"load_g": 200.0, "twisting_strain_pct": 11.25, "coiling_strain_pct": 46.89}
#: global parameters that make ADC0 the sense voltage (sensors: ADC0 + the ADS1115)
ADC0_SENSE_PARAMS = {"adc0_offset_v": 0.0, "adc0_units_per_v": SENSE_UNITS_PER_V, "sensors_enabled": 3}


def session_settings() -> dict[str, Any]:
    """TcsSession options of the SCP TCS: the length as a contraction, ADC0 kept in every recording."""
    return {"extra_fields": (SENSE_FIELD,)}


@dataclass(frozen=True)
class DividerRig:
    """The rig's resistance divider and the actuator's length (a real rig: measured)."""

    sense_ohm: float
    sense_gain: float
    excitation_V: float
    length_mm: float  # the hanging, untwisted actuator's length: the strain's reference

    @classmethod
    def from_sim(cls, sim: Any, channel: int) -> DividerRig:
        p = sim.plant_params(channel - 1)
        return cls(p["sense_ohm"], p["sense_gain"], p["excitation_V"], p["L0_m"] * 1e3)

    def full_scale_V(self) -> float:
        return self.excitation_V * self.sense_gain

    def resistance_ohm(self, sense_V: FloatArray) -> FloatArray:
        """R from ADC0's reading; the ATmega's code is floor(V 1024 / 5 V), so the voltage is taken at
        the middle of its code (the reading + half a code)."""
        v = np.asarray(sense_V, float) + 0.5 * ADC_V_PER_CODE
        with np.errstate(divide="ignore", invalid="ignore"):
            r = self.sense_ohm * (self.full_scale_V() / v - 1.0)
        return np.where(v > 0, r, np.nan)

    def resolution_ohm(self, resistance: float) -> float:
        """One ADC code in ohms at ``resistance`` (dR/dV x 5 V / 1024)."""
        v = self.full_scale_V() * self.sense_ohm / (resistance + self.sense_ohm)
        return float(self.sense_ohm * self.full_scale_V() / v**2 * ADC_V_PER_CODE)


def check_sense_reading(sense_V: FloatArray, rig: DividerRig) -> None:
    """Raises ExperimentError when ADC0 does not carry a divider's voltage."""
    v = np.asarray(sense_V, float)
    if v.size == 0 or not np.isfinite(v).any():
        raise ExperimentError(f"no resistance reading: the telemetry's {SENSE_FIELD} is empty (ADC0 sampling off: "
                              "global sensors_enabled needs bit 1, or the firmware sends no ADC0)")
    med = float(np.nanmedian(v))
    if med < 3 * ADC_V_PER_CODE:
        raise ExperimentError(f"the resistance sense input ADC0 reads {med * 1e3:.1f} mV: the divider is open (string "
                              "broken or not wired to ADC0, or no excitation); docs/wiring.md 'Resistance sense'")
    if med > min(rig.full_scale_V(), 5.0) - 3 * ADC_V_PER_CODE:
        raise ExperimentError(f"the resistance sense input ADC0 reads {med:.3f} V, at full scale "
                              f"({rig.full_scale_V():.2f} V): the string is shorted or --sense-ohm/--sense-gain/"
                              "--excitation-v are wrong")


@dataclass
class ResistanceFit:
    coef: list[float]          # a0 [ohm], a1 [ohm/%], a2 [ohm/%^2], k [per 100 turns travelled]
    coef_std: list[float]      # one standard deviation each (curve_fit's covariance)
    rms_ohm: float
    max_abs_ohm: float
    correlation: float         # of R and strain over the fit samples
    strain_range_pct: tuple[float, float]
    points: int

    def predict(self, strain_pct: FloatArray, travel_turns: FloatArray) -> FloatArray:
        a0, a1, a2, k = self.coef
        s = np.asarray(strain_pct, float)
        return (a0 + a1 * s + a2 * s * s) * (1.0 + k * np.asarray(travel_turns, float) / 100.0)

    def strain_from_resistance(self, resistance_ohm: FloatArray, travel_turns: FloatArray) -> FloatArray:
        """The inverse on the fitted strain range: R corrected for the creep, then the quadratic's
        monotone branch (clamped to the range's ends; an error when it is not monotone)."""
        a0, a1, a2, k = self.coef
        r0 = np.asarray(resistance_ohm, float) / (1.0 + k * np.asarray(travel_turns, float) / 100.0)
        lo, hi = self.strain_range_pct
        grid = np.linspace(lo, hi, 2001)
        curve = a0 + a1 * grid + a2 * grid * grid
        d = np.diff(curve)
        if not (np.all(d < 0) or np.all(d > 0)):
            raise ExperimentError("the fitted resistance-strain relation is not monotone over the strain range: "
                                  "the resistance cannot tell the strain")
        if d[0] < 0:
            grid, curve = grid[::-1], curve[::-1]
        return np.interp(r0, curve, grid)  # clamped to the fitted range's ends


def fit_resistance(strain_pct: FloatArray, resistance_ohm: FloatArray, travel_turns: FloatArray | None = None) -> ResistanceFit:
    """R = (a0 + a1 s + a2 s^2)(1 + k D / 100) by least squares (scipy curve_fit); without travel, k = 0."""
    from scipy.optimize import curve_fit  # noqa: PLC0415

    s, r = np.asarray(strain_pct, float), np.asarray(resistance_ohm, float)
    d = np.zeros_like(s) if travel_turns is None else np.asarray(travel_turns, float)
    ok = np.isfinite(s) & np.isfinite(r) & np.isfinite(d)
    s, r, d = s[ok], r[ok], d[ok]
    if s.size < 10 or np.ptp(s) <= 0:
        raise ExperimentError(f"too few resistance/strain samples to fit ({s.size})")
    a = np.polynomial.polynomial.polyfit(s, r, 2)
    with_creep = travel_turns is not None and np.ptp(d) > 0

    def model(x: FloatArray, a0: float, a1: float, a2: float, k: float = 0.0) -> FloatArray:
        return (a0 + a1 * x[0] + a2 * x[0] ** 2) * (1.0 + k * x[1] / 100.0)

    p0 = [*a, 0.0] if with_creep else list(a)
    popt, pcov = curve_fit(model, np.vstack([s, d]), r, p0=p0)
    std = np.sqrt(np.clip(np.diag(pcov), 0, None))
    coef, coef_std = list(map(float, popt)), list(map(float, std))
    if not with_creep:
        coef, coef_std = coef + [0.0], coef_std + [0.0]
    res = model(np.vstack([s, d]), *coef) - r
    return ResistanceFit(coef, coef_std, float(np.sqrt(np.mean(res**2))), float(np.max(np.abs(res))),
                         float(np.corrcoef(s, r)[0, 1]), (float(s.min()), float(s.max())), int(s.size))


@dataclass
class HoldDecay:
    start_s: float
    turns: float
    amplitude_ohm: float   # R(t) = R_inf + A exp(-(t - start) / tau) over the hold
    tau_s: float
    final_ohm: float
    span_s: float          # the fitted part of the hold: a tau well beyond it is not identified


def hold_segments(time_s: FloatArray, setpoint_turns: FloatArray, min_s: float = 0.8) -> list[slice]:
    """Runs of rows whose setpoint stays put for at least ``min_s`` (the protocol's holds)."""
    t, sp = np.asarray(time_s, float), np.asarray(setpoint_turns, float)
    moving = np.concatenate([[True], np.abs(np.diff(sp)) > 1e-6])
    starts = np.flatnonzero(moving)
    out = []
    for a, b in zip(starts, np.append(starts[1:], t.size)):
        if b - a > 2 and t[b - 1] - t[a] >= min_s:
            out.append(slice(int(a), int(b)))
    return out


def fit_decays(time_s: FloatArray, turns: FloatArray, resistance_ohm: FloatArray, holds: list[slice],
               settle_s: float = 0.1) -> list[HoldDecay]:
    """An exponential decay fitted to the resistance over each hold (``scipy.optimize.curve_fit``),
    from ``settle_s`` after the hold starts (the shaft has stopped); holds it cannot fit are left out."""
    from scipy.optimize import curve_fit  # noqa: PLC0415

    out = []
    for h in holds:
        t, r = np.asarray(time_s, float)[h], np.asarray(resistance_ohm, float)[h]
        keep = (t >= t[0] + settle_s) & np.isfinite(r)
        t, r = t[keep], r[keep]
        if t.size < 10:
            continue
        t0, span = float(t[0]), float(t[-1] - t[0])
        a0 = float(np.median(r[:5]) - np.median(r[-5:]))

        def model(x: FloatArray, r_inf: float, amp: float, tau: float) -> FloatArray:
            return r_inf + amp * np.exp(-(x - t0) / tau)

        try:
            popt, _ = curve_fit(model, t, r, p0=[float(np.median(r[-5:])), a0, max(span / 3, 0.05)],
                                bounds=([-np.inf, -np.inf, 0.02], [np.inf, np.inf, 100.0 * max(span, 0.1)]))
        except (RuntimeError, ValueError):
            continue
        out.append(HoldDecay(t0, float(np.median(np.asarray(turns, float)[h])), float(popt[1]), float(popt[2]),
                             float(popt[0]), span))
    return out


@dataclass
class PhaseStrain:
    cycle: int
    onset_turns: float | None
    twisting_strain_pct: float | None
    coiling_strain_pct: float | None      # further strain from the onset to the peak
    peak_turns: float
    peak_strain_pct: float
    transition_turns: float | None


@dataclass
class ScpTcsResult:
    cycles: list[PhaseStrain]
    fit: ResistanceFit
    fit_cycles: int
    validation: dict[str, float]
    rig: DividerRig
    resistance_resolution_ohm: float
    creep_ohm_per_cycle: float | None
    decays: list[HoldDecay] = field(default_factory=list)
    truth: dict[str, Any] = field(default_factory=dict)

    def identified_decays(self, min_amplitude_ohm: float) -> list[HoldDecay]:
        return [d for d in self.decays if abs(d.amplitude_ohm) >= min_amplitude_ohm and d.tau_s <= d.span_s]

    def decay_tau_s(self, min_amplitude_ohm: float) -> float | None:
        """Median decay time constant of the holds whose transient exceeds ``min_amplitude_ohm`` and
        whose fit is identified (tau at most the fitted span: a longer decay looks like a line)."""
        taus = [d.tau_s for d in self.identified_decays(min_amplitude_ohm)]
        return float(np.median(taus)) if taus else None

    def mean_std(self, name: str) -> tuple[float, float]:
        v = np.array([getattr(c, name) for c in self.cycles if getattr(c, name) is not None], float)
        return (float(np.mean(v)), float(np.std(v))) if v.size else (float("nan"), float("nan"))

    def summary(self) -> dict[str, Any]:
        tw, tws = self.mean_std("twisting_strain_pct")
        co, cos_ = self.mean_std("coiling_strain_pct")
        tr, trs = self.mean_std("transition_turns")
        on, ons = self.mean_std("onset_turns")
        return {"twisting_strain_pct": [tw, tws], "coiling_strain_pct": [co, cos_], "onset_turns": [on, ons],
                "transition_turns": [tr, trs], "cycles": [asdict(c) for c in self.cycles], "fit": asdict(self.fit),
                "fit_cycles": self.fit_cycles, "validation": self.validation, "rig": asdict(self.rig),
                "resistance_resolution_ohm": self.resistance_resolution_ohm,
                "creep_ohm_per_cycle": self.creep_ohm_per_cycle, "decays": [asdict(d) for d in self.decays],
                "decay_tau_s": self.decay_tau_s(self.resistance_resolution_ohm),
                "dissertation": SEED_SCP_TCS, "truth": self.truth}


def _validation_errors(est: FloatArray, ref: FloatArray) -> dict[str, float]:
    ok = np.isfinite(est) & np.isfinite(ref)
    if not ok.any():
        return {"rms_pct": float("nan"), "mean_abs_pct": float("nan"), "max_abs_pct": float("nan"), "points": 0}
    e = est[ok] - ref[ok]
    return {"rms_pct": float(np.sqrt(np.mean(e**2))), "mean_abs_pct": float(np.mean(np.abs(e))),
            "max_abs_pct": float(np.max(np.abs(e))), "points": int(ok.sum()), "covered": float(ok.mean())}


def analyse(time_s: FloatArray, turns: FloatArray, contraction_mm: FloatArray, sense_V: FloatArray, rig: DividerRig,
            *, validation_cycles: int = 1, truth_strain_pct: FloatArray | None = None,
            setpoint_turns: FloatArray | None = None) -> ScpTcsResult:
    """Strain per phase, transitions, the resistance fit and the self-sensing validation (module doc)."""
    t, th, c, v = (np.asarray(a, float) for a in (time_s, turns, contraction_mm, sense_V))
    check_sense_reading(v, rig)
    strain = 100.0 * c / rig.length_mm
    resistance = rig.resistance_ohm(v)
    cyc = strokes(th)
    if len(cyc) < validation_cycles + 1:
        raise ExperimentError(f"the log has {len(cyc)} twist/untwist cycles: the fit needs at least one more than "
                              f"the {validation_cycles} validation cycle(s)")
    try:
        trans = {x.cycle: x.transition_turns for x in extract_transitions(t, th, c)}
    except ExperimentError:
        trans = {}
    phases = []
    for k, (fwd, _back) in enumerate(cyc, start=1):
        onset = coiling_onset(th[fwd], c[fwd])
        peak_i = int(np.nanargmax(c[fwd]))
        peak = float(c[fwd][peak_i]) * 100.0 / rig.length_mm
        tw = None if onset is None else onset.contraction_mm * 100.0 / rig.length_mm
        phases.append(PhaseStrain(k, None if onset is None else onset.turns, tw, None if tw is None else peak - tw,
                                  float(th[fwd][peak_i]), peak, trans.get(k)))
    travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(th)))])
    split = cyc[len(cyc) - validation_cycles][0].start  # first sample of the first validation cycle
    fit_rows = np.arange(t.size) < split
    # the creep term needs the resistance at the same strain at two travels: two fit cycles at least
    fit = fit_resistance(strain[fit_rows], resistance[fit_rows], travel[fit_rows] if len(cyc) - validation_cycles >= 2
                         else None)
    val = ~fit_rows
    est = fit.strain_from_resistance(resistance[val], travel[val])
    validation = {"vs_measured": _validation_errors(est, strain[val])}
    if truth_strain_pct is not None:
        validation["vs_truth"] = _validation_errors(est, np.asarray(truth_strain_pct, float)[val])
    # the untwisted resistance at each cycle's start: its drift is the creep
    starts = np.array([float(np.nanmedian(resistance[f.start:f.start + 5])) for f, _ in cyc])
    creep = float(np.polyfit(np.arange(starts.size), starts, 1)[0]) if starts.size >= 2 else None
    res_ohm = float(np.nanmedian(resistance))
    decays = fit_decays(t, th, resistance, hold_segments(t, setpoint_turns)) if setpoint_turns is not None else []
    return ScpTcsResult(phases, fit, len(cyc) - validation_cycles, validation, rig, rig.resolution_ohm(res_ohm), creep,
                        decays)


def cycle_trajectory(peak_turns: float, rate_rev_s: float, cycles: int, hold_s: float, channel: int) -> Trajectory:
    """A hold at 0, then cycles 0 -> peak (held ``hold_s``: the transient decays) -> 0 (held) at ``rate_rev_s``."""
    ramp = peak_turns / rate_rev_s
    t, x = [0.0, hold_s], [0.0, 0.0]  # a hold first: the untwisted resistance before any move
    for _ in range(cycles):
        for target in (peak_turns, 0.0):
            t += [t[-1] + ramp, t[-1] + ramp + hold_s]
            x += [target, target]
    return Trajectory(np.array(t), np.array(x)[:, None], (channel,), "motor_rev", "linear",
                      f"SCP TCS cycles 0..{peak_turns:g} turns at {rate_rev_s:g} rev/s, held {hold_s:g} s, {cycles} cycles")


def sim_truth_columns(session: TcsSession, rec: Recording) -> dict[str, FloatArray]:
    """The simulator's strain and resistance at the recording's rows (device clock aligned by the turns)."""
    truth = session.sim.truth()
    c = session.channel - 1
    t_sim = truth["t_s"]
    t_dev = np.asarray(rec.time_s, float) + rec.meta["first_push_tick"] * session.board.tick_period_s \
        + session.board.tick_period_s
    off = session._clock_offset(t_dev, rec.turns, t_sim, truth["turns"][:, c])
    return {"truth_strain_pct": np.interp(t_dev + off, t_sim, truth["strain_pct"][:, c]),
            "truth_resistance_ohm": np.interp(t_dev + off, t_sim, truth["resistance_ohm"][:, c])}


def run(session: TcsSession, out_dir: Path, *, rig: DividerRig, peak_turns: float, rate_rev_s: float, cycles: int,
        hold_s: float, validation_cycles: int) -> tuple[ScpTcsResult, Path]:
    """Streams the cycles, writes the log and analyses it."""
    session.move_to(0.0)
    session._wait(max(hold_s, 0.5))
    session.reference_mm = session._reading_now()
    traj = cycle_trajectory(peak_turns, rate_rev_s, cycles, hold_s, session.channel)
    rec = session.run(traj, "scp-tcs")
    sense_V = rec.extra[SENSE_FIELD] / SENSE_UNITS_PER_V
    rec.extra["sense_V"] = sense_V
    rec.extra["resistance_ohm"] = rig.resistance_ohm(sense_V)
    if session.sim is not None:
        rec.extra.update(sim_truth_columns(session, rec))
    rec.meta["rig"] = asdict(rig)
    rec.meta["validation_cycles"] = validation_cycles
    path = rec.write(out_dir / "scp_tcs.csv")
    result = analyse(rec.time_s, rec.turns, rec.contraction_mm, sense_V, rig, validation_cycles=validation_cycles,
                     truth_strain_pct=rec.extra.get("truth_strain_pct"), setpoint_turns=rec.setpoint_turns)
    if session.sim is not None:
        result.truth = truth_figures(session.sim.plant_params(session.channel - 1), rec)
    return result, path


def truth_figures(params: dict[str, float], rec: Recording | None = None, columns: dict[str, FloatArray] | None = None
                  ) -> dict[str, Any]:
    """The simulated string's ground truth beside what the analysis found (never read by it)."""
    out: dict[str, Any] = {k: params[k] for k in ("coil_onset_turns", "transition_turns", "full_coiling_turns",
                                                   "onset_strain_pct", "load_g", "transient_tau_s",
                                                   "creep_per_100_turns") if k in params}
    cols = columns if columns is not None else (rec.extra if rec is not None else {})
    if "truth_resistance_ohm" in cols and "resistance_ohm" in cols:
        d = np.asarray(cols["resistance_ohm"]) - np.asarray(cols["truth_resistance_ohm"])
        out["resistance_read_minus_true_ohm"] = {"mean": float(np.nanmean(d)), "max_abs": float(np.nanmax(np.abs(d)))}
    if "truth_strain_pct" in cols:
        out["peak_strain_pct"] = float(np.nanmax(cols["truth_strain_pct"]))
    return out


def from_log(path: Path, *, rig: DividerRig | None = None, validation_cycles: int | None = None) -> ScpTcsResult:
    """Re-analyses a written log (its sidecar gives the rig unless ``rig``)."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    names = data.dtype.names or ()
    for col in ("time_s", "turns", "contraction_mm", "sense_V"):
        if col not in names:
            raise ExperimentError(f"{path}: no column {col!r} (columns: {', '.join(names)})")
    side_path = Path(str(path) + ".json")
    side = json.loads(side_path.read_text()) if side_path.is_file() else {}
    if rig is None:
        if "rig" not in side:
            raise ExperimentError(f"{path}: no sidecar with the rig; give --sense-ohm, --sense-gain, --excitation-v, "
                                  "--length-mm")
        rig = DividerRig(**side["rig"])
    vc = validation_cycles if validation_cycles is not None else int(side.get("validation_cycles", 1))
    truth = data["truth_strain_pct"] if "truth_strain_pct" in names else None
    result = analyse(data["time_s"], data["turns"], data["contraction_mm"], data["sense_V"], rig,
                     validation_cycles=vc, truth_strain_pct=truth,
                     setpoint_turns=data["setpoint_turns"] if "setpoint_turns" in names else None)
    if "truth_strain_pct" in names:
        cols = {n: data[n] for n in names}
        result.truth = truth_figures(side.get("simulated_truth", {}), columns=cols)
    return result


def table(result: ScpTcsResult) -> list[tuple[str, str, str]]:
    tw, tws = result.mean_std("twisting_strain_pct")
    co, cos_ = result.mean_std("coiling_strain_pct")
    f, v = result.fit, result.validation["vs_measured"]
    rows = [("twisting-phase strain (to the coiling onset)", f"{tw:.2f} +- {tws:.2f} %", "11.25 %"),
            ("coiling-phase strain (onset to peak)", f"{co:.2f} +- {cos_:.2f} %", "46.89 %"),
            ("resistance fit RMS / max (first cycles)", f"{f.rms_ohm:.3f} / {f.max_abs_ohm:.3f} ohm", "-"),
            ("self-sensed strain, validation cycle: RMS / max vs measured",
             f"{v['rms_pct']:.2f} / {v['max_abs_pct']:.2f} %", "- (correlation only)")]
    tau = result.decay_tau_s(result.resistance_resolution_ohm)
    big = result.identified_decays(result.resistance_resolution_ohm)
    rows.append(("resistance transient after a move: decay time constant (holds)",
                 "none identified (1 code, tau <= hold)" if tau is None else
                 f"{tau:.2f} s ({len(big)} holds, {min(abs(d.amplitude_ohm) for d in big):.2f}-"
                 f"{max(abs(d.amplitude_ohm) for d in big):.2f} ohm)", "decays seen, no values"))
    rows.append(("resistance creep (untwisted, per cycle) / fitted k",
                 f"{result.creep_ohm_per_cycle or float('nan'):+.3f} ohm / {result.fit.coef[3]:.4f} per 100 turns",
                 "'mild creep'"))
    if "vs_truth" in result.validation:
        w = result.validation["vs_truth"]
        rows.append(("self-sensed strain, validation cycle: RMS / max vs simulator truth",
                     f"{w['rms_pct']:.2f} / {w['max_abs_pct']:.2f} %", "-"))
    return rows


def plot(result: ScpTcsResult, log: Path, out: Path) -> Path:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    d = np.genfromtxt(log, delimiter=",", names=True)
    strain = 100.0 * d["contraction_mm"] / result.rig.length_mm
    travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(d["turns"])))])
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    ax[0, 0].plot(d["time_s"], strain, lw=0.7, label="measured")
    est = result.fit.strain_from_resistance(d["resistance_ohm"], travel)
    ax[0, 0].plot(d["time_s"], est, lw=0.6, label="from resistance")
    ax[0, 0].set(xlabel="time [s]", ylabel="strain [%]", title="(a) strain; self-sensed")
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].plot(d["turns"], strain, lw=0.7)
    for c in result.cycles:
        if c.onset_turns is not None:
            ax[0, 1].axvline(c.onset_turns, color="g", lw=0.5)
        if c.transition_turns is not None:
            ax[0, 1].axvline(c.transition_turns, color="r", lw=0.5)
    ax[0, 1].set(xlabel="motor turns", ylabel="strain [%]", title="(b) onset (green), transition (red)")
    ax[1, 0].plot(d["time_s"], d["resistance_ohm"], lw=0.6, label="read")
    if "truth_resistance_ohm" in (d.dtype.names or ()):
        ax[1, 0].plot(d["time_s"], d["truth_resistance_ohm"], lw=0.6, label="simulator truth")
    ax[1, 0].set(xlabel="time [s]", ylabel="resistance [ohm]", title="(c) resistance")
    ax[1, 0].legend(fontsize=8)
    ax[1, 1].plot(strain, d["resistance_ohm"], ".", ms=1)
    s = np.linspace(*result.fit.strain_range_pct, 100)
    ax[1, 1].plot(s, result.fit.predict(s, np.zeros_like(s)), "k", lw=1, label="fit (no creep)")
    ax[1, 1].set(xlabel="strain [%]", ylabel="resistance [ohm]", title="resistance vs strain")
    ax[1, 1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
