"""Firmware benchmarks, measured in the simulator's cycles (never wall time).

* control tick cycles (mean, max) with four channels active at a 1 kHz tick, measured by the
  firmware itself (timer 1 counts from the compare match to the end of the tick ISR; GET_DIAG);
* CPU load: tick cycles / tick period, and the whole-CPU busy share from the firmware's sleep
  accounting;
* encoder edge rate per channel, all four channels at once, at which the first count is lost
  (plant speed swept; firmware count compared with the simulator's true count);
* worst-case UART RX interrupt latency (the simulator watches the RX vector) under streaming load;
* flash and static RAM (avr-size), stack high-water mark (stack painting, GET_DIAG);
* simulator speed versus real time.
"""

from __future__ import annotations

import math
import re
import subprocess
from pathlib import Path
from typing import Any

from tsactl.device import protocol as p
from tsactl.device.sync_client import SyncClient
from tsactl.simboard.harness import SimulatedBoard, project_root

RAM_BYTES = 8192
FLASH_BYTES = 262144
CPR = 2500
MODEL_STREAM_TICKS_US = (16000, 8000)  # the experiments' tick on the simulated board, the default
EDGE_RATES = [5_000, 10_000, 20_000, 30_000, 40_000, 50_000, 60_000, 80_000]
SENSOR_ADC0, SENSOR_ADS1115, SENSOR_IMU = 0x01, 0x02, 0x04  # sensors_enabled bits


def _link(board: SimulatedBoard) -> SyncClient:
    """The minimal synchronous client on UART0, timed by simulated time, telemetry not kept."""
    return SyncClient(board.open_serial(timeout=0.02), keep_telemetry=False, device_time=board.sim_time_s)


def _sizes(elf: Path) -> tuple[int, int]:
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True, check=True).stdout
    sec = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out, re.M)}
    flash = sec.get(".text", 0) + sec.get(".data", 0)
    ram = sec.get(".data", 0) + sec.get(".bss", 0) + sec.get(".noinit", 0)
    return flash, ram


def _setup_1khz(link: SyncClient) -> None:
    link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0, "tick_period_us": 1000})
    for c in range(4):
        link.set_params("channel", {"limit_min_rev": -10000.0, "limit_max_rev": 10000.0, "stall_time_ms": 0}, channel=c)


def _diag_figures(d: dict[str, Any], tag: str) -> list[dict]:
    mean = d["tick_cycles_sum"] / max(1, d["tick_count"])
    window = d["tick_count"] * d["tick_period_cycles"]
    busy = 100.0 * (1.0 - d["sleep_cycles"] / window) if window else math.nan
    return [
        {"name": f"fw_tick_cycles_mean_4ch_1khz_{tag}", "value": mean, "unit": "cycles"},
        {"name": f"fw_tick_cycles_max_4ch_1khz_{tag}", "value": d["tick_cycles_max"], "unit": "cycles"},
        {"name": f"fw_tick_cpu_load_4ch_1khz_{tag}", "value": 100.0 * mean / d["tick_period_cycles"], "unit": "%"},
        {"name": f"fw_cpu_busy_4ch_1khz_{tag}", "value": busy, "unit": "%"},
    ]


def start_hold_phase(link: Any) -> None:
    """Phase "hold" (the budget's fw_tick_cpu_load_4ch_1khz_hold): four channels at 1 kHz moving to
    hold setpoints (efforts not saturated, encoders counting), telemetry every 10th tick; the
    diagnostic counters read once, so the next get_diag measures from here."""
    _setup_1khz(link)
    link.call("set_telemetry", decimation=10)
    link.call("set_setpoint", value=[20.0, -20.0, 10.0, -10.0], mask=0xF)
    link.wait(0.05)
    link.call("get_diag")


def _tick_figures(elf: Path) -> list[dict]:
    with SimulatedBoard(elf=elf) as board:
        link = _link(board)
        start_hold_phase(link)
        link.wait(0.5)
        hold = link.call("get_diag")
        # Phase "telemetry": telemetry at every tick, no commands: what the UART carries.
        link.call("set_telemetry", decimation=1)
        link.call("get_diag")
        u0, s0 = board.stats()["uart"]["from_avr"], board.sim_time_s()
        link.wait(0.5)
        tele = link.call("get_diag")
        u1, s1 = board.stats()["uart"]["from_avr"], board.sim_time_s()
        # Phase "stream": a streamed ramp (new setpoint every tick) and telemetry at every tick,
        # the heaviest regular load; the line saturates, replies keep priority.
        link.call("set_telemetry", decimation=1)
        board.command("stats", reset_latency=True)
        from_avr0 = board.stats()["uart"]["from_avr"]
        t0 = board.sim_time_s()
        link.call("get_diag")
        k = 0
        row0 = int(link.call("get_status")["stream_next_row"])  # the device's running row index
        while board.sim_time_s() < t0 + 1.0:
            rows = [[0.002 * (k + r) * (1 + c) for c in range(4)] for r in range(p.STREAM_MAX_TICKS)]
            ack = link.call("stream_setpoints", rows=p.STREAM_MAX_TICKS, mask=0xF, first_row=(row0 + k) & 0xFFFF,
                            value=rows)
            k += p.STREAM_MAX_TICKS
            if ack["free_slots"] < 2 * p.STREAM_MAX_TICKS:
                link.wait(0.01)
        stream = link.call("get_diag")
        stats = board.stats()
        t1 = board.sim_time_s()
        link.close()
    tx_rate = (stats["uart"]["from_avr"] - from_avr0) / (t1 - t0)
    stack_used = RAM_BYTES - stream["ram_static"] - stream["stack_free_min"]
    return _diag_figures(hold, "hold") + _diag_figures(tele, "telemetry") + _diag_figures(stream, "stream_telemetry") + [
        {"name": "sim_uart_tx_throughput_1mbaud", "value": (u1 - u0) / (s1 - s0), "unit": "bytes/s"},
        {"name": "fw_setpoint_rows_streamed_per_s_bench_client", "value": k / (t1 - t0), "unit": "rows/s"},
        {"name": "fw_telemetry_dropped_line_full", "value": stream["telemetry_dropped"], "unit": "frames"},
        {"name": "fw_uart_tx_during_stream_telemetry", "value": tx_rate, "unit": "bytes/s"},
        {"name": "fw_tick_overruns", "value": stream["tick_overruns"], "unit": "ticks"},
        {"name": "fw_stack_high_water", "value": stack_used, "unit": "bytes"},
        {"name": "fw_stack_never_touched", "value": stream["stack_free_min"], "unit": "bytes"},
        {"name": "fw_uart_rx_latency_max", "value": stats["uart"]["rx_latency_max_cycles"], "unit": "cycles"},
        {"name": "fw_uart_rx_latency_max_us", "value": stats["uart"]["rx_latency_max_cycles"] / 16.0, "unit": "us"},
        {"name": "fw_rx_ring_high_water", "value": stream["rx_ring_max"], "unit": "bytes"},
        {"name": "sim_speed_vs_real_time_fw", "value": stats["speed_ratio"], "unit": "x"},
    ]


def _edge_sweep(elf: Path) -> list[dict]:
    first_loss = math.nan
    best = 0
    with SimulatedBoard(elf=elf) as board:
        link = _link(board)
        _setup_1khz(link)
        sign = 1.0
        for rate in EDGE_RATES:
            rev_s = sign * rate / CPR
            for c in range(4):
                board.set_speed(c, rev_s)
            board.wait_sim_time(0.25)
            for c in range(4):
                board.set_speed(c, 0.0)
            board.wait_sim_time(0.01)
            truth = board.stats()["counts"]
            st = link.call("get_status")
            d = link.call("get_diag")
            fw = [round(t * CPR) for t in st["measured_turns"]]
            lost = any(a != b for a, b in zip(fw, truth)) or any(d["encoder_errors"])
            if lost:
                first_loss = rate
                break
            best = rate
            sign = -sign
        link.close()
    return [
        {"name": "fw_encoder_max_lossless_edge_rate_4ch", "value": best, "unit": "edges/s per channel"},
        {"name": "fw_encoder_first_loss_edge_rate_4ch", "value": first_loss, "unit": "edges/s per channel"},
    ]


def _bench_preisach_model(levels: int = 15) -> Any:
    """A smooth case-1 density at the device's largest L (m = 1) on [0, 26] turns."""
    import numpy as np

    from tsactl.models.preisach import PreisachModel, cell_rows_cols, plane_geometry

    i_lo, edge = plane_geometry(levels, 1, 0.0, 26.0)
    r, c = cell_rows_cols(levels)
    a, b = i_lo + (r - 0.5) * edge, i_lo + (c - 0.5) * edge
    dens = np.exp(-0.5 * ((a - b) / 5.0) ** 2) * 0.05 + np.where(c <= 1, 0.02, 0.0)
    return PreisachModel(levels, 1, 0.0, 26.0, 1, dens, bias=2.0)


def _bench_tcs_lut(theta_start_turns: float) -> tuple[Any, float, float]:
    """The TCS table of the model benchmarks (coil model 3, 96 points from theta_start_turns) and
    its contraction range."""
    from tsactl.models import tcs
    from tsactl.native._tsa_c import ffi, lib

    m = ffi.new("tsa_coil_model_t *")
    lib.tsa_coil_model3_init(m, 9, 32.0, 38.7, 0.0107, math.radians(13.5))
    twist = ffi.new("tsa_kin_params_t *")
    twist.L0_m, twist.r0_m, twist.variable_radius = 0.21, 6.4e-4, 0
    stroke = ffi.new("tsa_coil_stroke_t *")
    lib.tsa_coil_stroke_init(stroke, twist, m)
    lut = tcs.build_lut(stroke, 96, theta_start_turns)
    return lut, float(lut.contraction_m[0]), float(lut.contraction_m[lut.n_points - 1])


def _model_figures(elf: Path) -> list[dict]:
    """Tick cycles with a hysteretic channel (0, Preisach L = 15: exact inverse on each new
    setpoint, state fed at the telemetry rate) and a TCS channel (3, lookup every tick) active,
    the other two moving to hold setpoints; 1 kHz tick, telemetry every 10th tick; new desired
    values every 40 ms on both model channels."""
    from tsactl.native._tsa_c import ffi, lib
    from tsactl.device.board import preisach_model_bytes

    lut, c_lo, c_hi = _bench_tcs_lut(25.0)
    uploads = [(int(lib.TSA_MODEL_KIND_PREISACH), 0, preisach_model_bytes(_bench_preisach_model())),
               (int(lib.TSA_MODEL_KIND_TCS_LUT), 3, bytes(ffi.buffer(lut)))]
    with SimulatedBoard(elf=elf, channel_plants={0: "finger", 3: "tcs"}) as board:
        link = _link(board)
        _setup_1khz(link)
        link.set_params("channel", {"setpoint_space": p.SETPOINT_SPACES["hysteretic"], "kp_v_per_rev": 8.0}, channel=0)
        link.set_params("channel", {"setpoint_space": p.SETPOINT_SPACES["tcs_contraction"], "kp_v_per_rev": 8.0}, channel=3)
        step = int(lib.TSA_MODEL_CHUNK_MAX_BYTES)
        for kind, ch, data in uploads:
            for off in range(0, len(data), step):
                part = data[off : off + step]
                link.call("model_chunk", offset=off, len=len(part), data=part + bytes(step - len(part)))
            link.call("model_commit", kind=kind, channel=ch, size=len(data))
        link.call("set_telemetry", decimation=10)
        link.call("set_setpoint", value=[20.0, -20.0, 10.0, c_lo], mask=0xF)
        link.wait(0.05)
        link.call("get_diag")
        rng = __import__("random").Random(3)
        for _ in range(25):
            link.call("set_setpoint", value=[rng.uniform(5.0, 40.0), 0.0, 0.0, rng.uniform(c_lo, c_hi)], mask=0x9)
            link.wait(0.04)
        d = link.call("get_diag")
        link.close()
    out = _diag_figures(d, "models")
    out += [
        {"name": "fw_tick_overruns_models_1khz", "value": d["tick_overruns"], "unit": "ticks"},
        {"name": "fw_stack_never_touched_models", "value": d["stack_free_min"], "unit": "bytes"},
    ]
    return out


def _model_stream_figures(elf: Path) -> list[dict]:
    """Tick cycles while streaming desired values in both model spaces at once (the finger,
    channel 0, in the hysteretic space: a Preisach L = 15 inverse on every new row, the state fed
    every tick; the TCS, channel 3, in the contraction space: a lookup every tick) plus a turns
    channel, telemetry every tick, at the tick periods the experiments use (16 ms on the
    simulated board, the 8 ms default)."""
    import numpy as np

    from tsactl.device.board import Board
    from tsactl.models.preisach import PreisachOperator
    from tsactl.runs.trajectory import Trajectory

    lut, c_lo, c_hi = _bench_tcs_lut(0.0)
    out: list[dict] = []
    for tick_us in MODEL_STREAM_TICKS_US:
        with SimulatedBoard(elf=elf, channel_plants={0: "finger", 3: "tcs"}) as board:
            with Board.connect(board.url, reply_timeout_s=5.0) as dev:
                dev.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 1, "tick_period_us": tick_us})
                dev.set_telemetry(1)
                dev.set_params("channel", {"setpoint_space": p.SETPOINT_SPACES["hysteretic"], "kp_v_per_rev": 8.0,
                                           "limit_min_rev": -0.5, "limit_max_rev": 26.5, "stall_time_ms": 0}, channel=1)
                dev.set_params("channel", {"setpoint_space": p.SETPOINT_SPACES["tcs_contraction"],
                                           "kp_v_per_rev": 3.0, "limit_min_rev": -1.0, "limit_max_rev": 40.0,
                                           "stall_time_ms": 0}, channel=4)
                dev.upload_preisach(_bench_preisach_model(), 1)
                dev.upload_tcs_lut(lut, 4)
                period = tick_us * 1e-6
                t = np.arange(0.0, 6.0, period)
                host = PreisachOperator(_bench_preisach_model())
                lo, hi = host.output, host.step(26.0)
                # a new desired value every tick, inside the output range from the untouched state
                angle = lo + (hi - lo) * (0.5 + 0.4 * np.sin(2 * np.pi * 0.4 * t))
                rows = np.column_stack([angle, np.linspace(0.0, 3.0, t.size),
                                        np.linspace(c_lo + 1e-4, c_lo + 0.3 * (c_hi - c_lo), t.size)])
                dev.diag()  # a fresh window
                res = dev.stream(Trajectory(t, rows, (1, 2, 4), "mixed", "hold"), pipeline=2, wall_timeout_s=120.0)
                d = dev.diag()
        mean = d["tick_cycles_sum"] / max(1, d["tick_count"])
        tag = f"{tick_us // 1000}ms"
        out += [
            {"name": f"fw_tick_cycles_mean_model_streams_{tag}", "value": mean, "unit": "cycles"},
            {"name": f"fw_tick_cycles_max_model_streams_{tag}", "value": d["tick_cycles_max"], "unit": "cycles"},
            {"name": f"fw_tick_load_max_model_streams_{tag}",
             "value": 100.0 * d["tick_cycles_max"] / d["tick_period_cycles"], "unit": "%"},
            {"name": f"fw_tick_overruns_model_streams_{tag}", "value": d["tick_overruns"], "unit": "ticks"},
            {"name": f"fw_stream_underruns_model_streams_{tag}", "value": res.underruns, "unit": "ticks"},
        ]
    return out


def _bend_stream_figures(elf: Path, imu: bool = False) -> list[dict]:
    """Tick cycles while the arm's three channels stream in the bending space at a 1 ms tick
    (each row turned into turns by the device's inverse in the main loop when it arrives; the tick
    plays turns rows), telemetry every 10th tick, a host streaming as fast as acknowledged; with
    ``imu`` the BNO080 on as well (ADC0, ADS1115 and IMU: its reads' TWI interrupts nest in the
    tick), the figures named ``..._bend_stream_imu_1khz``."""
    import numpy as np

    from tsactl.device.board import Board
    from tsactl.runs.trajectory import Trajectory
    from tsactl.simboard.harness import ARM_PLANTS

    with SimulatedBoard(elf=elf, channel_plants=ARM_PLANTS) as board:
        with Board.connect(board.url, reply_timeout_s=5.0) as dev:
            sensors = {"sensors_enabled": SENSOR_ADC0 | SENSOR_ADS1115 | SENSOR_IMU} if imu else {}
            dev.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 10, "tick_period_us": 1000,
                                      **sensors})
            dev.set_telemetry(10)
            dev.set_bend_space()
            t = np.arange(0.0, 3.0, 0.001)
            rows = np.column_stack([0.5 + 0.4 * np.sin(2 * np.pi * 0.5 * t), 1.0 + 0.5 * np.sin(2 * np.pi * 0.3 * t),
                                    np.zeros_like(t)])
            d0 = dev.diag()  # a fresh window
            res = dev.stream(Trajectory(t, rows, (1, 2, 3), "bend_rad", "hold"), wall_timeout_s=120.0)
            d = dev.diag()
    mean = d["tick_cycles_sum"] / max(1, d["tick_count"])
    tag = "bend_stream_imu_1khz" if imu else "bend_stream_1khz"
    # The main loop's cycles: the window's less the tick's and the sleep's (ISR time inside a sleep
    # span counts as sleep); the rows a second the device could take: what the tick leaves, over them.
    window = 16000.0 * ((d["tick"] - d0["tick"]) & 0xFFFFFFFF)
    main = max(1.0, window - d["tick_cycles_sum"] - d["sleep_cycles"])
    return [
        {"name": f"fw_main_cycles_per_row_{tag}", "value": main / len(t), "unit": "cycles"},
        {"name": f"fw_rows_per_s_capacity_{tag}",
         "value": 1000.0 * (window - d["tick_cycles_sum"]) / main * len(t) / max(1.0, window / 16000.0),
         "unit": "rows/s"},
        {"name": f"fw_stack_never_touched_{tag}", "value": d["stack_free_min"], "unit": "bytes"},
        {"name": f"fw_tick_cycles_mean_{tag}", "value": mean, "unit": "cycles"},
        {"name": f"fw_tick_cycles_max_{tag}", "value": d["tick_cycles_max"], "unit": "cycles"},
        {"name": f"fw_tick_load_max_{tag}", "value": 100.0 * d["tick_cycles_max"] / 16000.0, "unit": "%"},
        {"name": f"fw_tick_overruns_{tag}", "value": d["tick_overruns"], "unit": "ticks"},
        {"name": f"fw_stream_underruns_{tag}", "value": res.underruns, "unit": "ticks"},
    ]


def run() -> list[dict]:
    elf = project_root() / "build" / "firmware" / "tsa_firmware.elf"
    flash, ram = _sizes(elf)
    out = [
        {"name": "fw_flash", "value": flash, "unit": "bytes"},
        {"name": "fw_flash_percent", "value": 100.0 * flash / FLASH_BYTES, "unit": "%"},
        {"name": "fw_static_ram", "value": ram, "unit": "bytes"},
        {"name": "fw_static_ram_percent", "value": 100.0 * ram / RAM_BYTES, "unit": "%"},
    ]
    out += _tick_figures(elf)
    out += _model_figures(elf)
    out += _model_stream_figures(elf)
    out += _bend_stream_figures(elf)
    out += _bend_stream_figures(elf, imu=True)
    out += _edge_sweep(elf)
    return out


#: the names run() writes (bench/figure_names.txt lists those of every module)
FIGURES: tuple[str, ...] = (
    "fw_flash", "fw_flash_percent", "fw_static_ram", "fw_static_ram_percent",
    *(f"{name}_{tag}" for tag in ("hold", "telemetry", "stream_telemetry", "models") for name in (
        "fw_tick_cycles_mean_4ch_1khz", "fw_tick_cycles_max_4ch_1khz", "fw_tick_cpu_load_4ch_1khz",
        "fw_cpu_busy_4ch_1khz")),
    "sim_uart_tx_throughput_1mbaud", "fw_setpoint_rows_streamed_per_s_bench_client", "fw_telemetry_dropped_line_full",
    "fw_uart_tx_during_stream_telemetry", "fw_tick_overruns", "fw_stack_high_water", "fw_stack_never_touched",
    "fw_uart_rx_latency_max", "fw_uart_rx_latency_max_us", "fw_rx_ring_high_water", "sim_speed_vs_real_time_fw",
    "fw_tick_overruns_models_1khz", "fw_stack_never_touched_models",
    *(f"{name}_{tick_us // 1000}ms" for tick_us in MODEL_STREAM_TICKS_US for name in (
        "fw_tick_cycles_mean_model_streams", "fw_tick_cycles_max_model_streams", "fw_tick_load_max_model_streams",
        "fw_tick_overruns_model_streams", "fw_stream_underruns_model_streams")),
    "fw_encoder_max_lossless_edge_rate_4ch", "fw_encoder_first_loss_edge_rate_4ch",
    *(f"{name}_{tag}" for tag in ("bend_stream_1khz", "bend_stream_imu_1khz") for name in (
        "fw_tick_cycles_mean", "fw_tick_cycles_max", "fw_tick_load_max", "fw_tick_overruns", "fw_stream_underruns",
        "fw_main_cycles_per_row", "fw_rows_per_s_capacity", "fw_stack_never_touched")),
)
