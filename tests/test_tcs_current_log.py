"""`tsactl experiment characterise --sim --driver g2`: the motor current travels in telemetry (the
global telemetry_current tail), each load's log carries it as a current_A column, and the motor
torque of the summary is computed from that column (Kt x the running median of |I|)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tsactl.commands.experiment import _uniform
from tsactl.experiments.characterise import characterise_trace
from tsactl.runs.logs import read_log

ROOT = Path(__file__).resolve().parent.parent
ELF = ROOT / "build" / "firmware" / "tsa_firmware.elf"

pytestmark = pytest.mark.sim


def test_characterise_logs_the_current_and_computes_the_torque_from_it(tmp_path: Path) -> None:
    if not ELF.is_file():
        pytest.fail(f"needs {ELF}: run `make firmware sim`")
    peak, rate = 38.0, 2.0
    r = subprocess.run([sys.executable, "-m", "tsactl", "experiment", "characterise", "--sim", "--driver", "g2",
                        "--loads", "2900", "--max-turns", str(peak), "--cycles", "1", "--rate", str(rate),
                        "--out", str(tmp_path), "--json"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["driver"] == "g2" and "current_A" in out["current_source"]
    cols, meta = read_log(out["logs"][0])
    assert "current_A" in cols and meta["columns"][-1] == "current_A"
    amps = cols["current_A"]
    moving = np.abs(cols["effort_V"]) > 1.0  # the estimate needs duty >= 5 %: it starts on the first ramp
    assert np.isfinite(amps[moving]).mean() > 0.95
    # the summary's motor torque is the logged column's, recomputed here from the CSV alone
    rec = SimpleNamespace(time_s=cols["time_s"], turns=cols["turns"], contraction_mm=cols["contraction_mm"],
                          meta={"tick_period_s": 0.016})
    t, th, c = _uniform(rec)
    row = characterise_trace(t, th, c, load_g=2900.0, length_mm=210.0, string="1.3 mm",
                             cycle_starts_s=np.arange(1) * 2 * peak / rate,
                             current_A=np.interp(t, cols["time_s"], amps), kt_Nm_per_A=out["kt_Nm_per_A"],
                             effort_V=np.interp(t, cols["time_s"], cols["effort_V"]), supply_V=12.0)
    summary = out["rows"][0]["per_cycle"]["current_torque_mNm"]
    for phase in ("twisting", "coiling"):
        assert summary[phase][0] == pytest.approx(row.cycles["current_torque_mNm"][phase][0], rel=1e-9)
        # and it is Kt x a current the log holds, not a figure from elsewhere
        assert 0.0 < summary[phase][0] <= out["kt_Nm_per_A"] * np.nanmax(np.abs(amps)) * 1e3 + 1e-9


def test_run_log_has_a_current_column_for_g2_channels_with_the_tail() -> None:
    """`tsactl run`'s log: chN_current_A (amperes, NaN for TSA_TELEMETRY_NONE) for the run's G2
    channels when telemetry_current is set, decoded from frames with the current tail."""
    from tsactl.commands.run import current_channels, log_columns, telemetry_rows
    from tsactl.device import protocol as p
    from tsactl.device import telemetry

    g2, drv = int(p.lib.TSA_DRIVER_G2), int(p.lib.TSA_DRIVER_DRV8871)
    chans = {1: {"driver_kind": drv}, 2: {"driver_kind": g2}, 3: {"driver_kind": drv}, 4: {"driver_kind": g2}}
    assert current_channels({"telemetry_current": 0}, chans, (1, 2, 4)) == ()
    current = current_channels({"telemetry_current": 1}, chans, (1, 2, 4))
    assert current == (2, 4)
    frames = [p.pack("telemetry", tick=100 + k, current_ma=[-32768, 1250 + k, -32768, -32768 if k == 0 else -400])
              for k in range(3)]
    rec = np.frombuffer(b"".join(telemetry.full_payload(f) for f in frames), dtype=telemetry.TELEMETRY_DTYPE)
    tlm = telemetry.decode(rec, telemetry.DEFAULT_COUNTS_PER_REV) | {"seq": np.arange(3)}
    cols = log_columns((1, 2, 4), current=current)
    rows = telemetry_rows(tlm, (1, 2, 4), 100, 0.001, current=current)
    assert cols[-2:] == ["ch2_current_A", "ch4_current_A"] and rows.shape == (3, len(cols))
    assert rows[:, -2].tolist() == [1.25, 1.251, 1.252]
    assert np.isnan(rows[0, -1]) and rows[1:, -1].tolist() == [-0.4, -0.4]
