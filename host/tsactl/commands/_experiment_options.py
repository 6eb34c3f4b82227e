"""The options the experiment commands share: the TCS/finger family (tsactl.commands.experiment)
and the soft arm's (tsactl.commands.experiment_arm) choose a board or a simulated board, open the
link, stream and end a run the same way. Each function returns click options in --help order;
``apply`` puts a list of them on a command."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import click

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def apply(f: Callable[..., Any], opts: Iterable[Decorator]) -> Callable[..., Any]:
    """The options on ``f``, the first listed shown first."""
    for opt in reversed(list(opts)):
        f = opt(f)
    return f


def board_options(sim_help: str) -> list[Decorator]:
    """--port (or env TSACTL_PORT) or --sim (what the simulated board carries: ``sim_help``)."""
    return [
        click.option("--port", "-p", "port", envvar="TSACTL_PORT", default=None,
                     help="Serial port or pyserial URL of the board; env TSACTL_PORT. Or --sim."),
        click.option("--sim", is_flag=True, help=sim_help),
    ]


def connection_options() -> list[Decorator]:
    """--baud, --reset/--no-reset, --boot-timeout, --timeout (tsactl.commands._link_options.connect)."""
    return [
        click.option("--baud", type=int, default=1_000_000, show_default=True, help="Baud rate."),
        click.option("--reset/--no-reset", "reset", default=None, help="Reset the board on open (see docs/cli.md)."),
        click.option("--boot-timeout", "boot_timeout_s", type=float, default=4.0, show_default=True,
                     help="Wall seconds to wait for the boot announcement after a reset."),
        click.option("--timeout", "reply_timeout_s", type=float, default=2.0, show_default=True,
                     help="Wall seconds to wait for a reply (retries included)."),
    ]


def stream_options() -> list[Decorator]:
    """--lease-ms and --pipeline of the session's streams."""
    return [
        click.option("--lease-ms", "lease_timeout_ms", type=click.IntRange(0, 60000), default=None,
                     help="Host lease (default: 10000 with --sim, else the board's own)."),
        click.option("--pipeline", type=click.IntRange(1, 2), default=None,
                     help="Stream commands in flight (default: 2 with --sim, else 1; see tsactl run --pipeline)."),
    ]


def run_end_options(whose_faults: str) -> list[Decorator]:
    """--allow-underruns and --clear-faults (of ``whose_faults``, e.g. "the channel's")."""
    return [
        click.option("--allow-underruns", is_flag=True,
                     help="Accept runs in which the device found its setpoint ring empty (reported, exit 0); "
                          "by default such a run makes the command exit 1."),
        click.option("--clear-faults", is_flag=True,
                     help=f"Clear {whose_faults} latched faults (an e-stop, a limit, a stall) before starting; by "
                          "default the command refuses to start (exit 5) while one is latched (see tsactl stop "
                          "--clear)."),
    ]


def quiet_option() -> Decorator:
    return click.option("--quiet", "-q", is_flag=True, help="No progress display.")


def chosen_port(port: str | None, sim: bool) -> str | None:
    """The port of ``board_options``: None with --sim (an explicit --sim wins over an exported
    TSACTL_PORT); a usage error unless exactly one of a port and --sim is given."""
    if sim and port is not None:
        ctx = click.get_current_context(silent=True)
        if ctx is not None and ctx.get_parameter_source("port") == click.core.ParameterSource.ENVIRONMENT:
            port = None
    if sim == (port is not None):
        raise click.UsageError("give exactly one of --port (a board) or --sim (a simulated board)")
    return port


def tick_us_option(default: int | None, help_text: str | None = None) -> Decorator:
    """--tick-us: the control period of the run, in the range of the device's tick_period_us."""
    from tsactl.device import protocol as p  # noqa: PLC0415

    field = next(f for f in p.param_fields("global") if f.name == "tick_period_us")
    return click.option("--tick-us", "tick_period_us", type=click.IntRange(int(field.min), int(field.max)),
                        default=default, show_default=default is not None, help=help_text)
