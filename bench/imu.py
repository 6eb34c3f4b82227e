"""`make bench` (module ``bench.imu``): cycles the firmware spends decoding one BNO080 rotation
vector report (imu.cpp decode_report: the quaternion to roll, pitch, yaw, bend and direction),
and in the TWI ISR, from PC samples of the simulated board (``bench.fwprofile``: build/tsasim-prof
running build/firmware-prof) over a hold at a 1 ms tick with the arm's IMU reporting every 10 ms
and the ADS1115 read at 860 SPS on the same bus. A sample counts for the decode when
decode_report is in its frame chain (inlined or called) and no interrupt vector is nearer the PC
(the tick and the other ISRs that interrupt it are theirs); the reports are the simulated part's
count over the same window. The TWI ISR's share is the fwprofile category's (the samples whose
innermost vector is TWI_vect); its bus events are counted from the two parts' transfers (a read or
write of n bytes: START, SLA, n bytes)."""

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
SENSOR_ADC0, SENSOR_ADS1115, SENSOR_IMU = 0x01, 0x02, 0x04
ADS_860_SPS = 7  # ads_data_rate code: one 2-byte read every 2 ticks
ADS_READ_EVENTS = 4  # START, SLA+R, two bytes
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
                                       "sensors_enabled": SENSOR_ADC0 | SENSOR_ADS1115 | SENSOR_IMU,
                                       "ads_data_rate": ADS_860_SPS})
            link.wait(0.5)  # identified, reports flowing
            imu0, ads0, c0 = sim.imu(), _ads_samples(link), sim.sim_time_s() * F_CPU_HZ
            link.wait(SIM_SECONDS)
            imu1, ads1, c1 = sim.imu(), _ads_samples(link), sim.sim_time_s() * F_CPU_HZ
            link.close()
        samples = fwprofile.load_samples(path, int(c0), int(c1))
        twi_share = fwprofile.profile(elf, samples, c1 - c0).fraction("TWI ISR")
    per_sample = (c1 - c0) / max(1, samples.size)
    decode = _inclusive(elf, samples, DECODE_FUNCTIONS) * per_sample
    reports = max(1, int(imu1["reports"]) - int(imu0["reports"]))
    imu_transfers = sum(int(imu1[k]) - int(imu0[k]) for k in ("reads", "writes", "naks"))
    if int(imu1["writes"]) != int(imu0["writes"]):
        raise RuntimeError("the IMU was written during the window: its bytes are not counted, restart the bench")
    events = (int(imu1["bytes_read"]) - int(imu0["bytes_read"]) + 2 * imu_transfers
              + ADS_READ_EVENTS * ((ads1 - ads0) & 0xFFFF))
    twi_cycles = twi_share * (c1 - c0)
    ms = (c1 - c0) / F_CPU_HZ * 1e3
    return [
        {"name": "fw_imu_decode_cycles_per_report", "value": decode / reports, "unit": "cycles"},
        {"name": "fw_imu_reports_per_s", "value": reports / ((c1 - c0) / F_CPU_HZ), "unit": "reports/s"},
        {"name": "fw_twi_isr_cycles_per_ms", "value": twi_cycles / ms, "unit": "cycles"},
        {"name": "fw_twi_events_per_ms", "value": events / ms, "unit": "events"},
        {"name": "fw_twi_isr_cycles_per_event", "value": twi_cycles / max(1, events), "unit": "cycles"},
    ]


def _ads_samples(link: SyncClient) -> int:
    """The firmware's ADS1115 read count (MODELS ads_samples, uint16)."""
    return int(link.call("get_models")["ads_samples"])


FIGURES: tuple[str, ...] = ("fw_imu_decode_cycles_per_report", "fw_imu_reports_per_s", "fw_twi_isr_cycles_per_ms",
                            "fw_twi_events_per_ms", "fw_twi_isr_cycles_per_event")


if __name__ == "__main__":
    for e in run():
        print(f"  {e['name']:<50} {e['value']:>12.6g} {e['unit']}")
