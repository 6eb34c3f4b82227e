"""The bicep's geometry (tsactl.experiments.bicep.BicepGeometry, host/sim/plant_bicep.c's cam): the
elbow cam goes through the dissertation's three length/angle pairs (ch. 5.4), its length falls
monotonically over the joint's range, and the inverse is the inverse; the simulator's constants are
the rig's (tsa/rig.h), the same curve."""

from __future__ import annotations


import numpy as np
import pytest

from tsactl.experiments.bicep import DISSERTATION, BicepGeometry
from tsactl.native.rig import RIG


def test_cam_passes_through_the_dissertations_three_poses_and_inverts() -> None:
    g = BicepGeometry.from_dissertation()
    d = DISSERTATION
    for angle, length in ((d["angle_untwisted_deg"], d["length_untwisted_mm"]),
                          (d["angle_twisted_deg"], d["length_twisted_mm"]),
                          (d["angle_coiled_deg"], d["length_coiled_mm"])):
        assert float(g.length_mm(angle)) == pytest.approx(length, abs=1e-9)
    angles = np.linspace(0.0, 170.0, 1701)
    lengths = g.length_mm(angles)
    assert np.all(np.diff(lengths) < 0)  # one angle per length: the potentiometer's contraction is defined
    np.testing.assert_allclose(g.angle_deg(lengths), angles, atol=1e-9)


def test_the_rigs_cam_is_the_dissertations_curve() -> None:
    # the host's BicepGeometry() and the simulator's plant read tsa/rig.h's cam (the simulator's
    # defaults against the rig: tests/test_rig.py)
    g = BicepGeometry.from_dissertation()
    assert RIG.bicep_cam_mm == pytest.approx((g.L0_mm, g.L1_mm_per_rad, g.L2_mm_per_rad2), abs=1e-3)
    default = BicepGeometry()
    assert (default.L0_mm, default.L1_mm_per_rad, default.L2_mm_per_rad2) == RIG.bicep_cam_mm
