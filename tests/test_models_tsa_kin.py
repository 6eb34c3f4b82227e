"""TSA kinematics of the C library against the float64 reference (tests/reference/models_ref.py).

Tolerances: the C computes in float32 (eps 1.2e-7). References are evaluated at the float32-
rounded inputs and parameters, so the remaining differences are float32 arithmetic: a few
1e-7 relative on lengths/contractions/angles, looser (1e-5) next to the variable-radius fold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference import models_ref as ref
from tsactl import models
from tsactl.native._tsa_c import ffi, lib
from tsactl.models.robot_params import TABLE_2_2, CompliantParams, RobotParams, TSAParams

F32 = np.float32
TWO_PI = 2 * math.pi


def f32(x):
    return np.asarray(x, dtype=F32).astype(float)


EPS32 = float(np.finfo(F32).eps)


def assert_close_cond(actual, func, theta, k=16.0, atol=1e-30):
    """|actual - f(theta)| <= k eps32 (1 + cond) |f(theta)| + atol, where cond = |theta f'/f| is the
    condition number of f (float64 central difference): float32 rounding of theta * r alone moves
    the result by eps * cond, which near the domain edge (L -> 0) or the fold is large."""
    theta = np.asarray(theta, dtype=float)
    desired = np.asarray(func(theta), dtype=float)
    d = 1e-7 * np.maximum(np.abs(theta), 1e-9)
    deriv = (np.asarray(func(theta + d)) - np.asarray(func(theta - d))) / (2 * d)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(desired != 0, np.abs(theta * deriv / desired), 0.0)
    tol = k * EPS32 * (1.0 + cond) * np.abs(desired) + atol
    err = np.abs(np.asarray(actual, dtype=float) - desired)
    worst = int(np.argmax(err - tol))
    assert np.all(err <= tol), f"element {worst}: {actual[worst]!r} vs {desired[worst]!r}, cond {cond[worst]:.3g}"


def rounded(p: TSAParams) -> TSAParams:
    return TSAParams(float(F32(p.L0_m)), float(F32(p.r0_m)), p.variable_radius)


def turns_f32(turns):
    """The radians C sees for `turns`, as float64."""
    return f32(np.asarray(turns, dtype=float) * TWO_PI)


def max_turns(p: TSAParams, fraction: float) -> float:
    x_max = p.L0_m * (math.sqrt(ref.FOLD_K) if p.variable_radius else 1.0)
    return fraction * x_max / p.r0_m / TWO_PI


tsa_params = st.builds(
    TSAParams,
    L0_m=st.floats(0.05, 0.5),
    r0_m=st.floats(1e-4, 3e-3),
    variable_radius=st.booleans(),
)


def test_c_defaults_match_python_table_2_2():
    kin = ffi.new("tsa_kin_params_t *")
    manip = ffi.new("tsa_manip_params_t *")
    red = ffi.new("tsa_reduced_params_t *")
    comp = ffi.new("tsa_compliant_dyn_params_t *")
    assert lib.tsa_kin_params_default(kin) == lib.TSA_OK
    assert lib.tsa_manip_params_default(manip) == lib.TSA_OK
    assert lib.tsa_reduced_params_default(red) == lib.TSA_OK
    assert lib.tsa_compliant_dyn_params_default(comp) == lib.TSA_OK
    r = RobotParams()
    pairs = [
        (kin.L0_m, r.L0_m), (kin.r0_m, r.r0_m), (manip.X0_m, r.X0_m), (manip.delta_m, r.delta_m),
        (manip.R_m, r.R_m), (manip.tsa.L0_m, r.L0_m), (red.inertia_kgm2, r.J0_kgm2), (red.damping_Nms, r.nu_Nms),
        (red.torque_per_volt_NmV, r.Km_NmV), (red.preload_N, r.preload_N),
        (red.stiffness_N_per_m, r.stiffness_N_per_m), (red.L0_m, r.L0_m), (red.r0_m, r.r0_m),
    ]
    c = CompliantParams()
    pairs += [
        (comp.tsa.L0_m, c.L0_m), (comp.tsa.w_m, c.w_m), (comp.tsa.KL_N, c.KL_N), (comp.tsa.Kw_N, c.Kw_N),
        (comp.inertia_kgm2, c.J_kgm2), (comp.damping_Nms, c.b_Nms), (comp.torque_const_NmA, c.Kt_NmA),
        (comp.resistance_ohm, c.resistance_ohm), (comp.coulomb_Nm, c.coulomb_Nm),
    ]
    for c_value, py_value in pairs:
        assert c_value == float(F32(py_value))
    assert kin.variable_radius == 0 and comp.tsa.n_strings == c.n_strings


@pytest.mark.parametrize("variable", [False, True])
def test_length_contraction_radius_table_2_2(variable):
    p = TSAParams(variable_radius=variable)
    q = rounded(p)
    turns = np.linspace(-max_turns(p, 0.99), max_turns(p, 0.99), 801)
    theta = turns_f32(turns)
    assert_close_cond(models.length(turns, p), lambda t: ref.length(t, q.L0_m, q.r0_m, variable), theta)
    assert_close_cond(models.contraction(turns, p), lambda t: ref.contraction(t, q.L0_m, q.r0_m, variable), theta)
    assert_close_cond(models.radius(turns, p), lambda t: ref.radius(t, q.L0_m, q.r0_m, variable), theta)


def test_small_contraction_keeps_relative_precision():
    # L0 - sqrt(L0^2 - x^2) in float32 would lose everything below ~1e-8 m; the C must not.
    turns = np.array([1e-3, 1e-2, 0.1])
    q = rounded(TABLE_2_2.tsa)
    c_ref = ref.contraction(turns_f32(turns), q.L0_m, q.r0_m, False)
    np.testing.assert_allclose(models.contraction(turns), c_ref, rtol=1e-6)
    assert np.all(models.contraction(turns) > 0)


@settings(max_examples=60, deadline=None)
@given(p=tsa_params, fractions=st.lists(st.floats(0.0, 0.97), min_size=1, max_size=20))
def test_contraction_random_parameters(p, fractions):
    q = rounded(p)
    turns = np.array(fractions) * max_turns(p, 1.0)
    theta = turns_f32(turns)
    assert_close_cond(models.contraction(turns, p),
                      lambda t: ref.contraction(t, q.L0_m, q.r0_m, p.variable_radius), theta)


@settings(max_examples=60, deadline=None)
@given(p=tsa_params, fractions=st.lists(st.floats(0.0, 0.97), min_size=1, max_size=20),
       direction=st.sampled_from([1, -1]))
def test_inverse_round_trip(p, fractions, direction):
    turns = direction * np.array(fractions) * max_turns(p, 1.0)
    c = models.contraction(turns, p)
    back = models.turns_from_contraction(c, p, direction)
    tol = 1e-4 if p.variable_radius else 2e-5
    np.testing.assert_allclose(back, turns, rtol=tol, atol=1e-5 * max_turns(p, 1.0))
    # the direction is kept wherever the contraction is a normal float32: below that (a subnormal
    # contraction, e.g. 2.8e-45 m) the product under (2.40)'s square root underflows to 0 turns
    assert np.all(np.sign(back[c >= np.finfo(np.float32).tiny]) == direction)


@settings(max_examples=40, deadline=None)
@given(p=tsa_params, fractions=st.lists(st.floats(0.0, 0.97), min_size=1, max_size=20),
       direction=st.sampled_from([1, -1]))
def test_inverse_matches_reference(p, fractions, direction):
    q = rounded(p)
    c = f32(np.array(fractions) * q.L0_m * ((1 - 1 / math.sqrt(3)) if p.variable_radius else 1.0))
    theta_ref = ref.theta_from_contraction(c, q.L0_m, q.r0_m, p.variable_radius, direction)
    np.testing.assert_allclose(models.turns_from_contraction(c, p, direction) * TWO_PI, theta_ref, rtol=2e-6,
                               atol=1e-9)
    L = f32(q.L0_m - c)
    L = L[L > 0]
    np.testing.assert_allclose(models.turns_from_length(L, p, direction) * TWO_PI,
                               ref.theta_from_length(L, q.L0_m, q.r0_m, p.variable_radius, direction), rtol=3e-5,
                               atol=1e-9 * q.L0_m / q.r0_m)


def test_recursive_estimate_matches_reference_and_converges_to_fixed_point():
    p = TABLE_2_2.tsa
    q = rounded(p)
    turns = np.linspace(0, 25, 200)  # a ramp sampled like the encoder in the seed
    L, r = models.recursive_length(turns, p)
    L_ref, r_ref = ref.recursive(turns_f32(turns), q.L0_m, q.r0_m)
    np.testing.assert_allclose(L, L_ref, rtol=5e-7)
    np.testing.assert_allclose(r, r_ref, rtol=5e-7)
    # Holding one angle, the recursion's fixed point is the exact variable-radius length.
    held = np.full(60, 20.0)
    L_held, r_held = models.recursive_length(held, p)
    pv = TSAParams(p.L0_m, p.r0_m, True)
    np.testing.assert_allclose(L_held[-1], models.length(20.0, pv), rtol=2e-6)
    np.testing.assert_allclose(r_held[-1], models.radius(20.0, pv), rtol=2e-6)
    assert models.radius_from_length(L_held[-1], p) == pytest.approx(r_held[-1], rel=1e-6)


@pytest.mark.parametrize("variable", [False, True])
def test_jacobian_and_linearisation(variable):
    p = TSAParams(variable_radius=variable)
    q = rounded(p)
    turns = np.linspace(-max_turns(p, 0.95), max_turns(p, 0.95), 301)
    theta = turns_f32(turns)
    assert_close_cond(models.jacobian(turns, p), lambda t: ref.jacobian(t, q.L0_m, q.r0_m, variable), theta)
    np.testing.assert_allclose(models.jacobian_lin(turns, p), ref.jacobian_lin(theta, q.L0_m, q.r0_m), rtol=1e-6,
                               atol=1e-15)
    if not variable:
        # h is the derivative of the contraction: compare with a float64 central difference.
        d = 1e-6
        fd = (ref.contraction(theta + d, q.L0_m, q.r0_m, False) - ref.contraction(theta - d, q.L0_m, q.r0_m, False)) / (2 * d)
        np.testing.assert_allclose(models.jacobian(turns, p), fd, rtol=1e-5, atol=1e-12)


def test_radius_rate_matches_2_11_and_the_fixed_point_derivative():
    p = TSAParams(variable_radius=True)
    q = rounded(p)
    turns = np.linspace(-max_turns(p, 0.9), max_turns(p, 0.9), 121)
    theta = turns_f32(turns)
    assert_close_cond(models.radius_rate(turns, p), lambda t: ref.radius_rate(t, q.L0_m, q.r0_m), theta)
    d = 1e-5
    fd = (ref.radius(theta + d, q.L0_m, q.r0_m, True) - ref.radius(theta - d, q.L0_m, q.r0_m, True)) / (2 * d)
    np.testing.assert_allclose(models.radius_rate(turns, p), fd, rtol=5e-4, atol=1e-12)
    assert np.all(models.radius_rate(turns, TABLE_2_2.tsa) == 0.0)


def test_linearisation_tolerance_relations():
    p = TABLE_2_2.tsa
    q = rounded(p)
    turns = np.linspace(0.5, 45, 90)
    theta = turns_f32(turns)
    lam = models.lin_tolerance(turns, p)
    np.testing.assert_allclose(lam, ref.lin_tolerance(theta, q.L0_m, q.r0_m), rtol=2e-6, atol=1e-9)
    np.testing.assert_allclose(lam, models.contraction(turns, p) / p.L0_m, rtol=1e-6)  # lambda = contraction ratio
    np.testing.assert_allclose(models.lin_turns_limit(lam, p), turns, rtol=1e-4)  # (2.20) inverts (2.19)
    tol = np.linspace(0, 1, 11)
    np.testing.assert_allclose(models.lin_utilisation(tol), ref.lin_utilisation(tol), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(models.lin_turns_limit(tol[:-1], p) * TWO_PI * p.r0_m / p.L0_m,
                               ref.lin_utilisation(tol[:-1]), rtol=1e-5, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(turns=st.floats(0, 60), load=st.floats(0, 200), KL=st.floats(2e3, 5e4))
def test_compliant_kinetostatic_matches_reference(turns, load, KL):
    p = CompliantParams(KL_N=KL)
    theta = float(turns_f32(turns))
    X_ref, fs_ref = ref.compliant(theta, float(F32(load)), float(F32(p.L0_m)), float(F32(p.w_m)), float(F32(KL)),
                                  p.n_strings)
    X, fs = models.compliant_kinetostatic(turns, load, p)
    assert X == pytest.approx(X_ref, rel=2e-6)
    assert fs == pytest.approx(fs_ref, rel=2e-5, abs=1e-6)


def test_compliant_model_limits():
    p = CompliantParams()
    turns = np.linspace(0, 60, 7)
    X0, fs0 = models.compliant_kinetostatic(turns, 0.0, p)
    rigid = TSAParams(p.L0_m, p.w_m, False)
    np.testing.assert_allclose(X0, models.length(turns, rigid), rtol=1e-6)
    assert np.all(fs0 == 0)
    X_loaded, fs = models.compliant_kinetostatic(turns, 50.0, p)
    assert np.all(X_loaded > X0)  # a load stretches the strings
    assert fs[0] == pytest.approx(25.0, rel=1e-6)  # untwisted: each of N = 2 strings carries Fz / 2
    assert np.all(np.diff(fs) > 0)  # twisting raises the fibre tension for the same load


# ---- domain errors -------------------------------------------------------------------------------


def test_out_of_domain_turns_raise_named_errors():
    limit = TABLE_2_2.L0_m / TABLE_2_2.r0_m / TWO_PI
    with pytest.raises(models.ModelDomainError) as e:
        models.contraction([1.0, 2.0, limit * 1.001], TABLE_2_2.tsa)
    msg = str(e.value)
    assert "turns[2]" in msg and "allowed" in msg and f"{limit:.4g}" in msg
    assert e.value.argument == "turns" and e.value.index == (2,) and e.value.status == "TSA_ERR_DOMAIN"
    with pytest.raises(models.ModelDomainError, match=r"turns\[1, 0\].*NaN"):
        models.length([[1.0, 2.0], [np.nan, 1.0]])
    with pytest.raises(models.ModelDomainError, match="NaN or infinite"):
        models.jacobian(np.inf)
    with pytest.raises(models.ModelDomainError, match="turns"):
        models.contraction(1e30)  # overflows float32: reported, not returned as inf
    pv = TSAParams(variable_radius=True)
    with pytest.raises(models.ModelDomainError, match="variable radius"):
        models.length(max_turns(pv, 1.01), pv)  # beyond the fold of (2.4)+(2.5)
    assert np.isfinite(models.length(max_turns(pv, 0.999), pv))


def test_inverse_domain_errors():
    p = TABLE_2_2.tsa
    for bad in (-1e-6, p.L0_m, 1.0, np.nan):
        with pytest.raises(models.ModelDomainError, match="contraction_m"):
            models.turns_from_contraction(bad, p)
    with pytest.raises(models.ModelDomainError, match="direction"):
        models.turns_from_contraction(0.01, p, direction=0)
    with pytest.raises(models.ModelDomainError, match="length_m"):
        models.turns_from_length(-0.1, p)
    with pytest.raises(models.ModelDomainError, match="tolerance"):
        models.lin_turns_limit(1.0, p)
    with pytest.raises(models.ModelDomainError, match="load_N"):
        models.compliant_kinetostatic(1.0, -2.0)


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError, match="L0_m"):
        TSAParams(L0_m=-1.0)
    with pytest.raises(ValueError, match="r0_m"):
        RobotParams(r0_m=float("nan"))
    with pytest.raises(TypeError, match="params"):
        models.contraction(1.0, params=TABLE_2_2)  # a RobotParams where a TSAParams is needed
    bad = ffi.new("tsa_kin_params_t *", {"L0_m": 0.1, "r0_m": 0.0, "variable_radius": 0})
    out = ffi.new("float *", 123.0)
    assert lib.tsa_kin_contraction(bad, 1.0, out) == lib.TSA_ERR_PARAM
    assert out[0] == 123.0  # outputs untouched on error
    assert lib.tsa_kin_contraction(ffi.NULL, 1.0, out) == lib.TSA_ERR_NULL
