"""`tsactl run TRAJECTORY`: stream a trajectory, log telemetry, print the tracking summary."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path
from typing import Any

import click

from tsactl.commands._link_options import (EXIT_ESTOPPED, EXIT_INTERRUPTED, EXIT_REFUSED, EXIT_TERMINATED, connect, emit,
                                           fail, handle_errors, link_options)

GENERATORS = ("steps", "triangle", "sine", "random", "random-bend")
#: the setpoint spaces' column names (tsactl.device.spaces.SPACES; listed here so `--help` imports nothing)
SPACE_COLUMNS = ("motor_rev", "contraction_m", "length_m", "hyst_out", "tcs_contraction_m", "bend_rad", "volts",
                 "adaptive_m")


def parse_trajectory(spec: str, channels: tuple[int, ...], seed: int, interpolate: str, space: str | None = None):
    """A CSV path, a preset name, or ``kind[:key=value,...]`` for a generator. ``space``: the
    setpoint space of a generator's values (default motor_rev); a CSV names its space in its
    columns and a preset is in turns, so a different ``space`` is refused for them."""
    from tsactl.runs import trajectory as tj  # noqa: PLC0415

    traj = _parse_trajectory(spec, channels, seed, interpolate, space or "motor_rev")
    if space is not None and traj.space != space:
        raise tj.TrajectoryError(f"--space {space}: the trajectory {tj.shorten(repr(spec))} is in {traj.space} "
                                 "(a CSV's columns name its space, a preset is in motor_rev); --space applies to "
                                 "generators")
    return traj


def _parse_trajectory(spec: str, channels: tuple[int, ...], seed: int, interpolate: str, space: str):
    from tsactl.runs import trajectory as tj  # noqa: PLC0415

    try:
        is_file = Path(spec).is_file()
    except OSError:  # e.g. a name longer than the system allows: not a file
        is_file = False
    if is_file or spec.endswith(".csv"):
        return tj.read_csv(spec, interpolation=interpolate)
    if spec in tj.PRESETS:
        return tj.preset(spec, channels=channels, seed=seed)
    kind, _, rest = spec.partition(":")
    if kind not in GENERATORS:
        raise tj.TrajectoryError(f"trajectory {tj.shorten(repr(spec))} is not a file, a preset ({', '.join(sorted(tj.PRESETS))}) "
                                 f"or a generator ({', '.join(GENERATORS)}, e.g. steps:start=3,stop=18,step=1,pause_s=2)")
    kwargs: dict[str, Any] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise tj.TrajectoryError(f"generator argument {tj.shorten(repr(item))} is not key=value")
        try:
            kwargs[key.strip()] = int(value) if key.strip() in ("cycles", "count", "seed") else float(value)
        except ValueError:
            raise tj.TrajectoryError(f"generator argument {tj.shorten(key)}={tj.shorten(repr(value))} is not a number") from None
    fn = {"steps": tj.steps, "triangle": tj.triangle, "sine": tj.sine, "random": tj.random_levels,
          "random-bend": tj.random_bends}[kind]
    if kind in ("random", "random-bend"):
        kwargs.setdefault("seed", seed)
    if kind == "random-bend":  # the bending space: channels 1-3 together, whatever --channels says
        channels = tj.ARM_CHANNELS
        if space not in ("motor_rev", tj.BEND_SPACE):  # motor_rev: the default when --space is not given
            raise tj.TrajectoryError(f"random-bend: its values are in {tj.BEND_SPACE}; --space does not apply")
    else:
        kwargs["space"] = space
    try:
        return fn(channels=channels, **kwargs)
    except TypeError as exc:
        raise tj.TrajectoryError(f"{kind}: {tj.shorten(exc, 200)}") from None


#: the arm's FSR forces in a run log (newtons, from telemetry's FSR codes: tsactl.device.telemetry)
FSR_LOG_COLUMNS = ("fsr1_N", "fsr2_N", "fsr3_N")


def log_columns(channels: tuple[int, ...], fsr: bool = False, current: tuple[int, ...] = ()) -> list[str]:
    """The run log's columns; ``fsr``: the FSRs are sampled (sensors_enabled TSA_SENSOR_FSR), the
    three forces follow the channels' columns; ``current``: channels whose G2 motor current telemetry
    carries (telemetry_current), a ``chN_current_A`` column each, last."""
    cols = ["time_s", "tick", "seq"]
    for ch in channels:
        cols += [f"ch{ch}_setpoint_rev", f"ch{ch}_measured_rev", f"ch{ch}_effort_V", f"ch{ch}_faults_flags"]
    return cols + (list(FSR_LOG_COLUMNS) if fsr else []) + [f"ch{ch}_current_A" for ch in current]


def current_channels(g: dict, chans: dict[int, dict], channels: tuple[int, ...]) -> tuple[int, ...]:
    """The run's channels with a G2 driver whose current telemetry carries (telemetry_current set)."""
    from tsactl.device import protocol as p  # noqa: PLC0415

    if not int(g.get("telemetry_current", 0)):
        return ()
    return tuple(ch for ch in channels if int(chans[ch].get("driver_kind", 0)) == int(p.lib.TSA_DRIVER_G2))


def telemetry_rows(tlm: dict, channels: tuple[int, ...], tick0: int, tick_period_s: float, fsr: bool = False,
                   current: tuple[int, ...] = ()):
    import numpy as np  # noqa: PLC0415

    from tsactl.device.channels import channel_index  # noqa: PLC0415

    idx = [channel_index(c) for c in channels]
    if tlm["tick"].size == 0:
        return np.empty((0, 3 + 4 * len(channels) + (len(FSR_LOG_COLUMNS) if fsr else 0) + len(current)))
    t = (tlm["tick"] - tick0) * tick_period_s
    parts = [t[:, None], tlm["tick"][:, None], tlm["seq"][:, None]]
    per_ch = np.stack([tlm["setpoint_rev"][:, idx], tlm["measured_rev"][:, idx], tlm["effort_V"][:, idx],
                       tlm["faults"][:, idx]], axis=2).reshape(len(t), -1)
    amps = [tlm["current_A"][:, [channel_index(c) for c in current]]] if current else []
    return np.hstack(parts + [per_ch] + ([tlm["fsr_N"]] if fsr else []) + amps)


def preflight(board, traj, g: dict, chans: dict[int, dict], *, strict: bool = False) -> dict:
    """The checks before anything is sent that changes the board, against the parameters ``g`` /
    ``chans`` the run will have: the channels' setpoint space, the rows at the control tick, the rows
    the soft limits clamp (BeyondSoftLimits with ``strict``), and latched faults (FaultsLatched:
    only ``tsactl stop --clear`` clears an e-stop, a limit or a stall). Returns the clamp counts."""
    from tsactl.device import faults  # noqa: PLC0415
    from tsactl.device import spaces  # noqa: PLC0415
    from tsactl.device.board import FaultsLatched  # noqa: PLC0415
    from tsactl.device.channels import CHANNEL_NUMBERS  # noqa: PLC0415
    from tsactl.device.limits import BeyondSoftLimits, clamped_rows, warning_text  # noqa: PLC0415

    space = spaces.check_channels(traj.space, traj.channels, chans)  # SpaceMismatch (exit 7)
    tick_s = g["tick_period_us"] * 1e-6
    traj.check_rows(tick_s)
    clamps = clamped_rows(traj, chans, tick_s)
    warning = warning_text(clamps)
    if warning and strict:
        raise BeyondSoftLimits(f"{warning}; --strict refuses a trajectory beyond the soft limits (nothing was streamed): "
                               "change the trajectory or the channel's limit_min_rev / limit_max_rev")
    st = board.status()
    latched = faults.blocking(dict(zip(CHANNEL_NUMBERS, st["faults"])), traj.channels)
    if latched:
        raise FaultsLatched("the run", latched)
    models = None
    if space.model is not None:  # a model space: the device must hold the model for each channel
        report = board.models()
        spaces.check_models(space, traj.channels, report)  # ModelNotLoaded (exit 5)
        models = {str(ch): m for ch, m in spaces.loaded_models(report).items() if ch in traj.channels}
    return {"clamped": clamps, "warning": warning, "models": models}


def execute_run(board, traj, log_path: Path, *, plot: bool, quiet: bool, extra_meta: dict | None = None,
                settle_s: float = 0.0, pipeline: int | None = None, checked: dict | None = None) -> dict:
    """Stream ``traj`` on a connected board while logging; returns the result summary.
    ``checked``: what ``preflight`` returned (run here when None). Raises DeviceReset / LinkError
    after closing the log (rows already received are kept)."""
    from tsactl import __version__  # noqa: PLC0415
    from tsactl.device import faults, paramfile  # noqa: PLC0415
    from tsactl.device import protocol as p  # noqa: PLC0415
    from tsactl.device.owner import serving  # noqa: PLC0415
    from tsactl.runs.logs import LogWriter, read_log, tracking_summary  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    g, chans = paramfile.read_board(board)
    if checked is None:
        checked = preflight(board, traj, g, chans)
    if checked["warning"]:
        click.echo(f"warning: {checked['warning']}", err=True)
    if not g["telemetry_decimation"]:
        board.set_telemetry(1)
    board.prepare_to_move(traj.channels, "the run")  # the lease and the last run's flags: the log shows this run's
    board.telemetry(clear=True)
    st0 = board.status()
    tick0 = int(st0["tick"])
    meta = {"host": {"tsactl": __version__, "protocol_version": int(p.lib.TSA_PROTOCOL_VERSION)},
            "device": board.hello, "firmware_build_id": f"0x{board.hello['build_id']:08x}", "url": board.url,
            "params": {"global": g, "channel": {str(c): v for c, v in chans.items()}},
            "trajectory": {"description": traj.description, "channels": list(traj.channels), "space": traj.space,
                           "duration_s": traj.duration_s, "samples": int(traj.time_s.size)},
            "tick_period_s": board.tick_period_s, "start_tick": tick0,
            "soft_limit_clamps": {str(c): v for c, v in checked["clamped"].items()},
            "device_models": checked.get("models"), **(extra_meta or {})}
    stop = threading.Event()
    owner = serving(board)
    if owner is not None:  # `tsactl stop` from another terminal e-stops through this process: stop streaming
        owner.on_estop(lambda _request: stop.set())
        owner.note(log=str(log_path))
    board.stream_first_tick = None
    fsr = bool(int(g.get("sensors_enabled", 0)) & int(p.lib.TSA_SENSOR_FSR))
    current = current_channels(g, chans, traj.channels)
    g2_silent = [ch for ch in traj.channels if int(chans[ch].get("driver_kind", 0)) == int(p.lib.TSA_DRIVER_G2)
                 and ch not in current]
    if g2_silent:
        click.echo(f"note: channel(s) {', '.join(map(str, g2_silent))} have a G2 driver but telemetry_current is 0: "
                   "no current column (set it in the parameter file; at 1 ms ticks with telemetry_decimation 2)", err=True)
    writer = LogWriter(log_path, log_columns(traj.channels, fsr, current), meta)
    done = threading.Event()

    held: list = []

    def pump() -> None:
        # time_s = 0 at the tick that plays the first row: wait for the first push's tick
        while True:
            finished = done.wait(0.05)
            first = getattr(board, "stream_first_tick", None)
            if first is None and not finished:
                held.append(board.telemetry())
                continue
            zero = (tick0 if first is None else first + 1)
            for chunk in [*held, board.telemetry()]:
                writer.write_rows(telemetry_rows(chunk, traj.channels, zero, board.tick_period_s, fsr, current))
            held.clear()
            if finished:
                return

    pumper = threading.Thread(target=pump, daemon=True, name="tsactl-log")
    pumper.start()
    stopped_by: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:  # Ctrl-C, SIGTERM: stop streaming, hold, keep the log
        stopped_by.append(signum)
        stop.set()

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    if threading.current_thread() is threading.main_thread():
        for sig in previous:
            signal.signal(sig, on_signal)
    result = None
    error: BaseException | None = None
    try:
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn  # noqa: PLC0415

        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total} rows"),
                      TimeRemainingColumn(), transient=True, disable=quiet) as bar:
            task = bar.add_task(f"streaming {traj.description}"[:60], total=traj.sample_count(board.tick_period_s))
            result = board.stream(traj, stop=stop, progress=lambda k, n: bar.update(task, completed=k, total=n),
                                  pipeline=pipeline)
        if settle_s > 0 and not stop.is_set():
            time.sleep(settle_s)
    except BaseException as exc:  # keep what was logged, then report
        error = exc
    finally:
        if threading.current_thread() is threading.main_thread():
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        done.set()
        pumper.join(timeout=5)
        status = "interrupted" if (result and result.interrupted) else ("error" if error else "complete")
        if result is not None and result.stopped and error is None:
            status = "faulted"  # a latched fault stopped a channel during the run
        if owner is not None and owner.estopped and error is None:
            status = "estopped"
        writer.close(complete=status == "complete", status=status,
                     error=None if error is None else f"{type(error).__name__}: {error}",
                     signal=signal.Signals(stopped_by[0]).name if stopped_by else None,
                     stream=None if result is None else result.__dict__, link=board.link.stats.as_dict(),
                     telemetry_tick_gaps=board.tlm.tick_gaps, device_resets=board.resets,
                     estops=[] if owner is None else owner.estops,
                     param_changes=[] if owner is None else owner.param_changes)
    columns, _ = read_log(log_path)
    summary = tracking_summary(columns)
    flagged = {str(ch): int(np.count_nonzero(columns[f"ch{ch}_faults_flags"].astype(np.int64) & faults.BITS["sp_clamped"]))
               for ch in traj.channels}
    writer.meta["summary"] = {str(k): v for k, v in summary.items()}
    writer.meta["sp_clamped_rows_logged"] = flagged  # telemetry rows with the device's SP_CLAMPED flag
    seen = {str(ch): faults.names(int(np.bitwise_or.reduce(columns[f"ch{ch}_faults_flags"].astype(np.int64), initial=0)))
            for ch in traj.channels}
    writer.meta["faults_seen"] = seen  # every fault bit any logged row of the channel had, by name
    writer.update_meta()
    png = None
    if plot and columns["time_s"].size:
        from tsactl.runs.plotting import plot_log  # noqa: PLC0415

        png = str(plot_log(log_path))
    out = {"log": str(log_path), "sidecar": str(log_path) + ".json", "plot": png, "rows": int(columns["time_s"].size),
           "summary": summary, "soft_limit_clamps": checked["clamped"], "sp_clamped_rows_logged": flagged,
           "faults_seen": seen,
           "stream": None if result is None else result.__dict__,
           "link": board.link.stats.as_dict(), "status": status,
           "signal": signal.Signals(stopped_by[0]).name if stopped_by else None}
    if error is not None:
        error.run_result = out  # type: ignore[attr-defined]
        raise error
    return out


def summary_text(out: dict) -> str:
    lines = []
    s = out.get("stream") or {}
    if s:
        lines.append(f"streamed {s['rows_sent']} rows in {s['commands']} commands, {s['duration_wall_s']:.1f} s wall, "
                     f"{s['underruns']} underruns" + (f", {s['reordered']} reordered" if s.get("reordered") else "")
                     + (" (interrupted: channels hold)" if s.get("interrupted") else ""))
    for ch, c in (out.get("soft_limit_clamps") or {}).items():
        if c.get("clamped"):
            lines.append(f"channel {ch}: {c['clamped']} of {c['rows']} rows clamped to the soft limits "
                         f"{c['limit_min_rev']:g}..{c['limit_max_rev']:g} rev")
    for ch, names in (out.get("faults_seen") or {}).items():
        # the ring runs dry after the last row until the final hold: an underrun flag then is no news
        shown = [n for n in names if n != "underrun" or s.get("underruns")]
        if shown:
            lines.append(f"channel {ch}: faults during the run: {','.join(shown)}")
    for ch, m in out["summary"].items():
        lines.append(f"channel {ch}: RMS error {m['rms_error']:.4f} rev, max error {m['max_error']:.4f} rev "
                     f"({m['samples']} samples)")
    link = out["link"]
    lines.append(f"link: {link['commands']} commands, {link['retransmissions']} retransmissions, "
                 f"{link['telemetry_frames']} telemetry frames, {link['telemetry_lost']} lost")
    lines.append(f"log: {out['log']} (+ .json sidecar)" + (f", plot: {out['plot']}" if out.get("plot") else ""))
    return "\n".join(lines)


def default_log_path() -> Path:
    return Path("logs") / time.strftime("run-%Y%m%d-%H%M%S.csv")


@click.command("run")
@click.argument("trajectory")
@link_options
@click.option("--channels", default="1", show_default=True, help="Channels for a generator or preset, e.g. 1,2,3,4.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random generator.")
@click.option("--space", type=click.Choice(list(SPACE_COLUMNS)), default=None,
              help="Setpoint space of a generator's values (default motor_rev): motor_rev (turns), contraction_m, "
                   "length_m, hyst_out (the Preisach model's unit), tcs_contraction_m, volts, adaptive_m (random-bend "
                   "is in bend_rad); the channels' setpoint_space must match.")
@click.option("--interpolate", type=click.Choice(["hold", "linear"]), default="hold", show_default=True,
              help="How CSV rows join: hold each row until the next, or linear.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Telemetry CSV (default logs/run-<time>.csv); a JSON sidecar goes next to it.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Push this parameter file first.")
@click.option("--plot/--no-plot", default=True, show_default=True, help="Write a PNG next to the log.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.option("--strict", is_flag=True,
              help="Refuse (exit 5, nothing streamed) a trajectory with rows beyond the channels' soft limits; "
                   "without it such rows are clamped by the device and counted in a warning and the sidecar.")
@click.option("--pipeline", type=click.IntRange(1, 4), default=4, show_default=True,
              help="Stream commands in flight (1..4, the link window): rows play exactly once and in order "
                   "at any depth; frames refused as out of order and re-sent are counted as 'reordered'.")
@handle_errors
def run(trajectory: str, channels: str, seed: int, space: str | None, interpolate: str, log_path: Path | None, params_file: Path | None,
        plot: bool, as_json: bool, quiet: bool, strict: bool, pipeline: int, **conn) -> None:
    """Stream TRAJECTORY: a CSV file (time_s,ch1_motor_rev,...), a preset (tsa-characterisation,
    tsa-random, tsa-dynamic, finger-steps, tcs-steps, tcs-triangle) or a generator
    (steps|triangle|sine|random|random-bend[:key=value,...]; random-bend: (beta_d, alpha_d) rows in
    the arm's bending space, radians, ch. 2.5.4). Ctrl-C stops cleanly and keeps the log."""
    from tsactl.device import paramfile  # noqa: PLC0415
    from tsactl.device.link import DeviceReset, LinkClosed, LinkTimeout  # noqa: PLC0415
    from tsactl.runs.trajectory import TrajectoryError  # noqa: PLC0415

    try:
        chans = tuple(int(c) for c in channels.split(",") if c.strip())
    except ValueError:
        raise TrajectoryError(f"--channels {channels!r}: expected numbers 1..4 separated by commas") from None
    traj = parse_trajectory(trajectory, chans, seed, interpolate, space)
    ps = paramfile.load(params_file) if params_file else None
    log_path = log_path or default_log_path()
    with connect(**conn) as board:
        g, cur = paramfile.read_board(board)
        if ps is not None:
            paramfile.validate(ps, g, cur, params_file)
        # every check against the parameters the run will have, before anything changes on the board
        checked = preflight(board, traj, {**g, **(ps.global_ if ps else {})},
                            {ch: {**cur[ch], **(ps.channels.get(ch, {}) if ps else {})} for ch in cur}, strict=strict)
        if ps is not None:
            paramfile.push(board, ps, params_file)
        try:
            out = execute_run(board, traj, log_path, plot=plot, quiet=quiet or as_json, pipeline=pipeline,
                              checked=checked)
        except DeviceReset as exc:
            rows = getattr(exc, "run_result", {}).get("rows", 0)
            raise DeviceReset(f"{exc}; the log keeps the {rows} rows received before: {log_path}") from None
        except (LinkTimeout, LinkClosed) as exc:
            rows = getattr(exc, "run_result", {}).get("rows", 0)
            raise type(exc)(f"the link to the board ended mid-run: {exc}; the log keeps the {rows} rows received "
                            f"before: {log_path}") from None
    emit(out, as_json, summary_text)
    if out["status"] == "estopped":
        fail(EXIT_ESTOPPED, f"e-stopped from another process during the run; the log keeps the {out['rows']} rows "
                            f"received: {out['log']}; clear with: tsactl stop --clear")
    if out["status"] == "faulted":
        from tsactl.device import faults  # noqa: PLC0415

        stopped = {int(ch): names for ch, names in out["stream"]["stopped"].items()}
        fail(EXIT_REFUSED, f"{faults.stopped_during('the run', stopped)}; the log keeps the {out['rows']} rows: "
                           f"{out['log']}")
    if out["status"] == "interrupted":
        raise SystemExit(EXIT_TERMINATED if out["signal"] == "SIGTERM" else EXIT_INTERRUPTED)


def register(group: click.Group) -> None:
    group.add_command(run)
