/* Soft manipulator bent by TSAs (dissertation ch. 2): bending angle from one TSA, bending
 * velocity, and the three-TSA forward and inverse models. Units: m, rad, rad/s.
 * Bending angle beta in [0, pi/2] (the validity range of (2.7)); bending direction alpha in
 * [-pi/6, 11pi/6] (both ends are the same direction, that of TSA 3). */
#ifndef TSA_MANIPULATOR_H
#define TSA_MANIPULATOR_H

#include <stdint.h>
#include "tsa/status.h"
#include "tsa/tsa_kin.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_MANIP_N_TSA 3
/* Bending-velocity models of (2.10)-(2.17). */
#define TSA_MANIP_RATE_COMPLETE 0
#define TSA_MANIP_RATE_CONVENTIONAL 1
#define TSA_MANIP_RATE_LINEARISED 2

typedef struct {
    tsa_kin_params_t tsa; /* the three TSAs are identical */
    float X0_m;           /* centre arc length of the arm */
    float delta_m;        /* string-motor connection to arm base */
    float R_m;            /* arm centre to the strings */
} tsa_manip_params_t;

/* cffi-skip-begin */
#define TSA_ROBOT_X0_M 0.165f
#define TSA_ROBOT_DELTA_M 0.023f
#define TSA_ROBOT_ARM_R_M 1.625e-2f
/* cffi-skip-end */

/* Table 2.2: L0 = 0.1884, r0 = 6.5e-4 (constant radius), X0 = 0.165, delta = 0.023, R = 1.625e-2 m. */
tsa_status_t tsa_manip_params_default(tsa_manip_params_t *p);
tsa_status_t tsa_manip_params_check(const tsa_manip_params_t *p);
/* Contraction at which the string becomes taut, L0 - X0 - delta (beta = 0 there). */
tsa_status_t tsa_manip_slack(const tsa_manip_params_t *p, float *slack_m);

/* (2.7): beta = (X0 - L + delta) / R = (C - slack) / R. A slack string (C < slack) leaves the arm
 * straight: beta = 0. beta > pi/2 (beyond the model's validity) is TSA_ERR_DOMAIN. */
tsa_status_t tsa_manip_bend_from_contraction(const tsa_manip_params_t *p, float contraction_m, float *beta_rad);
tsa_status_t tsa_manip_bend_from_theta(const tsa_manip_params_t *p, float theta_rad, float *beta_rad);
/* Alternative model (2.8)-(2.9): X = L - delta, X_outer = min(2 X0 - X, L0 - delta),
 * beta = (X_outer - X) / (2R); 0 when negative (slack). */
tsa_status_t tsa_manip_bend_alt_from_theta(const tsa_manip_params_t *p, float theta_rad, float *beta_rad);
/* Bending velocity: model TSA_MANIP_RATE_COMPLETE (2.10)+(2.11), _CONVENTIONAL (2.12)-(2.14),
 * _LINEARISED (2.17). Derivative of (2.7) (no slack clamp). */
tsa_status_t tsa_manip_bend_rate(const tsa_manip_params_t *p, float theta_rad, float omega_rad_s, uint8_t model,
                                 float *beta_rate_rad_s);

/* Three-TSA forward model (2.30)-(2.33): bending direction alpha in [-pi/6, 11pi/6) (0 when the
 * resultant contraction is 0: no direction), resultant contraction, bending angle via (2.7). */
tsa_status_t tsa_manip_forward3_contraction(const tsa_manip_params_t *p, const float contraction_m[3],
                                            float *alpha_rad, float *c_res_m, float *beta_rad);
tsa_status_t tsa_manip_forward3(const tsa_manip_params_t *p, const float theta_rad[3], float *alpha_rad,
                                float *c_res_m, float *beta_rad);

/* Domain checks of the inverse inputs: beta in [0, pi/2], alpha in [-pi/6, 11pi/6]. */
tsa_status_t tsa_manip_check_bend(float beta_rad);
tsa_status_t tsa_manip_check_direction(float alpha_rad);
/* One-TSA inverse (2.36): theta = direction sqrt(L0^2 - (X0 + delta - beta R)^2) / r. */
tsa_status_t tsa_manip_inverse1(const tsa_manip_params_t *p, float beta_rad, int8_t direction, float *theta_rad);
/* Three-TSA inverse (2.37)-(2.39): contractions C1..C3 (at most two non-zero) for (beta, alpha).
 * TSA_ERR_UNREACHABLE when the needed resultant contraction is negative (strings too short). */
tsa_status_t tsa_manip_inverse3_contraction(const tsa_manip_params_t *p, float beta_rad, float alpha_rad,
                                            float contraction_m[3]);
/* (2.40): the shaft angles of the three motors, twist directions +1/-1 per motor. */
tsa_status_t tsa_manip_inverse3(const tsa_manip_params_t *p, float beta_rad, float alpha_rad,
                                const int8_t direction[3], float theta_rad[3]);

/* The three-TSA inverse prepared for one arm (the device's bending space): the parameters and
 * twist directions checked and folded into constants once, so that a (beta, alpha) row costs two
 * short polynomials and two square roots (no library trigonometry, no division). For identical
 * TSAs 120 deg apart, (2.37)-(2.39) are C_a = K sin(b - alpha), C_b = K sin(alpha - a) with
 * K = (2/sqrt 3) C_res and [a, b) the region's TSA directions; offsets are taken with two-part
 * constants, so an almost idle TSA's contraction keeps its relative accuracy (where the square
 * root of (2.40) amplifies an absolute error). Same domain and status codes as
 * tsa_manip_inverse3; the result in turns. Agreement with tsa_manip_inverse3 (docs/manipulator.md):
 * |turns - theta / (2 pi)| <= TSA_MANIP_FAST_TURNS_ABS + TSA_MANIP_FAST_TURNS_REL |turns|. */
typedef struct {
    float slack_k;        /* (L0 - X0 - delta) k 2 / sqrt 3: the resultant contraction at beta = 0 in units of
                           * k / cos(pi/6) (k below; 1 / cos(pi/6) is (2.37)-(2.39)'s) */
    float R_k;            /* R k 2 / sqrt 3 */
    float L0_m;
    float L0_kc;          /* L0 k 2 / sqrt 3 */
    float two_L0_k;       /* 2 L0 k */
    float turns_per_root; /* k = 1 / (2 pi r0), or 1 / (2 pi r0 sqrt(L0)) with the variable radius */
    int8_t direction[3];
    uint8_t variable_radius;
} tsa_manip_inverse3_plan_t;

/* cffi-skip-begin */
#define TSA_MANIP_FAST_TURNS_ABS 2e-6f
#define TSA_MANIP_FAST_TURNS_REL 1e-6f
/* cffi-skip-end */

tsa_status_t tsa_manip_inverse3_prepare(const tsa_manip_params_t *p, const int8_t direction[3],
                                        tsa_manip_inverse3_plan_t *plan);
tsa_status_t tsa_manip_inverse3_turns(const tsa_manip_inverse3_plan_t *plan, float beta_rad, float alpha_rad,
                                      float turns[3]);

#ifdef __cplusplus
}
#endif

#endif /* TSA_MANIPULATOR_H */
