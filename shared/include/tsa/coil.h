/* Twisted and coiled string (TCS) kinematics, dissertation ch. 7 (docs/tcs.md).
 *
 * Coil i unwraps to a right triangle (7.1); its contraction is C_i = l_i (1 - sin alpha_i) (7.2)
 * with the bias angle alpha_i = G_i(theta - theta_l,i) + pi/2 on [theta_l,i, theta_u,i], frozen
 * beyond (7.3). G_i(x) = a_1 x + ... + a_m x^m (7.4) is decreasing; a_0 = 0 so alpha starts at
 * alpha_max = 90 deg and the model is continuous. Coils form one after another:
 * theta_l,1 = start of coiling, theta_l,i = theta_u,i-1 (7.5); C_total = sum_i C_i (7.6).
 *   Model 1: polynomial G_i (any order 1..TSA_COIL_MAX_ORDER).
 *   Model 2: linear G_i with slope K_i = (alpha_max - alpha_min)/(theta_l,i - theta_u,i) (7.7-7.8).
 *   Model 3: Model 2 with identical coils (same span and length).
 * All three are one tsa_coil_model_t; they differ only in how it is initialised.
 *
 * A stroke model joins the twisting phase (TSA kinematics, tsa/tsa_kin.h) to the coils: below
 * theta_l,1 the contraction is the TSA contraction, above it the TSA contraction at theta_l,1 plus
 * the coils, so it is continuous at the joint.
 *
 * The lookup table (tsa_coil_lut_t) is what the device evaluates every tick: breakpoints
 * (contraction, turns) strictly increasing in contraction, a straight line per segment
 * (turns = intercept + slope * C: no division, no float compare on the device; the search
 * compares IEEE bit patterns, valid because contractions are >= 0). Requests outside the table give
 * TSA_ERR_RANGE; a result never lies outside the table's turn range.
 *
 * Units: motor angle in turns (1 turn = 2 pi rad), lengths and contractions in metres, angles
 * (alpha, G_i) in radians, so a_k is in rad / turn^k. Outputs are written only on TSA_OK.
 *
 * Trust: evaluation functions check sizes (TSA_ERR_STATE) but not every stored float, to stay
 * cheap. A model must come from an init function or pass tsa_coil_model_check; a table from
 * tsa_coil_lut_build or pass tsa_coil_lut_check (do that once when one arrives over the link). */
#ifndef TSA_COIL_H
#define TSA_COIL_H

#include <stdint.h>
#include "tsa/status.h"
#include "tsa/tsa_kin.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_COIL_MAX_COILS 32
#define TSA_COIL_MAX_ORDER 4
/* Breakpoints in one lookup table (12 bytes each on the device, 1176 bytes in all). */
#define TSA_COIL_LUT_MAX_POINTS 96
/* Bound on the bisection steps of the exact inverse of a non-linear G_i. */
#define TSA_COIL_INVERSE_MAX_ITER 40
/* Samples per coil used to check that a Model 1 G_i is decreasing. */
#define TSA_COIL_MONOTONE_SAMPLES 16

typedef struct {
    uint8_t n_coils;                 /* n, 1..TSA_COIL_MAX_COILS */
    uint8_t order;                   /* m, 1..TSA_COIL_MAX_ORDER (1 for Models 2 and 3) */
    uint8_t pad[2];
    float theta_start_turns;         /* theta_l,1: where coiling starts */
    float theta_upper_turns[32];     /* TSA_COIL_MAX_COILS: theta_u,i, strictly increasing */
    float segment_length_m[32];      /* l_i > 0 */
    float g_coef[32][4];             /* [coil][k-1] = a_k,i, k = 1..order; unused entries 0 */
    /* Derived by the init functions (do not set by hand): */
    float contraction_lower_m[32];   /* C_l,i = F(theta_l,i) (7.11) */
    float contraction_final_m;       /* F(theta_u,n), the largest coil contraction */
} tsa_coil_model_t;

/* (7.8) with alpha_max = pi/2: K = (pi/2 - alpha_min) / (theta_l - theta_u), rad/turn (< 0).
 * alpha_min in (0, pi/2), theta_u > theta_l. */
tsa_status_t tsa_coil_linear_slope(float alpha_min_rad, float theta_lower_turns, float theta_upper_turns,
                                   float *slope_rad_per_turn);

/* Model 1: g_coef holds n_coils*order values, row-major [coil][k-1] = a_k,i. Each G_i must
 * decrease on its span (checked at TSA_COIL_MONOTONE_SAMPLES + 1 points) and keep alpha > 0. */
tsa_status_t tsa_coil_model1_init(tsa_coil_model_t *m, uint8_t n_coils, uint8_t order, float theta_start_turns,
                                  const float *theta_upper_turns, const float *segment_length_m,
                                  const float *g_coef);
/* Model 2: linear G_i with K_i from (7.8). */
tsa_status_t tsa_coil_model2_init(tsa_coil_model_t *m, uint8_t n_coils, float theta_start_turns,
                                  const float *theta_upper_turns, const float *segment_length_m,
                                  float alpha_min_rad);
/* Model 3: n_coils identical coils of span (theta_end - theta_start)/n_coils and length l. */
tsa_status_t tsa_coil_model3_init(tsa_coil_model_t *m, uint8_t n_coils, float theta_start_turns,
                                  float theta_end_turns, float segment_length_m, float alpha_min_rad);
/* TSA_OK when m is consistent (sizes, ordering, derived fields), else TSA_ERR_PARAM/SIZE. */
tsa_status_t tsa_coil_model_check(const tsa_coil_model_t *m);

/* theta_l,i of coil i (0-based). */
tsa_status_t tsa_coil_lower_turns(const tsa_coil_model_t *m, uint8_t coil, float *theta_lower_turns);
/* (7.3): bias angle of coil i at theta (pi/2 before the coil starts). */
tsa_status_t tsa_coil_bias_angle(const tsa_coil_model_t *m, uint8_t coil, float theta_turns, float *alpha_rad);
/* (7.2): contraction of coil i alone at theta. */
tsa_status_t tsa_coil_segment_contraction(const tsa_coil_model_t *m, uint8_t coil, float theta_turns,
                                          float *contraction_m);
/* (7.6): total coil contraction F(theta); 0 before coiling, frozen at the final value beyond theta_u,n. */
tsa_status_t tsa_coil_contraction(const tsa_coil_model_t *m, float theta_turns, float *contraction_m);
/* dF/dtheta in m/turn (0 before coiling and beyond theta_u,n). */
tsa_status_t tsa_coil_contraction_rate(const tsa_coil_model_t *m, float theta_turns, float *m_per_turn);
/* Exact inverse of F on [0, contraction_final]: the smallest theta with F(theta) = C.
 * Order 1 (Models 2, 3): the closed form (7.9)-(7.11); higher orders: bounded bisection on G_i.
 * C outside [0, contraction_final_m] gives TSA_ERR_RANGE. */
tsa_status_t tsa_coil_turns_for_contraction(const tsa_coil_model_t *m, float contraction_m, float *theta_turns);

typedef struct {
    tsa_kin_params_t twist;          /* twisting phase, theta in [0, theta_l,1] */
    tsa_coil_model_t coils;
    float joint_contraction_m;       /* derived: TSA contraction at theta_l,1 */
} tsa_coil_stroke_t;

/* Joins a twisting phase and a coil model; the TSA must be defined up to theta_l,1. */
tsa_status_t tsa_coil_stroke_init(tsa_coil_stroke_t *s, const tsa_kin_params_t *twist,
                                  const tsa_coil_model_t *coils);
/* Forward stroke contraction at theta >= 0 (theta < 0 gives TSA_ERR_DOMAIN). */
tsa_status_t tsa_coil_stroke_contraction(const tsa_coil_stroke_t *s, float theta_turns, float *contraction_m);
/* Exact inverse of the stroke on [0, joint + coil final]; beyond gives TSA_ERR_RANGE. */
tsa_status_t tsa_coil_stroke_turns(const tsa_coil_stroke_t *s, float contraction_m, float *theta_turns);

typedef struct {
    uint8_t n_points;                /* 2..TSA_COIL_LUT_MAX_POINTS */
    uint8_t pad[3];
    float turns_first;               /* turns at the first and last breakpoints: no result leaves them */
    float turns_last;
    float contraction_m[96];         /* TSA_COIL_LUT_MAX_POINTS breakpoints, >= 0, strictly increasing */
    /* Segment k (between breakpoints k and k+1): turns = intercept[k] + slope[k] * C, one multiply
     * and one add on the device. The last entries are unused (0). */
    float intercept_turns[96];
    float slope_turns_per_m[96];
    /* Error figures written by the builder (checked again by tsa_coil_lut_check): */
    float err_contraction_m;         /* sampled max |F(lookup(C)) - C| over the table */
    float bound_contraction_m;       /* hard bound on that error: per segment min(h^2 max|F''|/8, rise) */
    float bound_turns;               /* largest segment width: a hard bound on |lookup(C) - F^-1(C)| */
} tsa_coil_lut_t;

/* Build a table over the stroke from theta_start_turns (>= 0) to theta_u,n with n_points
 * breakpoints (<= TSA_COIL_LUT_MAX_POINTS). The joint and every coil threshold above
 * theta_start are breakpoints (TSA_ERR_SIZE if n_points cannot hold them); the remaining points
 * go, one at a time, to the segment whose chord deviates most from the model (bisection). */
tsa_status_t tsa_coil_lut_build(tsa_coil_lut_t *lut, const tsa_coil_stroke_t *s, float theta_start_turns,
                                uint8_t n_points);
/* Validate a table received from elsewhere: sizes, finiteness, ordering, continuity of the segments. */
tsa_status_t tsa_coil_lut_check(const tsa_coil_lut_t *lut);
/* Breakpoint k as (contraction, turns). */
tsa_status_t tsa_coil_lut_breakpoint(const tsa_coil_lut_t *lut, uint8_t k, float *contraction_m, float *turns);
/* Turns for a desired contraction by the table; TSA_ERR_RANGE outside
 * [contraction_m[0], contraction_m[n-1]], TSA_ERR_NAN for NaN/inf. */
tsa_status_t tsa_coil_lut_turns(const tsa_coil_lut_t *lut, float contraction_m, float *turns);
/* The same with a segment hint kept by the caller between ticks (start it at 0): the hint's
 * segment and its two neighbours are tried before the binary search; *segment is updated on
 * TSA_OK. Same results as tsa_coil_lut_turns for any hint. */
tsa_status_t tsa_coil_lut_turns_from(const tsa_coil_lut_t *lut, float contraction_m, uint8_t *segment,
                                     float *turns);

/* Fixed-point form of a lookup table, for the device's control tick (docs/tcs.md, section 2,
 * "integer lookup"): the desired contraction converted to integer units of 2^-P m above the
 * first breakpoint (P the largest with (C_last - C_first) 2^P <= 2^24) by integer arithmetic on
 * the float's bits (tsa_coil_lut_fixed_units), then an integer search and one 32 x 16-bit product,
 * turns out in 1/65536 turn. */
#define TSA_COIL_FIXED_UNITS_FULL 16777216UL /* 2^24: no breakpoint beyond this many units */
#define TSA_COIL_FIXED_TURNS_ONE 65536L      /* turns_q16 per turn */
#define TSA_COIL_FIXED_FINE_BITS 6           /* the conversion's extra bits below a unit */

typedef struct {
    uint8_t n_points;                /* as the float table */
    int8_t fine_shift;               /* P + TSA_COIL_FIXED_FINE_BITS (the float-to-integer scale) */
    uint8_t reserved[2];
    float contraction_first_m;       /* C_first: unit 0 */
    float contraction_unit_m;        /* one contraction unit, 2^-P m */
    uint32_t first_fine;             /* C_first in 2^-(P + fine bits) m, modulo 2^32 */
    uint32_t key_first, key_last;    /* the bits of C_first, C_last (>= 0: they order as integers) */
    float quantisation_turns;        /* bound on |fixed lookup - float lookup| (turns) */
    uint32_t contraction[96];        /* breakpoints in units, strictly increasing, 0 .. <= 2^24 */
    int32_t turns_q16[96];           /* turns at the breakpoints, 1/65536 turn */
    /* Segment k: turns_q16 = turns_q16[k] + slope[k] ((u - contraction[k]) >> shift[k]) / 2^16,
     * the shift making the segment's width < 2^16 (slope < 2^30). Last entries unused (0). */
    int32_t slope[96];
    uint8_t shift[96];
} tsa_coil_lut_fixed_t;

/* From a valid float table (tsa_coil_lut_check): TSA_ERR_FORMAT when two breakpoints fall on
 * one unit, TSA_ERR_RANGE when a turn value (|turns| < 32767) or a segment's slope does not fit.
 * Validates before it writes: on any error *fixed is unchanged. */
tsa_status_t tsa_coil_lut_fixed_init(tsa_coil_lut_fixed_t *fixed, const tsa_coil_lut_t *lut);
/* A contraction in the fixed table's units (rounded, within 0.5 + 2^-6 unit of exact; integer
 * only): TSA_ERR_NAN for NaN/inf, TSA_ERR_RANGE outside [C_first, C_last] as tsa_coil_lut_turns. */
tsa_status_t tsa_coil_lut_fixed_units(const tsa_coil_lut_fixed_t *fixed, float contraction_m, uint32_t *units);
/* Turns (1/65536 turn) for a contraction in units, with the caller's segment hint as
 * tsa_coil_lut_turns_from (start it at 0): TSA_ERR_RANGE beyond the table (units > 2^24 or
 * outside the breakpoints), TSA_ERR_STATE for a table with bad sizes. Integer only. */
tsa_status_t tsa_coil_lut_fixed_turns(const tsa_coil_lut_fixed_t *fixed, uint32_t units, uint8_t *segment,
                                      int32_t *turns_q16);
/* Both in one call (a new desired contraction every tick): tsa_coil_lut_fixed_units then
 * tsa_coil_lut_fixed_turns, the same results and statuses; *units is the conversion (for a
 * caller caching it; written on TSA_OK and when only the lookup failed). */
tsa_status_t tsa_coil_lut_fixed_turns_at(const tsa_coil_lut_fixed_t *fixed, float contraction_m, uint8_t *segment,
                                         int32_t *turns_q16, uint32_t *units);

#ifdef __cplusplus
}
#endif

#endif /* TSA_COIL_H */
