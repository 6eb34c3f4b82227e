"""Fixtures shared by test files."""

from __future__ import annotations

from pathlib import Path

import pytest

PROF_ELF = Path(__file__).resolve().parent.parent / "build" / "firmware-prof" / "tsa_firmware.elf"


@pytest.fixture(scope="module")
def prof_elf() -> Path:
    """The profiling build of the firmware (the full build with line tables)."""
    if not PROF_ELF.is_file():
        pytest.fail(f"needs {PROF_ELF}: run `make firmware-prof`")
    return PROF_ELF
