/* Array loops over the scalar shared model functions (host only; see models_glue.h). */
#include "models_glue.h"

#define CHECK_AT(i, call)                  \
    do {                                   \
        tsa_status_t st_ = (call);         \
        if (st_ != TSA_OK) {               \
            *bad_index = (i);              \
            return st_;                    \
        }                                  \
    } while (0)

static tsa_status_t kin_one(const tsa_kin_params_t *p, uint8_t quantity, float v, float *out)
{
    switch (quantity) {
    case TSA_GLUE_KIN_LENGTH: return tsa_kin_length(p, v, out);
    case TSA_GLUE_KIN_CONTRACTION: return tsa_kin_contraction(p, v, out);
    case TSA_GLUE_KIN_RADIUS: return tsa_kin_radius(p, v, out);
    case TSA_GLUE_KIN_JACOBIAN: return tsa_kin_jacobian(p, v, out);
    case TSA_GLUE_KIN_JACOBIAN_LIN: return tsa_kin_jacobian_lin(p, v, out);
    case TSA_GLUE_KIN_RADIUS_RATE: return tsa_kin_radius_rate(p, v, out);
    case TSA_GLUE_KIN_LIN_TOLERANCE: return tsa_kin_lin_tolerance(p, v, out);
    case TSA_GLUE_KIN_LIN_THETA_LIMIT: return tsa_kin_lin_theta_limit(p, v, out);
    case TSA_GLUE_KIN_LIN_UTILISATION: return tsa_kin_lin_utilisation(v, out);
    case TSA_GLUE_KIN_LENGTH_CONST_RADIUS: return tsa_kin_length_const_radius(p, v, out);
    case TSA_GLUE_KIN_RADIUS_FROM_LENGTH: return tsa_kin_radius_from_length(p, v, out);
    default: return TSA_ERR_PARAM;
    }
}

tsa_status_t tsa_glue_kin_map(const tsa_kin_params_t *p, uint8_t quantity, const float *in, float *out, uint32_t n,
                              uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (in == 0 || out == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i) CHECK_AT(i, kin_one(p, quantity, in[i], &out[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_kin_recursive(const tsa_kin_params_t *p, const float *theta_rad, float *length_m,
                                    float *radius_m, uint32_t n, uint32_t *bad_index)
{
    tsa_kin_recursive_t s;
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (theta_rad == 0 || length_m == 0 || radius_m == 0)) return TSA_ERR_NULL;
    CHECK_AT(0u, tsa_kin_recursive_init(&s, p));
    for (i = 0u; i < n; ++i) {
        CHECK_AT(i, tsa_kin_recursive_update(&s, p, theta_rad[i], &length_m[i]));
        radius_m[i] = s.radius_prev_m;
    }
    return TSA_OK;
}

tsa_status_t tsa_glue_kin_theta_from_contraction(const tsa_kin_params_t *p, const float *contraction_m,
                                                 const int8_t *direction, float *theta_rad, uint32_t n,
                                                 uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (contraction_m == 0 || direction == 0 || theta_rad == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i)
        CHECK_AT(i, tsa_kin_theta_from_contraction(p, contraction_m[i], direction[i], &theta_rad[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_kin_theta_from_length(const tsa_kin_params_t *p, const float *length_m, const int8_t *direction,
                                            float *theta_rad, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (length_m == 0 || direction == 0 || theta_rad == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i) CHECK_AT(i, tsa_kin_theta_from_length(p, length_m[i], direction[i], &theta_rad[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_compliant_kinetostatic(const tsa_compliant_params_t *p, const float *theta_rad,
                                             const float *load_N, float *length_m, float *tension_N, uint32_t n,
                                             uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (theta_rad == 0 || load_N == 0 || length_m == 0 || tension_N == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i)
        CHECK_AT(i, tsa_compliant_kinetostatic(p, theta_rad[i], load_N[i], &length_m[i], &tension_N[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_manip_bend(const tsa_manip_params_t *p, uint8_t alternative, const float *theta_rad,
                                 float *beta_rad, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (theta_rad == 0 || beta_rad == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i)
        CHECK_AT(i, alternative ? tsa_manip_bend_alt_from_theta(p, theta_rad[i], &beta_rad[i])
                                : tsa_manip_bend_from_theta(p, theta_rad[i], &beta_rad[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_manip_bend_rate(const tsa_manip_params_t *p, const float *theta_rad, const float *omega_rad_s,
                                      uint8_t model, float *beta_rate_rad_s, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (theta_rad == 0 || omega_rad_s == 0 || beta_rate_rad_s == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i)
        CHECK_AT(i, tsa_manip_bend_rate(p, theta_rad[i], omega_rad_s[i], model, &beta_rate_rad_s[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_manip_forward3(const tsa_manip_params_t *p, const float *theta3_rad, float *alpha_rad,
                                     float *c_res_m, float *beta_rad, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (theta3_rad == 0 || alpha_rad == 0 || c_res_m == 0 || beta_rad == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i)
        CHECK_AT(i, tsa_manip_forward3(p, &theta3_rad[3u * i], &alpha_rad[i], &c_res_m[i], &beta_rad[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_manip_inverse1(const tsa_manip_params_t *p, const float *beta_rad, const int8_t *direction,
                                     float *theta_rad, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (beta_rad == 0 || direction == 0 || theta_rad == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i) CHECK_AT(i, tsa_manip_inverse1(p, beta_rad[i], direction[i], &theta_rad[i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_manip_inverse3(const tsa_manip_params_t *p, const float *beta_rad, const float *alpha_rad,
                                     const int8_t *direction3, float *theta3_rad, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (beta_rad == 0 || alpha_rad == 0 || direction3 == 0 || theta3_rad == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i)
        CHECK_AT(i, tsa_manip_inverse3(p, beta_rad[i], alpha_rad[i], &direction3[3u * i], &theta3_rad[3u * i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_manip_inverse3_turns(const tsa_manip_inverse3_plan_t *plan, const float *beta_rad,
                                           const float *alpha_rad, float *turns3, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (beta_rad == 0 || alpha_rad == 0 || turns3 == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i) CHECK_AT(i, tsa_manip_inverse3_turns(plan, beta_rad[i], alpha_rad[i], &turns3[3u * i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_reduced_deriv(const tsa_reduced_params_t *p, const float *x2, const float *volts, float *dx2,
                                    uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (x2 == 0 || volts == 0 || dx2 == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i) CHECK_AT(i, tsa_reduced_deriv(p, &x2[2u * i], volts[i], &dx2[2u * i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_compliant_deriv(const tsa_compliant_dyn_params_t *p, const float *x2, const float *volts,
                                      const float *load_N, float *dx2, uint32_t n, uint32_t *bad_index)
{
    uint32_t i;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (n > 0u && (x2 == 0 || volts == 0 || load_N == 0 || dx2 == 0)) return TSA_ERR_NULL;
    for (i = 0u; i < n; ++i) CHECK_AT(i, tsa_compliant_deriv(p, &x2[2u * i], volts[i], load_N[i], &dx2[2u * i]));
    return TSA_OK;
}

tsa_status_t tsa_glue_reduced_simulate(const tsa_reduced_params_t *p, const float *x0, const float *volts,
                                       float dt_s, uint32_t substeps, float *x2_out, uint32_t n, uint32_t *bad_index)
{
    float x[2];
    float h;
    uint32_t i, k;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (x0 == 0 || (n > 0u && (volts == 0 || x2_out == 0))) return TSA_ERR_NULL;
    if (substeps == 0u) return TSA_ERR_SIZE;
    x[0] = x0[0];
    x[1] = x0[1];
    h = dt_s / (float)substeps;
    for (i = 0u; i < n; ++i) {
        for (k = 0u; k < substeps; ++k) CHECK_AT(i, tsa_rk4_step(tsa_reduced_deriv_fn, p, x, 2u, volts[i], h));
        x2_out[2u * i] = x[0];
        x2_out[2u * i + 1u] = x[1];
    }
    return TSA_OK;
}

tsa_status_t tsa_glue_compliant_simulate(const tsa_compliant_dyn_params_t *p, const float *x0, const float *volts,
                                         const float *load_N, float dt_s, uint32_t substeps, float *x2_out,
                                         uint32_t n, uint32_t *bad_index)
{
    tsa_compliant_ctx_t ctx;
    float x[2];
    float h;
    uint32_t i, k;
    if (bad_index == 0) return TSA_ERR_NULL;
    *bad_index = 0u;
    if (p == 0 || x0 == 0 || (n > 0u && (volts == 0 || load_N == 0 || x2_out == 0))) return TSA_ERR_NULL;
    if (substeps == 0u) return TSA_ERR_SIZE;
    ctx.params = *p;
    x[0] = x0[0];
    x[1] = x0[1];
    h = dt_s / (float)substeps;
    for (i = 0u; i < n; ++i) {
        ctx.load_N = load_N[i];
        for (k = 0u; k < substeps; ++k) CHECK_AT(i, tsa_rk4_step(tsa_compliant_deriv_fn, &ctx, x, 2u, volts[i], h));
        x2_out[2u * i] = x[0];
        x2_out[2u * i + 1u] = x[1];
    }
    return TSA_OK;
}
