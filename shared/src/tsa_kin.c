/* TSA kinematics (ch. 2.3.2) and the compliant kinetostatic model (4.1)-(4.2).
 * Float32 throughout: contractions are computed as x^2 / (L0 + sqrt((L0-x)(L0+x))) so small
 * contractions keep full relative precision (no cancellation in L0 - sqrt(L0^2 - x^2)). */
#include "tsa/tsa_kin.h"

#include <math.h>

#define TSA_TWO_PI_F 6.28318530717958647692f
/* Largest k = (theta r0 / L0)^2 for which L^3 - L0^2 L + k L0^3 = 0 has a root: 2 / (3 sqrt 3). */
#define TSA_KIN_FOLD_K 0.38490017945975050f
/* Physical branch of the variable-radius fixed point: L / L0 > 1/sqrt(3). */
#define TSA_KIN_FOLD_L_RATIO 0.57735026918962576f

static int finite_f(float v) { return isfinite(v) ? 1 : 0; }

tsa_status_t tsa_kin_params_default(tsa_kin_params_t *p)
{
    if (p == 0) return TSA_ERR_NULL;
    p->L0_m = TSA_ROBOT_L0_M;
    p->r0_m = TSA_ROBOT_R0_M;
    p->variable_radius = 0u;
    return TSA_OK;
}

tsa_status_t tsa_kin_params_check(const tsa_kin_params_t *p)
{
    if (p == 0) return TSA_ERR_NULL;
    if (!finite_f(p->L0_m) || !(p->L0_m > 0.0f)) return TSA_ERR_PARAM;
    if (!finite_f(p->r0_m) || !(p->r0_m > 0.0f)) return TSA_ERR_PARAM;
    if (p->variable_radius > 1u) return TSA_ERR_PARAM;
    return TSA_OK;
}

/* Contraction and length of a string of length L0 twisted to helix "width" x = |theta| r. */
static tsa_status_t contraction_of_x(float L0, float x, float *contraction, float *length)
{
    float len;
    if (!(x < L0)) return TSA_ERR_DOMAIN;
    len = sqrtf((L0 - x) * (L0 + x));
    *contraction = (x * x) / (L0 + len);
    *length = len;
    return TSA_OK;
}

/* The constant-radius string state at theta: parameters and theta checked first. */
static tsa_status_t const_radius_state(const tsa_kin_params_t *p, float theta_rad, float *contraction, float *length)
{
    tsa_status_t st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(theta_rad)) return TSA_ERR_NAN;
    return contraction_of_x(p->L0_m, fabsf(theta_rad) * p->r0_m, contraction, length);
}

tsa_status_t tsa_kin_length_const_radius(const tsa_kin_params_t *p, float theta_rad, float *length_m)
{
    float c, len;
    tsa_status_t st;
    if (length_m == 0) return TSA_ERR_NULL;
    st = const_radius_state(p, theta_rad, &c, &len);
    if (st != TSA_OK) return st;
    *length_m = len;
    return TSA_OK;
}

tsa_status_t tsa_kin_radius_from_length(const tsa_kin_params_t *p, float length_m, float *radius_m)
{
    tsa_status_t st;
    if (radius_m == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(length_m)) return TSA_ERR_NAN;
    if (!(length_m > 0.0f) || length_m > p->L0_m) return TSA_ERR_DOMAIN;
    {
        float r = p->r0_m * sqrtf(p->L0_m / length_m);
        if (!finite_f(r)) return TSA_ERR_DOMAIN; /* a denormal length: r overflows */
        *radius_m = r;
    }
    return TSA_OK;
}

/* Contraction ratio c = C/L0 of the variable-radius fixed point for k = (theta r0 / L0)^2.
 * With l = L/L0: l^3 - l + k = 0, and c = 1 - l satisfies c (1-c)(2-c) = k, so
 * c = k / (l (1 + l)) (no cancellation). l from the trigonometric root, then one Newton step. */
static tsa_status_t var_radius_ratio(float k, float *ratio_c)
{
    float l, c, g, dg;
    if (!(k < TSA_KIN_FOLD_K)) return TSA_ERR_DOMAIN;
    l = 1.15470053837925153f * cosf(acosf(-2.59807621135331512f * k) / 3.0f);
    c = k / (l * (1.0f + l));
    g = c * (1.0f - c) * (2.0f - c) - k;
    dg = 2.0f - 6.0f * c + 3.0f * c * c;
    if (dg > 0.05f) c -= g / dg;
    if (!(c >= 0.0f) || !(c < 1.0f - TSA_KIN_FOLD_L_RATIO + 1e-6f)) return TSA_ERR_DOMAIN;
    *ratio_c = c;
    return TSA_OK;
}

/* Length, contraction and radius with the model of p (p already checked, theta finite). */
static tsa_status_t model_state(const tsa_kin_params_t *p, float theta_rad, float *length, float *contraction,
                                float *radius)
{
    float x = fabsf(theta_rad) * p->r0_m;
    tsa_status_t st;
    if (!p->variable_radius) {
        st = contraction_of_x(p->L0_m, x, contraction, length);
        if (st != TSA_OK) return st;
        *radius = p->r0_m;
        return TSA_OK;
    } else {
        float k, c;
        if (!(x < p->L0_m)) return TSA_ERR_DOMAIN;
        k = (x / p->L0_m) * (x / p->L0_m);
        st = var_radius_ratio(k, &c);
        if (st != TSA_OK) return st;
        *contraction = c * p->L0_m;
        *length = (1.0f - c) * p->L0_m;
        *radius = p->r0_m / sqrtf(1.0f - c);
        return TSA_OK;
    }
}

static tsa_status_t checked_state(const tsa_kin_params_t *p, float theta_rad, float *length, float *contraction,
                                  float *radius)
{
    tsa_status_t st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(theta_rad)) return TSA_ERR_NAN;
    return model_state(p, theta_rad, length, contraction, radius);
}

tsa_status_t tsa_kin_length_var_radius(const tsa_kin_params_t *p, float theta_rad, float *length_m,
                                       float *radius_m)
{
    tsa_kin_params_t q;
    float len, c, r;
    tsa_status_t st;
    if (length_m == 0 || radius_m == 0 || p == 0) return TSA_ERR_NULL;
    q = *p;
    q.variable_radius = 1u;
    st = checked_state(&q, theta_rad, &len, &c, &r);
    if (st != TSA_OK) return st;
    *length_m = len;
    *radius_m = r;
    return TSA_OK;
}

tsa_status_t tsa_kin_length(const tsa_kin_params_t *p, float theta_rad, float *length_m)
{
    float len, c, r;
    tsa_status_t st;
    if (length_m == 0) return TSA_ERR_NULL;
    st = checked_state(p, theta_rad, &len, &c, &r);
    if (st == TSA_OK) *length_m = len;
    return st;
}

tsa_status_t tsa_kin_contraction(const tsa_kin_params_t *p, float theta_rad, float *contraction_m)
{
    float len, c, r;
    tsa_status_t st;
    if (contraction_m == 0) return TSA_ERR_NULL;
    st = checked_state(p, theta_rad, &len, &c, &r);
    if (st == TSA_OK) *contraction_m = c;
    return st;
}

tsa_status_t tsa_kin_radius(const tsa_kin_params_t *p, float theta_rad, float *radius_m)
{
    float len, c, r;
    tsa_status_t st;
    if (radius_m == 0) return TSA_ERR_NULL;
    st = checked_state(p, theta_rad, &len, &c, &r);
    if (st == TSA_OK) *radius_m = r;
    return st;
}

tsa_status_t tsa_kin_contraction_from_turns(const tsa_kin_params_t *p, float turns, float *contraction_m)
{
    /* NaN turns stay NaN in radians and are reported by tsa_kin_contraction. */
    return tsa_kin_contraction(p, turns * TSA_TWO_PI_F, contraction_m);
}

tsa_status_t tsa_kin_recursive_init(tsa_kin_recursive_t *s, const tsa_kin_params_t *p)
{
    tsa_status_t st;
    if (s == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    s->radius_prev_m = p->r0_m;
    return TSA_OK;
}

tsa_status_t tsa_kin_recursive_update(tsa_kin_recursive_t *s, const tsa_kin_params_t *p, float theta_rad,
                                      float *length_m)
{
    float c, len;
    tsa_status_t st;
    if (s == 0 || length_m == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(theta_rad)) return TSA_ERR_NAN;
    if (!finite_f(s->radius_prev_m) || !(s->radius_prev_m > 0.0f)) return TSA_ERR_STATE;
    st = contraction_of_x(p->L0_m, fabsf(theta_rad) * s->radius_prev_m, &c, &len);
    if (st != TSA_OK) return st;
    if (!(len > 0.0f)) return TSA_ERR_DOMAIN;
    s->radius_prev_m = p->r0_m * sqrtf(p->L0_m / len);
    *length_m = len;
    return TSA_OK;
}

static tsa_status_t check_direction(int8_t direction)
{
    return (direction == 1 || direction == -1) ? TSA_OK : TSA_ERR_DOMAIN;
}

/* theta from contraction C (0 <= C < L0): sqrt(L0^2 - L^2) = sqrt(C (2 L0 - C)). */
static tsa_status_t theta_of_contraction(const tsa_kin_params_t *p, float contraction, int8_t direction,
                                         float *theta_rad)
{
    float len = p->L0_m - contraction;
    float r = p->r0_m;
    if (!(contraction >= 0.0f) || !(contraction < p->L0_m) || !(len > 0.0f)) return TSA_ERR_DOMAIN;
    if (p->variable_radius) {
        if (!(len > TSA_KIN_FOLD_L_RATIO * p->L0_m)) return TSA_ERR_DOMAIN;
        r = p->r0_m * sqrtf(p->L0_m / len);
    }
    *theta_rad = (float)direction * sqrtf(contraction * (2.0f * p->L0_m - contraction)) / r;
    return TSA_OK;
}

tsa_status_t tsa_kin_theta_from_contraction(const tsa_kin_params_t *p, float contraction_m, int8_t direction,
                                            float *theta_rad)
{
    tsa_status_t st;
    if (theta_rad == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(contraction_m)) return TSA_ERR_NAN;
    st = check_direction(direction);
    if (st != TSA_OK) return st;
    return theta_of_contraction(p, contraction_m, direction, theta_rad);
}

tsa_status_t tsa_kin_theta_from_length(const tsa_kin_params_t *p, float length_m, int8_t direction,
                                       float *theta_rad)
{
    tsa_status_t st;
    if (theta_rad == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(length_m)) return TSA_ERR_NAN;
    if (!(length_m > 0.0f) || length_m > p->L0_m) return TSA_ERR_DOMAIN;
    st = check_direction(direction);
    if (st != TSA_OK) return st;
    return theta_of_contraction(p, p->L0_m - length_m, direction, theta_rad);
}

tsa_status_t tsa_kin_turns_from_contraction(const tsa_kin_params_t *p, float contraction_m, int8_t direction,
                                            float *turns)
{
    float theta;
    tsa_status_t st;
    if (turns == 0) return TSA_ERR_NULL;
    st = tsa_kin_theta_from_contraction(p, contraction_m, direction, &theta);
    if (st == TSA_OK) *turns = theta / TSA_TWO_PI_F;
    return st;
}

tsa_status_t tsa_kin_jacobian(const tsa_kin_params_t *p, float theta_rad, float *h_m_per_rad)
{
    float len, c, r;
    tsa_status_t st;
    if (h_m_per_rad == 0) return TSA_ERR_NULL;
    st = checked_state(p, theta_rad, &len, &c, &r);
    if (st != TSA_OK) return st;
    if (!(len > 0.0f)) return TSA_ERR_DOMAIN;
    *h_m_per_rad = r * r * theta_rad / len;
    return TSA_OK;
}

tsa_status_t tsa_kin_jacobian_lin(const tsa_kin_params_t *p, float theta_rad, float *h_m_per_rad)
{
    float len, c, r;
    tsa_status_t st;
    if (h_m_per_rad == 0) return TSA_ERR_NULL;
    /* Same domain as the nonlinear model: the linearisation is only defined where the TSA is. */
    st = checked_state(p, theta_rad, &len, &c, &r);
    if (st != TSA_OK) return st;
    *h_m_per_rad = p->r0_m * p->r0_m * theta_rad / p->L0_m;
    return TSA_OK;
}

tsa_status_t tsa_kin_radius_rate(const tsa_kin_params_t *p, float theta_rad, float *dr_m_per_rad)
{
    float len, c, r, s, den;
    tsa_status_t st;
    if (dr_m_per_rad == 0) return TSA_ERR_NULL;
    st = checked_state(p, theta_rad, &len, &c, &r);
    if (st != TSA_OK) return st;
    if (!p->variable_radius) {
        *dr_m_per_rad = 0.0f;
        return TSA_OK;
    }
    s = p->r0_m * sqrtf(p->L0_m);
    den = 2.0f * len * len * sqrtf(len) - s * r * theta_rad * theta_rad;
    if (!(den > 0.0f)) return TSA_ERR_DOMAIN;
    *dr_m_per_rad = s * theta_rad * r * r / den;
    return TSA_OK;
}

tsa_status_t tsa_kin_lin_tolerance(const tsa_kin_params_t *p, float theta_rad, float *lambda)
{
    float c, len;
    tsa_status_t st;
    if (lambda == 0) return TSA_ERR_NULL;
    st = const_radius_state(p, theta_rad, &c, &len);
    if (st != TSA_OK) return st;
    *lambda = c / p->L0_m;
    return TSA_OK;
}

tsa_status_t tsa_kin_lin_theta_limit(const tsa_kin_params_t *p, float lambda, float *theta_rad)
{
    tsa_status_t st;
    if (theta_rad == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(lambda)) return TSA_ERR_NAN;
    if (!(lambda >= 0.0f) || !(lambda < 1.0f)) return TSA_ERR_DOMAIN;
    *theta_rad = (p->L0_m / p->r0_m) * sqrtf(lambda * (2.0f - lambda));
    return TSA_OK;
}

tsa_status_t tsa_kin_lin_utilisation(float lambda, float *utilisation)
{
    if (utilisation == 0) return TSA_ERR_NULL;
    if (!finite_f(lambda)) return TSA_ERR_NAN;
    if (!(lambda >= 0.0f) || !(lambda <= 1.0f)) return TSA_ERR_DOMAIN;
    *utilisation = sqrtf(lambda * (2.0f - lambda));
    return TSA_OK;
}

tsa_status_t tsa_compliant_params_default(tsa_compliant_params_t *p)
{
    if (p == 0) return TSA_ERR_NULL;
    p->L0_m = 0.2f;
    p->w_m = 4e-4f;
    p->KL_N = 9.98e3f;
    p->Kw_N = 11.7e3f;
    p->n_strings = 2u;
    return TSA_OK;
}

tsa_status_t tsa_compliant_params_check(const tsa_compliant_params_t *p)
{
    if (p == 0) return TSA_ERR_NULL;
    if (!finite_f(p->L0_m) || !(p->L0_m > 0.0f)) return TSA_ERR_PARAM;
    if (!finite_f(p->w_m) || !(p->w_m > 0.0f)) return TSA_ERR_PARAM;
    if (!finite_f(p->KL_N) || !(p->KL_N > 0.0f)) return TSA_ERR_PARAM;
    if (!finite_f(p->Kw_N) || !(p->Kw_N > 0.0f)) return TSA_ERR_PARAM;
    if (p->n_strings < 1u) return TSA_ERR_PARAM;
    return TSA_OK;
}

/* X(s) for strain s = Fs/KL. Strains are resolved to 1e-6 relative or 1e-12 absolute (far below
 * float32 resolution of 1 + s), after which Fs is recomputed from the force balance. */
static float compliant_length(float L0, float a, float s)
{
    float stretched = L0 * (1.0f + s);
    return sqrtf((stretched - a) * (stretched + a));
}

tsa_status_t tsa_compliant_kinetostatic(const tsa_compliant_params_t *p, float theta_rad, float load_N,
                                        float *length_m, float *tension_N)
{
    float a, n, X0, lo, hi, s, X;
    uint8_t it;
    tsa_status_t st;
    if (length_m == 0 || tension_N == 0) return TSA_ERR_NULL;
    st = tsa_compliant_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(theta_rad) || !finite_f(load_N)) return TSA_ERR_NAN;
    n = (float)p->n_strings;
    /* Loads beyond a strain of 1 per string (Fz > N KL) are outside any string's elastic range. */
    if (!(load_N >= 0.0f) || !(load_N <= n * p->KL_N)) return TSA_ERR_DOMAIN;
    a = fabsf(theta_rad) * p->w_m;
    X0 = p->L0_m * (1.0f + load_N / (n * p->KL_N));
    if (!(a < X0)) return TSA_ERR_DOMAIN;
    if (load_N == 0.0f) {
        float c, len;
        st = contraction_of_x(p->L0_m, a, &c, &len);
        if (st != TSA_OK) return st;
        *length_m = len;
        *tension_N = 0.0f;
        return TSA_OK;
    }
    /* g(s) = KL s - Fz X0 / (N X(s)) is increasing; g(lo) <= 0 (X(lo) <= X0), g(hi) >= 0 (X(hi) >= X0). */
    lo = load_N / (n * p->KL_N);
    hi = (X0 + a) / p->L0_m - 1.0f; /* X(hi) >= X0 since (X0 + a)^2 - a^2 >= X0^2 */
    if (hi < lo) hi = lo;
    s = lo;
    for (it = 0u; it < TSA_KIN_COMPLIANT_MAX_ITER; ++it) {
        float g, dg, s_new;
        X = compliant_length(p->L0_m, a, s);
        if (!(X > 0.0f)) return TSA_ERR_DOMAIN;
        g = p->KL_N * s - load_N * X0 / (n * X);
        if (g <= 0.0f) lo = s; else hi = s;
        dg = p->KL_N + load_N * X0 / (n * X * X) * (p->L0_m * p->L0_m * (1.0f + s) / X);
        s_new = s - g / dg;
        if (!(s_new > lo && s_new < hi)) s_new = 0.5f * (lo + hi);
        if (fabsf(s_new - s) <= 1e-6f * s + 1e-12f || hi - lo <= 1e-6f * s + 1e-12f) {
            s = s_new;
            float fs;
            X = compliant_length(p->L0_m, a, s);
            if (!(X > 0.0f)) return TSA_ERR_DOMAIN;
            /* Tension from the force balance at the converged X keeps full float precision. */
            fs = load_N * X0 / (n * X);
            if (!finite_f(X) || !finite_f(fs)) return TSA_ERR_DOMAIN;
            *length_m = X;
            *tension_N = fs;
            return TSA_OK;
        }
        s = s_new;
    }
    return TSA_ERR_NO_CONVERGE;
}
