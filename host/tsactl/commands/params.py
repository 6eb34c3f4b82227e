"""`tsactl params show | set FIELD=VALUE... | push FILE | pull FILE | save | defaults | check FILE`."""

from __future__ import annotations

from pathlib import Path

import click

from tsactl.commands._link_options import connect, emit, handle_errors, link_options


def _strip(values: dict) -> dict:
    return {k: v for k, v in values.items() if not k.startswith("reserved")}


@click.group("params")
def params() -> None:
    """Parameters: show, push/pull TOML files (docs/parameters.md), save to EEPROM, defaults."""


@params.command("show")
@link_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of TOML.")
@handle_errors
def show(as_json: bool, **conn) -> None:
    """Print the board's active parameters (TOML, the push/pull format)."""
    from tsactl.device import paramfile  # noqa: PLC0415

    with connect(**conn) as board:
        g, chans = paramfile.read_board(board)
    data = {"global": _strip(g), "channel": {str(c): _strip(v) for c, v in chans.items()}}
    emit(data, as_json, lambda _: paramfile.render(g, chans))


@params.command("check")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@handle_errors
def check(file: Path) -> None:
    """Check a parameter file on the host only (merged onto the firmware defaults)."""
    from tsactl.device import paramfile  # noqa: PLC0415
    from tsactl.device import protocol as p  # noqa: PLC0415
    from tsactl.device.channels import CHANNEL_NUMBERS  # noqa: PLC0415

    ps = paramfile.load(file)
    paramfile.validate(ps, p.param_defaults("global"), {c: p.param_defaults("channel") for c in CHANNEL_NUMBERS}, file)
    counts = [f"{len(ps.global_)} global fields", f"{sum(len(v) for v in ps.channels.values())} channel fields"]
    counts += [f"{len(values)} {name} fields" for name, values in (("adaptive", ps.adaptive), ("bend", ps.bend)) if values]
    click.echo(f"{file}: ok ({', '.join(counts)})")


@params.command("push")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@link_options
@click.option("--save", is_flag=True, help="Also save to EEPROM afterwards.")
@handle_errors
def push(file: Path, save: bool, **conn) -> None:
    """Check FILE on the host, then write it to the board (the board checks again)."""
    from tsactl.device import paramfile  # noqa: PLC0415

    ps = paramfile.load(file)  # before connecting: a bad file never touches the board
    with connect(**conn) as board:
        paramfile.push(board, ps, file)
        if save:
            board.save_params()
    n = len(ps.global_) + sum(len(v) for v in ps.channels.values())
    click.echo(f"pushed {n} fields from {file}" + (" and saved to EEPROM" if save else " (not saved: tsactl params save)"))


@params.command("set")
@click.argument("assignments", nargs=-1, required=True, metavar="[global|channel.N] FIELD=VALUE...")
@click.option("--channel", "-c", "channels", type=click.IntRange(1, 4), multiple=True,
              help="The channel of the channel fields (repeat for several; or write channel.N before them).")
@link_options
@click.option("--save", is_flag=True, help="Also save to EEPROM afterwards.")
@handle_errors
def set_(assignments: tuple[str, ...], channels: tuple[int, ...], save: bool, **conn) -> None:
    """Change a few fields, e.g. `tsactl params set --channel 2 kp_v_per_rev=0.3 limit_max_rev=25`,
    with the checks of a file (field, type, range, then the cross-field rules against the board's
    values): nothing is written when any value is bad. The board checks again; a refused block
    keeps its old values."""
    from tsactl.device import paramfile  # noqa: PLC0415

    from tsactl.device.owner import LIVE_PARAMS, BoardBusy  # noqa: PLC0415

    ps = paramfile.from_assignments(assignments, channels)  # before connecting: a bad value never reaches the board
    with connect(**conn, attach=True) as board:  # while another process owns the board: through it
        owner = getattr(board, "owner", None)
        if owner:
            if save:
                raise BoardBusy(f"{owner.get('command')} (PID {owner.get('pid')}) owns the board: --save writes the "
                                "EEPROM, which waits for its end (then: tsactl params save)", owner)
            if not owner.get("passive"):
                click.echo(f"through PID {owner.get('pid')}: {owner.get('command')} (run {owner.get('run')}); "
                           f"live: {', '.join(LIVE_PARAMS['channel'])}, {', '.join(LIVE_PARAMS['global'])}")
        g, chans = paramfile.read_board(board)
        paramfile.validate(ps, g, chans, "params set")
        changes = [("global", k, g.get(k), v) for k, v in ps.global_.items()]
        changes += [(f"channel {ch}", k, chans[ch].get(k), v) for ch, vals in sorted(ps.channels.items())
                    for k, v in vals.items()]
        written: list[str] = []
        try:
            if ps.global_:
                board.set_params("global", ps.global_, base=g)
                written.append("global")
            for ch, values in sorted(ps.channels.items()):
                board.set_params("channel", values, channel=ch, base=chans[ch])
                written.append(f"channel {ch}")
        except Exception:
            if written:  # the board refused a later block: say which ones it took
                click.echo(f"written before the refusal: {', '.join(written)}", err=True)
            raise
        if save:
            board.save_params()
    for where, name, old, new in changes:
        click.echo(f"{where}: {name} {old:g} -> {new:g}")
    click.echo("saved to EEPROM" if save else "(not saved: tsactl params save)")


@params.command("pull")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@link_options
@handle_errors
def pull(file: Path, **conn) -> None:
    """Write the board's parameters to FILE (an existing file keeps its comments and layout)."""
    from tsactl.device import paramfile  # noqa: PLC0415

    with connect(**conn) as board:
        g, chans = paramfile.read_board(board)
    existing = file.read_text() if file.is_file() else None
    file.parent.mkdir(parents=True, exist_ok=True)
    file.write_text(paramfile.render(g, chans, existing=existing,
                                     header="tsactl parameter file pulled from the board (docs/parameters.md)"))
    click.echo(f"wrote {file}")


@params.command("save")
@link_options
@handle_errors
def save(**conn) -> None:
    """Save the active parameters to EEPROM (two alternating slots: a reset mid-save loses nothing)."""
    with connect(**conn) as board:
        board.save_params()
    click.echo("saved to EEPROM")


@params.command("defaults")
@link_options
@click.option("--save", is_flag=True, help="Also save the defaults to EEPROM.")
@handle_errors
def defaults(save: bool, **conn) -> None:
    """Load the firmware's defaults (the dissertation's values) into the active parameters."""
    with connect(**conn) as board:
        board.load_defaults()
        if save:
            board.save_params()
    click.echo("defaults loaded" + (" and saved" if save else " (not saved)"))


def register(group: click.Group) -> None:
    group.add_command(params)
