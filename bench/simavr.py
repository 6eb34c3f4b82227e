"""Cycle counts of AVR programs in libsimavr, for the benchmarks and the AVR tests.

``build_avr_program`` builds a timing program (``bench/c/avr_*.c``) for the ATmega2560 with the
firmware's -Os; ``run_in_simavr`` runs it under ``bench/c/simavr_cycles.c``, which records the CPU
cycle counter at the program's GPIOR0 marks and the bytes it writes to GPIOR2.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "build" / "models"


def run_tool(cmd: list[str]) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def need(*tools: str) -> None:
    for tool in tools:
        if shutil.which(tool) is None:
            raise RuntimeError(f"{tool} not found: run `make setup`")


def build_avr_program(source: str, shared_sources: list[str], elf: Path) -> Path:
    """Builds an AVR timing program (bench/c/avr_*.c) with the firmware's flags."""
    need("avr-gcc")
    elf.parent.mkdir(parents=True, exist_ok=True)
    run_tool(["avr-gcc", "-mmcu=atmega2560", "-DF_CPU=16000000UL", "-std=c99", "-Os", "-Wall", "-Wextra", "-Werror",
              "-Ishared/include", source, *[f"shared/src/{s}" for s in shared_sources], "-lm", "-o", str(elf)])
    return elf


def build_firmware_program(elf: Path, *sources: str) -> Path:
    """Builds a C++ test program for the ATmega2560 (``sources``: paths from the project root, e.g.
    tests/c/avr_*.cpp and the firmware file it tests) with the firmware's C++ flags, the ones
    platformio.ini defines (scripts/pio_flags.py)."""
    import shlex  # noqa: PLC0415

    need("avr-g++")
    elf.parent.mkdir(parents=True, exist_ok=True)
    flags = run_tool(["python3", "scripts/pio_flags.py", "cxxflags"])
    run_tool(["avr-g++", *shlex.split(flags), *sources, "-o", str(elf)])
    return elf


def build_cycle_runner() -> Path:
    """Builds the libsimavr cycle counter bench/c/simavr_cycles.c."""
    need("gcc", "pkg-config")
    BUILD.mkdir(parents=True, exist_ok=True)
    runner = BUILD / "simavr_cycles"
    cflags = run_tool(["pkg-config", "--cflags", "simavr"]).split()
    libs = run_tool(["pkg-config", "--libs", "simavr"]).split()
    run_tool(["gcc", "-std=gnu99", "-O2", "-Wall", "-Wextra", "-Werror", *cflags, "bench/c/simavr_cycles.c", *libs,
              "-lelf", "-o", str(runner)])
    return runner


@dataclass(frozen=True)
class CallStats:
    """Cycles of all calls marked with one id (marker overhead subtracted)."""

    calls: int
    mean: float
    max: int
    min: int


@dataclass
class SimavrRun:
    last: dict[int, int]          # id -> cycles of its last call
    stats: dict[int, CallStats]   # ids marked more than once
    data: bytes                   # bytes the program wrote to GPIOR2
    twi: bytes = b""              # (register, value) pairs written to GPIOR1 (0x4A), TWDR (0xBB), TWCR (0xBC)


def run_in_simavr(elf: Path) -> SimavrRun:
    """Runs an AVR timing program in simavr and parses the runner's report."""
    out = run_tool([str(build_cycle_runner()), str(elf)])
    result = SimavrRun({}, {}, b"")
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0].isdigit():
            result.last[int(parts[0])] = int(parts[1])
        elif len(parts) == 6 and parts[0] == "stats":
            result.stats[int(parts[1])] = CallStats(int(parts[2]), float(parts[3]), int(parts[4]), int(parts[5]))
        elif len(parts) == 2 and parts[0] == "bytes":
            result.data = bytes.fromhex(parts[1])
        elif len(parts) == 2 and parts[0] == "twi":
            result.twi = bytes.fromhex(parts[1])
    return result
