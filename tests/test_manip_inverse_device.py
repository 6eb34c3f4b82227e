"""The device's bending-space inverse (tsa_manip_inverse3_prepare / tsa_manip_inverse3_turns, the
shared C the firmware runs, compiled for the host) over the whole (beta, alpha) domain, against
two references: the float64 evaluation of (2.36)-(2.40) region by region (tests/reference), and the
host's float tsa_manip_inverse3 (models.three_tsa_inverse). The bounds are docs/manipulator.md's:

* against the float64 model: |turns| within TSA_MANIP_FAST_TURNS_REL |turns| + TSA_MANIP_FAST_TURNS_ABS
  (1e-6 relative, 2e-6 turns);
* against tsa_manip_inverse3: 2.5e-3 turns anywhere, 2.5e-4 turns at 1e-5 rad or more from a TSA
  direction, 5e-5 turns at 1e-3 rad or more (tsa_manip_inverse3's own float rounding: (2.39)'s
  C3 = C_res cos(alpha) / cos(pi/6) + C2 cancels next to a TSA direction, and the square root of
  (2.40) magnifies it where a TSA is almost idle).

The grid: 304 bends (both ends) x 3,700 directions, plus directions 1e-7..1e-2 rad either side of
the TSA directions and the regions' middles; both radius models, two sets of twist directions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from reference import models_ref as ref
from tsactl import models
from tsactl.models.robot_params import TABLE_2_2, RobotParams
from tsactl.native._tsa_c import ffi, lib

F32 = np.float32
DIRECTIONS = (-math.pi / 6, math.pi / 2, 7 * math.pi / 6, 11 * math.pi / 6)
MIDDLES = (math.pi / 6, 5 * math.pi / 6, 3 * math.pi / 2)
BOUNDARIES_F32 = tuple(float(F32(d)) for d in DIRECTIONS)  # the C library's constants
REL, ABS = 1e-6, 2e-6  # TSA_MANIP_FAST_TURNS_REL, _ABS (manipulator.h)
HOST_BOUNDS = ((0.0, 2.5e-3), (1e-5, 2.5e-4), (1e-3, 5e-5))  # (distance from a TSA direction, turns)


def rounded(r: RobotParams) -> RobotParams:
    return RobotParams(**{k: (float(F32(v)) if isinstance(v, float) else v) for k, v in r.__dict__.items()})


def domain_grid() -> tuple[np.ndarray, np.ndarray]:
    beta = np.concatenate([np.linspace(0.0, math.pi / 2, 301), [1e-7, 1e-4, math.pi / 2 - 1e-6]])
    alpha = list(np.linspace(-math.pi / 6, 11 * math.pi / 6, 3601))
    for d in DIRECTIONS + MIDDLES:
        alpha.append(d)
        for e in (1e-7, 3e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2):
            alpha += [d - e, d + e]
    a = np.array(alpha)
    a = a[(a >= -math.pi / 6) & (a <= 11 * math.pi / 6)]
    b, a = np.meshgrid(beta, a, indexing="ij")
    return F32(b).astype(float).ravel(), F32(a).astype(float).ravel()


@pytest.mark.parametrize("variable_radius", [False, True])
@pytest.mark.parametrize("direction", [(1, 1, 1), (1, -1, -1)])
def test_device_inverse_equals_the_model_and_the_host_inverse_over_the_domain(variable_radius, direction):
    robot = dataclasses.replace(TABLE_2_2, variable_radius=variable_radius)
    beta, alpha = domain_grid()
    device = models.three_tsa_inverse_device(beta, alpha, robot, direction)
    exact = ref.inverse3_turns(beta, alpha, rounded(robot), direction, BOUNDARIES_F32)
    host = models.three_tsa_inverse(beta, alpha, robot, direction)
    assert np.all(np.sign(device) * np.sign(exact) >= 0)  # twist senses kept
    excess = np.max(np.abs(device - exact) - (REL * np.abs(exact) + ABS), axis=1)
    worst = int(np.argmax(excess))
    assert excess[worst] <= 0.0, (beta[worst], alpha[worst], device[worst], exact[worst])
    distance = np.min(np.abs(alpha[:, None] - np.array(DIRECTIONS)[None, :]), axis=1)
    gap = np.max(np.abs(device - host), axis=1)
    for at_least, bound in HOST_BOUNDS:
        far = distance >= at_least
        assert gap[far].max() <= bound, (at_least, gap[far].max())
    assert np.abs(exact).max() > 20.0  # the whole range of turns, not a corner of it


def test_device_inverse_single_tsa_directions_and_twist_senses():
    t = models.three_tsa_inverse_device(1.0, np.array(DIRECTIONS), TABLE_2_2, (1, -1, 1))
    active = t != 0
    assert active.tolist() == [[False, False, True], [True, False, False], [False, True, False], [False, False, True]]
    np.testing.assert_allclose(np.abs(t).max(axis=1), models.single_tsa_inverse(1.0), rtol=2e-6)
    assert t[2, 1] < 0 < t[1, 0]


def _manip(L0_m=0.1884, r0_m=6.5e-4, R_m=1.625e-2):
    """Table 2.2's arm with one parameter changed (a raw struct: RobotParams refuses bad values)."""
    s = ffi.new("tsa_manip_params_t *")
    s.tsa.L0_m, s.tsa.r0_m, s.tsa.variable_radius = L0_m, r0_m, 0
    s.X0_m, s.delta_m, s.R_m = TABLE_2_2.X0_m, TABLE_2_2.delta_m, R_m
    return s


def _plan(manip, direction=(1, 1, 1)):
    plan = ffi.new("tsa_manip_inverse3_plan_t *")
    status = lib.tsa_manip_inverse3_prepare(manip, ffi.new("int8_t[3]", list(direction)), plan)
    return status, plan


def _statuses(manip, beta: float, alpha: float) -> tuple[int, int]:
    """(device status, host status) of one point."""
    status, plan = _plan(manip)
    assert status == lib.TSA_OK
    out, theta = ffi.new("float[3]"), ffi.new("float[3]")
    dev = lib.tsa_manip_inverse3_turns(plan, beta, alpha, out)
    host = lib.tsa_manip_inverse3(manip, beta, alpha, ffi.new("int8_t[3]", [1, 1, 1]), theta)
    return int(dev), int(host)


@pytest.mark.parametrize("beta, alpha, status", [
    (-1e-3, 1.0, "TSA_ERR_DOMAIN"), (math.pi / 2 + 1e-3, 1.0, "TSA_ERR_DOMAIN"), (math.nan, 1.0, "TSA_ERR_NAN"),
    (math.inf, 1.0, "TSA_ERR_NAN"), (0.5, -math.pi / 6 - 1e-3, "TSA_ERR_DOMAIN"),
    (0.5, 11 * math.pi / 6 + 1e-3, "TSA_ERR_DOMAIN"), (0.5, math.nan, "TSA_ERR_NAN"), (0.5, -math.inf, "TSA_ERR_NAN"),
    (-0.0, -0.0, "TSA_OK"),
])
def test_device_inverse_refuses_what_the_host_inverse_refuses(beta, alpha, status):
    assert _statuses(_manip(), beta, alpha) == (getattr(lib, status),) * 2


def test_device_inverse_unreachable_where_the_host_inverse_is():
    short = _manip(L0_m=0.18)  # strings shorter than X0 + delta: slack, unreachable while beta R < 8 mm
    assert _statuses(short, 0.0, 1.0) == (lib.TSA_ERR_UNREACHABLE,) * 2
    assert _statuses(short, 0.9, 1.0) == (lib.TSA_OK,) * 2
    wide = _manip(R_m=0.12)  # C_res = 0.18 m at beta 1.5: C3 = C_res / cos(pi/6) > L0 at alpha 0
    assert _statuses(wide, 1.5, 0.0) == (lib.TSA_ERR_UNREACHABLE,) * 2
    assert _statuses(wide, 1.5, math.pi / 2) == (lib.TSA_OK,) * 2
    assert _statuses(wide, 1.6, 0.0) == (lib.TSA_ERR_DOMAIN,) * 2  # beyond pi/2


def test_prepare_refuses_bad_directions_and_parameters():
    assert _plan(_manip(), direction=(1, 0, 1))[0] == lib.TSA_ERR_DOMAIN
    assert _plan(_manip(), direction=(1, 1, 2))[0] == lib.TSA_ERR_DOMAIN
    assert _plan(_manip(r0_m=0.0))[0] == lib.TSA_ERR_PARAM
    assert _plan(_manip(R_m=-1.0))[0] == lib.TSA_ERR_PARAM
    assert lib.tsa_manip_inverse3_prepare(_manip(), ffi.NULL, ffi.new("tsa_manip_inverse3_plan_t *")) == lib.TSA_ERR_NULL
