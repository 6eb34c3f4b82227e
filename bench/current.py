"""Cost of the G2 current sense in the control tick (docs/firmware.md "Motor current"), in the
simulator's cycles as the firmware measures its own tick (GET_DIAG): four channels holding
setpoints at a 1 kHz tick, telemetry every 10th tick, first with DRV8871 drivers (ADC0 alone in
the ADC round-robin), then with one and with four G2 channels (their CS lines join the
round-robin: one conversion a tick, each CS sample an estimate (V - offset) / (k D) with one
32-bit division, and the filter). The difference of the means is the current sense's cost. Last,
four G2 channels with the telemetry's current tail (global telemetry_current: 8 more bytes per
frame): its cost over the same four without it."""

from __future__ import annotations

from typing import Any

from tsactl.device.sync_client import SyncClient
from tsactl.simboard.harness import SimulatedBoard, project_root

CASES = (("drv8871", ()), ("g2_1ch", (3,)), ("g2_4ch", (0, 1, 2, 3)), ("g2_4ch_tail", (0, 1, 2, 3)))


def _hold_diag(elf: Any, g2_channels: tuple[int, ...], current_tail: bool = False) -> dict[str, Any]:
    with SimulatedBoard(elf=elf) as board:
        for c in g2_channels:
            board.set_params(c, driver=1)
        link = SyncClient(board.open_serial(timeout=0.02), keep_telemetry=False, device_time=board.sim_time_s)
        link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 0, "tick_period_us": 1000,
                                   "telemetry_current": 1 if current_tail else 0})
        for c in range(4):
            link.set_params("channel", {"limit_min_rev": -10000.0, "limit_max_rev": 10000.0, "stall_time_ms": 0,
                                        "driver_kind": 1 if c in g2_channels else 0}, channel=c)
        link.call("set_telemetry", decimation=10)
        link.call("set_setpoint", value=[20.0, -20.0, 10.0, -10.0], mask=0xF)
        link.wait(0.05)
        link.call("get_diag")
        link.wait(0.5)
        d = link.call("get_diag")
        link.close()
    return d


def run() -> list[dict]:
    elf = project_root() / "build" / "firmware" / "tsa_firmware.elf"
    out: list[dict] = []
    means: dict[str, float] = {}
    for tag, channels in CASES:
        d = _hold_diag(elf, channels, current_tail=tag.endswith("_tail"))
        means[tag] = d["tick_cycles_sum"] / max(1, d["tick_count"])
        out += [{"name": f"fw_tick_cycles_mean_hold_1khz_{tag}", "value": means[tag], "unit": "cycles"},
                {"name": f"fw_tick_cycles_max_hold_1khz_{tag}", "value": d["tick_cycles_max"], "unit": "cycles"}]
    for tag in ("g2_1ch", "g2_4ch"):
        out.append({"name": f"fw_current_sense_tick_cost_mean_{tag}", "value": means[tag] - means["drv8871"],
                    "unit": "cycles"})
    out.append({"name": "fw_current_tail_tick_cost_mean_g2_4ch", "value": means["g2_4ch_tail"] - means["g2_4ch"],
                "unit": "cycles"})
    return out


#: the names run() writes (bench/figure_names.txt lists those of every module)
FIGURES: tuple[str, ...] = (
    *(f"{name}_{tag}" for tag, _ in CASES for name in ("fw_tick_cycles_mean_hold_1khz", "fw_tick_cycles_max_hold_1khz")),
    "fw_current_sense_tick_cost_mean_g2_1ch", "fw_current_sense_tick_cost_mean_g2_4ch",
    "fw_current_tail_tick_cost_mean_g2_4ch",
)
