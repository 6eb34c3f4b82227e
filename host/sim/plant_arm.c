/* The soft manipulator plant (plant_arm.h): three motor + TSA channels bending one silicone arm.
 *
 * Per plant step (after the channels stepped their motors under the forces of the last step):
 *  1. C_i from each motor's shaft angle through the shared TSA model (tsa_kin_contraction);
 *  2. friction state z_i (Duhem): dz = (|dC| / scale) (sgn dC - z), exact over the step;
 *  3. string force Fz_i = Fel + g (H / 2) z_i (+ the limit load), where the elastic part
 *     Fel = taut(C) (preload + a sigma C_ref / 6) + a (1 - sigma) C + a sigma C^2 / C_ref is the
 *     identified preload + a C with a stiffening that leaves a straight-line fit over [0, C_ref]
 *     at preload + a C, and g = Fel / Fel(C_ref) makes the friction loop grow with the tension
 *     (it closes at low force, as the seed's loop does at the cycle's start);
 *  4. the contraction the arm sees: C_i - (Fz_i - taut preload) / k_string - g z_i w R / 2
 *     (w: bend_hysteresis, so that twisting lags and untwisting leads by g w / 2);
 *  5. the static bend from those by the shared forward model (2.30)-(2.33) (continued past pi/2,
 *     where the model stops), clamped at the bending limit;
 *  6. the bend vector follows the static bend through beta'' = wn^2 (beta_s - beta) - 2 zeta wn beta',
 *     wn and zeta growing with the bend (the silicone stiffens), semi-implicit Euler.
 * The bend vector rather than (beta, alpha) keeps the dynamics regular through the straight arm. */
#include "plant_arm.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "tsa/manipulator.h"
#include "tsa/rig.h"
#include "tsa/tsa_kin.h"

#define TWO_PI 6.283185307179586
#define DEG 0.017453292519943295
#define SQRT3_2 0.8660254037844386

/* Unit vectors of the three strings in the base plane (R1 = R j, R2, R3 at -150 and -30 deg). */
static const double string_dir[ARM_TSAS][2] = {{0.0, 1.0}, {-SQRT3_2, -0.5}, {SQRT3_2, -0.5}};

static void arm_defaults(arm_params_t *p) {
    p->X0_m = TSA_ROBOT_X0_M;
    p->delta_m = TSA_ROBOT_DELTA_M;
    p->R_m = TSA_ROBOT_ARM_R_M;
    p->force_hysteresis_N = 1.74;         /* at C_ref: the 3-18-3 turn cycle's largest difference is 1.37 N (ch. 2.2) */
    p->hysteresis_scale_m = 1.0e-3;
    p->force_stiffening = 0.2;
    p->stiffening_ref_m = 0.0149;         /* contraction at 18 turns, Table 2.2 string */
    p->string_stiffness_N_per_m = 1.06e5; /* N KL / L0 = 2 x 9.98e3 N / 0.1884 m (ch. 4 string) */
    p->bend_hysteresis_deg = 1.5;
    p->bend_wn0_rad_s = 2.8;
    p->bend_wn_per_rad = 25.0;
    p->bend_zeta0 = 0.2;
    p->bend_zeta_per_rad = 1.5;
    p->bend_zeta_max = 1.5;
    p->bend_limit_deg = 97.4;             /* ch. 2.2: largest bend reached (21 turns) */
    p->limit_stiffness_N_per_m = 1.06e5;
    p->fsr_rm_ohm = TSA_RIG_FSR_RM_OHM;
    p->fsr_supply_V = 5.0;
    p->fsr_noise_fraction = 0.0;
    p->fsr_noise_seed = 1.0;
    p->imu_present = 1.0;
    p->imu_address = TSA_RIG_IMU_ADDRESS;
    p->imu_noise_deg = 3.5;               /* BNO080 datasheet fig. 6-12: rotation vector dynamic error */
    p->imu_noise_tau_s = 1.0;
    p->imu_noise_seed = 1.0;
    p->imu_boot_ms = 104.0;
}

/* Motor constants of the arm channels (docs/simulator.md, "Arm plant: motor constants"). */
static void arm_motor_defaults(plant_motor_tsa_t *m) {
    plant_motor_tsa_init(m);
    m->inertia_kgm2 = 4.5e-3;
}

void plant_arm_init(plant_arm_t *a) {
    memset(a, 0, sizeof *a);
    arm_defaults(&a->ap);
    for (int i = 0; i < ARM_TSAS; i++) {
        arm_motor_defaults(&a->motor[i]);
        a->fsr_adc_pin[i] = TSA_RIG_FSR_ADC_FIRST + i;
    }
    a->built_fsr_seed = a->ap.fsr_noise_seed;
    a->fsr_noise_state = (uint64_t)a->ap.fsr_noise_seed * 0x9E3779B97F4A7C15ull + 11u;
}

static int manip_params(const plant_arm_t *a, tsa_manip_params_t *mp) {
    const plant_motor_tsa_t *m = &a->motor[0];
    mp->tsa.L0_m = (float)m->L0_m;
    mp->tsa.r0_m = (float)m->r0_m;
    mp->tsa.variable_radius = m->variable_radius != 0.0 ? 1u : 0u;
    mp->X0_m = (float)a->ap.X0_m;
    mp->delta_m = (float)a->ap.delta_m;
    mp->R_m = (float)a->ap.R_m;
    return tsa_manip_params_check(mp) == TSA_OK ? 0 : -1;
}

static double contraction_of(const plant_motor_tsa_t *m) {
    tsa_kin_params_t kin;
    float c = 0.0f;
    kin.L0_m = (float)m->L0_m;
    kin.r0_m = (float)m->r0_m;
    kin.variable_radius = m->variable_radius != 0.0 ? 1u : 0u;
    if (tsa_kin_contraction(&kin, (float)m->theta_rad, &c) != TSA_OK) {
        /* at the motor's hard stop (domain edge): the contraction there */
        c = (float)(m->L0_m * 0.999);
    }
    return c;
}

/* 0 while slack, rising smoothly to 1 as the slack is taken up. */
static double taut_of(double c, double slack) {
    if (!(slack > 0)) return c > 0 ? 1.0 : 0.0;
    double x = c / slack;
    if (x <= 0) return 0.0;
    if (x >= 1) return 1.0;
    return x * x * (3.0 - 2.0 * x);
}

static double slack_m(const plant_arm_t *a) {
    return a->motor[0].L0_m - a->ap.X0_m - a->ap.delta_m;
}

/* Elastic part of the string force (without the loop and the limit load). */
static double elastic_force(const plant_arm_t *a, const plant_motor_tsa_t *m, double c, double taut) {
    double sig = a->ap.force_stiffening, cref = a->ap.stiffening_ref_m, k = m->stiffness_N_per_m;
    return taut * (m->preload_N + k * sig * cref / 6.0) + k * (1.0 - sig) * c + k * sig * c * c / cref;
}

/* Static bend of the arm for contractions c[3]: the shared forward model (2.30)-(2.33), and the
 * same expressions continued past pi/2 (where the model reports TSA_ERR_DOMAIN). */
static void static_bend_of(const plant_arm_t *a, const double c[ARM_TSAS], double *beta, double *alpha) {
    tsa_manip_params_t mp;
    float cf[ARM_TSAS], al = 0.0f, cres = 0.0f, be = 0.0f;
    for (int i = 0; i < ARM_TSAS; i++) cf[i] = (float)c[i];
    if (manip_params(a, &mp) == 0 && tsa_manip_forward3_contraction(&mp, cf, &al, &cres, &be) == TSA_OK) {
        *beta = be;
        *alpha = al;
        return;
    }
    double y = c[0] - 0.5 * (c[1] + c[2]), x = SQRT3_2 * (c[2] - c[1]);
    double r = sqrt(x * x + y * y);
    *alpha = r > 0 ? atan2(y, x) : 0.0;
    double b = (r - slack_m(a)) / a->ap.R_m;
    *beta = b > 0 ? b : 0.0;
}

/* Strings: contractions, friction, forces, effective contractions, static bend (steps 1-5). */
static void arm_strings(plant_arm_t *a, int track_friction) {
    const arm_params_t *p = &a->ap;
    double slack = slack_m(a), eff[ARM_TSAS];
    for (int i = 0; i < ARM_TSAS; i++) {
        double c = (a->attached >> i) & 1u ? contraction_of(&a->motor[i]) : 0.0;
        if (track_friction) {
            double dc = c - a->contraction_m[i];
            if (dc != 0.0 && p->hysteresis_scale_m > 0) {
                double target = dc > 0 ? 1.0 : -1.0;
                a->friction[i] = target - (target - a->friction[i]) * exp(-fabs(dc) / p->hysteresis_scale_m);
            }
        }
        a->contraction_m[i] = c;
        double taut = taut_of(c, slack);
        double fel = elastic_force(a, &a->motor[i], c, taut);
        /* friction grows with the tension (Coulomb friction of the string on the channels) */
        double fref = elastic_force(a, &a->motor[i], p->stiffening_ref_m, 1.0);
        double grip = fref > 0 ? fel / fref : 0.0;
        double fz = fel + grip * 0.5 * p->force_hysteresis_N * a->friction[i];
        a->force_N[i] = (a->attached >> i) & 1u ? fz : 0.0;
        double stretch = p->string_stiffness_N_per_m > 0 ? (fz - taut * a->motor[i].preload_N) / p->string_stiffness_N_per_m : 0.0;
        double e = c - stretch - grip * a->friction[i] * 0.5 * p->bend_hysteresis_deg * DEG * p->R_m;
        eff[i] = e > 0 ? e : 0.0;
        a->effective_m[i] = eff[i];
    }
    double beta, alpha, limit = p->bend_limit_deg * DEG;
    static_bend_of(a, eff, &beta, &alpha);
    a->static_beyond_rad = 0.0;
    if (beta > limit) {
        /* the arm is against its limit: the strings stretch by what they would have contracted */
        a->static_beyond_rad = beta - limit;
        beta = limit;
        double e = a->static_beyond_rad * p->R_m;
        for (int i = 0; i < ARM_TSAS; i++) {
            double share = string_dir[i][0] * cos(alpha) + string_dir[i][1] * sin(alpha);
            if (share > 0 && ((a->attached >> i) & 1u)) a->force_N[i] += p->limit_stiffness_N_per_m * e * share;
        }
    }
    a->static_bend[0] = beta * cos(alpha);
    a->static_bend[1] = beta * sin(alpha);
}

void plant_arm_step(plant_arm_t *a, double dt_s) {
    if (!a->attached) return;
    const arm_params_t *p = &a->ap;
    arm_strings(a, 1);
    if (!a->started) {
        a->bend[0] = a->static_bend[0];
        a->bend[1] = a->static_bend[1];
        a->bend_rate[0] = a->bend_rate[1] = 0.0;
        a->started = 1;
        return;
    }
    double beta = hypot(a->bend[0], a->bend[1]);
    double wn = p->bend_wn0_rad_s + p->bend_wn_per_rad * beta;
    double zeta = p->bend_zeta0 + p->bend_zeta_per_rad * beta;
    if (zeta > p->bend_zeta_max) zeta = p->bend_zeta_max;
    for (int k = 0; k < 2; k++) {
        double acc = wn * wn * (a->static_bend[k] - a->bend[k]) - 2.0 * zeta * wn * a->bend_rate[k];
        a->bend_rate[k] += acc * dt_s;
        a->bend[k] += a->bend_rate[k] * dt_s;
    }
    double limit = p->bend_limit_deg * DEG, now = hypot(a->bend[0], a->bend[1]);
    if (now > limit) {
        /* against the limit: on it, no velocity outwards */
        double ux = a->bend[0] / now, uy = a->bend[1] / now;
        a->bend[0] = ux * limit;
        a->bend[1] = uy * limit;
        double radial = a->bend_rate[0] * ux + a->bend_rate[1] * uy;
        if (radial > 0) {
            a->bend_rate[0] -= radial * ux;
            a->bend_rate[1] -= radial * uy;
        }
    }
}

double plant_arm_bend_deg(const plant_arm_t *a) { return hypot(a->bend[0], a->bend[1]) / DEG; }

double plant_arm_direction_deg(const plant_arm_t *a) {
    if (a->bend[0] == 0.0 && a->bend[1] == 0.0) return 0.0;
    double d = atan2(a->bend[1], a->bend[0]) / DEG;
    if (d < -30.0) d += 360.0;
    if (d >= 330.0) d -= 360.0;
    return d;
}

void plant_arm_quaternion(const plant_arm_t *a, double q[4]) {
    double beta = hypot(a->bend[0], a->bend[1]);
    double s = sin(0.5 * beta), ca = 1.0, sa = 0.0;
    if (beta > 0) {
        ca = a->bend[0] / beta;
        sa = a->bend[1] / beta;
    }
    q[0] = -s * sa; /* i: axis (-sin alpha, cos alpha, 0) */
    q[1] = s * ca;  /* j */
    q[2] = 0.0;     /* k */
    q[3] = cos(0.5 * beta);
}

void plant_arm_attach(plant_arm_t *a, plant_arm_channel_t *ch, int c, double theta_rad, double omega_rad_s) {
    ch->arm = a;
    ch->index = c;
    arm_motor_defaults(&a->motor[c]);
    a->motor[c].theta_rad = theta_rad;
    a->motor[c].omega_rad_s = omega_rad_s;
    a->friction[c] = 0.0;
    a->attached |= 1u << c;
    a->contraction_m[c] = contraction_of(&a->motor[c]);
    arm_strings(a, 0);
}

void plant_arm_detach(plant_arm_t *a, int c) {
    a->attached &= ~(1u << c);
    a->force_N[c] = 0.0;
    if (!a->attached) a->started = 0;
}

/* ---- FSR-404 ----
 * Typical force-resistance curve of the FSR 400 series (tsa/rig.h): 0.2 N 30 kOhm, 1 N 6 kOhm,
 * 10 N 1 kOhm, 100 N 250 Ohm; straight lines in log-log between them (beyond 100 N the last one
 * continued); below the ~0.2 N actuation force the sensor is open (non-actuated resistance
 * > 10 MOhm: 10 MOhm here). Conductance is about proportional to force from 0.2 to 1 N (x5 for x5)
 * and grows as F^0.78 to 10 N and F^0.6 to 100 N. */
static const double fsr_force_N[TSA_RIG_FSR_POINTS] = TSA_RIG_FSR_CURVE_N;
static const double fsr_ohm[TSA_RIG_FSR_POINTS] = TSA_RIG_FSR_CURVE_OHM;
#define FSR_POINTS TSA_RIG_FSR_POINTS
#define FSR_OPEN_OHM 1e7

double plant_arm_fsr_ohm(double force_N) {
    if (!(force_N >= fsr_force_N[0])) return FSR_OPEN_OHM;
    int k = 0;
    while (k < FSR_POINTS - 2 && force_N > fsr_force_N[k + 1]) k++;
    double slope = log(fsr_ohm[k + 1] / fsr_ohm[k]) / log(fsr_force_N[k + 1] / fsr_force_N[k]);
    return fsr_ohm[k] * exp(slope * log(force_N / fsr_force_N[k]));
}

double plant_arm_fsr_volts(const arm_params_t *ap, double force_N) {
    double r = plant_arm_fsr_ohm(force_N);
    return ap->fsr_supply_V * ap->fsr_rm_ohm / (ap->fsr_rm_ohm + r);
}

/* ---- channel plants ---- */

static plant_arm_t *arm_of(const void *self) { return ((const plant_arm_channel_t *)self)->arm; }
static int index_of(const void *self) { return ((const plant_arm_channel_t *)self)->index; }

static int arm_channel_params(void *self, plant_param_t *out, int max) {
    plant_arm_t *a = arm_of(self);
    int c = index_of(self);
    arm_params_t *p = &a->ap;
    int n = plant_motor_tsa_param_table(&a->motor[c], out, max);
    const plant_param_t table[] = {
        {"fsr_adc_pin", &a->fsr_adc_pin[c], 0, 15, "ATmega ADC pin of this string's FSR divider"},
        {"X0_m", &p->X0_m, 1e-3, 10.0, "arm: centre arc length X0 (shared by the arm channels)"},
        {"delta_m", &p->delta_m, 0.0, 10.0, "arm: string-motor connection to arm base"},
        {"R_m", &p->R_m, 1e-4, 1.0, "arm: arm centre to the strings"},
        {"force_hysteresis_N", &p->force_hysteresis_N, 0.0, 100.0, "arm: width of the twist/untwist force loop at C_ref (grows with the tension)"},
        {"hysteresis_scale_m", &p->hysteresis_scale_m, 1e-6, 1.0, "arm: contraction over which a loop develops"},
        {"force_stiffening", &p->force_stiffening, 0.0, 0.9, "arm: dF/dC from a(1-s) to a(1+s) over [0, C_ref]"},
        {"stiffening_ref_m", &p->stiffening_ref_m, 1e-4, 1.0, "arm: C_ref of the force stiffening"},
        {"string_stiffness_N_per_m", &p->string_stiffness_N_per_m, 0.0, 1e9, "arm: series stiffness of string + FSR pad (0: rigid)"},
        {"bend_hysteresis_deg", &p->bend_hysteresis_deg, 0.0, 30.0, "arm: width of the twist/untwist bend loop at C_ref (grows with the tension)"},
        {"bend_wn0_rad_s", &p->bend_wn0_rad_s, 0.01, 1000.0, "arm: bending natural frequency at beta = 0"},
        {"bend_wn_per_rad", &p->bend_wn_per_rad, 0.0, 1000.0, "arm: its growth per radian of bend"},
        {"bend_zeta0", &p->bend_zeta0, 0.0, 10.0, "arm: bending damping ratio at beta = 0"},
        {"bend_zeta_per_rad", &p->bend_zeta_per_rad, 0.0, 100.0, "arm: its growth per radian of bend"},
        {"bend_zeta_max", &p->bend_zeta_max, 0.0, 10.0, "arm: largest damping ratio"},
        {"bend_limit_deg", &p->bend_limit_deg, 1.0, 180.0, "arm: the arm bends no further"},
        {"limit_stiffness_N_per_m", &p->limit_stiffness_N_per_m, 0.0, 1e9, "arm: string load per m beyond the limit"},
        {"fsr_rm_ohm", &p->fsr_rm_ohm, 1.0, 1e7, "arm: FSR divider resistor to ground"},
        {"fsr_supply_V", &p->fsr_supply_V, 0.0, 5.5, "arm: FSR divider supply"},
        {"fsr_noise_fraction", &p->fsr_noise_fraction, 0.0, 1.0, "arm: Gaussian FSR resistance noise (relative sd)"},
        {"fsr_noise_seed", &p->fsr_noise_seed, 0.0, 4294967295.0, "arm: seed of the FSR noise"},
        {"imu_present", &p->imu_present, 0.0, 1.0, "arm: BNO080 on the TWI bus (0: absent, NAKs)"},
        {"imu_address", &p->imu_address, 0x4A, 0x4B, "arm: BNO080 7-bit address (0x4B SparkFun default, 0x4A)"},
        {"imu_noise_deg", &p->imu_noise_deg, 0.0, 90.0, "arm: RMS rotation error of the reports"},
        {"imu_noise_tau_s", &p->imu_noise_tau_s, 1e-3, 1e4, "arm: correlation time of the rotation error"},
        {"imu_noise_seed", &p->imu_noise_seed, 0.0, 4294967295.0, "arm: seed of the rotation error"},
        {"imu_boot_ms", &p->imu_boot_ms, 0.0, 10000.0, "arm: BNO080 reset to first advertisement"},
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0] && n < max; i++) out[n++] = table[i];
    return n;
}

static int arm_channel_validate(void *self, char *err, size_t err_len) {
    plant_arm_t *a = arm_of(self);
    int c = index_of(self);
    if (plant_motor_tsa_check(&a->motor[c], err, err_len)) return -1;
    a->fsr_adc_pin[c] = floor(a->fsr_adc_pin[c]);
    a->ap.imu_address = floor(a->ap.imu_address);
    a->ap.imu_present = a->ap.imu_present != 0.0 ? 1.0 : 0.0;
    tsa_manip_params_t mp;
    if (manip_params(a, &mp)) {
        snprintf(err, err_len, "arm geometry rejected by tsa_manip_params_check (X0_m, delta_m, R_m with TSA 1's L0_m)");
        return -1;
    }
    if (a->ap.fsr_noise_seed != a->built_fsr_seed) {
        a->built_fsr_seed = a->ap.fsr_noise_seed;
        a->fsr_noise_state = (uint64_t)a->ap.fsr_noise_seed * 0x9E3779B97F4A7C15ull + 11u;
    }
    arm_strings(a, 0);
    return 0;
}

static void arm_channel_step(void *self, double volts, int bridge_mode, double dt_s) {
    plant_arm_t *a = arm_of(self);
    int c = index_of(self);
    plant_motor_tsa_step_load(&a->motor[c], volts, bridge_mode, dt_s, a->force_N[c]);
}

static double arm_channel_angle(const void *self) { return arm_of(self)->motor[index_of(self)].theta_rad; }

static void arm_channel_truth(const void *self, double out[PLANT_TRUTH_COUNT]) {
    const plant_arm_t *a = arm_of(self);
    int c = index_of(self);
    plant_motor_tsa_ops.truth(&a->motor[c], out);
    out[PLANT_TRUTH_CONTRACTION_M] = a->contraction_m[c];
    out[PLANT_TRUTH_FORCE_N] = a->force_N[c];
    out[PLANT_TRUTH_SENSOR_V] = plant_arm_fsr_volts(&a->ap, a->force_N[c]);
    out[PLANT_TRUTH_BEND_DEG] = plant_arm_bend_deg(a);
    out[PLANT_TRUTH_DIRECTION_DEG] = plant_arm_direction_deg(a);
}

static void arm_channel_set_stall(void *self, int on) { plant_motor_tsa_ops.set_stall(&arm_of(self)->motor[index_of(self)], on); }
static void arm_channel_set_speed(void *self, double w) {
    plant_motor_tsa_ops.set_speed_override(&arm_of(self)->motor[index_of(self)], w);
}
static void arm_channel_set_angle(void *self, double theta) {
    plant_motor_tsa_ops.set_angle(&arm_of(self)->motor[index_of(self)], theta);
}

static double arm_channel_sensor_volts(void *self) {
    plant_arm_t *a = arm_of(self);
    int c = index_of(self);
    double r = plant_arm_fsr_ohm(a->force_N[c]);
    if (a->ap.fsr_noise_fraction > 0) r *= 1.0 + a->ap.fsr_noise_fraction * plant_noise_normal(&a->fsr_noise_state);
    if (!(r > 0)) r = 1.0;
    return a->ap.fsr_supply_V * a->ap.fsr_rm_ohm / (a->ap.fsr_rm_ohm + r);
}

static int arm_channel_sensor_input(const void *self) { return (int)arm_of(self)->fsr_adc_pin[index_of(self)]; }

const plant_ops_t plant_arm_channel_ops = {
    .kind = "arm",
    .params = arm_channel_params,
    .validate = arm_channel_validate,
    .step = arm_channel_step,
    .shaft_angle_rad = arm_channel_angle,
    .truth = arm_channel_truth,
    .set_stall = arm_channel_set_stall,
    .set_speed_override = arm_channel_set_speed,
    .set_angle = arm_channel_set_angle,
    .sensor_volts = arm_channel_sensor_volts,
    .sensor_input = arm_channel_sensor_input,
    .sync = NULL,
};
