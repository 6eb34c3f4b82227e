"""Where the firmware's cycles go: PC samples from the simulated board, named by the ELF's
line tables (including inlined functions), sorted into the categories of the link/telemetry work.

The samples come from ``build/tsasim-prof`` (host/sim/prof/pcprof.c: the harness plus a cycle
timer that records the PC, the sleep state and the innermost return addresses on the stack every
~1,000 cycles) running ``build/firmware-prof/tsa_firmware.elf`` (the firmware built with line
tables; GCC's code does not depend on -g). A sample belongs to the innermost frame that matches a
category: the function (or inlined function) it is in, else the ones it was called from. A
library routine (float arithmetic, memcpy) therefore counts for the firmware function that
called it. Interrupt entries do not look like calls, so an ISR sample never counts for the code
it interrupted.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: record of host/sim/prof/pcprof.c (keep in step with PCPROF_RETS there)
RECORD_DTYPE = np.dtype([("cycle", "<u8"), ("pc", "<u4"), ("flags", "<u4"), ("ret", "<u4", (6,))])
FLAG_SLEEPING = 1

#: (category, the functions it takes). A function is named as ``inline_chains`` names a frame:
#: qualified when it has its own code (``uart::write_frame``), unqualified where it is only inlined
#: (``handle_frame``, ``service_one``); a name ending in ``*`` takes every function it begins.
#: The innermost frame that is a category's function decides; every name must be a function of
#: the ELF (``check_categories``), so a renamed firmware function cannot empty a category.
CATEGORIES: list[tuple[str, tuple[str, ...]]] = [
    ("UDRE (TX) ISR", ("__vector_26",)),
    ("RX ISR", ("__vector_25",)),
    ("encoder ISR", ("__vector_9",)),
    ("TWI ISR", ("__vector_39",)),
    ("CRC", ("tsa_crc32", "tsa_crc16")),
    ("TX ring copy (uart::write*, put_frame)", (
        "uart::write_frame", "uart::write_unsolicited", "put_frame", "put_body", "put_crc", "uart::copy_in",
        "reserve_locked", "frame_crc", "uart::commit", "uart::tx_free", "uart::tx_empty")),
    ("stream parse (frame decoder)", ("tsa_frame_decoder_*",)),
    ("stream command (cmd_stream, to_turns, stream_push)", (
        "commands::cmd_stream_setpoints", "commands::cmd_stream_counts", "commands::cmd_stream_bend",
        "commands::stream_rows_are_next", "commands::stream_mask_accepted", "commands::push_frame",
        "commands::push_bend_frame", "bend_rows_to_turns", "commands::stream_value", "commands::to_turns",
        "control::stream_push", "control::stream_push_counts", "control::place_row", "control::publish_rows",
        "models::stream_check", "tsa_kin_*")),
    ("other commands (handle_frame, replies)", (
        "handle_frame", "ran_before", "note_run", "forget_session", "hostlink::reply", "hostlink::ack",
        "hostlink::nak", "commands::cmd_*", "control::take_effect", "control::lease_renew")),
    ("service_link (rx ring, decoder feed loop)", (
        "hostlink::service_link", "service_one", "hostlink::telemetry_room_wanted", "hostlink::reply_room_wanted",
        "hostlink::rx_bytes_needed", "uart::claim_reply_room", "uart::release_reply_room", "uart::rx_count",
        "uart::rx_peek", "uart::rx_consume", "control::counts_to_next_telemetry")),
    ("idle() (sleep bookkeeping)", (
        "idle", "control::note_sleep", "control::now_cycles", "control::tick_ran_while_sleeping",
        "control::set_sleeping")),
    ("tick: telemetry frame (build_telemetry)", ("build_telemetry", "control::internal::send_telemetry")),
    ("tick ISR (control, sensors, models)", ("__vector_17",)),
    ("main loop other", ("main",)),
]
SLEEP = "asleep (idle mode)"
UNKNOWN = "unattributed"


@dataclass(frozen=True)
class Profile:
    samples: int
    cycles: float  # simulated cycles covered
    by_category: dict[str, int]
    by_function: dict[str, int]  # innermost function (inlined included) of the PC

    def fraction(self, category: str) -> float:
        return self.by_category.get(category, 0) / self.samples if self.samples else 0.0


def load_samples(path: Path, cycle_from: int = 0, cycle_to: int | None = None) -> np.ndarray:
    """Records of a pcprof file within [cycle_from, cycle_to) (a partial last record is ignored)."""
    raw = path.read_bytes()
    raw = raw[: len(raw) - len(raw) % RECORD_DTYPE.itemsize]
    rec = np.frombuffer(raw, dtype=RECORD_DTYPE)
    keep = rec["cycle"] >= cycle_from
    if cycle_to is not None:
        keep &= rec["cycle"] < cycle_to
    return rec[keep]


def _addr2line() -> str:
    tool = shutil.which("avr-addr2line")
    if tool is None:
        raise RuntimeError("avr-addr2line not found (binutils-avr): needed to name the sampled addresses")
    return tool


def inline_chains(elf: Path, byte_addrs: list[int]) -> dict[int, list[str]]:
    """Function names at each byte address, innermost (inlined) first, from the line tables."""
    if not byte_addrs:
        return {}
    out = subprocess.run([_addr2line(), "-a", "-f", "-i", "-C", "-e", str(elf)],
                         input="".join(f"0x{a:x}\n" for a in byte_addrs), capture_output=True, text=True, check=True)
    chains: dict[int, list[str]] = {}
    current: list[str] | None = None
    lines = out.stdout.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("0x"):
            current = []
            chains[int(line, 16)] = current
            i += 1
            continue
        if current is not None:
            current.append(re.sub(r"\(.*$", "", line.strip().replace("(anonymous namespace)::", "")))
        i += 2  # function line, then file:line
    return chains


def _takes(pattern: str, fn: str) -> bool:
    return fn.startswith(pattern[:-1]) if pattern.endswith("*") else fn == pattern


def categorise(chain: list[str]) -> str:
    for fn in chain:
        for name, functions in CATEGORIES:
            if any(_takes(pattern, fn) for pattern in functions):
                return name
    return UNKNOWN


def _text_range(elf: Path) -> tuple[int, int]:
    tool = shutil.which("avr-readelf")
    if tool is None:
        raise RuntimeError("avr-readelf not found (binutils-avr): needed to read the ELF's sections")
    out = subprocess.run([tool, "-S", "-W", str(elf)], capture_output=True, text=True, check=True).stdout
    m = re.search(r"\s\.text\s+PROGBITS\s+([0-9a-f]+)\s+[0-9a-f]+\s+([0-9a-f]+)", out)
    if m is None:
        raise RuntimeError(f"{elf}: no .text section")
    start = int(m.group(1), 16)
    return start, start + int(m.group(2), 16)


def elf_functions(elf: Path) -> set[str]:
    """Every name a frame of ``elf`` can have: the functions (and inlined functions) at each
    instruction address of .text, as ``inline_chains`` names them (needs the line tables)."""
    start, end = _text_range(elf)
    return {fn for chain in inline_chains(elf, list(range(start, end, 2))).values() for fn in chain}


def missing_functions(elf: Path) -> dict[str, list[str]]:
    """category -> the names of its functions that ``elf`` does not have (empty: all there)."""
    have = elf_functions(elf)
    out: dict[str, list[str]] = {}
    for name, functions in CATEGORIES:
        gone = [pattern for pattern in functions if not any(_takes(pattern, fn) for fn in have)]
        if gone:
            out[name] = gone
    return out


def check_categories(elf: Path) -> None:
    """Raises ValueError when a category names a function ``elf`` does not have."""
    missing = missing_functions(elf)
    if missing:
        detail = "; ".join(f"{name}: {', '.join(fns)}" for name, fns in missing.items())
        raise ValueError(f"profile categories name functions {elf} does not have ({detail}): update "
                         "bench/fwprofile.py CATEGORIES to the firmware's functions (the ELF needs line "
                         "tables: `make firmware-prof`)")


def profile(elf: Path, samples: np.ndarray, cycles: float) -> Profile:
    """Attribute samples (load_samples) of a run of ``elf`` (its categories checked first)."""
    check_categories(elf)
    pcs = samples["pc"].astype(np.int64) * 2
    rets = samples["ret"].astype(np.int64) * 2 - 2  # the call instruction before the return address
    addrs = set(np.unique(pcs).tolist()) | set(np.unique(rets[rets > 0]).tolist())
    chains = inline_chains(elf, sorted(addrs))
    by_category: Counter[str] = Counter()
    by_function: Counter[str] = Counter()
    keys = np.column_stack([pcs, samples["flags"].astype(np.int64) & FLAG_SLEEPING, rets])
    uniq, counts = np.unique(keys, axis=0, return_counts=True)
    for row, n in zip(uniq, counts):
        pc, sleeping, frames = int(row[0]), int(row[1]), [int(r) for r in row[2:] if r > 0]
        inner = chains.get(pc, ["?"])
        by_function[inner[0] if inner else "?"] += int(n)
        if sleeping:
            by_category[SLEEP] += int(n)
            continue
        chain = list(inner)
        for r in frames:
            chain += chains.get(r, [])
        by_category[categorise(chain)] += int(n)
    return Profile(int(samples.size), cycles, dict(by_category), dict(by_function))


def profiling_elf() -> Path:
    """The firmware built with line tables (``make firmware-prof``)."""
    from tsactl.simboard.harness import project_root  # noqa: PLC0415

    return project_root() / "build" / "firmware-prof" / "tsa_firmware.elf"


def profiling_builds() -> tuple[Path, Path]:
    """(the profiling firmware's ELF, the sampling harness), FileNotFoundError naming the make
    rule of one that is missing."""
    from tsactl.simboard.harness import project_root  # noqa: PLC0415

    elf, harness = profiling_elf(), project_root() / "build" / "tsasim-prof"
    for need, rule in ((elf, "firmware-prof"), (harness, "sim-prof")):
        if not need.is_file():
            raise FileNotFoundError(f"{need} is missing: build it with `make {rule}`")
    return elf, harness


def start_profiled_board(samples_path: Path, **board_kw: Any) -> tuple[Path, Any]:
    """(the ELF, a started SimulatedBoard on the sampling harness writing its PC samples to
    ``samples_path``); ``board_kw`` go to SimulatedBoard."""
    from tsactl.simboard.harness import SimulatedBoard  # noqa: PLC0415

    elf, harness = profiling_builds()
    os.environ["TSA_PCPROF_OUT"] = str(samples_path)
    try:
        return elf, SimulatedBoard(elf, harness=harness, **board_kw).start()
    finally:
        del os.environ["TSA_PCPROF_OUT"]
