/* Soft manipulator models of ch. 2: bending from contraction, three-TSA forward/inverse.
 * Bending angles are computed from contractions (C - slack) / R: no cancellation between the
 * nearly equal X0 + delta and L. */
#include "tsa/manipulator.h"

#include <math.h>

#define PI_F 3.14159265358979323846f
#define HALF_PI_F 1.57079632679489661923f
#define PI_6_F 0.52359877559829887308f      /* pi/6: direction of TSA 3 (lower end of alpha) */
#define SEVEN_PI_6_F 3.66519142918809211154f /* 7pi/6: direction of TSA 2 */
#define ELEVEN_PI_6_F 5.75958653158128760386f
#define TWO_PI_F 6.28318530717958647692f
#define SQRT3_2_F 0.86602540378443864676f   /* cos(pi/6) */
/* beta up to this much above pi/2 is float rounding of a boundary request, reported as pi/2. */
#define BETA_ROUNDING_RAD 1e-5f
#define TSA_FLOAT_EPS 1.1920929e-7f

static int finite_f(float v) { return isfinite(v) ? 1 : 0; }

tsa_status_t tsa_manip_params_default(tsa_manip_params_t *p)
{
    tsa_status_t st;
    if (p == 0) return TSA_ERR_NULL;
    st = tsa_kin_params_default(&p->tsa);
    if (st != TSA_OK) return st;
    p->X0_m = TSA_ROBOT_X0_M;
    p->delta_m = TSA_ROBOT_DELTA_M;
    p->R_m = TSA_ROBOT_ARM_R_M;
    return TSA_OK;
}

tsa_status_t tsa_manip_params_check(const tsa_manip_params_t *p)
{
    if (p == 0) return TSA_ERR_NULL;
    if (!finite_f(p->X0_m) || !(p->X0_m > 0.0f)) return TSA_ERR_PARAM;
    if (!finite_f(p->delta_m) || !(p->delta_m >= 0.0f)) return TSA_ERR_PARAM;
    if (!finite_f(p->R_m) || !(p->R_m > 0.0f)) return TSA_ERR_PARAM;
    return tsa_kin_params_check(&p->tsa);
}

static float slack_of(const tsa_manip_params_t *p) { return p->tsa.L0_m - p->X0_m - p->delta_m; }

tsa_status_t tsa_manip_slack(const tsa_manip_params_t *p, float *slack_m)
{
    tsa_status_t st;
    if (slack_m == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    *slack_m = slack_of(p);
    return TSA_OK;
}

/* beta from contraction, p checked and 0 <= C < L0. */
static tsa_status_t bend_of(const tsa_manip_params_t *p, float contraction, float *beta_rad)
{
    float beta = (contraction - slack_of(p)) / p->R_m;
    if (beta < 0.0f) beta = 0.0f;
    if (beta > HALF_PI_F) {
        if (beta > HALF_PI_F + BETA_ROUNDING_RAD) return TSA_ERR_DOMAIN;
        beta = HALF_PI_F;
    }
    *beta_rad = beta;
    return TSA_OK;
}

tsa_status_t tsa_manip_bend_from_contraction(const tsa_manip_params_t *p, float contraction_m, float *beta_rad)
{
    tsa_status_t st;
    if (beta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(contraction_m)) return TSA_ERR_NAN;
    if (!(contraction_m >= 0.0f) || !(contraction_m < p->tsa.L0_m)) return TSA_ERR_DOMAIN;
    return bend_of(p, contraction_m, beta_rad);
}

tsa_status_t tsa_manip_bend_from_theta(const tsa_manip_params_t *p, float theta_rad, float *beta_rad)
{
    float c;
    tsa_status_t st;
    if (beta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    st = tsa_kin_contraction(&p->tsa, theta_rad, &c);
    if (st != TSA_OK) return st;
    return bend_of(p, c, beta_rad);
}

tsa_status_t tsa_manip_bend_alt_from_theta(const tsa_manip_params_t *p, float theta_rad, float *beta_rad)
{
    float c, outer_minus_inner, beta;
    tsa_status_t st;
    if (beta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    st = tsa_kin_contraction(&p->tsa, theta_rad, &c);
    if (st != TSA_OK) return st;
    /* X_outer - X = 2 (X0 - X) = 2 (C - slack) until X_outer reaches L0 - delta, then L0 - delta - X = C. */
    outer_minus_inner = 2.0f * (c - slack_of(p));
    if (outer_minus_inner > c) outer_minus_inner = c;
    beta = outer_minus_inner / (2.0f * p->R_m);
    if (beta < 0.0f) beta = 0.0f;
    if (beta > HALF_PI_F + BETA_ROUNDING_RAD) return TSA_ERR_DOMAIN;
    *beta_rad = beta > HALF_PI_F ? HALF_PI_F : beta;
    return TSA_OK;
}

tsa_status_t tsa_manip_bend_rate(const tsa_manip_params_t *p, float theta_rad, float omega_rad_s, uint8_t model,
                                 float *beta_rate_rad_s)
{
    float len, r, h, dr;
    tsa_status_t st;
    if (beta_rate_rad_s == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    if (!finite_f(theta_rad) || !finite_f(omega_rad_s)) return TSA_ERR_NAN;
    if (model > TSA_MANIP_RATE_LINEARISED) return TSA_ERR_PARAM;
    if (model == TSA_MANIP_RATE_LINEARISED) {
        st = tsa_kin_jacobian_lin(&p->tsa, theta_rad, &h);
        if (st != TSA_OK) return st;
        *beta_rate_rad_s = h * omega_rad_s / p->R_m;
        return TSA_OK;
    }
    if (model == TSA_MANIP_RATE_CONVENTIONAL) {
        st = tsa_kin_jacobian(&p->tsa, theta_rad, &h);
        if (st != TSA_OK) return st;
        *beta_rate_rad_s = h * omega_rad_s / p->R_m;
        return TSA_OK;
    }
    st = tsa_kin_length(&p->tsa, theta_rad, &len);
    if (st != TSA_OK) return st;
    st = tsa_kin_radius(&p->tsa, theta_rad, &r);
    if (st != TSA_OK) return st;
    st = tsa_kin_radius_rate(&p->tsa, theta_rad, &dr);
    if (st != TSA_OK) return st;
    if (!(len > 0.0f)) return TSA_ERR_DOMAIN;
    /* (2.10) with r' = (dr/dtheta) theta' from (2.11). */
    *beta_rate_rad_s = (omega_rad_s * r + theta_rad * dr * omega_rad_s) * theta_rad * r / (p->R_m * len);
    return TSA_OK;
}

tsa_status_t tsa_manip_forward3_contraction(const tsa_manip_params_t *p, const float contraction_m[3],
                                            float *alpha_rad, float *c_res_m, float *beta_rad)
{
    float y, x, c_res, alpha, beta;
    uint8_t i;
    tsa_status_t st;
    if (contraction_m == 0 || alpha_rad == 0 || c_res_m == 0 || beta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) {
        if (!finite_f(contraction_m[i])) return TSA_ERR_NAN;
        if (!(contraction_m[i] >= 0.0f) || !(contraction_m[i] < p->tsa.L0_m)) return TSA_ERR_DOMAIN;
    }
    /* (2.30)-(2.33): components of the resultant along j (TSA 1) and i. */
    y = contraction_m[0] - 0.5f * (contraction_m[1] + contraction_m[2]);
    x = SQRT3_2_F * (contraction_m[2] - contraction_m[1]);
    c_res = sqrtf(x * x + y * y);
    if (!(c_res < p->tsa.L0_m)) return TSA_ERR_DOMAIN;
    alpha = (c_res > 0.0f) ? atan2f(y, x) : 0.0f;
    if (alpha < -PI_6_F) alpha += TWO_PI_F;
    if (alpha >= ELEVEN_PI_6_F) alpha -= TWO_PI_F;
    st = bend_of(p, c_res, &beta);
    if (st != TSA_OK) return st;
    *alpha_rad = alpha;
    *c_res_m = c_res;
    *beta_rad = beta;
    return TSA_OK;
}

tsa_status_t tsa_manip_forward3(const tsa_manip_params_t *p, const float theta_rad[3], float *alpha_rad,
                                float *c_res_m, float *beta_rad)
{
    float c[TSA_MANIP_N_TSA];
    uint8_t i;
    tsa_status_t st;
    if (theta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) {
        st = tsa_kin_contraction(&p->tsa, theta_rad[i], &c[i]);
        if (st != TSA_OK) return st;
    }
    return tsa_manip_forward3_contraction(p, c, alpha_rad, c_res_m, beta_rad);
}

tsa_status_t tsa_manip_check_bend(float beta_rad)
{
    if (!finite_f(beta_rad)) return TSA_ERR_NAN;
    return (beta_rad >= 0.0f && beta_rad <= HALF_PI_F) ? TSA_OK : TSA_ERR_DOMAIN;
}

tsa_status_t tsa_manip_check_direction(float alpha_rad)
{
    if (!finite_f(alpha_rad)) return TSA_ERR_NAN;
    return (alpha_rad >= -PI_6_F && alpha_rad <= ELEVEN_PI_6_F) ? TSA_OK : TSA_ERR_DOMAIN;
}

/* Resultant contraction for beta (2.36 with Lres = X0 + delta - beta R). */
static tsa_status_t resultant_of(const tsa_manip_params_t *p, float beta_rad, float *c_res)
{
    float c = slack_of(p) + beta_rad * p->R_m;
    /* A zero slack (X0 + delta = L0) computes as +-a few ulp of L0: that is 0, not unreachable. */
    if (c < 0.0f && c >= -4.0f * TSA_FLOAT_EPS * p->tsa.L0_m) c = 0.0f;
    if (c < 0.0f) return TSA_ERR_UNREACHABLE;
    if (!(c < p->tsa.L0_m)) return TSA_ERR_DOMAIN;
    *c_res = c;
    return TSA_OK;
}

tsa_status_t tsa_manip_inverse1(const tsa_manip_params_t *p, float beta_rad, int8_t direction, float *theta_rad)
{
    float c;
    tsa_status_t st;
    if (theta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    st = tsa_manip_check_bend(beta_rad);
    if (st != TSA_OK) return st;
    st = resultant_of(p, beta_rad, &c);
    if (st != TSA_OK) return st;
    return tsa_kin_theta_from_contraction(&p->tsa, c, direction, theta_rad);
}

tsa_status_t tsa_manip_inverse3_contraction(const tsa_manip_params_t *p, float beta_rad, float alpha_rad,
                                            float contraction_m[3])
{
    float cr, ca, sa, c1, c2, c3;
    uint8_t i;
    tsa_status_t st;
    if (contraction_m == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    st = tsa_manip_check_bend(beta_rad);
    if (st != TSA_OK) return st;
    st = tsa_manip_check_direction(alpha_rad);
    if (st != TSA_OK) return st;
    st = resultant_of(p, beta_rad, &cr);
    if (st != TSA_OK) return st;
    ca = cosf(alpha_rad);
    sa = sinf(alpha_rad);
    /* Boundary directions: a single TSA actuates (2.39). */
    if (alpha_rad == HALF_PI_F) {
        c1 = cr; c2 = 0.0f; c3 = 0.0f;
    } else if (alpha_rad == SEVEN_PI_6_F) {
        c1 = 0.0f; c2 = cr; c3 = 0.0f;
    } else if (alpha_rad == -PI_6_F || alpha_rad == ELEVEN_PI_6_F) {
        c1 = 0.0f; c2 = 0.0f; c3 = cr;
    } else if (alpha_rad < HALF_PI_F) { /* (2.37): TSAs 1 and 3 */
        c2 = 0.0f;
        c3 = cr * ca / SQRT3_2_F;
        c1 = c3 * 0.5f + cr * sa;
    } else if (alpha_rad < SEVEN_PI_6_F) { /* (2.38): TSAs 1 and 2 */
        c3 = 0.0f;
        c2 = -cr * ca / SQRT3_2_F;
        c1 = c2 * 0.5f + cr * sa;
    } else { /* (2.39): TSAs 2 and 3 */
        c1 = 0.0f;
        c2 = -0.5f * cr * (sa / 0.5f + ca / SQRT3_2_F);
        c3 = cr * ca / SQRT3_2_F + c2;
    }
    contraction_m[0] = c1;
    contraction_m[1] = c2;
    contraction_m[2] = c3;
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) {
        /* Float rounding near a region boundary can give -1 ulp for a TSA that should be idle. */
        if (contraction_m[i] < 0.0f) contraction_m[i] = 0.0f;
        if (!(contraction_m[i] < p->tsa.L0_m)) return TSA_ERR_UNREACHABLE;
    }
    return TSA_OK;
}

tsa_status_t tsa_manip_inverse3(const tsa_manip_params_t *p, float beta_rad, float alpha_rad,
                                const int8_t direction[3], float theta_rad[3])
{
    float c[TSA_MANIP_N_TSA], th[TSA_MANIP_N_TSA];
    uint8_t i;
    tsa_status_t st;
    if (direction == 0 || theta_rad == 0) return TSA_ERR_NULL;
    st = tsa_manip_inverse3_contraction(p, beta_rad, alpha_rad, c);
    if (st != TSA_OK) return st;
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) {
        st = tsa_kin_theta_from_contraction(&p->tsa, c[i], direction[i], &th[i]);
        if (st != TSA_OK) return st == TSA_ERR_DOMAIN && (direction[i] == 1 || direction[i] == -1)
                                       ? TSA_ERR_UNREACHABLE
                                       : st;
    }
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) theta_rad[i] = th[i];
    return TSA_OK;
}

/* Two-part angles: HI (the nearest float, the constants above) + LO is the angle to ~1e-15 rad;
 * x - HI is exact for x within a factor 2 of HI (Sterbenz), so an offset from a TSA's direction
 * keeps its relative accuracy however small it is. */
#define FAST_PI_6_LO -1.457046306e-08f
#define FAST_HALF_PI_LO -4.371138829e-08f
#define FAST_SEVEN_PI_6_LO 1.721604548e-08f
#define FAST_ELEVEN_PI_6_LO 1.973527759e-07f
#define FIVE_PI_6_F 2.61799387799149436539f
#define FIVE_PI_6_LO 4.635697337e-08f
#define THREE_PI_2_F 4.71238898038468985769f
#define THREE_PI_2_LO -1.192488064e-08f
#define PI_3_F 1.04719755119659774615f
#define TWO_PI_3_F 2.09439510239319549231f
#define FOUR_PI_3_F 4.18879020478639098462f
#define FIVE_PI_3_F 5.23598775598298873077f
#define TWO_OVER_SQRT3_F 1.15470053837925152902f
#define FOLD_L_RATIO_F 0.57735026918962576f     /* tsa_kin.c: the variable radius folds at L = L0 / sqrt 3 */

/* sin t / 2 (*half_sin) and (sqrt 3 / 2) cos t (*cos_part) for 0 <= t <= pi/6: the polynomials are
 * fitted on [0, pi/6] for the least largest error (sin t = t P(t^2): 1.3e-7 relative; cos t =
 * Q(t^2): 1.1e-9 absolute; 2.3e-7 and 1.2e-7 relative with float rounding). A region's two shares
 * (sin of each TSA's offset from the other's direction, the offsets adding up to 2 pi / 3) are
 *   within pi/6 of a TSA direction, t that offset: sin(2 pi/3 - t) = c + h and sin t = 2 h;
 *   within pi/6 of the region's middle, t the offset from it: sin(pi/3 + t) = c + h and
 *   sin(pi/3 - t) = c - h
 * (h = sin t / 2, c = (sqrt 3 / 2) cos t; no cancellation: c >= 3/4 > h). */
static void halves_of(float t, float *half_sin, float *cos_part)
{
    float t2 = t * t;
    float p = 4.1259033605e-03f;
    float q = -1.1910877656e-03f;
    p = p * t2 - 8.3329126239e-02f;
    q = q * t2 + 3.6082386971e-02f;
    p = p * t2 + 4.9999994040e-01f;
    q = q * t2 - 4.3301260471e-01f;
    *half_sin = p * t;
    *cos_part = q * t2 + 8.6602538824e-01f;
}

/* The bits of a float as an int32: for floats >= +0 (and any float against a positive one) they
 * order as the floats do, and a compare costs a few cycles instead of a library call on the AVR.
 * Equal bits: equal floats (apart from -0 and NaN, which callers rule out). */
static int32_t ord_of(float v)
{
    union {
        float f;
        int32_t i;
    } u;
    u.f = v;
    return u.i;
}

/* 2 v for a normal v >= 0 (the exponent one up), 0 for 0: a float multiply saved. */
static float twice(float v)
{
    union {
        float f;
        int32_t i;
    } u;
    u.f = v;
    if (u.i >= (INT32_C(1) << 23)) {
        u.i += INT32_C(1) << 23;
        return u.f;
    }
    return v + v;
}

tsa_status_t tsa_manip_inverse3_prepare(const tsa_manip_params_t *p, const int8_t direction[3],
                                        tsa_manip_inverse3_plan_t *plan)
{
    float k, kc;
    uint8_t i;
    tsa_status_t st;
    if (direction == 0 || plan == 0) return TSA_ERR_NULL;
    st = tsa_manip_params_check(p);
    if (st != TSA_OK) return st;
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) {
        if (direction[i] != 1 && direction[i] != -1) return TSA_ERR_DOMAIN;
    }
    k = 1.0f / (TWO_PI_F * p->tsa.r0_m);
    if (p->tsa.variable_radius) k /= sqrtf(p->tsa.L0_m);
    kc = k * TWO_OVER_SQRT3_F;
    plan->slack_k = slack_of(p) * kc;
    plan->R_k = p->R_m * kc;
    plan->L0_m = p->tsa.L0_m;
    plan->L0_kc = p->tsa.L0_m * kc;
    plan->two_L0_k = 2.0f * p->tsa.L0_m * k;
    plan->turns_per_root = k;
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) plan->direction[i] = direction[i];
    plan->variable_radius = p->tsa.variable_radius;
    return TSA_OK;
}

tsa_status_t tsa_manip_inverse3_turns(const tsa_manip_inverse3_plan_t *plan, float beta_rad, float alpha_rad,
                                      float turns[3])
{
    float s[TSA_MANIP_N_TSA] = {0.0f, 0.0f, 0.0f}; /* contraction / K: at most two non-zero */
    float out[TSA_MANIP_N_TSA];
    float kc, ck, root;
    int32_t ob, oa;
    uint8_t i;
    if (plan == 0 || turns == 0) return TSA_ERR_NULL;
    /* tsa_manip_check_bend / _check_direction (-0 is 0; NaN and infinity fail the range, then are
     * told apart: TSA_ERR_NAN) */
    ob = ord_of(beta_rad);
    if (ob == INT32_MIN) ob = 0;
    if (ob < 0 || ob > ord_of(HALF_PI_F)) return isfinite(beta_rad) ? TSA_ERR_DOMAIN : TSA_ERR_NAN;
    oa = ord_of(alpha_rad); /* a negative float's bits: the sign bit and its magnitude's */
    if (oa < 0 ? (oa & INT32_MAX) > ord_of(PI_6_F) : oa > ord_of(ELEVEN_PI_6_F)) {
        return isfinite(alpha_rad) ? TSA_ERR_DOMAIN : TSA_ERR_NAN;
    }
    /* resultant_of in units of the plan: kc = k K = k (2 / sqrt 3) C_res */
    kc = plan->slack_k + beta_rad * plan->R_k;
    if (ord_of(kc) < 0) {
        if (kc < -4.0f * TSA_FLOAT_EPS * plan->L0_kc) return TSA_ERR_UNREACHABLE;
        kc = 0.0f;
    }
    if (!(ord_of(kc) < ord_of(plan->L0_kc))) return TSA_ERR_DOMAIN;
    /* The region [a, b) and its TSAs (index 0: TSA 1 at pi/2, 1: TSA 2 at 7pi/6, 2: TSA 3 at -pi/6);
     * the boundary directions themselves: a single TSA (2.39). C = K s: s = sqrt 3 / 2 there. Inside,
     * C_a = K sin(b - alpha), C_b = K sin(alpha - a); the smaller offset is taken from the nearer
     * direction (alpha below or above the region's middle), with its two-part constant. The int
     * compares against positive constants also order negative alphas (their bits are negative). */
    if (oa == ord_of(HALF_PI_F)) {
        s[0] = SQRT3_2_F;
    } else if (oa == ord_of(SEVEN_PI_6_F)) {
        s[1] = SQRT3_2_F;
    } else if (oa == ord_of(-PI_6_F) || oa == ord_of(ELEVEN_PI_6_F)) {
        s[2] = SQRT3_2_F;
    } else {
        float t, h, cp;
        uint8_t closer, other; /* the TSA the direction is nearer to (the larger share), the other */
        uint8_t by_direction;  /* t measured from closer's direction (else from the region's middle) */
        if (oa < ord_of(HALF_PI_F)) { /* (2.37): TSAs 3 and 1 */
            if (oa < ord_of(PI_6_F)) {
                closer = 2u; other = 0u;
                by_direction = oa < 0; /* alpha < 0 */
                t = by_direction ? (alpha_rad + PI_6_F) + FAST_PI_6_LO : (PI_6_F - alpha_rad) + FAST_PI_6_LO;
            } else {
                closer = 0u; other = 2u;
                by_direction = oa >= ord_of(PI_3_F);
                t = by_direction ? (HALF_PI_F - alpha_rad) + FAST_HALF_PI_LO : (alpha_rad - PI_6_F) - FAST_PI_6_LO;
            }
        } else if (oa < ord_of(SEVEN_PI_6_F)) { /* (2.38): TSAs 1 and 2 */
            if (oa < ord_of(FIVE_PI_6_F)) {
                closer = 0u; other = 1u;
                by_direction = oa < ord_of(TWO_PI_3_F);
                t = by_direction ? (alpha_rad - HALF_PI_F) - FAST_HALF_PI_LO : (FIVE_PI_6_F - alpha_rad) + FIVE_PI_6_LO;
            } else {
                closer = 1u; other = 0u;
                by_direction = oa >= ord_of(PI_F);
                t = by_direction ? (SEVEN_PI_6_F - alpha_rad) + FAST_SEVEN_PI_6_LO
                                 : (alpha_rad - FIVE_PI_6_F) - FIVE_PI_6_LO;
            }
        } else { /* (2.39): TSAs 2 and 3 */
            if (oa < ord_of(THREE_PI_2_F)) {
                closer = 1u; other = 2u;
                by_direction = oa < ord_of(FOUR_PI_3_F);
                t = by_direction ? (alpha_rad - SEVEN_PI_6_F) - FAST_SEVEN_PI_6_LO
                                 : (THREE_PI_2_F - alpha_rad) + THREE_PI_2_LO;
            } else {
                closer = 2u; other = 1u;
                by_direction = oa >= ord_of(FIVE_PI_3_F);
                t = by_direction ? (ELEVEN_PI_6_F - alpha_rad) + FAST_ELEVEN_PI_6_LO
                                 : (alpha_rad - THREE_PI_2_F) - THREE_PI_2_LO;
            }
        }
        halves_of(ord_of(t) > 0 ? t : 0.0f, &h, &cp);
        s[closer] = cp + h;
        s[other] = by_direction ? twice(h) : cp - h;
    }
    /* (2.40) in turns: k sqrt(C (2 L0 - C)), or k sqrt(C (2 L0 - C) (L0 - C)) with the variable
     * radius (k from the plan), C = K s, so that ck = kc s = k C. */
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) {
        root = 0.0f;
        if (ord_of(s[i]) != 0) {
            ck = kc * s[i];
            /* C < L0: ck < L0 k, whose bits are 2 L0 k's with the exponent one less */
            if (!(ord_of(ck) < ord_of(plan->two_L0_k) - (INT32_C(1) << 23))) return TSA_ERR_UNREACHABLE;
            root = ck * (plan->two_L0_k - ck);
            if (plan->variable_radius) {
                float len = plan->L0_m - ck / plan->turns_per_root;
                if (!(len > FOLD_L_RATIO_F * plan->L0_m)) return TSA_ERR_UNREACHABLE;
                root *= len;
            }
            root = sqrtf(root);
        }
        out[i] = plan->direction[i] < 0 ? -root : root;
    }
    for (i = 0u; i < TSA_MANIP_N_TSA; ++i) turns[i] = out[i];
    return TSA_OK;
}
