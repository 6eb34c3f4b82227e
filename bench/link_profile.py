"""`make bench` (module ``bench.link_profile``): where the device's cycles go while it
streams four-channel setpoints at 1 kHz with telemetry every tick at 1,000,000 baud (the
bench_link configuration), from PC samples of the simulated board (``bench.fwprofile``):
share of all cycles and cycles per 1 ms tick for each category (TX ISR, RX ISR, tick, CRC,
telemetry, stream parsing, sleep...), plus the busiest functions."""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench import fwprofile
from bench.link import TICK_US, four_channel_sine, prepare
from tsactl.device.board import Board
from tsactl.device.link import LinkError

SIM_SECONDS = 12.0
F_CPU_HZ = 16e6
PIPELINE = 4
TOP_FUNCTIONS = 12
TAG = "link.profile"


def _measure(profile_path: Path) -> tuple[Path, float, float, int]:
    elf, sim = fwprofile.start_profiled_board(profile_path, realtime=True)
    with sim:
        with Board.connect(sim.url, reset=False) as board:
            prepare(board)
            traj = four_channel_sine(SIM_SECONDS)
            s0 = sim.sim_time_s()
            rows = 0
            try:
                rows = board.stream(traj, pipeline=PIPELINE).rows_sent
            except LinkError as exc:
                print(f"  bench_link_profile: stream failed: {exc}", file=sys.stderr, flush=True)
            s1 = sim.sim_time_s()
    return elf, s0 * F_CPU_HZ, s1 * F_CPU_HZ, rows


def run(keep: Path | None = None) -> list[dict]:
    """Figures; ``keep``: also save the raw samples there (``python -m bench.link_profile
    --keep FILE``; ``--from FILE`` analyses saved samples again)."""
    sys.setswitchinterval(0.0005)
    with tempfile.TemporaryDirectory(prefix="tsa-pcprof-") as tmp:
        path = Path(tmp) / "samples.bin"
        elf, c0, c1, rows = _measure(path)
        if keep is not None:
            shutil.copyfile(path, keep)
            Path(f"{keep}.window").write_text(f"{c0} {c1} {rows}\n")
        samples = fwprofile.load_samples(path, int(c0), int(c1))
    return _figures(elf, samples, c0, c1, rows)


def _figures(elf: Path, samples: np.ndarray, c0: float, c1: float, rows: int) -> list[dict]:
    prof = fwprofile.profile(elf, samples, c1 - c0)
    ticks = (c1 - c0) / (F_CPU_HZ * TICK_US * 1e-6)
    tag = TAG
    out = [{"name": f"{tag}.samples", "value": prof.samples, "unit": "samples"},
           {"name": f"{tag}.rows_per_sim_s", "value": rows / ((c1 - c0) / F_CPU_HZ), "unit": "rows/s"}]
    for name, n in sorted(prof.by_category.items(), key=lambda kv: -kv[1]):
        share = n / prof.samples
        out.append({"name": f"{tag}.{name}", "value": share * 100.0, "unit": "% of cycles"})
        out.append({"name": f"{tag}.{name} per tick", "value": share * (c1 - c0) / ticks, "unit": "cycles/tick"})
    for name, n in sorted(prof.by_function.items(), key=lambda kv: -kv[1])[:TOP_FUNCTIONS]:
        out.append({"name": f"{tag}.fn.{name}", "value": n / prof.samples * 100.0, "unit": "% of cycles (self)"})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.link_profile")
    parser.add_argument("--keep", type=Path, help="save the raw samples (and FILE.window) here")
    parser.add_argument("--from", dest="source", type=Path, help="analyse samples saved by --keep instead of running")
    args = parser.parse_args(argv)
    if args.source is not None:
        c0, c1, rows = (float(v) for v in Path(f"{args.source}.window").read_text().split())
        elf = fwprofile.profiling_elf()
        entries = _figures(elf, fwprofile.load_samples(args.source, int(c0), int(c1)), c0, c1, int(rows))
    else:
        entries = run(args.keep)
    for e in entries:
        print(f"  {e['name']:<70} {e['value']:>10.4g} {e['unit']}")
    return 0


#: the names run() writes (bench/figure_names.txt lists those of every module): a category
#: appears when it has samples; ``<function>`` stands for each of the TOP_FUNCTIONS busiest
FIGURES: tuple[str, ...] = (
    f"{TAG}.samples", f"{TAG}.rows_per_sim_s",
    *(f"{TAG}.{name}{suffix}" for name in (*(c for c, _ in fwprofile.CATEGORIES), fwprofile.SLEEP, fwprofile.UNKNOWN)
      for suffix in ("", " per tick")),
    f"{TAG}.fn.<function>",
)


if __name__ == "__main__":
    sys.exit(main())
