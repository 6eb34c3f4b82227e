/* Compliant TSA channel (plant_compliant.h): J theta'' = Kt i - b theta' - tau_c sgn(theta') -
 * tau_load(theta, Fz), L i' = v - R i - Kt theta', tau_load the string term of (4.3)-(4.4) from the
 * shared tsa_compliant_deriv, X from the kinetostatic model (4.1)-(4.2). RK4 per plant step on
 * [theta, omega, i]; the Coulomb term sticks the shaft when the net torque is below tau_c. */
#include "plant_compliant.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "tsa/adaptive.h"
#include "tsa/dynamics.h"
#include "tsa/rig.h"
#include "tsa/tsa_kin.h"

#define TWO_PI 6.283185307179586
#define HALF_PI 1.5707963267948966

void plant_compliant_init(plant_compliant_t *p) {
    memset(p, 0, sizeof *p);
    p->J_kgm2 = 9.7e-8;
    p->b_Nms = 7.6e-6;
    p->coulomb_Nm = 2e-4;       /* 0.7 % of the 18 V stall torque (assumed) */
    p->R_ohm = 9.21;
    p->Kt_NmA = 14.6e-3;
    p->L_H = 4.3e-4;
    p->L0_m = 0.2;
    p->w_m = 4e-4;
    p->KL_N = 9.98e3;
    p->Kw_N = 11.7e3;
    p->n_strings = 2;
    p->load_mean_N = 5.0;
    p->load_amp_N = 2.0;
    p->load_freq_rad_s = 0.5;
    p->time_varying = 0;
    p->tv_duration_s = 10.0;
    p->sensor_V_at_0mm = 0.5;
    p->sensor_V_per_mm = 4.0 / 225.0;
    p->length_noise_mm = 0.005;
    p->ads_input = 0;
    p->hx711_counts_per_N = TSA_RIG_HX711_COUNTS_PER_N;
    p->hx711_offset_counts = 0.0;
    p->hx711_noise_counts = 20.0;
    p->hx711_rate_hz = 80.0;
    p->hx711_present = 1;
    p->noise_seed = 16;
    p->speed_override_rad_s = NAN;
    p->noise_state = 16;
}

/* Parameters now: (4.30) over the elapsed time, capped at tv_duration_s. */
static void current_params(plant_compliant_t *p, tsa_compliant_dyn_params_t *dp) {
    double tv = p->time_varying != 0.0 ? fmin(p->tv_elapsed_s, p->tv_duration_s) : 0.0;
    p->KL_now_N = p->KL_N - 100.0 * tv;
    p->Kw_now_N = p->Kw_N - 100.0 * tv;
    p->J_now_kgm2 = p->J_kgm2 + 1e-8 * tv;
    p->b_now_Nms = p->b_Nms + 1e-8 * tv;
    memset(dp, 0, sizeof *dp);
    tsa_compliant_params_default(&dp->tsa);
    dp->tsa.L0_m = (float)p->L0_m;
    dp->tsa.w_m = (float)p->w_m;
    dp->tsa.KL_N = (float)p->KL_now_N;
    dp->tsa.Kw_N = (float)p->Kw_now_N;
    dp->tsa.n_strings = (uint8_t)p->n_strings;
    /* string torque alone: unit inertia, no motor terms (the motor is integrated here in double) */
    dp->inertia_kgm2 = 1.0f;
    dp->damping_Nms = 0.0f;
    dp->coulomb_Nm = 0.0f;
    dp->torque_const_NmA = (float)p->Kt_NmA;
    dp->resistance_ohm = (float)p->R_ohm;
    double R = p->R_ohm, Kt = p->Kt_NmA;
    p->psi21 = R * p->J_now_kgm2 / Kt;
    p->psi22 = R * p->b_now_Nms / Kt + Kt; /* back-EMF: R (b + Kt^2/R) / Kt */
    p->psi23 = R * p->KL_now_N / Kt;
    p->psi24 = R * p->KL_now_N * p->KL_now_N / (Kt * p->Kw_now_N);
}

static double load_at(const plant_compliant_t *p, double t) {
    double f = p->load_mean_N + p->load_amp_N * sin(p->load_freq_rad_s * t - HALF_PI);
    return f > 0.0 ? f : 0.0;
}

/* String torque at theta under Fz; NAN outside the kinetostatic domain. */
static double string_torque(const tsa_compliant_dyn_params_t *dp, double theta, double fz) {
    float x[2] = {(float)theta, 0.0f}, dx[2];
    if (tsa_compliant_deriv(dp, x, 0.0f, (float)fz, dx) != TSA_OK) return NAN;
    return -(double)dx[1];
}

typedef struct {
    const plant_compliant_t *p;
    const tsa_compliant_dyn_params_t *dp;
    double volts, fz, J, b;
    int coasting;
} deriv_ctx_t;

static int deriv(const deriv_ctx_t *c, const double x[3], double dx[3]) {
    double tl = string_torque(c->dp, x[0], c->fz);
    if (isnan(tl)) return -1;
    double sgn = x[1] > 0.0 ? 1.0 : (x[1] < 0.0 ? -1.0 : 0.0);
    dx[0] = x[1];
    dx[1] = (c->p->Kt_NmA * x[2] - c->b * x[1] - c->p->coulomb_Nm * sgn - tl) / c->J;
    dx[2] = c->coasting ? 0.0 : (c->volts - c->p->R_ohm * x[2] - c->p->Kt_NmA * x[1]) / c->p->L_H;
    return 0;
}

static void compliant_step(void *self, double volts, int bridge_mode, double dt) {
    plant_compliant_t *p = self;
    tsa_compliant_dyn_params_t dp;
    p->t_s += dt;
    if (p->time_varying != 0.0) p->tv_elapsed_s += dt;
    current_params(p, &dp);
    double fz = load_at(p, p->t_s);
    p->force_N = fz;
    if (p->stalled) {
        p->omega_rad_s = 0.0;
    } else if (!isnan(p->speed_override_rad_s)) {
        p->omega_rad_s = p->speed_override_rad_s;
        p->theta_rad += p->speed_override_rad_s * dt;
    } else {
        deriv_ctx_t c = {p, &dp, volts, fz, p->J_now_kgm2, p->b_now_Nms, bridge_mode == BRIDGE_COAST};
        if (c.coasting) p->current_A = 0.0;
        double x[3] = {p->theta_rad, p->omega_rad_s, p->current_A}, k[4][3], xt[3];
        static const double a[4] = {0.0, 0.5, 0.5, 1.0};
        int bad = 0;
        for (int s = 0; s < 4 && !bad; s++) {
            for (int j = 0; j < 3; j++) xt[j] = x[j] + (s ? a[s] * dt * k[s - 1][j] : 0.0);
            bad = deriv(&c, xt, k[s]);
        }
        p->at_hard_stop = 0;
        if (bad) {
            /* beyond the kinetostatic domain: the strings are twisted to the end, the shaft stops */
            p->omega_rad_s = 0.0;
            p->at_hard_stop = 1;
        } else {
            double xn[3];
            for (int j = 0; j < 3; j++) xn[j] = x[j] + dt / 6.0 * (k[0][j] + 2 * k[1][j] + 2 * k[2][j] + k[3][j]);
            /* stiction: a speed through zero, or at rest, stays 0 while the net torque is below tau_c */
            if (x[1] * xn[1] <= 0.0) {
                double tl = string_torque(&dp, xn[0], fz);
                double drive = p->Kt_NmA * xn[2] - (isnan(tl) ? 0.0 : tl);
                if (fabs(drive) <= p->coulomb_Nm) {
                    xn[1] = 0.0;
                    xn[0] = x[0];
                }
            }
            p->theta_rad = xn[0];
            p->omega_rad_s = xn[1];
            p->current_A = xn[2];
        }
    }
    float X = NAN, fs = NAN;
    if (tsa_compliant_kinetostatic(&dp.tsa, (float)p->theta_rad, (float)fz, &X, &fs) == TSA_OK) {
        p->length_m = X;
        p->fs_N = fs;
    }
}

void plant_compliant_take_shaft(plant_compliant_t *p, double theta_rad, double omega_rad_s) {
    p->theta_rad = theta_rad;
    p->omega_rad_s = omega_rad_s;
    tsa_compliant_dyn_params_t dp;
    current_params(p, &dp);
    float X, fs;
    p->force_N = load_at(p, p->t_s);
    if (tsa_compliant_kinetostatic(&dp.tsa, (float)theta_rad, (float)p->force_N, &X, &fs) == TSA_OK) {
        p->length_m = X;
        p->fs_N = fs;
    } else {
        p->length_m = p->L0_m;
    }
}

int32_t plant_compliant_hx711_code(plant_compliant_t *p, int gain, int channel_b) {
    double code = p->hx711_offset_counts * gain / 128.0;
    if (!channel_b) code += p->force_N * p->hx711_counts_per_N * gain / 128.0;
    code += p->hx711_noise_counts * plant_noise_normal(&p->noise_state);
    code = floor(code + 0.5);
    if (code > 8388607.0) code = 8388607.0;
    if (code < -8388608.0) code = -8388608.0;
    return (int32_t)code;
}

static int compliant_params(void *self, plant_param_t *out, int max) {
    plant_compliant_t *p = self;
    const plant_param_t table[] = {
        {"J_kgm2", &p->J_kgm2, 1e-12, 1.0, "motor + hub inertia J"},
        {"b_Nms", &p->b_Nms, 0.0, 1.0, "viscous damping b (the back-EMF comes on top)"},
        {"coulomb_Nm", &p->coulomb_Nm, 0.0, 1.0, "Coulomb friction tau_c (sticks below it)"},
        {"R_ohm", &p->R_ohm, 0.01, 1e3, "terminal resistance R"},
        {"Kt_NmA", &p->Kt_NmA, 1e-5, 10.0, "torque (and back-EMF) constant Kt"},
        {"L_H", &p->L_H, 1e-6, 1.0, "inductance"},
        {"L0_m", &p->L0_m, 1e-3, 10.0, "unloaded untwisted string length L0"},
        {"w_m", &p->w_m, 1e-6, 0.1, "TSA radius w"},
        {"KL_N", &p->KL_N, 1.0, 1e7, "longitudinal stiffness KL (per unit strain)"},
        {"Kw_N", &p->Kw_N, 1.0, 1e7, "radial stiffness Kw"},
        {"n_strings", &p->n_strings, 1, 8, "strings N"},
        {"load_mean_N", &p->load_mean_N, 0.0, 1e4, "external load Fz, mean"},
        {"load_amp_N", &p->load_amp_N, 0.0, 1e4, "external load, amplitude (sin(w t - pi/2), clipped at 0)"},
        {"load_freq_rad_s", &p->load_freq_rad_s, 0.0, 1e3, "external load, frequency"},
        {"time_varying", &p->time_varying, 0, 1, "1: (4.30) KL, Kw -100 N/s, J, b +1e-8 /s from now on"},
        {"tv_duration_s", &p->tv_duration_s, 0.0, 1e4, "(4.30) stops changing after this long"},
        {"sensor_V_at_0mm", &p->sensor_V_at_0mm, -10, 10, "SPS-L225 output at X = 0"},
        {"sensor_V_per_mm", &p->sensor_V_per_mm, -1, 1, "SPS-L225 gain"},
        {"length_noise_mm", &p->length_noise_mm, 0.0, 10.0, "length sensor noise, sd"},
        {"ads_input", &p->ads_input, 0, 3, "ADS1115 input of the length sensor"},
        {"hx711_counts_per_N", &p->hx711_counts_per_N, -1e6, 1e6, "load cell + HX711 at gain 128"},
        {"hx711_offset_counts", &p->hx711_offset_counts, -8388608, 8388607, "code at no load (gain 128)"},
        {"hx711_noise_counts", &p->hx711_noise_counts, 0.0, 1e5, "HX711 noise, sd"},
        {"hx711_rate_hz", &p->hx711_rate_hz, 10, 80, "HX711 output rate: 10 or 80 (RATE pin)"},
        {"hx711_present", &p->hx711_present, 0, 1, "0: the HX711 stops answering (DOUT stays high)"},
        {"noise_seed", &p->noise_seed, 0, 1e15, "seed of the length and force noise"},
        {"KL_now_N", &p->KL_now_N, -1e9, 1e9, "read-only: KL now"},
        {"Kw_now_N", &p->Kw_now_N, -1e9, 1e9, "read-only: Kw now"},
        {"J_now_kgm2", &p->J_now_kgm2, -1e9, 1e9, "read-only: J now"},
        {"b_now_Nms", &p->b_now_Nms, -1e9, 1e9, "read-only: b now"},
        {"tv_elapsed_s", &p->tv_elapsed_s, 0, 1e9, "time (4.30) has run"},
        {"psi21", &p->psi21, -1e12, 1e12, "read-only: R J / Kt now"},
        {"psi22", &p->psi22, -1e12, 1e12, "read-only: R b / Kt + Kt now (b with the back-EMF)"},
        {"psi23", &p->psi23, -1e12, 1e12, "read-only: R KL / Kt now"},
        {"psi24", &p->psi24, -1e12, 1e12, "read-only: R KL^2 / (Kt Kw) now"},
    };
    int n = (int)(sizeof table / sizeof table[0]);
    if (n > max) n = max;
    memcpy(out, table, (size_t)n * sizeof table[0]);
    return n;
}

static int compliant_validate(void *self, char *err, size_t err_len) {
    plant_compliant_t *p = self;
    tsa_compliant_dyn_params_t dp;
    p->n_strings = floor(p->n_strings);
    p->ads_input = floor(p->ads_input);
    p->time_varying = p->time_varying != 0.0 ? 1.0 : 0.0;
    p->hx711_present = p->hx711_present != 0.0 ? 1.0 : 0.0;
    if (p->hx711_rate_hz != 10.0 && p->hx711_rate_hz != 80.0) {
        snprintf(err, err_len, "hx711_rate_hz must be 10 or 80 (the RATE pin), got %g", p->hx711_rate_hz);
        return -1;
    }
    p->noise_state = (uint64_t)p->noise_seed;
    current_params(p, &dp);
    tsa_status_t st = tsa_compliant_params_check(&dp.tsa);
    if (st != TSA_OK) {
        snprintf(err, err_len, "string parameters rejected by tsa_compliant_params_check: %s", tsa_status_name(st));
        return -1;
    }
    plant_compliant_take_shaft(p, p->theta_rad, p->omega_rad_s);
    return 0;
}

static double compliant_angle(const void *self) { return ((const plant_compliant_t *)self)->theta_rad; }

static void compliant_truth(const void *self, double out[PLANT_TRUTH_COUNT]) {
    const plant_compliant_t *p = self;
    for (int i = 0; i < PLANT_TRUTH_COUNT; i++) out[i] = NAN;
    out[PLANT_TRUTH_TURNS] = p->theta_rad / TWO_PI;
    out[PLANT_TRUTH_OMEGA_RAD_S] = p->omega_rad_s;
    out[PLANT_TRUTH_CONTRACTION_M] = p->L0_m - p->length_m;
    out[PLANT_TRUTH_FORCE_N] = p->force_N;
    out[PLANT_TRUTH_LENGTH_MM] = p->length_m * 1e3;
    out[PLANT_TRUTH_SENSOR_V] = p->sensor_V_at_0mm + p->sensor_V_per_mm * p->length_m * 1e3;
}

static void compliant_set_stall(void *self, int stalled) {
    plant_compliant_t *p = self;
    p->stalled = stalled;
    if (stalled) p->omega_rad_s = 0.0;
}

static void compliant_set_speed(void *self, double omega) { ((plant_compliant_t *)self)->speed_override_rad_s = omega; }

static void compliant_set_angle(void *self, double theta) { plant_compliant_take_shaft(self, theta, 0.0); }

static double compliant_sensor_volts(void *self) {
    plant_compliant_t *p = self;
    double mm = p->length_m * 1e3 + p->length_noise_mm * plant_noise_normal(&p->noise_state);
    return p->sensor_V_at_0mm + p->sensor_V_per_mm * mm;
}

static int compliant_sensor_input(const void *self) {
    return PLANT_SENSOR_ADS + (int)((const plant_compliant_t *)self)->ads_input;
}

const plant_ops_t plant_compliant_ops = {
    .kind = "compliant",
    .params = compliant_params,
    .validate = compliant_validate,
    .step = compliant_step,
    .shaft_angle_rad = compliant_angle,
    .truth = compliant_truth,
    .set_stall = compliant_set_stall,
    .set_speed_override = compliant_set_speed,
    .set_angle = compliant_set_angle,
    .sensor_volts = compliant_sensor_volts,
    .sensor_input = compliant_sensor_input,
    .sync = NULL,
};
