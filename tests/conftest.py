"""Fixtures shared by test files."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

# Tests send SIGINT to the tsactl processes they start (Ctrl-C). A suite started as a background
# job of a non-interactive shell inherits SIGINT ignored, and so would every child, which would
# then never see it: the suite's processes take SIGINT as a terminal's foreground job does.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

PROF_ELF = Path(__file__).resolve().parent.parent / "build" / "firmware-prof" / "tsa_firmware.elf"


@pytest.fixture(scope="module")
def prof_elf() -> Path:
    """The profiling build of the firmware (the full build with line tables)."""
    if not PROF_ELF.is_file():
        pytest.fail(f"needs {PROF_ELF}: run `make firmware-prof`")
    return PROF_ELF
