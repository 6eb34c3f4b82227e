"""`tsactl experiment arm-*`: the soft manipulator's experiments of dissertation ch. 2
(docs/manipulator.md). Each runs its protocol on a board (``--port``) or on a simulated board it
starts (``--sim``: the arm plant on channels 1-3), prints ours beside the dissertation's figure and
writes a log (CSV + JSON sidecar), a JSON summary and a plot into ``--out``. Ctrl-C (or SIGTERM)
stops the stream, the channels hold, and what was recorded is written (exit 130 / 143).
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import click

from tsactl.commands import _experiment_options as opts
from tsactl.commands._link_options import connect
from tsactl.commands.experiment import (_interrupted_exit, _stop_on_signals, check_underruns, experiment,
                                        experiment_errors, pacing_text, progress_bar, run_report)


def arm_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--port / --sim, the link options, the arm's controller and the output options."""
    return opts.apply(f, [
        *opts.board_options("Start a simulated board (the arm plant on channels 1-3)."),
        click.option("--imu-noise-deg", type=click.FloatRange(0, 20), default=None,
                     help="--sim: the simulated BNO080's RMS orientation error (default: the simulator's 3.5 deg, "
                          "the datasheet's)."),
        click.option("--kp", "kp_v_per_rev", type=click.FloatRange(0, 100), default=None,
                     help="Kp of the arm's motors, V/rev (default: the experiment's, see docs/manipulator.md)."),
        *opts.connection_options(),
        *opts.stream_options(),
        click.option("--speed", type=click.FloatRange(0, 1000), default=None,
                     help="--sim: at most this many simulated seconds per wall second (default: 500 rows per wall s)."),
        *opts.run_end_options("the arm channels'"),
        click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
                     help="Directory for the log, the JSON summary and the plot (default build/<experiment>)."),
        click.option("--plot/--no-plot", default=True, show_default=True, help="Write the figure's PNG."),
        click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON."),
        opts.quiet_option(),
    ])


@contextlib.contextmanager
def open_arm_session(kw: dict[str, Any], tick_period_us: int, kp_default: float | None = None) -> Iterator[Any]:
    """An ArmSession on ``--port`` or on a simulated board with the arm plant."""
    from tsactl.experiments.arm_session import ArmSession  # noqa: PLC0415

    sim = kw["sim"]
    port = opts.chosen_port(kw["port"], sim)
    if not sim and (kw["speed"] is not None or kw["imu_noise_deg"] is not None):
        raise click.UsageError("--speed and --imu-noise-deg set the simulated board: they need --sim")
    with contextlib.ExitStack() as stack:
        board_sim = None
        url = port
        if sim:
            from tsactl.simboard.harness import ARM_PLANTS, scripted_board  # noqa: PLC0415

            params = {} if kw["imu_noise_deg"] is None else {0: {"imu_noise_deg": kw["imu_noise_deg"]}}
            board_sim = stack.enter_context(scripted_board(speed=kw["speed"], tick_period_s=tick_period_us * 1e-6,
                                                           channel_plants=ARM_PLANTS, truth_rate_hz=200.0,
                                                           params=params))
            url = board_sim.url
        board = stack.enter_context(connect(url, kw["baud"], kw["reset"], kw["boot_timeout_s"], kw["reply_timeout_s"]))
        kp = kw["kp_v_per_rev"] if kw["kp_v_per_rev"] is not None else kp_default
        session = ArmSession(board, sim=board_sim, tick_period_us=tick_period_us,
                             lease_timeout_ms=kw["lease_timeout_ms"], pipeline=kw["pipeline"],
                             clear_faults=kw["clear_faults"],
                             channel_params=None if kp is None else {"kp_v_per_rev": kp})
        stack.enter_context(_stop_on_signals(session))
        yield session


def _finish(result: Any, out_dir: Path, kw: dict[str, Any], report: dict[str, Any], where: str) -> None:
    from tsactl.experiments.arm import json_summary, plot_result, table_lines  # noqa: PLC0415

    out_dir.mkdir(parents=True, exist_ok=True)
    logs = [str(rec.write(out_dir / f"{result.name if k == 0 or rec.name == result.name else rec.name}.csv"))
            for k, rec in enumerate(result.recordings)]
    plot = str(plot_result(result, out_dir / f"{result.name}.png")) if kw["plot"] else None
    summary = {"experiment": result.name, "where": where, "figures": [list(r) for r in result.rows],
               **json_summary(result), "logs": logs, "plot": plot, **report}
    path = out_dir / f"{result.name}.json"
    path.write_text(json.dumps(summary, indent=1, default=float) + "\n")
    if kw["as_json"]:
        click.echo(json.dumps(summary, indent=1, default=float))
    else:
        click.echo("\n".join(table_lines(result, where)))
        click.echo(f"log: {', '.join(logs)}; summary {path}" + (f"; plot {plot}" if plot else ""))
        if report.get("runs"):
            click.echo(pacing_text(report))


def run_arm_experiment(name: str, kw: dict[str, Any], tick_period_us: int, protocol: Callable[[Any, Any], Any],
                       summarise: Callable[[Any], Any], description: str, kp_default: float | None = None) -> None:
    """Open the session, run ``protocol(session, progress)`` (-> ArmRecording), summarise, write,
    print; an interrupted run writes what it recorded and exits 130 / 143."""
    from tsactl.experiments import ExperimentInterrupted  # noqa: PLC0415

    out_dir = kw["out_dir"] or Path("build") / name
    quiet = kw["quiet"] or kw["as_json"]
    with open_arm_session(kw, tick_period_us, kp_default) as session:
        where = "simulated board" if session.sim is not None else "board"
        try:
            with progress_bar(f"{name}: {description}", quiet, "s device time") as bar:
                rec = protocol(session, bar)
        except ExperimentInterrupted as exc:
            if exc.recording is not None:
                out_dir.mkdir(parents=True, exist_ok=True)
                path = exc.recording.write(out_dir / f"{name}-interrupted.csv")
                click.echo(f"interrupted: {name} stopped after {exc.recording.time_s.size} rows, the channels hold; "
                           f"log: {path} (+ .json, status interrupted)", err=True)
            else:
                click.echo(f"interrupted: {exc}; the channels hold", err=True)
            sys.exit(_interrupted_exit(exc))
        report = run_report(session)
    _finish(summarise(rec), out_dir, kw, report, where)
    check_underruns(report, kw["allow_underruns"])


def analyse_log(name: str, log: Path, kw: dict[str, Any], summarise: Callable[[Any], Any]) -> None:
    """--from-log: the summary of an existing recording (no board)."""
    from tsactl.experiments.arm_session import ArmRecording  # noqa: PLC0415

    rec = ArmRecording.read(log)
    _finish(summarise(rec), kw["out_dir"] or Path("build") / name, kw, {}, f"log {log.name}")


_from_log = click.option("--from-log", "from_log", type=click.Path(exists=True, dir_okay=False, path_type=Path),
                         default=None, help="Analyse this log of the experiment instead of running it (no board); the step "
                              "experiments share one (arm-characterisation, arm-single-tsa, arm-force).")


def _steps_options(f: Callable[..., Any]) -> Callable[..., Any]:
    for opt in reversed([
        click.option("--start", type=float, default=3.0, show_default=True, help="First level, turns (pre-twist)."),
        click.option("--stop", type=float, default=18.0, show_default=True, help="Highest level, turns."),
        click.option("--step", type=float, default=1.0, show_default=True, help="Step, turns."),
        click.option("--pause-s", type=float, default=2.0, show_default=True, help="Hold at each level, s."),
        click.option("--cycles", type=click.IntRange(1, 100), default=1, show_default=True),
        opts.tick_us_option(16000, "Control period."),
    ]):
        f = opt(f)
    return f


def _steps_command(name: str, summary_name: str, kw: dict[str, Any]) -> None:
    from tsactl.experiments import arm  # noqa: PLC0415

    summarise = getattr(arm, summary_name)
    log = kw.pop("from_log", None)
    if log is not None:
        return analyse_log(name, log, kw, summarise)
    traj = arm.characterisation_trajectory(kw["start"], kw["stop"], kw["step"], kw["pause_s"], kw["cycles"])
    run_arm_experiment(name, kw, kw["tick_period_us"], lambda s, bar: arm.run_characterisation(s, traj, bar),
                       summarise, traj.description)


@experiment.command("arm-characterisation", short_help='Fig. 2.2 (ch. 2.2): steps 3 -> 18 -> 3 rev, settling of theta and beta.')
@_steps_options
@_from_log
@arm_options
@experiment_errors
def arm_characterisation_cmd(**kw: Any) -> None:
    """Fig. 2.2: 1-rev steps 3 -> 18 -> 3 on TSA 1 with 2 s pauses; 5 % settling of the motor angle
    and of the IMU's bend after each step, the bend against the motor angle."""
    _steps_command("arm-characterisation", "characterisation_summary", kw)


@experiment.command("arm-single-tsa", short_help='Fig. 2.8: bend at rest against (2.7) and (2.8)-(2.9).')
@_steps_options
@_from_log
@arm_options
@experiment_errors
def arm_single_tsa_cmd(**kw: Any) -> None:
    """Fig. 2.8: the bend at rest after each 1-rev step against (2.7) and the alternative
    (2.8)-(2.9) on the measured turns; mean errors."""
    _steps_command("arm-single-tsa", "single_tsa_summary", kw)


@experiment.command("arm-force", short_help='Figs. 2.3, 2.9: FSR force against contraction, linear fit, hysteresis.')
@_steps_options
@_from_log
@arm_options
@experiment_errors
def arm_force_cmd(**kw: Any) -> None:
    """Figs. 2.3, 2.9: the FSR force at rest after each step against the contraction; the line
    Fz = a C + F0 (least squares), its mean error, the twist/untwist hysteresis width. Needs the
    FSR forces of the telemetry (fsr1_N .. fsr3_N)."""
    _steps_command("arm-force", "force_summary", kw)


@experiment.command("arm-multi-tsa", short_help='Fig. 2.11: random setpoints on TSAs 1 and 3 against the forward model.')
@click.option("--count", type=click.IntRange(1, 10000), default=15, show_default=True, help="Random setpoints.")
@click.option("--hold-s", type=float, default=4.0, show_default=True, help="Hold of each setpoint, s.")
@click.option("--seed", type=int, default=1, show_default=True, help="Seed of the random setpoints.")
@opts.tick_us_option(16000)
@_from_log
@arm_options
@experiment_errors
def arm_multi_tsa_cmd(count: int, hold_s: float, seed: int, **kw: Any) -> None:
    """Fig. 2.11: random setpoints in [3, 18] rev on TSAs 1 and 3 (P control), TSA 2 untwisted;
    the IMU's bend and direction against the forward model (2.30)-(2.33) on the measured turns."""
    from tsactl.experiments import arm  # noqa: PLC0415

    log = kw.pop("from_log", None)
    if log is not None:
        return analyse_log("arm-multi-tsa", log, kw, arm.multi_tsa_summary)

    traj = arm.multi_tsa_trajectory(count, hold_s, seed)
    run_arm_experiment("arm-multi-tsa", kw, kw["tick_period_us"], lambda s, bar: arm.run_multi_tsa(s, traj, bar),
                       arm.multi_tsa_summary, traj.description)


@experiment.command("arm-open-loop", short_help="Fig. 2.13: random bends through the device's bending space.")
@click.option("--count", type=click.IntRange(1, 10000), default=15, show_default=True, help="Random targets.")
@click.option("--hold-s", type=float, default=4.0, show_default=True, help="Hold of each target, s.")
@click.option("--seed", type=int, default=1, show_default=True, help="Seed of the random targets.")
@opts.tick_us_option(8000, "Control period (ch. 2.5.4: 8 ms).")
@click.option("--imu-loop", "imu_loop", is_flag=True,
              help="With the device's IMU loop on (parameter block bend, docs/manipulator.md \"IMU loop\").")
@click.option("--compare", is_flag=True, help="Run the trajectory twice, open loop and with the IMU loop on.")
@click.option("--loop-params", "loop_params", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default=None, help="A parameter file whose [bend] section sets the IMU loop (gains, limit, ...).")
@_from_log
@arm_options
@experiment_errors
def arm_open_loop_cmd(count: int, hold_s: float, seed: int, imu_loop: bool, compare: bool, loop_params: Path | None,
                      **kw: Any) -> None:
    """Fig. 2.13: random (beta_d, alpha_d), beta_d in [0, pi/3], alpha_d in [-pi/6, pi/2], streamed
    through the device's bending space (its inverse model (2.36)-(2.40)); the IMU's bend and
    direction against the desired ones. --imu-loop: with the device's IMU loop on; --compare: both,
    the same trajectory."""
    from tsactl.experiments import arm  # noqa: PLC0415

    log = kw.pop("from_log", None)
    if log is not None:
        return analyse_log("arm-open-loop", log, kw, arm.open_loop_summary)
    from tsactl.runs.trajectory import random_bends  # noqa: PLC0415

    loop: dict[str, Any] = {}
    if loop_params is not None:
        from tsactl.device.paramfile import load  # noqa: PLC0415

        loop = dict(load(loop_params).bend)
    traj = random_bends(hold_s, count, seed=seed)
    if compare:
        run_arm_experiment("arm-open-loop", kw, kw["tick_period_us"],
                           lambda s, bar: arm.run_open_loop_compare(s, traj, bar, imu_loop=loop),
                           lambda recs: arm.open_loop_compare_summary(*recs),
                           traj.description + ", open loop then IMU loop")
        return
    run_arm_experiment("arm-open-loop", kw, kw["tick_period_us"],
                       lambda s, bar: arm.run_open_loop(s, traj, bar, imu_loop=loop if imu_loop else None),
                       arm.open_loop_summary, traj.description + (", IMU loop" if imu_loop else ""))


@experiment.command("arm-velocity", short_help='Fig. 2.10: 3.6 V step, the three bending-velocity models.')
@click.option("--volts", type=float, default=3.6, show_default=True, help="Step voltage, V.")
@click.option("--step-s", type=float, default=9.0, show_default=True, help="Duration of the step, s.")
@click.option("--pretwist", type=float, default=3.0, show_default=True, help="Turns before the step (P control).")
@opts.tick_us_option(16000)
@_from_log
@arm_options
@experiment_errors
def arm_velocity_cmd(volts: float, step_s: float, pretwist: float, **kw: Any) -> None:
    """Fig. 2.10: an open-loop voltage step on TSA 1 (the voltage setpoint space); the bending
    velocity from the IMU (Savitzky-Golay) against the complete (2.10), conventional (2.12) and
    linearised (2.17) models on the motor angle."""
    from tsactl.experiments import arm  # noqa: PLC0415

    log = kw.pop("from_log", None)
    if log is not None:
        return analyse_log("arm-velocity", log, kw, arm.velocity_summary)

    traj = arm.velocity_trajectory(volts, step_s)
    run_arm_experiment("arm-velocity", kw, kw["tick_period_us"],
                       lambda s, bar: arm.run_velocity(s, traj, pretwist, bar), arm.velocity_summary, traj.description)


def _dynamics_tick_us(requested: int) -> int:
    """The requested control period, or the longest the parameter accepts."""
    from tsactl.device import protocol as p  # noqa: PLC0415

    top = next(int(f.max) for f in p.param_fields("global") if f.name == "tick_period_us")
    return min(requested, top)


@experiment.command("arm-dynamics", short_help='Fig. 2.12: (2.35) replayed against the recorded voltages.')
@click.option("--levels", default="3,4,6,9,13,9,6,4,3", show_default=True, help="Setpoints, turns.")
@click.option("--hold-s", type=float, default=10.0, show_default=True, help="Hold of each setpoint, s.")
@click.option("--tick-us", "tick_period_us", type=click.IntRange(1000, 100000), default=40000, show_default=True,
              help="Control period (ch. 2.5.3: 40 ms; capped at the parameter's maximum).")
@_from_log
@arm_options
@experiment_errors
def arm_dynamics_cmd(levels: str, hold_s: float, **kw: Any) -> None:
    """Fig. 2.12: P control (Kp 0.27 V/rev) through the setpoints; the reduced model (2.35)
    integrated under the recorded voltages, with the complete h and the linearised h~."""
    from tsactl.experiments import arm  # noqa: PLC0415

    log = kw.pop("from_log", None)
    if log is not None:
        return analyse_log("arm-dynamics", log, kw, arm.dynamics_summary)
    from tsactl.experiments.session import ExperimentError  # noqa: PLC0415

    try:
        lv = tuple(float(x) for x in levels.split(",") if x.strip())
    except ValueError:
        raise ExperimentError(f"--levels {levels!r}: give turns separated by commas") from None
    tick = _dynamics_tick_us(kw["tick_period_us"])
    traj = arm.dynamics_trajectory(lv, hold_s)
    run_arm_experiment("arm-dynamics", kw, tick, lambda s, bar: arm.run_dynamics(s, traj, bar), arm.dynamics_summary,
                       traj.description + (f" ({tick / 1000:g} ms tick, the longest the board takes)"
                                           if tick != kw["tick_period_us"] else ""), kp_default=0.27)


def register(group: click.Group) -> None:
    """The commands join the `experiment` group (tsactl.commands.experiment registers it)."""
