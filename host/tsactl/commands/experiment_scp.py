"""`tsactl experiment scp-identify`: dissertation ch. 3.5.2 on a heater channel (docs/hysteresis.md,
"SCP actuator"). With --sim the channel gets the simulated SCP actuator (host/sim/plant_scp.c)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import click

from tsactl.commands.experiment import (_json_option, _session_kwargs, check_underruns, experiment,
                                        experiment_errors, open_session, pacing_text, run_report, session_options)
from tsactl.native.rig import RIG


@experiment.command("scp-identify")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/scp-identify"),
              show_default=True, help="Directory for the logs, the JSON summary and the plot.")
@click.option("--step-v", type=click.FloatRange(0.01, 5.0), default=0.23, show_default=True,
              help="Voltage step of every sequence (the dissertation's 0.23 V).")
@click.option("--hold-s", type=click.FloatRange(0.1, 120.0), default=10.0, show_default=True,
              help="Hold of each voltage (the dissertation's 10 s).")
@click.option("--tracking-points", type=click.IntRange(1, 200), default=20, show_default=True,
              help="Desired strains of the open-loop tracking run.")
@click.option("--thermal-tau-s", type=click.FloatRange(0.01, 100.0), default=None,
              help="--sim: the simulated actuator's cooling time constant (default 1.5 s; shortened runs want "
                   "it well below --hold-s).")
@click.option("--rest-length-mm", type=float, default=None,
              help="Rig: the actuator's length at zero strain (--sim: the simulator's).")
@click.option("--sensor-zero-mm", type=float, default=None,
              help="Rig: the length sensor's reading at zero strain (--sim: the simulator's).")
@click.option("--sense-ohm", type=float, default=RIG.scp_sense_ohm, show_default=True, help="Rig: the sense resistor.")
@click.option("--sense-gain", type=float, default=RIG.scp_sense_gain, show_default=True,
              help="Rig: the sense amplifier's gain.")
@_json_option
@session_options
@experiment_errors
def scp_identify_cmd(out_dir: Path, step_v: float, hold_s: float, tracking_points: int, thermal_tau_s: float | None,
                     rest_length_mm: float | None, sensor_zero_mm: float | None, sense_ohm: float, sense_gain: float,
                     as_json: bool, **kw: Any) -> None:
    """Ch. 3.5.2 on a heater channel: the SCP actuator's voltage-strain hysteresis after a load switch
    from 400 g to 200 g, identified on 0 -> 11.5 -> 0 V (0.23 V steps, 10 s each) with the expanded
    Preisach operator (L = 13, m = 1, i_ext ~ -0.95, non-positive densities), the conventional one (m = 0)
    and a 2nd-order polynomial; validated on two further sequences; open-loop strain tracking through
    the device's exact inverse in the heater's voltage space. Prints ours beside the dissertation's."""
    from tsactl.experiments import ExperimentError  # noqa: PLC0415
    from tsactl.experiments import scp  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    skw = _session_kwargs(kw, default_channel=scp.SCP_CHANNEL)
    with open_session(**skw, plant="scp") as session:
        board = session.board
        board.set_params("global", {"adc0_offset_v": 0.0, "adc0_units_per_v": scp.SENSE_UNITS_PER_V,
                                    "sensors_enabled": 3})
        if session.sim is not None:
            if thermal_tau_s is not None:
                session.sim.set_params(session.channel - 1, thermal_tau_s=thermal_tau_s)
            rig = scp.ScpRig.from_sim(session.sim, session.channel)
        else:
            if rest_length_mm is None or sensor_zero_mm is None:
                raise ExperimentError("on a rig give --rest-length-mm and --sensor-zero-mm (the strain's reference)")
            supply = float(board.get_params("global")["supply_voltage_v"])
            rig = scp.ScpRig(rest_length_mm, sensor_zero_mm, sense_ohm, sense_gain, supply)
        r = scp.scp_identify(session, out_dir, rig=rig, step_v=step_v, hold_s=hold_s, tracking_points=tracking_points,
                             progress=None if quiet else (lambda m: click.echo(m, err=True)))
        where = "simulated board" if session.sim is not None else "board"
        report = run_report(session)
    png = scp.plot(r, out_dir / "scp_identify.png")
    summary = {"rms_pct": r.rms_pct, "tracking_mean_abs_pct": r.tracking_mean_abs_pct,
               "tracking_max_abs_pct": r.tracking_max_abs_pct, "tracking_unreachable": r.tracking_unreachable,
               "lonely_stroke_pct": r.lonely_stroke_pct, "first_cell_density": r.first_cell_density, "i_ext": r.i_ext,
               "levels": r.levels, "step_v": r.step_v, "hold_s": r.hold_s, "truth_check": r.truth_check,
               "resistance_fit": r.resistance_fit, "dissertation": scp.SEED_SCP, "rig": dataclasses.asdict(rig),
               "plant_differs_from_model": session.sim is not None, "logs": r.logs, "plot": str(png), **report}
    (out_dir / "scp_identify.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    if as_json:
        click.echo(json.dumps(summary, indent=1, default=str))
        check_underruns(report, allow)
        return
    click.echo(f"SCP actuator (ch. 3.5.2) on the {where}: L = {r.levels}, plane [{r.i_ext:.3f}, 11.5] V, "
               f"{r.step_v:g} V steps held {r.hold_s:g} s")
    if session.sim is not None:
        click.echo("(the simulated actuator's hysteresis is a Duhem operator in temperature, not the Preisach "
                   "model identified)")
    click.echo(f"{'figure':<58} {where:>16} {'dissertation':>13}")
    for name, ours, seed in scp.scp_table(r):
        click.echo(f"{name:<58} {ours:>16} {seed:>13}")
    if r.truth_check:
        click.echo("against the simulator's truth: " + ", ".join(f"{k} {v:.4g}" for k, v in r.truth_check.items()))
    if r.resistance_fit:
        f = r.resistance_fit
        click.echo(f"self-sensed resistance vs strain (identification, heating): {f['slope_ohm_per_pct']:.3f} ohm/% "
                   f"+ {f['intercept_ohm']:.2f} ohm, r = {f['correlation']:.3f} ({f['points']} steps)")
    click.echo(f"summary: {out_dir / 'scp_identify.json'}; plot: {png}")
    click.echo(pacing_text(report))
    check_underruns(report, allow)


@experiment.command("scp-tcs")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/scp-tcs"),
              show_default=True, help="Directory for the log, the JSON summary and the plot.")
@click.option("--max-turns", type=click.FloatRange(1, 200), default=38.7, show_default=True,
              help="Peak of each cycle, turns (the TCS protocols' default peak, 1.3 below the channel's 40-turn limit).")
@click.option("--rate", "rate_rev_s", type=click.FloatRange(0.01, 20), default=1.0, show_default=True,
              help="Speed, rev/s.")
@click.option("--cycles", type=click.IntRange(2, 100), default=4, show_default=True,
              help="Cycles (the last --validation-cycles validate the self-sensing, the others fit it).")
@click.option("--validation-cycles", type=click.IntRange(1, 50), default=1, show_default=True)
@click.option("--hold-s", type=click.FloatRange(0, 120), default=8.0, show_default=True,
              help="Hold at the peak and at zero (the resistance's transient decays; its time constant is "
                   "found from holds at least as long).")
@click.option("--length-mm", type=float, default=None,
              help="Rig: the hanging untwisted actuator's length, the strain's reference (--sim: the simulator's).")
@click.option("--sense-ohm", type=float, default=68.0, show_default=True, help="Rig: the divider's sense resistor.")
@click.option("--sense-gain", type=float, default=1.0, show_default=True, help="Rig: the sense amplifier's gain.")
@click.option("--excitation-v", "excitation_V", type=float, default=5.0, show_default=True,
              help="Rig: the divider's excitation voltage.")
@click.option("--from-log", "from_log", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Re-analyse this log (its sidecar gives the rig) instead of running; no board.")
@_json_option
@session_options
@experiment_errors
def scp_tcs_cmd(out_dir: Path, max_turns: float, rate_rev_s: float, cycles: int, validation_cycles: int, hold_s: float,
                length_mm: float | None, sense_ohm: float, sense_gain: float, excitation_V: float,
                from_log: Path | None, as_json: bool, **kw: Any) -> None:
    """Compliant SCP TCS (ch. 5.3.4, Fig. 5.7): a 6-ply SCP string pair under 200 g twisted by the motor
    through the twisting and coiling phases for --cycles cycles; strain per phase (the coiling onset
    from the length trace), the transition of each untwisting stroke, the resistance-strain relation
    fitted on the first cycles and the strain self-sensed from the resistance alone on the last."""
    from tsactl.experiments import ExperimentError  # noqa: PLC0415
    from tsactl.experiments import scp_tcs  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    out_dir.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"runs": [], "underruns_total": 0, "move_underruns": 0}
    if from_log is not None:
        rig = (scp_tcs.DividerRig(sense_ohm, sense_gain, excitation_V, length_mm) if length_mm is not None else None)
        r = scp_tcs.from_log(from_log, rig=rig)
        log, where = from_log, f"log {from_log}"
    else:
        ctx = click.get_current_context()
        if ctx.get_parameter_source("load_g") == click.core.ParameterSource.DEFAULT:
            kw["load_g"] = scp_tcs.SEED_SCP_TCS["load_g"]
        skw = _session_kwargs(kw)
        load = skw["load_g"]
        with open_session(**skw, plant="scp_tcs") as session:
            if session.sim is not None:
                session.sim.set_params(session.channel - 1, load_g=load)
                rig = scp_tcs.DividerRig.from_sim(session.sim, session.channel)
                session.board.set_params("channel", {"limit_max_rev": max(max_turns + 0.5, float(
                    session.channel_params["limit_max_rev"]))}, channel=session.channel)
            else:
                if length_mm is None:
                    raise ExperimentError("on a rig give --length-mm (the hanging actuator's length: the strain's reference)")
                rig = scp_tcs.DividerRig(sense_ohm, sense_gain, excitation_V, length_mm)
            from tsactl.experiments import check_within_max_turns  # noqa: PLC0415

            check_within_max_turns(session, max_turns, "--max-turns")
            if not quiet:
                click.echo(f"SCP TCS: {cycles} cycles 0 -> {max_turns:g} turns at {rate_rev_s:g} rev/s", err=True)
            r, log = scp_tcs.run(session, out_dir, rig=rig, peak_turns=max_turns, rate_rev_s=rate_rev_s, cycles=cycles,
                                 hold_s=hold_s, validation_cycles=validation_cycles)
            if session.sim is not None:  # the sidecar keeps the truth for --from-log
                side = Path(str(log) + ".json")
                meta = json.loads(side.read_text())
                meta["simulated_truth"] = r.truth
                side.write_text(json.dumps(meta, indent=1, default=str) + "\n")
            where = "simulated board" if session.sim is not None else "board"
            report = run_report(session)
    png = scp_tcs.plot(r, log, out_dir / "scp_tcs.png")
    summary = {**r.summary(), "source": where, "log": str(log), "plot": str(png),
               "plant_differs_from_model": bool(r.truth), **report}  # a simulated string's truth: another model
    (out_dir / "scp_tcs.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    if as_json:
        click.echo(json.dumps(summary, indent=1, default=str))
    else:
        click.echo(f"compliant SCP TCS (ch. 5.3.4) on the {where}: {len(r.cycles)} cycles, fit on {r.fit_cycles}")
        click.echo(f"{'figure':<66} {'ours':>22} {'dissertation':>14}")
        for name, ours, seed in scp_tcs.table(r):
            click.echo(f"{name:<66} {ours:>22} {seed:>14}")
        f = r.fit
        click.echo(f"R = ({f.coef[0]:.3f} + {f.coef[1]:.4f} s + {f.coef[2]:.2e} s^2)(1 + {f.coef[3]:.4f} D/100) ohm "
                   f"(s strain %, D turns travelled); sd {', '.join(f'{x:.2g}' for x in f.coef_std)}; "
                   f"one ADC code = {r.resistance_resolution_ohm:.3f} ohm")
        if r.truth:
            click.echo("simulator truth: " + json.dumps(r.truth, default=str))
        click.echo(f"log: {log}; summary: {out_dir / 'scp_tcs.json'}; plot: {png}")
        if report["runs"]:
            click.echo(pacing_text(report))
    check_underruns(report, allow)
