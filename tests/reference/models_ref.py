"""Float64 numpy/scipy reference of the TSA and manipulator models (ch. 2, ch. 4.2).

Written straight from the equations (MODELS.md / the dissertation), without the C library's
algebraic rewrites: lengths via sqrt(L0^2 - theta^2 r^2), the variable-radius fixed point by
a bracketing root finder, the compliant model by a root finder on the tension. Angles in rad.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

FOLD_K = 2.0 / (3.0 * math.sqrt(3.0))


def length_const(theta, L0, r0):
    """(2.4) with r = r0; NaN outside the domain."""
    theta = np.asarray(theta, dtype=float)
    return np.sqrt(L0**2 - theta**2 * r0**2)


def radius_of_length(length, L0, r0):
    """(2.5)."""
    return r0 * np.sqrt(L0 / np.asarray(length, dtype=float))


def _var_contraction_scalar(theta: float, L0: float, r0: float) -> float:
    if theta == 0.0:
        return 0.0
    # L^2 = L0^2 - theta^2 r(L)^2 with r(L)^2 = r0^2 L0 / L, written for C = L0 - L (so that small
    # contractions keep their relative precision): C (2 L0 - C) (L0 - C) = theta^2 r0^2 L0.
    # Physical branch: L in [L0/sqrt3, L0], i.e. C in [0, L0 (1 - 1/sqrt3)].
    rhs = theta**2 * r0**2 * L0

    def f(c: float) -> float:
        return c * (2 * L0 - c) * (L0 - c) - rhs

    return brentq(f, 0.0, L0 * (1 - 1 / math.sqrt(3.0)), xtol=1e-300, rtol=1e-15, maxiter=500)


def contraction_var(theta, L0, r0):
    """Exact fixed point of (2.4)+(2.5) by root bracketing, as a contraction."""
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    return np.array([_var_contraction_scalar(float(t), L0, r0) for t in theta.ravel()]).reshape(theta.shape)


def length_var(theta, L0, r0):
    return L0 - contraction_var(theta, L0, r0)


def length(theta, L0, r0, variable):
    return length_var(theta, L0, r0) if variable else length_const(theta, L0, r0)


def radius(theta, L0, r0, variable):
    if not variable:
        return np.full(np.shape(theta), r0, dtype=float)
    return radius_of_length(length_var(theta, L0, r0), L0, r0)


def contraction(theta, L0, r0, variable):
    if variable:
        return contraction_var(theta, L0, r0)
    x2 = np.asarray(theta, dtype=float) ** 2 * r0**2
    return x2 / (L0 + np.sqrt(L0**2 - x2))  # = L0 - sqrt(L0^2 - x^2) without float64 cancellation


def recursive(thetas, L0, r0):
    """(2.6) along a sequence: L[k] = sqrt(L0^2 - theta[k]^2 r[k-1]^2), r[0] = r0."""
    r_prev = r0
    lengths, radii = [], []
    for t in np.asarray(thetas, dtype=float):
        length_k = math.sqrt(L0**2 - t**2 * r_prev**2)
        r_prev = r0 * math.sqrt(L0 / length_k)
        lengths.append(length_k)
        radii.append(r_prev)
    return np.array(lengths), np.array(radii)


def theta_from_length(length, L0, r0, variable, direction=1):
    """(2.40): theta = +-sqrt(L0^2 - L^2) / r, r = r0 or r0 sqrt(L0/L)."""
    length = np.asarray(length, dtype=float)
    r = radius_of_length(length, L0, r0) if variable else r0
    return direction * np.sqrt(L0**2 - length**2) / r


def theta_from_contraction(c, L0, r0, variable, direction=1):
    """(2.40) with L = L0 - C, L0^2 - L^2 = C (2 L0 - C) (no float64 cancellation for small C)."""
    c = np.asarray(c, dtype=float)
    r = radius_of_length(L0 - c, L0, r0) if variable else r0
    return direction * np.sqrt(c * (2 * L0 - c)) / r


def jacobian(theta, L0, r0, variable):
    """(2.12): h = r^2 theta / sqrt(L0^2 - r^2 theta^2) with the current r."""
    theta = np.asarray(theta, dtype=float)
    r = radius(theta, L0, r0, variable)
    return r**2 * theta / np.sqrt(L0**2 - r**2 * theta**2)


def jacobian_lin(theta, L0, r0):
    """(2.16)."""
    return r0**2 * np.asarray(theta, dtype=float) / L0


def radius_rate(theta, L0, r0):
    """(2.11) per unit theta'."""
    theta = np.asarray(theta, dtype=float)
    length_ = length_var(theta, L0, r0)
    r = radius_of_length(length_, L0, r0)
    s = r0 * math.sqrt(L0)
    return s * theta * r**2 / (2 * length_**2.5 - s * r * theta**2)


def lin_tolerance(theta, L0, r0):
    """(2.18) literally: 1 - h~/h with constant radius r0 (theta != 0)."""
    return 1.0 - jacobian_lin(theta, L0, r0) / jacobian(theta, L0, r0, False)


def lin_theta_limit(lam, L0, r0):
    """(2.20)."""
    lam = np.asarray(lam, dtype=float)
    return L0 / r0 * np.sqrt(1.0 - (1.0 - lam) ** 2)


def lin_utilisation(lam):
    """(2.21)."""
    lam = np.asarray(lam, dtype=float)
    return np.sqrt(1.0 - (1.0 - lam) ** 2)


def compliant(theta: float, load: float, L0: float, w: float, KL: float, n: int) -> tuple[float, float]:
    """(4.1)-(4.2) with X0 = L0 (1 + Fz/(N KL)): solve Fs = Fz X0 / (N X(Fs)) for Fs; returns (X, Fs)."""
    X0 = L0 * (1.0 + load / (n * KL))

    def X(fs: float) -> float:
        return math.sqrt(L0**2 * (1.0 + fs / KL) ** 2 - theta**2 * w**2)

    if load == 0.0:
        return X(0.0), 0.0
    lo = load / n
    if lo - load * X0 / (n * X(lo)) >= 0.0:
        return X(lo), lo
    hi = lo
    while load * X0 / (n * X(hi)) > hi:
        hi *= 2.0
    fs = brentq(lambda f: f - load * X0 / (n * X(f)), lo, hi, xtol=1e-14, rtol=1e-15)
    return X(fs), fs


# ---- manipulator (ch. 2) ----------------------------------------------------------------------


def bend(theta, robot, variable=False):
    """(2.7) beta = (X0 - L + delta)/R with the documented slack choice: max(beta, 0)."""
    L = length(theta, robot.L0_m, robot.r0_m, variable)
    return np.maximum((robot.X0_m - L + robot.delta_m) / robot.R_m, 0.0)


def bend_alt(theta, robot, variable=False):
    """(2.8)-(2.9) literally, then max(., 0)."""
    L = length(theta, robot.L0_m, robot.r0_m, variable)
    X = L - robot.delta_m
    outer = robot.X0_m + (robot.X0_m - X)
    outer = np.where(outer < robot.L0_m - robot.delta_m, outer, robot.L0_m - robot.delta_m)
    return np.maximum((outer - X) / (2 * robot.R_m), 0.0)


def bend_rate(theta, omega, robot, model, variable=False):
    theta = np.asarray(theta, dtype=float)
    L0, r0, R = robot.L0_m, robot.r0_m, robot.R_m
    r = radius(theta, L0, r0, variable)
    if model == "linearised":  # (2.17), linearised at theta = 0 where r = r0
        return r0**2 * theta * omega / (R * L0)
    if model == "conventional":  # (2.12)
        return r**2 * theta / (R * np.sqrt(L0**2 - r**2 * theta**2)) * omega
    rdot = radius_rate(theta, L0, r0) * omega if variable else 0.0  # (2.11)
    return (omega * r + theta * rdot) * theta * r / (R * np.sqrt(L0**2 - theta**2 * r**2))  # (2.10)


def wrap_direction(alpha):
    """Into [-pi/6, 11pi/6)."""
    return (np.asarray(alpha, dtype=float) + math.pi / 6) % (2 * math.pi) - math.pi / 6


def forward3_contraction(c, robot):
    """(2.30)-(2.33): contractions (..., 3) -> (alpha, Cres, beta)."""
    c = np.asarray(c, dtype=float)
    c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2]
    alpha = wrap_direction(np.arctan2(c1 - (c2 + c3) / 2, (math.sqrt(3) / 2) * (c3 - c2)))
    c_res = np.sqrt((c1 - (c2 + c3) / 2) ** 2 + 0.75 * (c3 - c2) ** 2)
    l_res = robot.L0_m - c_res
    beta = np.maximum((robot.X0_m - l_res + robot.delta_m) / robot.R_m, 0.0)
    return alpha, c_res, beta


def inverse3_contraction(beta, alpha, robot):
    """(2.36)-(2.39) region by region as in the dissertation."""
    l_res = robot.X0_m + robot.delta_m - beta * robot.R_m
    c_res = robot.L0_m - l_res
    p6 = math.pi / 6
    if -p6 < alpha < math.pi / 2:
        c2 = 0.0
        c3 = c_res * math.cos(alpha) / math.cos(p6)
        c1 = c3 * math.sin(p6) + c_res * math.sin(alpha)
    elif math.pi / 2 < alpha < 7 * p6:
        c3 = 0.0
        c2 = -c_res * math.cos(alpha) / math.cos(p6)
        c1 = c2 * math.sin(p6) + c_res * math.sin(alpha)
    elif 7 * p6 < alpha < 11 * p6:
        c1 = 0.0
        c2 = -(c_res / 2) * (math.sin(alpha) / math.sin(p6) + math.cos(alpha) / math.cos(p6))
        c3 = c_res * math.cos(alpha) / math.cos(p6) + c2
    elif alpha == math.pi / 2:
        c1, c2, c3 = c_res, 0.0, 0.0
    elif alpha == 7 * p6:
        c1, c2, c3 = 0.0, c_res, 0.0
    else:  # -pi/6 or 11pi/6
        c1, c2, c3 = 0.0, 0.0, c_res
    return np.array([c1, c2, c3])


def inverse3_turns(beta, alpha, robot, direction=(1, 1, 1), boundaries=None):
    """(2.36)-(2.40) in turns over arrays: the regions of inverse3_contraction (float64), then
    theta_from_contraction. ``boundaries``: the four TSA directions (-pi/6, pi/2, 7pi/6, 11pi/6) as
    the caller's inputs spell them (the float32 constants of the C library: an input equal to one
    is that single-TSA direction)."""
    beta = np.asarray(beta, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    lo, b1, b2, hi = boundaries if boundaries is not None else (-math.pi / 6, math.pi / 2, 7 * math.pi / 6,
                                                                11 * math.pi / 6)
    c_res = robot.L0_m - (robot.X0_m + robot.delta_m - beta * robot.R_m)
    p6 = math.pi / 6
    ca, sa = np.cos(alpha), np.sin(alpha)
    r1 = (alpha > lo) & (alpha < b1)
    r2 = (alpha > b1) & (alpha < b2)
    r3 = (alpha > b2) & (alpha < hi)
    c = np.zeros(beta.shape + (3,))
    c3 = c_res * ca / math.cos(p6)
    c2_r2 = -c_res * ca / math.cos(p6)
    c2_r3 = -(c_res / 2) * (sa / math.sin(p6) + ca / math.cos(p6))
    c[..., 0] = np.where(r1, c3 * math.sin(p6) + c_res * sa, np.where(r2, c2_r2 * math.sin(p6) + c_res * sa, 0.0))
    c[..., 1] = np.where(r2, c2_r2, np.where(r3, c2_r3, 0.0))
    c[..., 2] = np.where(r1, c3, np.where(r3, c3 + c2_r3, 0.0))
    c[..., 0] = np.where(alpha == b1, c_res, c[..., 0])
    c[..., 1] = np.where(alpha == b2, c_res, c[..., 1])
    c[..., 2] = np.where((alpha == lo) | (alpha == hi), c_res, c[..., 2])
    c = np.maximum(c, 0.0)
    theta = theta_from_contraction(c, robot.L0_m, robot.r0_m, robot.variable_radius, np.asarray(direction))
    return theta / (2 * math.pi)


# ---- dynamics -----------------------------------------------------------------------------------


def reduced_deriv(x, volts, robot, variable=False):
    """(2.35) with Fz = preload + a C(theta)."""
    theta, omega = float(x[0]), float(x[1])
    h = np.asarray(jacobian(theta, robot.L0_m, robot.r0_m, variable)).item()
    c = np.asarray(contraction(theta, robot.L0_m, robot.r0_m, variable)).item()
    fz = robot.preload_N + robot.stiffness_N_per_m * c
    return np.array([omega, (robot.Km_NmV * volts - robot.nu_Nms * omega - h * fz) / robot.J0_kgm2])


def compliant_deriv(x, volts, load, p):
    """(4.3)-(4.4)."""
    theta, omega = float(x[0]), float(x[1])
    X, _ = compliant(theta, load, p.L0_m, p.w_m, p.KL_N, p.n_strings)
    w = p.w_m
    H = theta * w**2 / X
    dcx = 2 * (w / X**2) ** 2 * ((2 * p.L0_m**2 - w**2 * theta**2) / p.Kw_N * w * theta**3 + p.L0_m**3 / p.KL_N * theta)
    tau_m = p.Kt_NmA / p.resistance_ohm * volts
    acc = (tau_m - (H + 0.5 * dcx * load) * load - p.b_Nms * omega - p.coulomb_Nm * np.sign(omega)) / p.J_kgm2
    return np.array([omega, acc])
