"""`make bench` (module ``bench.bend_loop``): cycles the firmware spends on one IMU report in the
bending space's IMU loop (bend_loop.cpp update: the forward model of the held targets and the two
inverses through bend::to_turns), from PC samples of the simulated board (``bench.fwprofile``:
build/tsasim-prof running build/firmware-prof) over a bending hold at a 1 ms tick with the loop
integrating; and how many of the part's reports a second the loop used (GET_BEND_LOOP updates).
A sample counts for the loop when update is in its frame chain and no interrupt vector is nearer
the PC (bench.imu's rule)."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from bench import fwprofile
from bench.imu import _inclusive
from tsactl.device import protocol as p
from tsactl.device.sync_client import SyncClient
from tsactl.simboard.harness import ARM_PLANTS, SimulatedBoard, project_root

SIM_SECONDS = 3.0
F_CPU_HZ = 16e6
SENSOR_IMU = 0x04
LOOP_FUNCTIONS = ("update",)


def run() -> list[dict]:
    root = project_root()
    elf = root / "build" / "firmware-prof" / "tsa_firmware.elf"
    harness = root / "build" / "tsasim-prof"
    for need, rule in ((elf, "firmware-prof"), (harness, "sim-prof")):
        if not need.is_file():
            raise FileNotFoundError(f"{need} is missing: build it with `make {rule}`")
    sys.setswitchinterval(0.0005)
    with tempfile.TemporaryDirectory(prefix="tsa-bendloopprof-") as tmp:
        path = Path(tmp) / "samples.bin"
        os.environ["TSA_PCPROF_OUT"] = str(path)
        try:
            sim = SimulatedBoard(elf, harness=harness, channel_plants=ARM_PLANTS).start()
        finally:
            del os.environ["TSA_PCPROF_OUT"]
        with sim:
            link = SyncClient(sim.open_serial(timeout=0.02), keep_telemetry=False, device_time=sim.sim_time_s)
            link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 10, "tick_period_us": 1000,
                                       "sensors_enabled": SENSOR_IMU})
            for ch in (0, 1, 2):
                link.set_params("channel", {"stall_time_ms": 0, "kp_v_per_rev": 3.6, "limit_min_rev": -1.0,
                                            "limit_max_rev": 21.0, "setpoint_space": p.SETPOINT_SPACES["bend"]},
                                channel=ch)
            link.wait(0.5)  # identified, reports flowing
            # integrating from the first report (no settle wait) at a bend the seeded IMU error moves
            link.set_params("bend", {"enabled": 1, "settle_ms": 0, "settle_rev": 0.0})
            link.call("set_setpoint", value=[0.5, 0.7, 0.0, 0.0], mask=0x7)
            link.wait(0.5)
            u0, c0 = int(link.call("get_bend_loop")["updates"]), sim.sim_time_s() * F_CPU_HZ
            link.wait(SIM_SECONDS)
            u1, c1 = int(link.call("get_bend_loop")["updates"]), sim.sim_time_s() * F_CPU_HZ
            link.close()
        samples = fwprofile.load_samples(path, int(c0), int(c1))
    per_sample = (c1 - c0) / max(1, samples.size)
    used = max(1, (u1 - u0) & 0xFFFF)
    loop = _inclusive(elf, samples, LOOP_FUNCTIONS) * per_sample
    return [
        {"name": "fw_bend_loop_cycles_per_report", "value": loop / used, "unit": "cycles"},
        {"name": "fw_bend_loop_reports_used_per_s", "value": used / ((c1 - c0) / F_CPU_HZ), "unit": "reports/s"},
    ]


FIGURES: tuple[str, ...] = ("fw_bend_loop_cycles_per_report", "fw_bend_loop_reports_used_per_s")


if __name__ == "__main__":
    for e in run():
        print(f"  {e['name']:<50} {e['value']:>12.6g} {e['unit']}")
