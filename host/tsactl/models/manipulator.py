"""The soft manipulator of dissertation ch. 2: bending angle and rate from one TSA, the three-TSA
forward (2.30)-(2.33) and inverse (2.36)-(2.40) kinematics."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from tsactl.models._c_arrays import (
    TWO_PI,
    ArrayLike,
    FloatArray,
    _buf,
    _check_type,
    _directions,
    _f32,
    _floats,
    _manip_struct,
    _run,
    _theta_domain,
)
from tsactl.models.robot_params import TABLE_2_2, RobotParams
from tsactl.native._tsa_c import ffi, lib

RateModel = Literal["complete", "conventional", "linearised"]
DIRECTION_DOMAIN = "[-pi/6, 11pi/6] rad"
BEND_DOMAIN = "[0, pi/2] rad"


def _bend_domain(robot: RobotParams) -> str:
    return (f"turns within the TSA domain and bending angle (2.7) <= pi/2, i.e. contraction < "
            f"{robot.slack_m + robot.R_m * math.pi / 2:.5g} m")


def _manip_map(function: str, alternative: int, turns: ArrayLike, robot: RobotParams) -> FloatArray:
    _check_type("robot", robot, RobotParams)
    x = _floats("turns", turns)
    xin = _f32(x * TWO_PI)
    out = np.empty(x.shape, dtype=np.float32)
    p = _manip_struct(robot)
    _run(function, lambda n, bad: lib.tsa_glue_manip_bend(p, alternative, _buf(xin, "float"), _buf(out, "float"), n,
                                                          bad),
         x.size, x.shape, [("turns", x)], _bend_domain(robot))
    return out.astype(np.float64)


def bend_angle(turns: ArrayLike, robot: RobotParams = TABLE_2_2) -> FloatArray:
    """(2.7): bending angle (rad) from one TSA at ``turns``; 0 while the string is slack."""
    return _manip_map("bend_angle", 0, turns, robot)


def bend_angle_alt(turns: ArrayLike, robot: RobotParams = TABLE_2_2) -> FloatArray:
    """Alternative model (2.8)-(2.9) (rad)."""
    return _manip_map("bend_angle_alt", 1, turns, robot)


_RATE_MODELS: dict[str, int] = {"complete": 0, "conventional": 1, "linearised": 2}


def bend_rate(turns: ArrayLike, turns_per_s: ArrayLike, robot: RobotParams = TABLE_2_2,
              model: RateModel = "conventional") -> FloatArray:
    """Bending velocity (rad/s): complete (2.10)-(2.11), conventional (2.12)-(2.14), linearised (2.17)."""
    _check_type("robot", robot, RobotParams)
    if model not in _RATE_MODELS:
        raise ValueError(f"bend_rate: model={model!r} unknown; allowed: {sorted(_RATE_MODELS)}")
    t = _floats("turns", turns)
    w = _floats("turns_per_s", turns_per_s)
    t, w = np.broadcast_arrays(t, w)
    tin, win = _f32(t * TWO_PI), _f32(w * TWO_PI)
    out = np.empty(t.shape, dtype=np.float32)
    p = _manip_struct(robot)
    _run("bend_rate",
         lambda n, bad: lib.tsa_glue_manip_bend_rate(p, _buf(tin, "float"), _buf(win, "float"), _RATE_MODELS[model],
                                                     _buf(out, "float"), n, bad),
         t.size, t.shape, [("turns", t), ("turns_per_s", w)], _theta_domain(robot.tsa))
    return out.astype(np.float64)


def three_tsa_forward(turns: ArrayLike, robot: RobotParams = TABLE_2_2) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(2.30)-(2.33): motor turns (..., 3) -> (bending direction alpha in [-pi/6, 11pi/6) rad,
    resultant contraction m, bending angle rad). alpha is 0 where the resultant is 0."""
    _check_type("robot", robot, RobotParams)
    t = _floats("turns", turns)
    if t.ndim < 1 or t.shape[-1] != 3:
        raise ValueError(f"three_tsa_forward: turns must have shape (..., 3), got {t.shape}")
    shape = t.shape[:-1]
    tin = _f32(t * TWO_PI)
    alpha = np.empty(shape, dtype=np.float32)
    c_res = np.empty(shape, dtype=np.float32)
    beta = np.empty(shape, dtype=np.float32)
    p = _manip_struct(robot)
    _run("three_tsa_forward",
         lambda n, bad: lib.tsa_glue_manip_forward3(p, _buf(tin, "float"), _buf(alpha, "float"), _buf(c_res, "float"),
                                                    _buf(beta, "float"), n, bad),
         int(np.prod(shape)), shape, [("turns", t)], _bend_domain(robot) + " for each TSA and for the resultant")
    return alpha.astype(np.float64), c_res.astype(np.float64), beta.astype(np.float64)


def single_tsa_inverse(beta_rad: ArrayLike, robot: RobotParams = TABLE_2_2, direction: ArrayLike = 1) -> FloatArray:
    """(2.36): turns of one TSA that bend the arm by ``beta_rad``."""
    _check_type("robot", robot, RobotParams)
    b = _floats("beta_rad", beta_rad)
    d = _directions("single_tsa_inverse", "direction", direction)
    b, d = np.broadcast_arrays(b, d)
    bin_, din = _f32(b), np.ascontiguousarray(d, dtype=np.int8)
    out = np.empty(b.shape, dtype=np.float32)
    p = _manip_struct(robot)
    _run("single_tsa_inverse",
         lambda n, bad: lib.tsa_glue_manip_inverse1(p, _buf(bin_, "float"), _buf(din, "int8_t"), _buf(out, "float"),
                                                    n, bad),
         b.size, b.shape, [("beta_rad", b)], BEND_DOMAIN)
    return out.astype(np.float64) / TWO_PI


def three_tsa_inverse(beta_rad: ArrayLike, alpha_rad: ArrayLike, robot: RobotParams = TABLE_2_2,
                      direction: ArrayLike = (1, 1, 1)) -> FloatArray:
    """(2.36)-(2.40): turns (..., 3) of the three motors for bending angle ``beta_rad`` in [0, pi/2]
    and direction ``alpha_rad`` in [-pi/6, 11pi/6]; ``direction`` the twist sense per motor."""
    _check_type("robot", robot, RobotParams)
    b = _floats("beta_rad", beta_rad)
    a = _floats("alpha_rad", alpha_rad)
    b, a = np.broadcast_arrays(b, a)
    d = _directions("three_tsa_inverse", "direction", direction)
    if d.ndim < 1 or d.shape[-1] != 3:
        raise ValueError(f"three_tsa_inverse: direction must have shape (..., 3), got {d.shape}")
    d = np.broadcast_to(d, b.shape + (3,))
    bin_, ain, din = _f32(b), _f32(a), np.ascontiguousarray(d, dtype=np.int8)
    out = np.empty(b.shape + (3,), dtype=np.float32)
    p = _manip_struct(robot)
    _run("three_tsa_inverse",
         lambda n, bad: lib.tsa_glue_manip_inverse3(p, _buf(bin_, "float"), _buf(ain, "float"), _buf(din, "int8_t"),
                                                    _buf(out, "float"), n, bad),
         b.size, b.shape, [("beta_rad", b), ("alpha_rad", a)],
         f"beta_rad in {BEND_DOMAIN}, alpha_rad in {DIRECTION_DOMAIN}",
         {"beta_rad": lambda v: int(lib.tsa_manip_check_bend(v)),
          "alpha_rad": lambda v: int(lib.tsa_manip_check_direction(v))})
    return out.astype(np.float64) / TWO_PI


def three_tsa_inverse_device(beta_rad: ArrayLike, alpha_rad: ArrayLike, robot: RobotParams = TABLE_2_2,
                             direction: tuple[int, int, int] = (1, 1, 1)) -> FloatArray:
    """The device's bending-space inverse (``tsa_manip_inverse3_prepare`` / ``_turns``: polynomial
    sines, no library trigonometry): turns (..., 3), equal to :func:`three_tsa_inverse` within
    ``TSA_MANIP_FAST_TURNS_ABS + TSA_MANIP_FAST_TURNS_REL |turns|`` (docs/manipulator.md)."""
    _check_type("robot", robot, RobotParams)
    b = _floats("beta_rad", beta_rad)
    a = _floats("alpha_rad", alpha_rad)
    b, a = np.broadcast_arrays(b, a)
    d = _directions("three_tsa_inverse_device", "direction", direction)
    if d.shape != (3,):
        raise ValueError(f"three_tsa_inverse_device: direction must be three +-1, got {d.shape}")
    plan = ffi.new("tsa_manip_inverse3_plan_t *")
    dirs = ffi.new("int8_t[3]", [int(v) for v in d])
    status = lib.tsa_manip_inverse3_prepare(_manip_struct(robot), dirs, plan)
    if status != lib.TSA_OK:
        _run("three_tsa_inverse_device", lambda n, bad: status, 1, (), [], "the robot's parameters")
    bin_, ain = _f32(b), _f32(a)
    out = np.empty(b.shape + (3,), dtype=np.float32)
    _run("three_tsa_inverse_device",
         lambda n, bad: lib.tsa_glue_manip_inverse3_turns(plan, _buf(bin_, "float"), _buf(ain, "float"),
                                                          _buf(out, "float"), n, bad),
         b.size, b.shape, [("beta_rad", b), ("alpha_rad", a)],
         f"beta_rad in {BEND_DOMAIN}, alpha_rad in {DIRECTION_DOMAIN}",
         {"beta_rad": lambda v: int(lib.tsa_manip_check_bend(v)),
          "alpha_rad": lambda v: int(lib.tsa_manip_check_direction(v))})
    return out.astype(np.float64)
