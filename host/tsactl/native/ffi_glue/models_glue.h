/* Host-only array loops over the scalar model functions of tsa_kin.h, manipulator.h and
 * dynamics.h (for tsactl.models). Each takes n elements, stops at the first failing element,
 * writes its index to *bad_index and returns its status; outputs before it are written.
 * Arrays of vectors are row-major: theta3[3*i + k] is motor k of element i. */
#ifndef TSA_MODELS_GLUE_H
#define TSA_MODELS_GLUE_H

#include <stdint.h>
#include <tsa/status.h>
#include <tsa/tsa_kin.h>
#include <tsa/manipulator.h>
#include <tsa/dynamics.h>

/* Which per-element TSA quantity tsa_glue_kin_map computes. */
#define TSA_GLUE_KIN_LENGTH 0
#define TSA_GLUE_KIN_CONTRACTION 1
#define TSA_GLUE_KIN_RADIUS 2
#define TSA_GLUE_KIN_JACOBIAN 3
#define TSA_GLUE_KIN_JACOBIAN_LIN 4
#define TSA_GLUE_KIN_RADIUS_RATE 5
#define TSA_GLUE_KIN_LIN_TOLERANCE 6
#define TSA_GLUE_KIN_LIN_THETA_LIMIT 7
#define TSA_GLUE_KIN_LIN_UTILISATION 8
#define TSA_GLUE_KIN_LENGTH_CONST_RADIUS 9
#define TSA_GLUE_KIN_RADIUS_FROM_LENGTH 10

tsa_status_t tsa_glue_kin_map(const tsa_kin_params_t *p, uint8_t quantity, const float *in, float *out, uint32_t n,
                              uint32_t *bad_index);
/* (2.6) along the sequence theta[0..n-1], starting from r = r0. */
tsa_status_t tsa_glue_kin_recursive(const tsa_kin_params_t *p, const float *theta_rad, float *length_m,
                                    float *radius_m, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_kin_theta_from_contraction(const tsa_kin_params_t *p, const float *contraction_m,
                                                 const int8_t *direction, float *theta_rad, uint32_t n,
                                                 uint32_t *bad_index);
tsa_status_t tsa_glue_kin_theta_from_length(const tsa_kin_params_t *p, const float *length_m, const int8_t *direction,
                                            float *theta_rad, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_compliant_kinetostatic(const tsa_compliant_params_t *p, const float *theta_rad,
                                             const float *load_N, float *length_m, float *tension_N, uint32_t n,
                                             uint32_t *bad_index);

/* 0: (2.7), 1: alternative (2.9). */
tsa_status_t tsa_glue_manip_bend(const tsa_manip_params_t *p, uint8_t alternative, const float *theta_rad,
                                 float *beta_rad, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_manip_bend_rate(const tsa_manip_params_t *p, const float *theta_rad, const float *omega_rad_s,
                                      uint8_t model, float *beta_rate_rad_s, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_manip_forward3(const tsa_manip_params_t *p, const float *theta3_rad, float *alpha_rad,
                                     float *c_res_m, float *beta_rad, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_manip_inverse1(const tsa_manip_params_t *p, const float *beta_rad, const int8_t *direction,
                                     float *theta_rad, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_manip_inverse3(const tsa_manip_params_t *p, const float *beta_rad, const float *alpha_rad,
                                     const int8_t *direction3, float *theta3_rad, uint32_t n, uint32_t *bad_index);
/* The prepared inverse at n points: turns3[3i..3i+2] (tsa_manip_inverse3_turns). */
tsa_status_t tsa_glue_manip_inverse3_turns(const tsa_manip_inverse3_plan_t *plan, const float *beta_rad,
                                           const float *alpha_rad, float *turns3, uint32_t n, uint32_t *bad_index);

/* Derivatives at n states x2[2i..2i+1] with inputs volts[i] (and load_N[i]). */
tsa_status_t tsa_glue_reduced_deriv(const tsa_reduced_params_t *p, const float *x2, const float *volts, float *dx2,
                                    uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_compliant_deriv(const tsa_compliant_dyn_params_t *p, const float *x2, const float *volts,
                                      const float *load_N, float *dx2, uint32_t n, uint32_t *bad_index);
/* Integrate from x0 with RK4: volts[i] (and load_N[i]) held over sample i of length dt_s, split in
 * `substeps` RK4 steps; x2_out[2i..] is the state at the end of sample i. */
tsa_status_t tsa_glue_reduced_simulate(const tsa_reduced_params_t *p, const float *x0, const float *volts,
                                       float dt_s, uint32_t substeps, float *x2_out, uint32_t n, uint32_t *bad_index);
tsa_status_t tsa_glue_compliant_simulate(const tsa_compliant_dyn_params_t *p, const float *x0, const float *volts,
                                         const float *load_N, float dt_s, uint32_t substeps, float *x2_out,
                                         uint32_t n, uint32_t *bad_index);

#endif /* TSA_MODELS_GLUE_H */
