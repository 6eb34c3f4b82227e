"""`tsactl status`: the board's identity, link counters, positions, faults, the models it holds and
(on a direct link) its CPU, stack and encoder figures from DIAG."""

from __future__ import annotations

import click

from tsactl.commands._link_options import connect, emit, handle_errors, link_options


def fault_names(bits: int) -> list[str]:
    from tsactl.device import faults  # noqa: PLC0415

    return faults.names(bits)


def _text(d: dict) -> str:
    from tsactl.device.channels import CHANNEL_NUMBERS, channel_index  # noqa: PLC0415

    h, s = d["hello"], d["status"]
    lines = [f"board: protocol {h['protocol_version']}, build 0x{h['build_id']:08x}, boot #{h['boot_counter']}, "
             f"reset cause 0x{h['reset_cause']:02x}, params from {d['param_source']}",
             f"tick {s['tick']}, lease {'ok' if s['lease_ok'] else 'EXPIRED'}, stream ring {s['stream_free']} slots free ({s['stream_rows']} rows queued), "
             f"underruns {s['underruns']}",
             f"device link: {s['frames_ok']} frames ok, {s['crc_errors']} CRC errors, {s['rx_overruns']} overruns, "
             f"{s['duplicates']} duplicates"]
    if d.get("owner"):
        lines.insert(0, f"owned by PID {d['owner'].get('pid')}: {d['owner'].get('command')} (run {d['owner'].get('run')}); "
                        "answered through its link")
    models = d.get("models") or {}
    for ch in CHANNEL_NUMBERS:
        i = channel_index(ch)
        faults = ",".join(fault_names(s["faults"][i])) or "-"
        lines.append(f"channel {ch}: measured {s['measured_turns'][i]:9.4f} rev, setpoint {s['setpoint_turns'][i]:9.4f} rev, "
                     f"mode {'stream' if s['mode'][i] else 'hold'}, faults {faults}, model {model_text(models.get(ch, []))}")
    loop = d.get("bend_loop")
    if loop and loop["state"]:
        lines.append(bend_loop_text(loop))
    if d.get("diag"):
        lines.extend(diag_text(d["diag"]))
    if any(models.values()):
        lines.append("models are in the device's RAM only: a reset loses them (push again with tsactl model push)")
    return "\n".join(lines)


def bend_loop_text(loop: dict) -> str:
    """One line on the bending space's IMU loop (BEND_LOOP): its state bits, correction, error."""
    from tsactl.device import protocol as p  # noqa: PLC0415

    bits = [name for name, v in p.BEND_LOOP_BITS.items() if int(loop["state"]) & v]
    cx, cy = (v / 100.0 for v in loop["correction_centideg"])
    ex, ey = (v / 100.0 for v in loop["error_centideg"])
    return (f"IMU loop: {', '.join(bits)}; correction ({cx:.2f}, {cy:.2f}) deg, last error ({ex:.2f}, {ey:.2f}) deg "
            f"(bend-plane x, y), {loop['updates']} reports")


def diag_text(diag: dict) -> list[str]:
    """The device's own measure (DIAG, since the last GET_DIAG or boot): the control tick's cycles
    against its period, lost periods, the longest main-loop pass, the stack never touched, RAM,
    the receive ring's peak, dropped telemetry and impossible encoder transitions."""
    period = max(1, int(diag["tick_period_cycles"]))
    mean = diag["tick_cycles_sum"] / max(1, diag["tick_count"])
    worst = int(diag["tick_cycles_max"])
    errors = ",".join(str(int(e)) for e in diag["encoder_errors"])
    gap = int(diag["loop_gap_max_ticks"])
    return [f"device CPU over {diag['tick_count']} ticks: tick mean {mean:,.0f} cycles ({100.0 * mean / period:.1f} % of "
            f"the {period:,}-cycle period), max {worst:,} ({100.0 * worst / period:.1f} %), {diag['tick_overruns']} "
            f"periods lost, longest main-loop pass {gap} tick{'' if gap == 1 else 's'}",
            f"device memory: stack never touched {diag['stack_free_min']} B, static RAM {diag['ram_static']:,} B, "
            f"receive ring peak {diag['rx_ring_max']} B; telemetry frames dropped {diag['telemetry_dropped']}, "
            f"encoder errors {errors}"]


def model_text(models: list[dict]) -> str:
    """``Preisach L = 12`` / ``TCS table, 40 points`` / ``none`` for one channel's loaded models."""
    parts = [f"Preisach L = {m['levels']}" if m["kind"] == "preisach" else f"TCS table, {m['points']} points"
             for m in models]
    return " + ".join(parts) or "none"


@click.command("status")
@link_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@handle_errors
def status(as_json: bool, **conn) -> None:
    """Show the board's status (exit 4 when it does not answer)."""
    from tsactl.device import protocol as p  # noqa: PLC0415
    from tsactl.device.channels import CHANNEL_NUMBERS, channel_index  # noqa: PLC0415
    from tsactl.device.spaces import loaded_models  # noqa: PLC0415

    with connect(**conn, attach=True) as board:  # while a run owns the board: through that process
        st = board.status()
        held = loaded_models(board.models())  # GET_MODELS: the core build reports none
        data = {"url": board.url, "hello": board.hello, "status": st,
                "models": {ch: held.get(ch, []) for ch in CHANNEL_NUMBERS},
                "param_source": p.PARAM_SOURCES.get(st["param_source"], "?"),
                "faults": {ch: fault_names(st["faults"][channel_index(ch)]) for ch in CHANNEL_NUMBERS},
                "host_link": board.link.stats.as_dict(), "owner": getattr(board, "owner", None)}
        if hasattr(board, "bend_loop"):  # a direct link (the owner's socket does not forward these)
            data["bend_loop"] = board.bend_loop()
            data["diag"] = board.diag()  # reading DIAG starts the device's next measurement window
        emit(data, as_json, _text)


def register(group: click.Group) -> None:
    group.add_command(status)
