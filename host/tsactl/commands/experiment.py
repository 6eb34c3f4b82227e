"""`tsactl experiment ...`: TCS protocols with logs ready for `tsactl identify tcs` (docs/cli.md).

Every subcommand runs on a board (``--port``) or on a simulated board it starts itself
(``--sim``: TCS plant on the rig's TCS channel, load ``--load-g``; the simulator also sets the load for
``min-load``; capped at ``--speed`` and paused while the host is silent, so the host keeps up).
Every run's underruns are reported; a run that underran makes the command exit 1 unless
``--allow-underruns``. Logs: ``time_s, turns, contraction_mm, setpoint_turns, effort_V`` + JSON sidecar.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import click

from tsactl.commands import _experiment_options as opts
from tsactl.commands._link_options import (EXIT_BAD_FILE, EXIT_INTERRUPTED, EXIT_TERMINATED, connect, fail,
                                           handle_errors)
from tsactl.native.rig import RIG

#: the rig's channels (tsa/rig.h) in the CLI's numbering 1..4
TCS_CHANNEL = RIG.tcs_channel + 1
#: the default peak of the triangle protocol: the seed's maximum turns (ch. 5), 1.3 turns below the
#: channel's soft limit (RIG.tcs_max_turns, 40): a ramp to the limit itself overshoots it by ~0.02
#: turns with the protocols' feed-forward and latches LIMIT
PROTOCOL_PEAK_TURNS = 38.7
FINGER_CHANNEL = RIG.finger_channel + 1

#: exit status of a command whose run underran (as `tsactl demo`)
EXIT_UNDERRUN = 1


def session_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--port / --sim and the link and channel options shared by the experiment commands."""
    return opts.apply(f, [
        *opts.board_options("Start a simulated board (TCS plant on the channel) for this command."),
        click.option("--load-g", type=click.FloatRange(50, 5000), default=800.0, show_default=True,
                     help="--sim: the hanging load at start, grams."),
        click.option("--string-seed", type=int, default=1, show_default=True,
                     help="--sim: seed of the simulated string's coil geometry."),
        click.option("--channel", type=click.IntRange(1, 4), default=None,
                     help=f"The channel (default: the rig's, {TCS_CHANNEL} for the TCS, {FINGER_CHANNEL} for finger-e2e)."),
        *opts.connection_options(),
        opts.tick_us_option(None, "Control period for the run (default: 16000 with --sim, else the board's own)."),
        *opts.stream_options(),
        click.option("--speed", type=click.FloatRange(0, 1000), default=None,
                     help="--sim: at most this many simulated seconds per wall second (default: 500 rows per wall "
                          "second, 8 at the 16 ms tick; 0: as fast as the host allows, with --host-lead-ms 0 an "
                          "unpaced board)."),
        click.option("--realtime", is_flag=True, help="--sim: run at wall-clock speed (the same as --speed 1)."),
        click.option("--host-lead-ms", "host_lead_ms", type=click.FloatRange(0, 3_600_000), default=None,
                     help="--sim: pause the simulator while the host has sent nothing for this long, simulated ms "
                          "(default: two STREAM_COUNTS frames' rows, 20 ticks; 0: never pause)."),
        *opts.run_end_options("the channel's"),
        opts.quiet_option(),
    ])


@contextlib.contextmanager
def open_session(port: str | None, sim: bool, load_g: float, string_seed: int, channel: int, baud: int,
                 reset: bool | None, boot_timeout_s: float, reply_timeout_s: float, tick_period_us: int | None,
                 lease_timeout_ms: int | None, pipeline: int | None, speed: float | None = None,
                 realtime: bool = False, host_lead_ms: float | None = None, plant: str = "tcs",
                 clear_faults: bool = False) -> Iterator[Any]:
    from tsactl.experiments import SIM_TICK_PERIOD_US, TcsSession  # noqa: PLC0415

    port = opts.chosen_port(port, sim)
    if not sim and (speed is not None or realtime or host_lead_ms is not None):
        raise click.UsageError("--speed, --realtime and --host-lead-ms pace the simulated board: they need --sim "
                               "(a board on --port runs at its own speed)")
    if realtime and speed is not None and speed != 1:
        raise click.UsageError(f"--realtime means --speed 1; got --speed {speed:g} too")
    with contextlib.ExitStack() as stack:
        board_sim = None
        url = port
        if sim:
            from tsactl.simboard.harness import scripted_board  # noqa: PLC0415

            pacing = {"speed": 1.0 if realtime else speed,  # None: tsactl.simboard.harness.scripted_speed(tick)
                      "tick_period_s": (tick_period_us or SIM_TICK_PERIOD_US) * 1e-6,
                      "host_lead_s": None if host_lead_ms is None else host_lead_ms * 1e-3}
            if plant == "tcs":
                board_sim = stack.enter_context(scripted_board(**pacing, channel_plants={channel - 1: "tcs"},
                                                               tcs_load_g=load_g, truth_rate_hz=200.0,
                                                               params={channel - 1: {"seed": float(string_seed)}}))
            else:
                board_sim = stack.enter_context(scripted_board(**pacing, channel_plants={channel - 1: plant},
                                                               truth_rate_hz=100.0))
            url = board_sim.url
        board = stack.enter_context(connect(url, baud, reset, boot_timeout_s, reply_timeout_s))
        from tsactl.experiments import FINGER_OUTPUT_COLUMN, finger_sensor_field  # noqa: PLC0415

        finger = ({"sensor": finger_sensor_field(), "relative": False, "output_column": FINGER_OUTPUT_COLUMN}
                  if plant == "finger" else {})
        if plant == "scp":
            from tsactl.experiments.scp import session_settings  # noqa: PLC0415

            finger = session_settings()
        if plant == "scp_tcs":
            from tsactl.experiments.scp_tcs import ADC0_SENSE_PARAMS  # noqa: PLC0415
            from tsactl.experiments.scp_tcs import session_settings as scp_tcs_settings  # noqa: PLC0415

            finger = scp_tcs_settings()
            board.set_params("global", ADC0_SENSE_PARAMS)  # ADC0 reads the string's resistance divider
        if plant == "bicep":
            from tsactl.experiments.bicep import pot_params  # noqa: PLC0415

            finger = {"sensor": finger_sensor_field(), "relative": False}
            board.set_params("global", pot_params())  # ADC0 reads the joint potentiometer in degrees
        session = TcsSession(board, channel=channel, sim=board_sim, tick_period_us=tick_period_us,
                             lease_timeout_ms=lease_timeout_ms, pipeline=pipeline, clear_faults=clear_faults, **finger)
        stack.enter_context(_stop_on_signals(session))
        yield session


#: the signals that stopped a session's stream in this process (the exit code follows the first)
_STOPPED_BY: list[int] = []


@contextlib.contextmanager
def _stop_on_signals(session: Any) -> Iterator[None]:
    """Ctrl-C and SIGTERM set ``session.stop``: the stream in progress ends, the channel holds and
    the run raises ExperimentInterrupted with what it recorded (experiment_errors writes it)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_signal(signum: int, _frame: object) -> None:
        _STOPPED_BY.append(signum)
        session.stop.set()

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in previous:
        signal.signal(sig, on_signal)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _interrupted_exit(exc: BaseException) -> int:
    return EXIT_TERMINATED if _STOPPED_BY[:1] == [signal.SIGTERM] else EXIT_INTERRUPTED


def write_interrupted(rec: Any, path: Path) -> Path:
    """Write an interrupted run's recording (log + JSON sidecar, ``status`` interrupted) and say so."""
    written = rec.write(path)
    click.echo(f"interrupted: {rec.name} stopped after {rec.time_s.size} rows, the channel holds; "
               f"log: {written} (+ .json, status interrupted)", err=True)
    return written


def _session_kwargs(kw: dict[str, Any], default_channel: int = TCS_CHANNEL) -> dict[str, Any]:
    if kw.get("channel") is None:
        kw["channel"] = default_channel
    keys = ("port", "sim", "load_g", "string_seed", "channel", "baud", "reset", "boot_timeout_s", "reply_timeout_s",
            "tick_period_us", "lease_timeout_ms", "pipeline", "speed", "realtime", "host_lead_ms", "clear_faults")
    return {k: kw.pop(k) for k in keys}


def run_report(session: Any) -> dict[str, Any]:
    """Every recorded run's underruns, the moves' between them and (--sim) the simulator's pacing:
    the ``runs`` part of each command's JSON. Call it while the session is open."""
    runs = [{"name": name, "underruns": n} for name, n in session.run_underruns]
    out: dict[str, Any] = {"runs": runs, "underruns_total": sum(r["underruns"] for r in runs),
                           "move_underruns": session.move_underruns}
    if session.sim is not None:
        from tsactl.simboard.harness import SimulatorError, pacing_stats  # noqa: PLC0415

        with contextlib.suppress(SimulatorError):  # a Ctrl-C in a terminal stops the harness too
            out["simulator"] = pacing_stats(session.sim)
    return out


def pacing_text(report: dict[str, Any]) -> str:
    """One line: runs, underruns, and how the simulator was paced."""
    text = (f"{len(report['runs'])} run(s), {report['underruns_total']} underrun ticks"
            + (f" (moves between runs: {report['move_underruns']})" if report["move_underruns"] else ""))
    p = report.get("simulator")
    if p:
        cap = f"at most {p['speed_cap']:g} simulated s per wall s" if p["speed_cap"] else "uncapped"
        text += (f"; simulator {cap}, {p['sim_s']:.1f} s simulated in {p['wall_s']:.1f} s wall, paused for the host "
                 f"{p['host_pauses']} times ({p['host_paused_wall_s']:.1f} s wall, lead {p['host_lead_s'] * 1e3:g} ms)")
    return text


def check_underruns(report: dict[str, Any], allow: bool) -> None:
    """Exit EXIT_UNDERRUN naming each run that found the ring empty, unless ``allow``: such a run
    did not play its schedule (the device held a row while it waited)."""
    bad = [r for r in report["runs"] if r["underruns"]]
    if not bad:
        return
    what = "; ".join(f"{r['name']}: {r['underruns']} underrun ticks" for r in bad)
    if allow:
        click.echo(f"warning: the device ran out of setpoints ({what}); accepted (--allow-underruns)", err=True)
        return
    p = report.get("simulator")
    hint = (f"the host did not keep up with the simulator at --speed {p['speed_cap']:g}; try a lower --speed"
            if p else "the host did not keep up with the board; try a longer --tick-us")
    fail(EXIT_UNDERRUN, f"the device ran out of setpoints in {len(bad)} of {len(report['runs'])} runs ({what}): {hint}, "
                        "or accept them with --allow-underruns")


def experiment_errors(f: Callable[..., Any]) -> Callable[..., Any]:
    """ExperimentError and SimulatorError become one-line messages (exit 7 / 1); the rest as
    the other board commands (handle_errors)."""

    @functools.wraps(f)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from tsactl.experiments import ExperimentError, ExperimentInterrupted  # noqa: PLC0415
        from tsactl.simboard.harness import SimulatorError  # noqa: PLC0415
        from tsactl.models.tcs import TcsError  # noqa: PLC0415

        try:
            return f(*args, **kwargs)
        except ExperimentInterrupted as exc:  # keep what the run recorded, as tsactl run does
            if exc.recording is not None:
                write_interrupted(exc.recording, _default_log(f"{exc.name}-interrupted"))
            else:
                click.echo(f"interrupted: {exc}; the channel holds", err=True)
            sys.exit(_interrupted_exit(exc))
        except (ExperimentError, TcsError) as exc:
            fail(EXIT_BAD_FILE, str(exc))
        except SimulatorError as exc:
            fail(1, f"simulated board: {exc}")

    return handle_errors(wrapper)


@contextlib.contextmanager
def progress_bar(description: str, quiet: bool, unit: str = "s") -> Iterator[Callable[[float, float], None]]:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn  # noqa: PLC0415

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed:.1f}/{task.total:.1f} "
                  + unit), TimeRemainingColumn(), transient=True, disable=quiet) as bar:
        task = bar.add_task(description[:60], total=1.0)
        yield lambda done, total: bar.update(task, completed=done, total=total)


def identify_tcs_command(path: Path) -> str:
    """The `tsactl identify tcs` command for a log, with the coil start its stroke needs when it
    starts before coiling (tsactl.models.tcs.coil_start_estimate)."""
    from tsactl.models import tcs  # noqa: PLC0415

    cmd = f"tsactl identify tcs {path}"
    try:
        start = tcs.coil_start_estimate(tcs.read_stroke_log(path))
    except tcs.TcsError as exc:
        return f"{cmd} (this log does not identify: {exc})"
    return cmd if start is None else f"{cmd} --coil-start {start:.2f}"


def _default_log(kind: str) -> Path:
    return Path("logs") / time.strftime(f"tcs-{kind}-%Y%m%d-%H%M%S.csv")


def _record(kw: dict[str, Any], traj: Any, name: str, log: Path | None, as_json: bool, plot: bool = True) -> None:
    from tsactl.experiments import ExperimentInterrupted  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    with open_session(**_session_kwargs(kw)) as session:
        try:
            with progress_bar(f"{name}: {traj.description}", quiet, "s device time") as bar:
                rec = session.run(traj, name, progress=bar)
        except ExperimentInterrupted as exc:
            if exc.recording is None:
                raise
            write_interrupted(exc.recording, log or _default_log(name))
            sys.exit(_interrupted_exit(exc))
        session.move_to(0.0)
        report = run_report(session)
    path = rec.write(log or _default_log(name))
    png = None
    if plot and rec.time_s.size:
        from tsactl.runs.plotting import plot_log  # noqa: PLC0415

        png = plot_log(path)
    out = {"log": str(path), "sidecar": str(path) + ".json", "plot": None if png is None else str(png),
           "rows": int(rec.time_s.size),
           "contraction_source": rec.contraction_source, "underruns": rec.meta["underruns"],
           "max_turns": float(rec.turns.max()) if rec.turns.size else None,
           "max_contraction_mm": float(rec.contraction_mm.max()) if rec.turns.size else None, **report}
    if as_json:
        click.echo(json.dumps(out, indent=1))
    else:
        click.echo(f"{name}: {out['rows']} rows, up to {out['max_turns']:.2f} turns and {out['max_contraction_mm']:.2f} mm; "
                   f"{out['underruns']} underruns\ncontraction from {rec.contraction_source}\n"
                   f"log: {path} (+ .json)" + (f", plot: {png}" if png else "")
                   + f"; identify with: {identify_tcs_command(path)}\n{pacing_text(report)}")
    check_underruns(report, allow)


@click.group("experiment")
def experiment() -> None:
    """TCS experiment protocols (steps, triangle, train, min-load) and the ch. 7 run (tcs-e2e)."""


_log_option = click.option("--log", type=click.Path(dir_okay=False, path_type=Path), default=None,
                           help="Log CSV (default logs/tcs-<kind>-<time>.csv); a .json sidecar goes next to it.")
_json_option = click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
_plot_option = click.option("--plot/--no-plot", default=True, show_default=True, help="Write a PNG next to the log.")


@experiment.command("steps")
@click.option("--start", type=float, default=0.0, show_default=True, help="First level, turns.")
@click.option("--stop", type=float, default=RIG.tcs_max_turns, show_default=True,
              help="Last level, turns (default: the TCS maximum turns).")
@click.option("--step", type=float, default=2.0, show_default=True, help="Step size N, turns.")
@click.option("--pause-s", type=float, default=2.0, show_default=True, help="Hold at each level, seconds.")
@click.option("--down/--no-down", default=True, show_default=True, help="Step back down to --start.")
@_log_option
@_plot_option
@_json_option
@session_options
@experiment_errors
def steps_cmd(start: float, stop: float, step: float, pause_s: float, down: bool, log: Path | None, plot: bool,
              as_json: bool, **kw: Any) -> None:
    """Steps of N turns with pauses (ch. 5.3: 2-turn steps 0 -> 40, 2 s)."""
    from tsactl.experiments import steps_trajectory  # noqa: PLC0415

    kw["channel"] = kw["channel"] or TCS_CHANNEL
    _record(kw, steps_trajectory(start, stop, step, pause_s, down=down, channel=kw["channel"]), "steps", log, as_json,
            plot)


@experiment.command("triangle")
@click.option("--low", type=float, default=0.0, show_default=True, help="Low bound, turns.")
@click.option("--high", type=float, default=PROTOCOL_PEAK_TURNS, show_default=True,
              help="High bound (the largest peak), turns (default: the seed's 38.7, below the TCS maximum turns, "
                   "the soft limit).")
@click.option("--rate", "rate_rev_s", type=float, default=1.2, show_default=True, help="Speed, rev/s.")
@click.option("--cycles", type=click.IntRange(1, 1000), default=4, show_default=True)
@click.option("--amplitude", "mode", type=click.Choice(["constant", "rising", "falling"]), default="constant",
              show_default=True, help="Peaks all at --high, or rising/falling by --amplitude-step per cycle.")
@click.option("--amplitude-step", type=float, default=0.15, show_default=True,
              help="Change of the amplitude per cycle, as a fraction of high - low.")
@_log_option
@_plot_option
@_json_option
@session_options
@experiment_errors
def triangle_cmd(low: float, high: float, rate_rev_s: float, cycles: int, mode: str, amplitude_step: float,
                 log: Path | None, plot: bool, as_json: bool, **kw: Any) -> None:
    """Triangle cycles between bounds at a given rev/s (ch. 5.4, 7: validation falling, tracking rising)."""
    from tsactl.experiments import triangle_trajectory  # noqa: PLC0415

    kw["channel"] = kw["channel"] or TCS_CHANNEL
    traj = triangle_trajectory(low, high, rate_rev_s, cycles, mode=mode, amplitude_step=amplitude_step,
                               channel=kw["channel"])
    _record(kw, traj, "triangle", log, as_json, plot)


#: train: a cycle leaving more than this after untwisting means a slack string (min-load's tolerance)
SLACK_WARNING_MM = 0.5


@experiment.command("train")
@click.option("--cycles", type=click.IntRange(1, 10000), default=50, show_default=True,
              help="Twist/untwist cycles in all (ch. 5: about 50).")
@click.option("--max-turns", type=float, default=38.7, show_default=True, help="Twist to this, turns.")
@click.option("--rate", "rate_rev_s", type=float, default=4.0, show_default=True, help="Speed, rev/s.")
@click.option("--state", "state_path", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("logs/tcs-train.state.json"), show_default=True,
              help="State file: completed cycles; an existing one is resumed.")
@click.option("--restart", is_flag=True, help="Ignore an existing state file and start at cycle 1.")
@_json_option
@session_options
@experiment_errors
def train_cmd(cycles: int, max_turns: float, rate_rev_s: float, state_path: Path, restart: bool, as_json: bool,
              **kw: Any) -> None:
    """The training of ch. 5: twist/untwist cycles at the minimum taut load; resumable (the state
    file records each completed cycle; run the same command again to continue)."""
    import threading  # noqa: PLC0415

    from tsactl.experiments import ExperimentError, TrainState, train  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    if state_path.exists() and not restart:
        state = TrainState.load(state_path)
        if (abs(state.max_turns - max_turns) > 1e-9 or abs(state.rate_rev_s - rate_rev_s) > 1e-9):
            raise ExperimentError(f"{state_path} was started with --max-turns {state.max_turns} --rate "
                                  f"{state.rate_rev_s}; resume with those, or --restart")
        state.cycles_total = max(cycles, state.cycles_done)
        resumed = state.cycles_done
    else:
        state = TrainState(cycles, max_turns, rate_rev_s, kw["load_g"] if kw["sim"] else None)
        resumed = 0
        state.save(state_path)
    stop = threading.Event()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn  # noqa: PLC0415

    with open_session(**_session_kwargs(kw)) as session:
        with Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(), TextColumn("cycles"),
                      TimeRemainingColumn(), disable=quiet) as bar:
            task = bar.add_task("train", total=state.cycles_total, completed=state.cycles_done)
            try:
                train(session, state, state_path, on_cycle=lambda s: bar.update(task, completed=s.cycles_done))
            except KeyboardInterrupt:  # the state holds every completed cycle: the same command resumes
                stop.set()
        if not stop.is_set():
            session.move_to(0.0)
        report = run_report(session)
    out = {"state": str(state_path), "cycles_done": state.cycles_done, "cycles_total": state.cycles_total,
           "resumed_at": resumed, "complete": state.cycles_done >= state.cycles_total,
           "peak_contraction_mm": state.peak_contraction_mm, "return_mm": state.return_mm, **report}
    if as_json:
        click.echo(json.dumps(out, indent=1))
    else:
        click.echo(f"training: {state.cycles_done}/{state.cycles_total} cycles"
                   + (f" (resumed after {resumed})" if resumed else "") + f"; state: {state_path}")
        if state.peak_contraction_mm:
            click.echo(f"last cycle: peak contraction {state.peak_contraction_mm[-1]:.2f} mm, "
                       f"{state.return_mm[-1]:.2f} mm left after untwisting")
        click.echo(f"this session: {pacing_text(report)}")
    slack = [r for r in state.return_mm if abs(r) > SLACK_WARNING_MM]
    if slack:  # ch. 5.2.1: training needs a sufficiently taut string
        click.echo(f"warning: {len(slack)} of {len(state.return_mm)} cycles did not return to the initial length "
                   f"(up to {max(slack, key=abs):.2f} mm left after untwisting, more than {SLACK_WARNING_MM} mm): the "
                   "load is below the string's minimum taut load; find it with tsactl experiment min-load", err=True)
    if stop.is_set():
        click.echo(f"interrupted: {state.cycles_done} cycles done; run the same command to resume", err=True)
        raise SystemExit(130)
    check_underruns(report, allow)


@experiment.command("min-load")
@click.option("--start-g", type=float, default=100.0, show_default=True, help="First load, grams.")
@click.option("--step-g", type=float, default=100.0, show_default=True, help="Increase per trial, grams.")
@click.option("--max-g", type=float, default=2000.0, show_default=True, help="Give up above this load, grams.")
@click.option("--twist-turns", type=float, default=30.0, show_default=True,
              help="Full twist of the normal twisting phase (below the coiling onset), turns.")
@click.option("--rate", "rate_rev_s", type=float, default=2.0, show_default=True, help="Speed, rev/s.")
@click.option("--tolerance-mm", type=float, default=0.5, show_default=True,
              help="Back at the initial length means within this, mm.")
@click.option("--ask", is_flag=True, help="Judge the return by eye (a prompt) instead of the length sensor.")
@_json_option
@session_options
@experiment_errors
def min_load_cmd(start_g: float, step_g: float, max_g: float, twist_turns: float, rate_rev_s: float,
                 tolerance_mm: float, ask: bool, as_json: bool, **kw: Any) -> None:
    """Guided search for the minimum taut load (ch. 5): from 100 g, +100 g until the string returns
    to its initial length after a full twist and untwist. With --sim the simulator sets the load;
    on a rig you are prompted to change it."""
    from tsactl.experiments import min_load  # noqa: PLC0415

    kw.pop("quiet")
    allow = kw.pop("allow_underruns")
    with open_session(**_session_kwargs(kw)) as session:
        if session.sim is not None:
            setter = session.set_load
        else:
            def setter(grams: float) -> None:
                click.prompt(f"hang {grams:g} g on the TCS, then press Enter", default="", show_default=False,
                             prompt_suffix=" ", err=True)

        judge = None
        if ask:
            def judge(grams: float, initial: float, after: float) -> bool:
                return click.confirm(f"{grams:g} g: did the string return to its initial length without help?", err=True)

        def report(t: Any) -> None:
            if not as_json:
                click.echo(f"{t.load_g:g} g: initial {t.initial_mm:.2f} mm, after untwisting {t.after_mm:.2f} mm -> "
                           + ("returned (taut)" if t.returned else "did not return"))

        result = min_load(session, setter, start_g=start_g, step_g=step_g, max_g=max_g, twist_turns=twist_turns,
                          rate_rev_s=rate_rev_s, tolerance_mm=tolerance_mm, judge=judge, on_trial=report)
        # the simulated string's own minimum (the plant's truth), to compare the search with
        true_g = session.sim.plant_params(session.channel - 1).get("min_taut_load_g") if session.sim else None
        report = run_report(session)
    out = {"min_load_g": result.load_g, "trials": [t.__dict__ for t in result.trials], **report}
    if true_g is not None:
        out["simulated_min_taut_load_g"] = true_g
    if as_json:
        click.echo(json.dumps(out, indent=1))
    elif result.load_g is None:
        click.echo(f"no load up to {max_g:g} g kept the string taut")
    else:
        click.echo(f"minimum taut load: {result.load_g:g} g (train at it: tsactl experiment train)")
    if true_g is not None and not as_json:
        click.echo(f"(the simulated string's true minimum taut load: {true_g:.1f} g)")
    if not as_json:
        click.echo(pacing_text(report))
    check_underruns(report, allow)
    if result.load_g is None:
        raise SystemExit(1)


@experiment.command("tcs-e2e")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/tcs-e2e"),
              show_default=True, help="Directory for the three logs.")
@click.option("--rate", "rate_rev_s", type=float, default=1.2, show_default=True, help="Speed, rev/s.")
@click.option("--low", "low_turns", type=float, default=32.0, show_default=True, help="Coil start, turns.")
@click.option("--high", "high_turns", type=float, default=38.7, show_default=True, help="End of the stroke, turns.")
@_json_option
@session_options
@experiment_errors
def tcs_e2e_cmd(out_dir: Path, rate_rev_s: float, low_turns: float, high_turns: float, as_json: bool,
                **kw: Any) -> None:
    """Ch. 7 on a board: identification (one stroke in the coiling range), validation (four triangle
    cycles of falling amplitude), inverse-compensated tracking (four of rising amplitude), forward
    strokes; prints the RMS table beside the dissertation's figures."""
    from tsactl.experiments import e2e_table, tcs_e2e  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    load = kw["load_g"]
    with open_session(**_session_kwargs(kw)) as session:
        r = tcs_e2e(session, out_dir, low_turns=low_turns, high_turns=high_turns, rate_rev_s=rate_rev_s,
                    progress=None if quiet else (lambda m: click.echo(m, err=True)))
        where = "simulated board" if session.sim is not None else "board"
        report = run_report(session)
    if as_json:
        click.echo(json.dumps({"identification_rms_mm": r.identification_rms_mm, "validation_rms_mm": r.validation_rms_mm,
                               "tracking_rms_mm": r.tracking_rms_mm, "tracking_range_mm": r.tracking_range_mm,
                               "coils": r.coils, "coiling_range_mm": r.coiling_range_mm,
                               "logs": {k: str(v) for k, v in r.logs.items()}, "tracking_setpoints": r.tracking_setpoints,
                               "device_hold_desired_mm": r.device_hold_desired_mm,
                               "device_hold_measured_mm": r.device_hold_measured_mm,
                               "device_hold_rms_mm": r.device_hold_rms_mm, **report},
                              indent=1))
        check_underruns(report, allow)
        return
    load_text = f"{load:g} g, " if where == "simulated board" else ""
    click.echo(f"TCS ch. 7 protocols on the {where} ({load_text}{rate_rev_s:g} rev/s, {low_turns:g}-{high_turns:g} "
               "turns, forward strokes)")
    click.echo(f"{'figure':<44} {where:>16} {'dissertation':>13}")
    for name, ours, seed in e2e_table(r):
        click.echo(f"{name:<44} {ours:>16} {seed:>13}")
    click.echo(f"tracking setpoints: {r.tracking_setpoints}")
    click.echo("logs: " + ", ".join(str(p) for p in r.logs.values()))
    click.echo(pacing_text(report))
    check_underruns(report, allow)


@experiment.command("finger-e2e")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/finger-e2e"),
              show_default=True, help="Directory for the three logs.")
@click.option("--levels", type=click.IntRange(2, 32), default=15, show_default=True, help="Preisach levels L.")
@_json_option
@session_options
@experiment_errors
def finger_e2e_cmd(out_dir: Path, levels: int, as_json: bool, **kw: Any) -> None:
    """Ch. 3.5.1 on a board, from the untouched finger: identification on the 2-rev steps 0 -> 25 -> 0
    (expanded Preisach m = 1 and conventional m = 0, L = 15), validation on triangles of falling
    amplitude, inverse-compensated tracking of four angle triangles (the device's exact inverse; expanded,
    conventional and no hysteresis model side by side).
    The angle is the firmware's ADC0 reading in telemetry (sensor_adc0*, deg)."""
    from tsactl.experiments import finger_e2e, finger_e2e_table  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    with open_session(**_session_kwargs(kw, default_channel=FINGER_CHANNEL), plant="finger") as session:
        r = finger_e2e(session, out_dir, levels=levels, progress=None if quiet else (lambda m: click.echo(m, err=True)))
        where = "simulated board" if session.sim is not None else "board"
        report = run_report(session)
    if as_json:
        click.echo(json.dumps({"identification_rms_deg": r.identification_rms_deg, "validation_rms_deg": r.validation_rms_deg,
                               "tracking_rms_deg": r.tracking_rms_deg, "tracking_unreachable": r.tracking_unreachable,
                               "tracking": {k: dataclasses.asdict(v) for k, v in r.tracking.items()},
                               "levels": r.levels, "logs": {k: str(v) for k, v in r.logs.items()}, **report}, indent=1))
        check_underruns(report, allow)
        return
    click.echo(f"finger (ch. 3.5.1) on the {where}: L = {r.levels}, plane [0, 26] turns")
    click.echo(f"{'figure':<48} {where:>16} {'dissertation':>13}")
    for name, ours, seed in finger_e2e_table(r):
        click.echo(f"{name:<48} {ours:>16} {seed:>13}")
    click.echo("logs: " + ", ".join(str(p) for p in r.logs.values()))
    click.echo(pacing_text(report))
    check_underruns(report, allow)


@experiment.command("bicep")
@click.option("--max-turns", type=float, default=38.5, show_default=True,
              help="Peak of the phases stroke, turns (the lookup's range ends there).")
@click.option("--rate", "rate_rev_s", type=float, default=1.0, show_default=True, help="Speed of the phases stroke, rev/s.")
@click.option("--cycles", type=click.IntRange(1, 20), default=4, show_default=True,
              help="Triangles of rising amplitude in the tracked elbow angle.")
@click.option("--angle-rate", "rate_deg_s", type=float, default=10.0, show_default=True,
              help="Speed of the desired elbow angle, deg/s.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/bicep"),
              show_default=True, help="Directory for the logs, the JSON summary and the plot.")
@_json_option
@session_options
@experiment_errors
def bicep_cmd(max_turns: float, rate_rev_s: float, cycles: int, rate_deg_s: float, out_dir: Path, as_json: bool,
              **kw: Any) -> None:
    """The robotic bicep (ch. 5.4): a forearm on an elbow lifted by the TCS (with --sim the
    simulated arm, plant kind bicep, on the TCS channel), its angle read by a potentiometer on
    ADC0. Drives it through the twisting and coiling phases (0 -> --max-turns -> 0), identifies the
    device's TCS lookup on that stroke, then tracks an elbow-angle trajectory through it: desired
    angle -> contraction by the arm's geometry -> the device's lookup -> turns. Prints the angles of
    the phases beside the dissertation's and the tracking errors."""
    from tsactl.experiments.bicep import bicep, table_lines  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    say = (lambda m: None) if quiet else (lambda m: click.echo(m, err=True))
    with open_session(**_session_kwargs(kw), plant="bicep") as session:
        r = bicep(session, out_dir, max_turns=max_turns, rate_rev_s=rate_rev_s, cycles=cycles, rate_deg_s=rate_deg_s,
                  progress=say)
        report = run_report(session)
    out = r.summary() | report
    (out_dir / "bicep.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    if as_json:
        click.echo(json.dumps(out, indent=1, default=float))
    else:
        click.echo("\n".join(table_lines(r)))
        click.echo("logs: " + ", ".join(r.logs.values()) + f"; summary {out_dir / 'bicep.json'}")
        click.echo(pacing_text(report))
    check_underruns(report, allow)


def register(group: click.Group) -> None:
    from tsactl.commands import experiment_scp  # noqa: F401, PLC0415  (adds scp-identify to the group)

    group.add_command(experiment)


# ----------------------------------------------------------------------------- the ch. 5 lab


def string_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--string-diameter-mm / --string-stiffness-n: the simulated string (--sim only)."""
    f = click.option("--string-stiffness-n", "string_stiffness_N", type=click.FloatRange(10, 1e6), default=None,
                     help="--sim: axial stiffness EA of one of the two strings, N per unit strain "
                          "(the dissertation's 1.3 mm string: 1013; default: the simulator's).")(f)
    return click.option("--string-diameter-mm", type=click.FloatRange(0.3, 3.0), default=None,
                        help="--sim: the simulated string's diameter, mm (default 1.3).")(f)


def apply_string(session: Any, diameter_mm: float | None, stiffness_N: float | None) -> dict[str, float]:
    """Sets the simulated string (a new string, untwisted) and re-reads the session's zero; returns
    the simulator's ground truth of the string (empty on a rig)."""
    from tsactl.experiments import ExperimentError  # noqa: PLC0415

    if session.sim is None:
        if diameter_mm is not None or stiffness_N is not None:
            raise ExperimentError("--string-diameter-mm / --string-stiffness-n set the simulated string: they need --sim")
        return {}
    values = {k: v for k, v in (("string_diameter_mm", diameter_mm), ("string_stiffness_N", stiffness_N)) if v is not None}
    if values:
        session.move_to(0.0)
        session.sim.set_params(session.channel - 1, **values)
        session.__dict__.pop("_sim_params_cache", None)
        session.reference_mm = session._reading_now()
    return session.sim.plant_params(session.channel - 1)


_TRUTH_KEYS = ("string_diameter_mm", "string_stiffness_N", "load_g", "seed", "coil_onset_turns", "full_coiling_turns",
               "break_turns", "coils_available", "broken")


@experiment.command("max-turns")
@click.option("--start", type=float, default=20.0, show_default=True, help="First level, turns (ch. 5.2.1: 20).")
@click.option("--step", type=float, default=2.0, show_default=True, help="Step, turns (ch. 5.2.1: 2).")
@click.option("--pause-s", type=float, default=2.0, show_default=True, help="Hold at each level, seconds.")
@click.option("--rate", "rate_rev_s", type=float, default=2.0, show_default=True, help="Speed between levels, rev/s.")
@click.option("--target", "target_fraction", type=click.FloatRange(0.05, 0.99), default=0.8, show_default=True,
              help="Coiled share of the contracted actuator to stop at.")
@click.option("--guard", "guard_fraction", type=click.FloatRange(0.05, 1.0), default=0.9, show_default=True,
              help="Safety margin: never step to a level predicted above this coiled share.")
@click.option("--full-coil-strain", type=click.FloatRange(0.1, 0.99), default=0.8, show_default=True,
              help="Strain at close to 100 %% coil formation (ch. 5.3.2: around 80 %%).")
@click.option("--length-mm", type=float, default=210.0, show_default=True, help="The string's length, mm.")
@click.option("--ceiling", type=float, default=80.0, show_default=True,
              help="Never twist beyond this during the search, turns.")
@click.option("--save", is_flag=True, help="Also save the parameters (the new limit_max_rev) to EEPROM.")
@click.option("--no-write", is_flag=True, help="Report the limit only; leave limit_max_rev as it was.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/max-turns"),
              show_default=True, help="Directory for the log, the JSON summary and the plot.")
@string_options
@_json_option
@session_options
@experiment_errors
def max_turns_cmd(start: float, step: float, pause_s: float, rate_rev_s: float, target_fraction: float,
                  guard_fraction: float, full_coil_strain: float, length_mm: float, ceiling: float, save: bool,
                  no_write: bool, out_dir: Path, string_diameter_mm: float | None, string_stiffness_N: float | None,
                  as_json: bool, **kw: Any) -> None:
    """Maximum turns (ch. 5.2.1): from --start, twist on in --step steps until about --target of the
    contracted actuator is coiled, judged from the length trace only (coiling onset by the slope
    change, coiled share from the coiling contraction); writes the channel's limit_max_rev."""
    from tsactl.experiments import ExperimentError  # noqa: PLC0415
    from tsactl.experiments.maxturns import board_level_fn, joined_log, plot_max_turns, search_max_turns  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    say = (lambda m: None) if quiet else (lambda m: click.echo(m, err=True))
    recordings: list[Any] = []
    with open_session(**_session_kwargs(kw)) as session:
        truth = apply_string(session, string_diameter_mm, string_stiffness_N)
        board, ch = session.board, session.channel
        before = float(board.get_params("channel", ch)["limit_max_rev"])
        board.set_params("channel", {"limit_max_rev": ceiling}, channel=ch)  # the search's own bound
        session.channel_params["limit_max_rev"] = ceiling
        limit_now = before
        result = None
        try:
            result = search_max_turns(
                board_level_fn(session, rate_rev_s, pause_s, recordings), start=start, step=step, ceiling=ceiling,
                target_fraction=target_fraction, guard_fraction=guard_fraction, length_mm=length_mm,
                full_coil_strain=full_coil_strain,
                on_level=lambda v: say(f"{v.turns:g} turns: {v.contraction_mm:.2f} mm, estimated {v.coiled_fraction:.0%} "
                                       "coiled" + ("" if v.predicted_next is None else
                                                   f", next step predicted {v.predicted_next:.0%}")))
        finally:
            session.move_to(0.0)
            if not no_write and result is not None and result.limit_turns is not None:
                limit_now = result.limit_turns
            board.set_params("channel", {"limit_max_rev": limit_now}, channel=ch)
            session.channel_params["limit_max_rev"] = limit_now
        if save and not no_write and result.limit_turns is not None:
            board.save_params()
        if session.sim is not None:
            truth = session.sim.plant_params(ch - 1)
        report = run_report(session)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = joined_log(recordings)
    log_path = log.write(out_dir / "max_turns.csv")
    plot_max_turns(result, log.turns, log.contraction_mm, out_dir / "max_turns.png")
    out = {"limit_max_rev": limit_now, "previous_limit_max_rev": before, "written": not no_write and
           result.limit_turns is not None, "saved": bool(save and not no_write and result.limit_turns is not None),
           **result.summary(), "log": str(log_path), "plot": str(out_dir / "max_turns.png"), **report}
    if truth:
        out["simulated_truth"] = {k: truth[k] for k in _TRUTH_KEYS if k in truth}
    (out_dir / "max_turns.json").write_text(json.dumps(out, indent=1) + "\n")
    if as_json:
        click.echo(json.dumps(out, indent=1))
    else:
        on = result.onset
        click.echo(f"coiling onset (slope change): {on.turns:.2f} turns, {on.contraction_mm:.1f} mm "
                   f"({on.twist_slope_mm_per_turn:.1f} -> {on.coil_slope_mm_per_turn:.1f} mm/turn)" if on else
                   "no coiling onset found")
        click.echo(f"stopped: {result.reason}")
        click.echo(f"maximum turns: {result.limit_turns}" + ("" if no_write or result.limit_turns is None else
                   f" -> channel {ch} limit_max_rev (was {before:g})" + (", saved to EEPROM" if save else "")))
        if truth:
            click.echo(f"(simulated string: onset {truth['coil_onset_turns']:.2f}, full coiling "
                       f"{truth['full_coiling_turns']:.2f}, breaks past {truth['break_turns']:.2f} turns; "
                       f"broken: {'yes' if truth['broken'] else 'no'})")
        click.echo(f"log: {log_path}; summary {out_dir / 'max_turns.json'}; plot {out_dir / 'max_turns.png'}")
        click.echo(pacing_text(report))
    check_underruns(report, allow)
    if result.limit_turns is None:
        raise ExperimentError(f"no maximum found: {result.reason}")


def apply_driver(session: Any, driver: str, kt_Nm_per_A: float | None) -> tuple[bool, float | None]:
    """Sets the channel's `driver_kind` parameter (and the simulated board's driver with --sim) unless
    `keep`; returns (the channel has a G2, the torque constant for its current)."""
    from tsactl.experiments import ExperimentError  # noqa: PLC0415
    from tsactl.native._tsa_c import lib  # noqa: PLC0415

    board, ch = session.board, session.channel
    if driver != "keep":
        code = int(lib.TSA_DRIVER_G2) if driver == "g2" else int(lib.TSA_DRIVER_DRV8871)
        if session.sim is not None:
            session.sim.set_params(ch - 1, driver=code)
        board.set_params("channel", {"driver_kind": code}, channel=ch)
        session.channel_params["driver_kind"] = code
    g2 = int(board.get_params("channel", ch)["driver_kind"]) == int(lib.TSA_DRIVER_G2)
    if not g2:
        return False, None
    if not int(board.get_params("global")["telemetry_current"]):
        # the current tail in every telemetry frame: the logs' current_A column (refused, naming
        # telemetry_decimation, when the line cannot carry it at this tick and decimation)
        board.set_params("global", {"telemetry_current": 1})
    if kt_Nm_per_A is None and session.sim is not None:
        kt_Nm_per_A = float(session.sim.plant_params(ch - 1)["kt_Nm_per_A"])
    if kt_Nm_per_A is None:
        raise ExperimentError("the channel has a G2 driver: give its motor's torque constant with --kt (N m/A)")
    return True, kt_Nm_per_A


def _uniform(rec: Any) -> tuple[Any, Any, Any]:
    """(time, turns, contraction_mm) on the device tick grid (a lost telemetry frame interpolated)."""
    import numpy as np  # noqa: PLC0415

    t = rec.time_s
    period = float(rec.meta.get("tick_period_s") or np.median(np.diff(t)))
    grid = t[0] + period * np.arange(int(round((t[-1] - t[0]) / period)) + 1)
    return grid, np.interp(grid, t, rec.turns), np.interp(grid, t, rec.contraction_mm)


@experiment.command("characterise")
@click.option("--loads", "loads_g", type=str, default="2900", show_default=True,
              help="Comma-separated loads, grams (ch. 5.3.3: 2000 / 2900 / 3400 g for 1.0 / 1.3 / 2.0 mm).")
@click.option("--max-turns", type=float, default=None,
              help="Peak of each cycle, turns (default: the channel's limit_max_rev, e.g. from max-turns).")
@click.option("--rate", "rate_rev_s", type=float, default=1.0, show_default=True, help="Speed, rev/s.")
@click.option("--cycles", type=click.IntRange(1, 100), default=4, show_default=True, help="Cycles per load (ch. 5: 4).")
@click.option("--length-mm", type=float, default=210.0, show_default=True, help="The string's length L0, mm.")
@click.option("--label", "string_label", type=str, default=None,
              help="Name of the string in the table (default: its diameter with --sim, else 'string').")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("build/characterise"), show_default=True, help="Directory for logs, JSON and plot.")
@click.option("--driver", type=click.Choice(["keep", "drv8871", "g2"]), default="keep", show_default=True,
              help="The channel's motor driver (parameter `driver_kind`): g2 senses the motor current (with --sim the "
                   "simulated board gets a G2 too); keep: as the device has it.")
@click.option("--kt", "kt_Nm_per_A", type=click.FloatRange(1e-4, 100), default=None,
              help="Motor torque constant at the output shaft, N m/A, for the torque from current (default with "
                   "--sim: the simulated motor's; a rig with a G2 needs it).")
@string_options
@_json_option
@session_options
@experiment_errors
def characterise_cmd(loads_g: str, max_turns: float | None, rate_rev_s: float, cycles: int, length_mm: float,
                     string_label: str | None, out_dir: Path, driver: str, kt_Nm_per_A: float | None,
                     string_diameter_mm: float | None, string_stiffness_N: float | None, as_json: bool,
                     **kw: Any) -> None:
    """Stiff-TCS characterisation (ch. 5.3.3, Figs. 5.5, 5.6): per load, --cycles triangles 0 ->
    --max-turns -> 0; maximum strain, speed and torque in the twisting and coiling phases, mean
    and standard deviation over the cycles. Torque: the load's by virtual work (m g dC/dtheta),
    and beside it, when the channel has a G2 driver, the motor torque Kt x current as the
    dissertation measures it."""
    import numpy as np  # noqa: PLC0415

    from tsactl.experiments import ExperimentError, check_within_max_turns, triangle_trajectory  # noqa: PLC0415
    from tsactl.experiments.characterise import (SEED_TEXT, characterise_trace, plot_characterisation,  # noqa: PLC0415
                                                 table_lines)

    try:
        loads = [float(x) for x in loads_g.split(",") if x.strip()]
    except ValueError:
        raise ExperimentError(f"--loads {loads_g!r}: give grams separated by commas, e.g. 2000,2900") from None
    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    say = (lambda m: None) if quiet else (lambda m: click.echo(m, err=True))
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, traces, logs = [], [], []
    kw["load_g"] = loads[0] if kw["sim"] and loads else kw["load_g"]
    with open_session(**_session_kwargs(kw)) as session:
        truth = apply_string(session, string_diameter_mm, string_stiffness_N)
        label = string_label or (f"{truth['string_diameter_mm']:g} mm" if truth else "string")
        g2, kt = apply_driver(session, driver, kt_Nm_per_A)
        peak = max_turns if max_turns is not None else float(
            session.board.get_params("channel", session.channel)["limit_max_rev"])
        if session.sim is not None and max_turns is not None:
            # a fresh simulated board has the default limit; a rig keeps its own (run max-turns there)
            # (half a turn above the peak: the shaft's overshoot at the limit itself trips the channel)
            session.board.set_params("channel", {"limit_max_rev": max(peak + 0.5, float(session.channel_params[
                "limit_max_rev"]))}, channel=session.channel)
        check_within_max_turns(session, peak, "--max-turns")
        traj = triangle_trajectory(0.0, peak, rate_rev_s, cycles, channel=session.channel)
        for load in loads:
            session.move_to(0.0)
            if session.sim is not None:
                session.set_load(load)
                session.reference_mm = session._reading_now()  # the zero at this load (its elastic stretch)
            else:
                click.prompt(f"hang {load:g} g on the TCS, then press Enter", default="", show_default=False,
                             prompt_suffix=" ", err=True)
                session.reference_mm = session._reading_now()
            say(f"{label}, {load:g} g: {traj.description}")
            rec = session.run(traj, f"characterise {load:g} g")
            path = rec.write(out_dir / f"characterise_{load:g}g.csv")
            logs.append(str(path))
            t, th, c = _uniform(rec)
            # the motor current from the log's current_A column (telemetry's G2 current tail)
            current = np.interp(t, rec.time_s, rec.extra["current_A"]) if g2 and "current_A" in rec.extra else None
            if g2 and current is None:
                raise ExperimentError(f"{path}: the G2 channel's log has no current_A column (no current in telemetry)")
            g = session.board.get_params("global")
            rows.append(characterise_trace(t, th, c, load_g=load, length_mm=length_mm, string=label,
                                           cycle_starts_s=np.arange(cycles) * 2 * peak / rate_rev_s,
                                           current_A=current, kt_Nm_per_A=kt,
                                           effort_V=np.interp(t, rec.time_s, rec.effort_V),
                                           supply_V=float(g["supply_voltage_v"]),
                                           cs_V_per_A=float(g["g2_cs_uv_per_a"]) * 1e-6))
            traces.append((t, th, c))
        session.move_to(0.0)
        if session.sim is not None:
            truth = session.sim.plant_params(session.channel - 1)
        report = run_report(session)
    plot = out_dir / "characterise.png"
    plot_characterisation(rows, traces, plot)
    out = {"rows": [r.summary() for r in rows], "max_turns": peak, "rate_rev_s": rate_rev_s, "cycles": cycles,
           "torque": "torque_mNm: load torque by virtual work m g |dC/dtheta| (mN m); current_torque_mNm: Kt x the "
                     "G2's motor current (mN m), NaN without a G2",
           "driver": "g2" if g2 else "drv8871", "kt_Nm_per_A": kt,
           "current_source": ("the logs' current_A column (telemetry current_ma of the G2 channel, A)" if g2 else None),
           "dissertation": SEED_TEXT, "logs": logs, "plot": str(plot), **report}
    if truth:
        out["simulated_truth"] = {k: truth[k] for k in _TRUTH_KEYS if k in truth}
    (out_dir / "characterise.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    if as_json:
        click.echo(json.dumps(out, indent=1, default=float))
    else:
        click.echo("\n".join(table_lines(rows)))
        click.echo("dissertation (ch. 5.3.3): " + "; ".join(f"{k}: {v}" for k, v in SEED_TEXT.items()))
        click.echo(f"logs: {', '.join(logs)}; summary {out_dir / 'characterise.json'}; plot {plot}")
        click.echo(pacing_text(report))
    check_underruns(report, allow)


@experiment.command("transitions")
@click.argument("log", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--load-g", type=float, default=None,
              help="The load of the log, grams (default: the sidecar's simulated_tcs_load_g, if any).")
@click.option("--turns-column", default="turns", show_default=True)
@click.option("--contraction-column", default="contraction_mm", show_default=True)
@click.option("--fit-to-mm", type=float, default=2.0, show_default=True,
              help="Fit each stroke's gap to the twisting curve up to this, mm.")
@_json_option
@experiment_errors
def transitions_cmd(log: Path, load_g: float | None, turns_column: str, contraction_column: str, fit_to_mm: float,
                    as_json: bool) -> None:
    """Transition point of every untwisting stroke of LOG (ch. 6, Figs. 6.3-6.5: where the last coil
    dissipates), from the trace alone, tabulated with the load, the untwisting rate and the
    preceding peak; writes LOG.transitions.json and LOG.transitions.png."""
    import numpy as np  # noqa: PLC0415

    from tsactl.experiments import ExperimentError  # noqa: PLC0415
    from tsactl.experiments.transitions import extract_transitions, table_lines, transitions_summary  # noqa: PLC0415

    data = np.genfromtxt(log, delimiter=",", names=True)
    names = data.dtype.names or ()
    for col in ("time_s", turns_column, contraction_column):
        if col not in names:
            raise ExperimentError(f"{log}: no column {col!r} (columns: {', '.join(names)})")
    side = Path(str(log) + ".json")
    if load_g is None and side.is_file():
        with contextlib.suppress(ValueError, OSError):
            load_g = json.loads(side.read_text()).get("simulated_tcs_load_g")
    t, th, c = data["time_s"], data[turns_column], data[contraction_column]
    items = extract_transitions(t, th, c, load_g=load_g, fit_to_mm=fit_to_mm)
    out = {"log": str(log), "load_g": load_g, "transitions": transitions_summary(items)}
    plot = Path(str(log) + ".transitions.png")
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(th, c, lw=0.7)
    for x in items:
        if x.transition_turns is not None:
            ax.axvline(x.transition_turns, color="r", lw=0.6)
    ax.set_xlabel("motor turns")
    ax.set_ylabel("contraction [mm]")
    ax.set_title("transition points (red): the last coil dissipates")
    fig.tight_layout()
    fig.savefig(plot, dpi=110)
    plt.close(fig)
    out["plot"] = str(plot)
    Path(str(log) + ".transitions.json").write_text(json.dumps(out, indent=1) + "\n")
    if as_json:
        click.echo(json.dumps(out, indent=1))
    else:
        click.echo("\n".join(table_lines(items)))
        click.echo(f"summary {log}.transitions.json; plot {plot}")


@experiment.command("train-status")
@click.option("--state", "state_path", type=click.Path(dir_okay=False, path_type=Path, exists=True),
              default=Path("logs/tcs-train.state.json"), show_default=True, help="The train command's state file.")
@click.option("--tolerance-mm", type=float, default=0.3, show_default=True,
              help="Settled: every cycle-to-cycle change of the peak contraction within this.")
@click.option("--window", type=click.IntRange(1, 1000), default=5, show_default=True,
              help="... over this many last cycles.")
@_json_option
@experiment_errors
def train_status_cmd(state_path: Path, tolerance_mm: float, window: int, as_json: bool) -> None:
    """Whether the training (tsactl experiment train) has settled the string's response: the
    peak contraction's cycle-to-cycle change over the last --window cycles within --tolerance-mm.
    Exit 0 if settled, 3 if not (yet)."""
    from tsactl.experiments import TrainState  # noqa: PLC0415
    from tsactl.experiments.settling import training_settled  # noqa: PLC0415

    state = TrainState.load(state_path)
    s = training_settled(state.peak_contraction_mm, tolerance_mm, window)
    out = {"state": str(state_path), "cycles_done": state.cycles_done, "settled": s.settled,
           "since_cycle": s.since_cycle, "last_changes_mm": s.last_changes_mm, "tolerance_mm": tolerance_mm,
           "window": window, "criterion": s.text()}
    click.echo(json.dumps(out, indent=1) if as_json else f"{state.cycles_done} cycles: {s.text()}")
    if not s.settled:
        raise SystemExit(3)


@experiment.command("lifetime")
@click.option("--cycles", type=click.IntRange(1, 100000), default=1030, show_default=True,
              help="Cycles in all (the dissertation's string lasted 1030).")
@click.option("--max-turns", type=float, default=35.0, show_default=True, help="Peak of each cycle, turns.")
@click.option("--step", type=float, default=5.0, show_default=True, help="Step, turns (ch. 5.3.3: 5).")
@click.option("--pause-s", type=float, default=0.2, show_default=True, help="Pause after each step, s (200 ms).")
@click.option("--rate", "rate_rev_s", type=float, default=4.0, show_default=True, help="Speed of each step, rev/s.")
@click.option("--length-mm", type=float, default=210.0, show_default=True, help="The string's length L0, mm.")
@click.option("--state", "state_path", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("logs/tcs-lifetime.state.json"), show_default=True,
              help="State file: completed cycles; an existing one is resumed.")
@click.option("--restart", is_flag=True, help="Ignore an existing state file and start at cycle 1.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Directory for the per-cycle log, the JSON summary and the plot (default: next to the state).")
@_json_option
@session_options
@experiment_errors
def lifetime_cmd(cycles: int, max_turns: float, step: float, pause_s: float, rate_rev_s: float, length_mm: float,
                 state_path: Path, restart: bool, out_dir: Path | None, as_json: bool, **kw: Any) -> None:
    """Lifetime (ch. 5.3.3, Fig. 5.6(d)): cycles 0 -> --max-turns -> 0 in --step steps with --pause-s
    pauses; per cycle the peak strain and the untwisted length; the creep fitted over the cycles.
    Resumable: Ctrl-C stops it (exit 130), the same command continues at the next cycle."""
    import numpy as np  # noqa: PLC0415

    from tsactl.experiments import ExperimentError, check_within_max_turns  # noqa: PLC0415
    from tsactl.experiments.lifetime import LifetimeState, creep_fit, plot_lifetime, run_lifetime  # noqa: PLC0415

    quiet = kw.pop("quiet") or as_json
    allow = kw.pop("allow_underruns")
    fresh = LifetimeState(cycles, max_turns, step, pause_s, rate_rev_s, length_mm)
    if state_path.exists() and not restart:
        state = LifetimeState.load(state_path)
        if not state.same_protocol(fresh):
            raise ExperimentError(f"{state_path} was started with --max-turns {state.max_turns:g} --step {state.step:g} "
                                  f"--pause-s {state.pause_s:g} --rate {state.rate_rev_s:g}; resume with those, or --restart")
        state.cycles_total = max(cycles, state.cycles_done)
    else:
        state = fresh
    resumed = state.cycles_done
    interrupted = False
    with open_session(**_session_kwargs(kw)) as session:
        check_within_max_turns(session, max_turns, "--max-turns")
        if state.reference_mm:
            session.reference_mm = dict(state.reference_mm)  # the first session's zero: creep stays visible
        else:
            state.reference_mm = dict(session.reference_mm)
        state.sessions += 1
        state.save(state_path)

        def progress(s: Any) -> None:
            if not quiet:
                click.echo(f"cycle {s.cycles_done}/{s.cycles_total}: peak {s.peak_contraction_mm[-1]:.2f} mm, "
                           f"untwisted {s.rest_contraction_mm[-1]:+.2f} mm", err=True)

        try:
            run_lifetime(session, state, state_path, on_cycle=progress)
        except KeyboardInterrupt:  # the state holds every completed cycle: the same command resumes
            interrupted = True
        if not interrupted:
            session.move_to(0.0)
        truth = session.sim.plant_params(session.channel - 1) if session.sim is not None else {}
        report = run_report(session)
    out = out_dir or state_path.parent
    out.mkdir(parents=True, exist_ok=True)
    stem = state_path.name.removesuffix(".json").removesuffix(".state")
    log = out / f"{stem}.csv"
    np.savetxt(log, np.column_stack([state.cycle, state.peak_contraction_mm,
                                     100 * np.asarray(state.peak_contraction_mm) / length_mm,
                                     state.rest_contraction_mm]) if state.cycle else np.empty((0, 4)),
               delimiter=",", header="cycle,peak_contraction_mm,peak_strain_pct,untwisted_contraction_mm",
               comments="", fmt="%.6g")
    summary: dict[str, Any] = {"state": str(state_path), "log": str(log), "cycles_done": state.cycles_done,
                               "cycles_total": state.cycles_total, "resumed_at": resumed,
                               "complete": state.cycles_done >= state.cycles_total, "sessions": state.sessions,
                               "broken_at_cycle": state.broken_at_cycle}
    if state.cycles_done >= 2:
        fit = creep_fit(state)
        summary["creep"] = fit.__dict__
        plot = out / f"{stem}.png"
        plot_lifetime(state, plot)
        summary["plot"] = str(plot)
    if truth:
        summary["simulated_truth"] = {k: truth[k] for k in ("creep_max_mm", "creep_turns", "creep_mm", "travel_turns",
                                                             "broken", "load_g", "seed", "wear", "wear_turns",
                                                             "wear_exponent", "full_coiling_turns") if k in truth}
    summary.update(report)
    (out / f"{stem}.summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    if as_json:
        click.echo(json.dumps(summary, indent=1))
    else:
        click.echo(f"lifetime: {state.cycles_done}/{state.cycles_total} cycles"
                   + (f" (resumed after {resumed})" if resumed else "") + f"; state {state_path}; log {log}")
        if "creep" in summary:
            c = summary["creep"]
            click.echo(f"peak strain {c['strain_first_pct']:.1f} % (cycle 1) -> {c['strain_last_pct']:.1f} % (last); "
                       f"creep {c['slope_mm_per_100_cycles']:+.3f} mm per 100 cycles"
                       + (f", saturating at {c['total_mm']:.2f} mm (tau {c['tau_cycles']:.0f} cycles)"
                          if c["total_mm"] is not None else ""))
        if state.broken_at_cycle is not None:
            click.echo(f"the string broke in cycle {state.broken_at_cycle} (its load fell: the length trace jumped "
                       "beyond the untwisted length); the run stopped there")
    if interrupted:
        click.echo(f"interrupted: {state.cycles_done} cycles done; run the same command to resume", err=True)
        raise SystemExit(130)
    check_underruns(report, allow)


@experiment.command("adaptive")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("build/adaptive"),
              show_default=True, help="Directory of the summary JSON, the log, the estimates file and the plot.")
@click.option("--estimation-s", type=click.FloatRange(1, 600), default=20.0, show_default=True,
              help="Length of the estimation run, s.")
@click.option("--control-s", type=click.FloatRange(1, 600), default=8.0, show_default=True,
              help="Length of each controller's run, s.")
@click.option("--constant-only", is_flag=True, help="Without the time-varying (4.30) runs.")
@click.option("--port", "-p", "port", envvar="TSACTL_PORT", default=None,
              help="Serial port or pyserial URL of the board (channel 1 wired as the rig); env TSACTL_PORT. Or --sim.")
@click.option("--sim", is_flag=True, help="Start a simulated board (the compliant TSA plant on channel 1).")
@click.option("--baud", type=int, default=1_000_000, show_default=True, help="Baud rate.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@experiment_errors
def adaptive_cmd(out_dir: Path, estimation_s: float, control_s: float, constant_only: bool, port: str | None,
                 sim: bool, baud: int, as_json: bool) -> None:
    """Dissertation ch. 4.5 on the device: estimation run, then MRAC, PCFF and PC on one sinusoidal
    length reference, with and without (4.30) (docs/adaptive.md, "On the device")."""
    from tsactl.experiments.adaptive import (AdaptiveError, AdaptiveRig, format_report, run_experiment,  # noqa: PLC0415
                                             sim_plant_params, write_outputs)

    if sim == (port is not None):
        raise click.UsageError("give exactly one of --port (a board) or --sim (a simulated board)")
    rig = AdaptiveRig(estimation_s=estimation_s, control_s=control_s)
    with contextlib.ExitStack() as stack:
        board_sim = None
        url = port
        if sim:
            from tsactl.simboard.harness import SimulatedBoard  # noqa: PLC0415

            board_sim = stack.enter_context(SimulatedBoard(channel_plants={rig.channel - 1: "compliant"},
                                                           params={rig.channel - 1: sim_plant_params(rig)},
                                                           truth_rate_hz=200.0))
            url = board_sim.url
        board = stack.enter_context(connect(url, baud, False if sim else None, 4.0, 2.0))
        try:
            res = run_experiment(board, board_sim, rig, time_varying=(False,) if constant_only else (False, True))
        except AdaptiveError as exc:
            fail(EXIT_BAD_FILE, str(exc))
        paths = write_outputs(res, out_dir, board.get_params("adaptive"))
    if as_json:
        click.echo(json.dumps(res.summary(), indent=2, default=float))
    else:
        click.echo(format_report(res))
        click.echo("wrote " + ", ".join(str(v) for v in paths.values()))
