"""`make bench` (module ``bench.imu``): cycles the firmware spends decoding one BNO080 rotation
vector report (imu.cpp decode_report: the quaternion to roll, pitch, yaw, bend and direction),
from PC samples of the simulated board (``bench.fwprofile``: build/tsasim-prof running
build/firmware-prof) over a hold at a 1 ms tick with the arm's IMU reporting every 10 ms. A sample
counts for the decode when decode_report is in its frame chain (inlined or called) and no
interrupt vector is nearer the PC (the tick and the other ISRs that interrupt it are theirs); the
reports are the simulated part's count over the same window."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from bench import fwprofile
from tsactl.device.sync_client import SyncClient
from tsactl.simboard.harness import ARM_PLANTS

SIM_SECONDS = 3.0
F_CPU_HZ = 16e6
SENSOR_ADC0, SENSOR_IMU = 0x01, 0x04
DECODE_FUNCTIONS = ("decode_report",)


def _inclusive(elf: Path, samples: np.ndarray, functions: tuple[str, ...]) -> int:
    """Samples with one of ``functions`` anywhere in their frame chain (the PC's inline chain
    and those of the return addresses)."""
    pcs = samples["pc"].astype(np.int64) * 2
    rets = samples["ret"].astype(np.int64) * 2 - 2
    addrs = sorted(set(np.unique(pcs).tolist()) | set(np.unique(rets[rets > 0]).tolist()))
    chains = fwprofile.inline_chains(elf, addrs)
    n = 0
    for pc, row in zip(pcs.tolist(), rets.tolist()):
        chain = list(chains.get(pc, []))
        for r in row:
            if r > 0:
                chain += chains.get(r, [])
        for fn in chain:  # innermost first: an interrupt that came during the decode is not the decode's
            if fn.startswith("__vector"):
                break
            if fn in functions:
                n += 1
                break
    return n


def run() -> list[dict]:
    sys.setswitchinterval(0.0005)
    with tempfile.TemporaryDirectory(prefix="tsa-imuprof-") as tmp:
        path = Path(tmp) / "samples.bin"
        elf, sim = fwprofile.start_profiled_board(path, channel_plants=ARM_PLANTS)
        with sim:
            link = SyncClient(sim.open_serial(timeout=0.02), keep_telemetry=False, device_time=sim.sim_time_s)
            link.set_params("global", {"lease_timeout_ms": 0, "telemetry_decimation": 10, "tick_period_us": 1000,
                                       "sensors_enabled": SENSOR_ADC0 | SENSOR_IMU})
            link.wait(0.5)  # identified, reports flowing
            r0, c0 = int(sim.imu()["reports"]), sim.sim_time_s() * F_CPU_HZ
            link.wait(SIM_SECONDS)
            r1, c1 = int(sim.imu()["reports"]), sim.sim_time_s() * F_CPU_HZ
            link.close()
        samples = fwprofile.load_samples(path, int(c0), int(c1))
    per_sample = (c1 - c0) / max(1, samples.size)
    decode = _inclusive(elf, samples, DECODE_FUNCTIONS) * per_sample
    reports = max(1, r1 - r0)
    return [
        {"name": "fw_imu_decode_cycles_per_report", "value": decode / reports, "unit": "cycles"},
        {"name": "fw_imu_reports_per_s", "value": reports / ((c1 - c0) / F_CPU_HZ), "unit": "reports/s"},
    ]


FIGURES: tuple[str, ...] = ("fw_imu_decode_cycles_per_report", "fw_imu_reports_per_s")


if __name__ == "__main__":
    for e in run():
        print(f"  {e['name']:<50} {e['value']:>12.6g} {e['unit']}")
