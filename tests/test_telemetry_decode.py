"""The host's decoding of the telemetry fields the device leaves to it (protocol 9,
tsactl.device.telemetry): the FSR codes through the divider and the FSR-404 curve, and the tip's
bend and direction from the IMU's Tait-Bryan angles.

References written here: the divider and the FSR 400 series' typical curve (docs/simulator.md
"FSR-404": 0.2 N 30 kOhm, 1 N 6 kOhm, 10 N 1 kOhm, 100 N 250 Ohm, log-log straight lines, the last
continued) evaluated point by point, and scipy's Rotation for the tip's z axis."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from tsactl.device import telemetry
from tsactl.native.rig import RIG

# the rig's curve (tsa/rig.h; tests/test_rig.py checks it against the datasheet)
FORCE_N = list(RIG.fsr_curve_n)
OHM = list(RIG.fsr_curve_ohm)


def _force(code: int) -> float:
    if code == 0:
        return 0.0
    r = RIG.fsr_rm_ohm * (1024.0 / (code + 0.5) - 1.0)
    if r >= OHM[0]:
        return 0.0
    k = 0
    while k < 2 and r < OHM[k + 1]:
        k += 1
    lr0, lr1, lf0, lf1 = math.log(OHM[k]), math.log(OHM[k + 1]), math.log(FORCE_N[k]), math.log(FORCE_N[k + 1])
    return math.exp(lf0 + (math.log(r) - lr0) * (lf1 - lf0) / (lr1 - lr0))


def test_fsr_codes_to_forces_follow_the_curve_point_by_point():
    codes = np.arange(0, 1024)
    got = telemetry.fsr_force_n(codes)
    want = np.array([_force(int(c)) for c in codes])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=0.0)
    assert got[0] == 0.0 and np.all(np.diff(got) >= 0)  # more force, more conductance: monotone


def test_packed_fsr_codes_and_the_no_reading_bit():
    word = 5 | 600 << 10 | 1023 << 20
    raw = np.frombuffer(np.array([word, word | 1 << 31], dtype="<u4").tobytes(), dtype=np.uint8).reshape(2, 4)
    codes, valid = telemetry.fsr_codes(raw)
    assert codes.tolist() == [[5, 600, 1023]] * 2 and valid.tolist() == [True, False]


def test_bend_and_direction_from_roll_pitch_yaw_are_the_tip_z_axis():
    rng = np.random.default_rng(4)
    bends, dirs = rng.uniform(0, math.radians(95), 200), rng.uniform(-math.pi, math.pi, 200)
    rot = Rotation.from_rotvec(bends[:, None] * np.column_stack([-np.sin(dirs), np.cos(dirs), np.zeros(200)]))
    yaw, pitch, roll = np.rint(rot.as_euler("ZYX", degrees=True) * 100.0).T
    bend, direction = telemetry.tip_bend_direction_centideg(roll, pitch, yaw)
    np.testing.assert_allclose(bend / 100.0, np.degrees(bends), atol=0.03)
    dd = (direction / 100.0 - np.degrees(dirs) + 180.0) % 360.0 - 180.0
    assert np.all(np.abs(dd[np.degrees(bends) > 2.0]) < 0.5)
    none = telemetry.tip_bend_direction_centideg(np.array([-32768]), np.array([0]), np.array([0]))
    assert none[0][0] == -32768 and none[1][0] == -32768
