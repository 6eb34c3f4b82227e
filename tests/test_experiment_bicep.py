"""`tsactl experiment bicep --sim` shortened (docs/tcs.md "The robotic bicep"): the phases stroke to
37 turns at 3 rev/s and one tracking triangle at 10 deg/s, checked against the simulator's ground
truth (the true bending angle of plant_bicep.c, and its coiling onset), not against the figures the
command computes from its own sensor."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tsactl.native.rig import RIG

from fwutil import require_sim

pytestmark = pytest.mark.sim
ROOT = Path(__file__).resolve().parent.parent
# the joint potentiometer through ADC0: 0.22 deg
POT_DEG_PER_CODE = 5.0 / 1024 / ((RIG.bicep_pot_v_at_180deg - RIG.bicep_pot_v_at_0deg) / 180.0)


def test_bicep_phases_and_tracking_against_the_true_angle(tmp_path: Path) -> None:
    require_sim()
    r = subprocess.run([sys.executable, "-m", "tsactl", "experiment", "bicep", "--sim", "--max-turns", "37",
                        "--rate", "3", "--cycles", "1", "--angle-rate", "10", "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    truth, angles, tr = out["truth"], out["angles_deg"], out["tracking"]
    # the potentiometer reads the true angle within about one ADC code (and simavr's truncation)
    assert abs(angles["untwisted"] - truth["true_angle_untwisted_deg"]) <= 1.5 * POT_DEG_PER_CODE
    assert abs(angles["peak"] - truth["true_angle_peak_hold_deg"]) <= 1.5 * POT_DEG_PER_CODE
    assert tr["sensor_rms_deg"] < 2 * POT_DEG_PER_CODE
    # phases: the onset found from the angle trace (through the geometry) is the plant's own
    assert abs(out["onset_turns"] - truth["coil_onset_turns"]) < 0.6
    twisting = angles["end_of_twisting"] - angles["untwisted"]
    coiling = angles["peak"] - angles["end_of_twisting"]
    assert twisting > 20.0 and coiling > twisting  # ch. 5.4: coiling lifts further (73.7 vs 60.3 deg)
    # tracking through the device's lookup: the true angle follows the desired one over > 60 deg
    assert tr["range_deg"] > 60.0
    assert tr["true_rms_deg_all"] < 3.0 and tr["true_max_deg_all"] < 8.0
    assert abs(tr["measured_rms_deg_all"] - tr["true_rms_deg_all"]) < 0.5
    for name in ("bicep_phases.csv", "bicep_tracking.csv", "bicep.json", "bicep.png"):
        assert (tmp_path / name).is_file(), name
