"""Where the plain-hold tick's cycles go (``.venv/bin/python -m bench.hold_profile``; not part of
``make bench``): the hold phase of bench.firmware (four channels moving to hold setpoints, 1 kHz
tick, telemetry every 10th tick) on ``build/tsasim-prof`` and ``build/firmware-prof`` (``make
sim-prof firmware-prof``), PC samples every 37 cycles (bench.fwprofile), and of those the ones
inside a tick: from the first to the last sample of the tick ISR's own code, the
interrupts nested in it included, as the firmware's own tick timing counts them. Prints the
firmware's tick mean (GET_DIAG) and the cycles per tick of each part."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from bench import fwprofile
from bench.firmware import _link, start_hold_phase
from tsactl.simboard.harness import SimulatedBoard, project_root

F_CPU_HZ = 16e6
PERIOD_CYCLES = 16000  # the 1 kHz tick
SAMPLE_PERIOD = 37     # cycles between samples (prime)
TICK_ISR = "__vector_17"

#: The telemetry frame: built and queued by the tick interrupt after the tick's timing, so in the
#: windows (they run on to the ISR's exit) but not in the firmware's tick figure.
TELEMETRY_PART = "telemetry frame (every 10th tick; after the tick's timing)"

#: (part, functions), the innermost frame that matches decides (names as bench.fwprofile's)
PARTS: list[tuple[str, tuple[str, ...]]] = [
    ("encoder ISR (nested)", ("__vector_9",)),
    ("UART ISRs (nested)", ("__vector_25", "__vector_26")),
    ("TWI ISR (nested)", ("__vector_39",)),
    (TELEMETRY_PART, ("build_telemetry", "control::internal::send_telemetry", "tsa_crc32", "uart::*")),
    ("control law (control_channel, P term, outputs)", ("control_channel", "q16_mul_round", "output", "motor::*",
                                                         "adaptive::tick", "models::tick_target")),
    ("sensors, heater, model feed", ("sensors::*", "adc_inputs", "heater::*", "models::*", "current::*", "twi::*",
                                     "imu::*")),
    ("encoder snapshot", ("encoder::*",)),
    ("tick frame (entry, exit, lease, timing)", (TICK_ISR, "run_tick")),
]


def _part(chain: list[str]) -> str:
    for fn in chain:
        for name, functions in PARTS:
            if any(fwprofile._takes(p, fn) for p in functions):
                return name
    return "other (the window's edges)"


def missing_parts(elf: Path) -> dict[str, list[str]]:
    """part -> the names of its functions that ``elf`` does not have (empty: all there)."""
    have = fwprofile.elf_functions(elf)
    out: dict[str, list[str]] = {}
    for name, functions in PARTS:
        gone = [p for p in functions if not any(fwprofile._takes(p, fn) for fn in have)]
        if gone:
            out[name] = gone
    return out


def measure(elf: Path, seconds: float = 0.5) -> tuple[dict, np.ndarray, float, float]:
    harness = project_root() / "build" / "tsasim-prof"
    for need, rule in ((elf, "firmware-prof"), (harness, "sim-prof")):
        if not need.is_file():
            raise FileNotFoundError(f"{need} is missing: build it with `make {rule}`")
    with tempfile.TemporaryDirectory(prefix="tsa-holdprof-") as tmp:
        path = Path(tmp) / "samples.bin"
        os.environ["TSA_PCPROF_OUT"], os.environ["TSA_PCPROF_PERIOD"] = str(path), str(SAMPLE_PERIOD)
        try:
            board = SimulatedBoard(elf=elf, harness=harness).start()
        finally:
            del os.environ["TSA_PCPROF_OUT"], os.environ["TSA_PCPROF_PERIOD"]
        with board:
            link = _link(board)
            start_hold_phase(link)
            c0 = board.sim_time_s() * F_CPU_HZ
            link.wait(seconds)
            diag = link.call("get_diag")
            c1 = board.sim_time_s() * F_CPU_HZ
            link.close()
        samples = fwprofile.load_samples(path, int(c0), int(c1))
    return diag, samples, c0, c1


def tick_parts(elf: Path, samples: np.ndarray, c0: float, c1: float) -> dict[str, float]:
    """Cycles per tick of each part, from the samples inside the tick windows."""
    pcs = samples["pc"].astype(np.int64) * 2
    rets = samples["ret"].astype(np.int64) * 2 - 2
    chains = fwprofile.inline_chains(elf, sorted(set(pcs.tolist()) | set(rets[rets > 0].tolist())))
    own = [chains.get(int(pc), ["?"]) for pc in pcs]
    full = [o + [f for r in rs if r > 0 for f in chains.get(int(r), [])] for o, rs in zip(own, rets)]
    # the tick's own code: in the ISR's body, or in the functions it calls (their return
    # addresses lead to it before they lead to the main loop); not a nested interrupt's
    def own_code(o: list[str], rs: np.ndarray) -> bool:
        if TICK_ISR in o:
            return True
        if o[0].startswith("__vector") or o[0] in ("idle", "main"):
            return False
        for r in rs[rs > 0]:
            frame = chains.get(int(r), [])
            if TICK_ISR in frame:
                return True
            if "idle" in frame or "main" in frame:
                return False
        return False

    in_tick = np.array([own_code(o, rs) for o, rs in zip(own, rets)])
    cyc = samples["cycle"].astype(np.int64)
    # one tick: a run of the tick's own samples with no gap of a quarter period (a tick's library
    # calls and nested interrupts are far shorter, the idle time between ticks far longer)
    ticks = np.flatnonzero(in_tick)
    # ... and no main-loop sample between two of them: the main loop cannot run inside the tick's
    # ISR, so one there means a stale return address on the stack made a main-loop sample look
    # like the tick's (two windows, not one)
    main_loop = np.array([not t and ("idle" in o or "main" in o) for t, o in zip(in_tick, own)])
    seen_main = np.cumsum(main_loop)[ticks]
    breaks = np.flatnonzero((np.diff(cyc[ticks]) > PERIOD_CYCLES // 4) | (np.diff(seen_main) > 0))
    firsts = ticks[np.r_[0, breaks + 1]]
    lasts = ticks[np.r_[breaks, ticks.size - 1]]
    window = np.zeros(cyc.size, bool)
    for a, b in zip(firsts, lasts):
        window[a : b + 1] = True
    per_sample = (c1 - c0) / samples.size / ((c1 - c0) / PERIOD_CYCLES)  # cycles per tick of one sample
    parts = Counter(_part(full[i]) for i in np.flatnonzero(window))
    return {name: n * per_sample for name, n in parts.most_common()}


def tick_sum(parts: dict[str, float]) -> float:
    """The parts the firmware's tick figure holds: all but the telemetry frame."""
    return sum(v for name, v in parts.items() if name != TELEMETRY_PART)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.hold_profile")
    parser.add_argument("--elf", type=Path, default=project_root() / "build" / "firmware-prof" / "tsa_firmware.elf",
                        help="a firmware built with line tables (default: make firmware-prof's)")
    args = parser.parse_args(argv)
    elf = args.elf
    diag, samples, c0, c1 = measure(elf)
    mean = diag["tick_cycles_sum"] / max(1, diag["tick_count"])
    print(f"tick mean {mean:.0f} cycles ({100.0 * mean / PERIOD_CYCLES:.1f} %), max {diag['tick_cycles_max']} "
          f"(GET_DIAG, {diag['tick_count']} ticks); {samples.size} samples")
    parts = tick_parts(elf, samples, c0, c1)
    for name, gone in missing_parts(elf).items():
        print(f"  (this ELF has no {', '.join(gone)}: not counted for {name!r})")
    for name, cycles in parts.items():
        print(f"  {name:<50} {cycles:8.0f} cycles/tick")
    print(f"  {'sum but the telemetry frame (the tick figure)':<50} {tick_sum(parts):8.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
