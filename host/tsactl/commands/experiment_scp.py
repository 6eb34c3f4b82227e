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
