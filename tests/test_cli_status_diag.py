"""`tsactl status` on a direct link shows the device's own CPU and memory figures (DIAG): the
tick's cycles against its period (128,000 cycles at the default 8 ms, more than 16 bits hold),
lost periods, the stack never touched, encoder errors. Reading DIAG starts the next window, so
a second status covers the ticks since the first."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tsactl.device import protocol as p
from tsactl.simboard.harness import SimulatedBoard

from fwutil import FW_ELF, require_sim

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.sim


def tsactl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tsactl", *args], capture_output=True, text=True, timeout=60,
                          cwd=ROOT)


def test_status_shows_the_tick_load_against_the_period_and_the_stack_margin() -> None:
    require_sim()
    period_cycles = p.param_defaults("global")["tick_period_us"] * 16  # 16 MHz
    with SimulatedBoard(elf=FW_ELF) as board:
        first = tsactl("status", "--port", board.url, "--json")
        assert first.returncode == 0, first.stderr
        second = tsactl("status", "--port", board.url, "--json")
        assert second.returncode == 0, second.stderr
        text = tsactl("status", "--port", board.url)
        assert text.returncode == 0, text.stderr
    d1, diag = json.loads(first.stdout)["diag"], json.loads(second.stdout)["diag"]
    assert d1["tick_period_cycles"] == diag["tick_period_cycles"] == period_cycles == 128_000
    assert diag["tick_overruns"] == 0 and diag["encoder_errors"] == [0, 0, 0, 0]
    assert 0 < diag["tick_cycles_sum"] / diag["tick_count"] <= diag["tick_cycles_max"] < period_cycles
    assert diag["stack_free_min"] >= 256 and diag["ram_static"] > 0
    # the window is the ticks since the reading before (DIAG's tick is read just after the window
    # is taken: a tick may fall between, at either reading)
    assert abs(diag["tick_count"] - (diag["tick"] - d1["tick"])) <= 2, (diag, d1)
    cpu = next(line for line in text.stdout.splitlines() if line.startswith("device CPU"))
    assert "of the 128,000-cycle period" in cpu and "0 periods lost" in cpu, cpu
    mean_pct, max_pct = (float(v) for v in re.findall(r"\(([\d.]+) %", cpu))
    assert 0.0 < mean_pct <= max_pct < 100.0, cpu
    memory = next(line for line in text.stdout.splitlines() if line.startswith("device memory"))
    assert "stack never touched" in memory and "encoder errors 0,0,0,0" in memory, memory
