"""Stiff-TCS characterisation (dissertation ch. 5.3.3, Figs. 5.5 and 5.6(a)-(c)): per string and
load, over ``cycles`` twist/untwist triangles, the maximum strain (5.1), the maximum speed and the
maximum load torque in the twisting and in the coiling phase, each as mean and standard deviation
over the cycles (docs/tcs.md "Characterisation").

* phases: the coiling onset is found on the first forward stroke from the slope change
  (``maxturns.coiling_onset``); a twisting stroke is in the coiling phase from the onset on, an
  untwisting one down to its transition point (``transitions``: the last coil dissipates);
* strain S = -C / L0 x 100 % (5.1); reported as contraction (positive): the twisting phase's
  maximum (at the phase boundary) and the coiling phase's maximum (the cycle's peak);
* speed: |dC/dt| by Savitzky-Golay (``tcs.contraction_velocity``, as the identification does),
  speeds and torques not within half the smoothing window of a phase change (it mixes the two);
* torque, two figures side by side: the **load torque by virtual work**, tau = m g |dC/dtheta|
  (dC/dtheta = (dC/dt) / (dtheta/dt), theta in rad, both by Savitzky-Golay, where the shaft moves
  faster than a quarter of the rate): the quasi-static torque the hanging weight demands through
  the string, without the motor's and the string's friction; and, when the channel has a G2
  driver (its current sense in the log), the **motor torque from current** as the dissertation
  computes it, tau = Kt I (the device's filtered current, smoothed over the same window by a
  running median, then the phase's maximum). The current reading's resolution is one ADC code,
  244 mA / duty (docs/firmware.md "Motor current"): the summary gives it, as a torque, per phase.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tsactl.experiments.maxturns import CoilingOnset, coiling_onset
from tsactl.experiments.session import ExperimentError, FloatArray

GRAVITY = 9.80665
PHASES = ("twisting", "coiling")
QUANTITIES = ("strain_pct", "speed_mm_s", "torque_mNm", "current_torque_mNm")
#: the G2 current-sense gain the firmware assumes by default (global g2_cs_uv_per_a), V/A
DEFAULT_CS_V_PER_A = 0.020
#: one ADC code of the G2 current sense at full duty (5 V / 1024 / 20 mV/A), amperes
CURRENT_A_PER_CODE = 5.0 / 1024 / DEFAULT_CS_V_PER_A


@dataclass
class CharacterisationRow:
    """One string at one load: per quantity and phase, the per-cycle maxima."""

    string: str
    load_g: float
    length_mm: float
    onset: CoilingOnset | None
    cycles: dict[str, dict[str, list[float]]] = field(default_factory=dict)  # quantity -> phase -> per cycle
    kt_Nm_per_A: float | None = None  # torque constant of the current figure (None: no current sensed)
    #: per phase, the median torque resolution of the current figure, Kt x one ADC code / duty (mN m)
    current_resolution_mNm: dict[str, float] = field(default_factory=dict)

    def stats(self, quantity: str, phase: str) -> tuple[float, float]:
        v = np.asarray(self.cycles[quantity][phase], float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return float("nan"), float("nan")
        return float(np.mean(v)), float(np.std(v, ddof=1)) if v.size > 1 else 0.0

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"string": self.string, "load_g": self.load_g, "length_mm": self.length_mm,
                               "onset_turns": None if self.onset is None else self.onset.turns,
                               "onset_contraction_mm": None if self.onset is None else self.onset.contraction_mm,
                               "per_cycle": self.cycles, "kt_Nm_per_A": self.kt_Nm_per_A,
                               "current_torque_resolution_mNm": self.current_resolution_mNm}
        for q in QUANTITIES:
            for ph in PHASES:
                m, s = self.stats(q, ph)
                out[f"{q}_{ph}_mean"], out[f"{q}_{ph}_std"] = m, s
        return out


def running_median(x: FloatArray, half: int) -> FloatArray:
    """Median over [i - half, i + half] (NaNs left out; NaN where the window holds none)."""
    from numpy.lib.stride_tricks import sliding_window_view  # noqa: PLC0415

    x = np.asarray(x, float)
    if half <= 0 or x.size == 0:
        return x.copy()
    padded = np.pad(x, half, constant_values=np.nan)
    win = sliding_window_view(padded, 2 * half + 1)
    out = np.full(x.size, np.nan)
    has = np.isfinite(win).any(axis=1)
    out[has] = np.nanmedian(win[has], axis=1)
    return out


def characterise_trace(time_s: FloatArray, turns: FloatArray, contraction_mm: FloatArray, *, load_g: float,
                       length_mm: float, cycle_starts_s: FloatArray, string: str = "",
                       window_turns: float = 0.25, current_A: FloatArray | None = None,
                       kt_Nm_per_A: float | None = None, effort_V: FloatArray | None = None,
                       supply_V: float = 12.0, cs_V_per_A: float = DEFAULT_CS_V_PER_A) -> CharacterisationRow:
    """The row of one load's log (uniform samples; cycle k runs from cycle_starts_s[k] to the next
    start or the end). With ``current_A`` (the G2 current sense: the log's current_A column) and
    ``kt_Nm_per_A`` also the motor torque from current; ``effort_V`` / ``supply_V`` give the duty
    for its resolution, one ADC code (5 V / 1024 / ``cs_V_per_A``, the device's g2_cs_uv_per_a) / duty."""
    from tsactl.models import tcs  # noqa: PLC0415

    t, th, c = (np.asarray(a, float) for a in (time_s, turns, contraction_mm))
    ok = np.isfinite(c)
    if ok.sum() < 20:
        raise ExperimentError("the log has no length readings to characterise")
    has_current = current_A is not None and kt_Nm_per_A is not None and bool(np.isfinite(current_A).any())
    cur = np.asarray(current_A, float)[ok] if has_current else np.full(int(ok.sum()), np.nan)
    eff = np.asarray(effort_V, float)[ok] if effort_V is not None else np.full(int(ok.sum()), np.nan)
    t, th, c = t[ok], th[ok], c[ok]
    fwd = tcs.forward_strokes(th)
    if not fwd:
        raise ExperimentError("the log has no forward (twisting) stroke")
    first = fwd[0]
    onset = coiling_onset(th[first], c[first])
    c_on = onset.contraction_mm if onset is not None else np.inf
    data = tcs.StrokeData(t, th, c * 1e-3)
    v = np.abs(tcs.contraction_velocity(data, window_turns)) * 1e3  # mm/s
    omega = np.abs(tcs.contraction_velocity(tcs.StrokeData(t, th, th), window_turns)) * 2 * np.pi  # rad/s
    moving = omega > 0.25 * np.percentile(omega, 90)
    torque = np.where(moving, load_g * 1e-3 * GRAVITY * (v * 1e-3) / np.maximum(omega, 1e-9), np.nan) * 1e3  # mN m
    # coiling: from the onset on a twisting stroke, down to the stroke's transition point (the
    # last coil dissipating) on an untwisting one
    coiling = c > c_on
    from tsactl.experiments.transitions import extract_transitions, strokes  # noqa: PLC0415

    for (f, back), tr in zip(strokes(th), extract_transitions(t, th, c)):
        if onset is not None:
            coiling[f] = th[f] >= onset.turns
        if tr.transition_turns is not None:
            coiling[back] = th[back] > tr.transition_turns
    # speeds and torques away from a phase change by half the smoothing window (it mixes the phases)
    half = int(np.ceil(0.5 * window_turns / max(float(np.median(np.abs(np.diff(th)))), 1e-9)))
    change = np.flatnonzero(np.diff(coiling.astype(np.int8)) != 0)
    clean = np.ones(th.size, bool)
    for i in change:
        clean[max(i - half, 0):i + half + 2] = False
    motor_torque = (running_median(np.abs(cur), half) * kt_Nm_per_A * 1e3 if has_current
                    else np.full(th.size, np.nan))  # mN m
    duty = np.clip(np.abs(eff) / supply_V, 0.05, 1.0)
    resolution = (kt_Nm_per_A or 0.0) * (5.0 / 1024 / cs_V_per_A) / duty * 1e3
    row = CharacterisationRow(string, load_g, length_mm, onset,
                              {q: {ph: [] for ph in PHASES} for q in QUANTITIES},
                              kt_Nm_per_A if has_current else None)
    edges = np.append(np.asarray(cycle_starts_s, float), np.inf)
    for k in range(len(cycle_starts_s)):
        cyc = (t >= edges[k]) & (t < edges[k + 1])
        for ph, sel in (("twisting", cyc & ~coiling), ("coiling", cyc & coiling)):
            has = bool(sel.any())
            row.cycles["strain_pct"][ph].append(float(100 * c[sel].max() / length_mm) if has else float("nan"))
            away = sel & clean
            row.cycles["speed_mm_s"][ph].append(float(v[away].max()) if away.any() else float("nan"))
            tq = torque[away] if away.any() else np.array([])
            row.cycles["torque_mNm"][ph].append(float(np.nanmax(tq)) if np.isfinite(tq).any() else float("nan"))
            mt = motor_torque[away] if away.any() else np.array([])
            row.cycles["current_torque_mNm"][ph].append(float(np.nanmax(mt)) if np.isfinite(mt).any() else float("nan"))
    if has_current:
        for ph, sel in (("twisting", ~coiling), ("coiling", coiling)):
            r = resolution[sel & clean & np.isfinite(resolution)]
            row.current_resolution_mNm[ph] = float(np.median(r)) if r.size else float("nan")
    return row


#: Table 1 of the dissertation is not in the seed text; what it says in words (ch. 5.3.3)
SEED_TEXT = {"contraction": "around 70 % in all cases (1.0/1.3/2.0 mm at 2000/2900/3400 g)",
             "speed": "significantly greater in the coiling phase than in the twisting phase",
             "torque": "coiling required more torque than twisting (current x torque constant)"}


def table_lines(rows: list[CharacterisationRow]) -> list[str]:
    """A table like the dissertation's: mean +- standard deviation over the cycles."""
    current = any(r.kt_Nm_per_A is not None for r in rows)
    head = (f"{'string':<10} {'load g':>7} {'phase':<9} {'strain %':>13} {'max speed mm/s':>16} "
            f"{'load torque mN m*':>18}" + (f" {'motor torque mN m**':>20} {'res. mN m':>9}" if current else ""))
    lines = [head]
    for r in rows:
        for ph in PHASES:
            cells = []
            for q in QUANTITIES:
                m, s = r.stats(q, ph)
                cells.append("-" if not np.isfinite(m) else f"{m:.1f} +- {s:.1f}")
            line = f"{r.string:<10} {r.load_g:>7g} {ph:<9} {cells[0]:>13} {cells[1]:>16} {cells[2]:>18}"
            if current:
                res = r.current_resolution_mNm.get(ph, float("nan"))
                line += f" {cells[3]:>20} {'-' if not np.isfinite(res) else f'{res:.0f}':>9}"
            lines.append(line)
    lines.append("* load torque by virtual work, m g |dC/dtheta|: the weight's quasi-static demand through the string, "
                 "no friction")
    if current:
        lines.append("** motor torque = Kt x motor current (G2 current sense, as the dissertation computes it); res.: "
                     "one ADC code of the current (244 mA / duty) x Kt, the phase's median")
    else:
        lines.append("(no motor-current column: the channel's driver is not a G2, so its current is not sensed)")
    return lines


def plot_characterisation(rows: list[CharacterisationRow], logs: list[tuple[FloatArray, FloatArray, FloatArray]],
                          path: Any) -> None:
    """Fig. 5.5-like: strain vs turns per load, and Fig. 5.6-like bars with standard deviations."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes[0, 0]
    for r, (t, th, c) in zip(rows, logs):
        ax.plot(th, 100 * c / r.length_mm, lw=0.7, label=f"{r.string} {r.load_g:g} g")
    ax.set_xlabel("motor turns")
    ax.set_ylabel("contraction (-strain) [%]")
    ax.legend(fontsize=7)
    current = any(r.kt_Nm_per_A is not None for r in rows)
    for ax, q, unit in ((axes[0, 1], "strain_pct", "max contraction [%]"), (axes[1, 0], "speed_mm_s", "max speed [mm/s]"),
                        (axes[1, 1], "torque_mNm", "max torque [mN m]" if current else "max load torque (virtual work) [mN m]")):
        x = np.arange(len(rows))
        series = [(q, ph, ph) for ph in PHASES]
        if q == "torque_mNm" and current:
            series = [(q, ph, f"{ph}, virtual work") for ph in PHASES] + [
                ("current_torque_mNm", ph, f"{ph}, Kt x current") for ph in PHASES]
        width = 0.76 / len(series)
        for j, (qq, ph, label) in enumerate(series):
            ms = np.array([r.stats(qq, ph) for r in rows])
            ax.bar(x + (j - (len(series) - 1) / 2) * width, ms[:, 0], width, yerr=ms[:, 1], capsize=3, label=label)
        ax.set_xticks(x, [f"{r.string}\n{r.load_g:g} g" for r in rows], fontsize=7)
        ax.set_ylabel(unit)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
