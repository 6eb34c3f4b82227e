/* Compliant SCP TCS channel (see plant_scp_tcs.h; docs/simulator.md "Compliant SCP TCS"). */
#include "plant_scp_tcs.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "tsa/rig.h"

#define TWO_PI 6.283185307179586
#define GRAVITY 9.80665
#define DEG 0.017453292519943295
#define HELIX_ITERATIONS 60

static void scp_tcs_defaults(scp_tcs_params_t *s) {
    s->load_g = 200.0;
    s->strand_length_mm = 210.0;
    s->strand_radius_mm = 0.5;
    s->strand_stiffness_N = 19.6;
    s->onset_helix_deg = 40.0;
    s->onset_reference_load_g = 800.0;
    s->onset_load_exponent = 0.5;
    s->coil_mm_per_turn = 8.5;
    s->full_coil_strain = 0.80;
    s->coil_lag_turns = 3.0;
    s->twist_play_turns = 0.4;
    s->R0_ohm = 67.2;
    s->gauge = 1.0;
    s->contact_twist = 0.5;
    s->contact_coil = 0.25;
    s->creep_per_100_turns = 0.005;
    s->transient_gain = 0.3;
    s->transient_tau_s = 3.0;
    s->noise_ohm = 0.1;
    s->noise_seed = 1.0;
    s->sense_ohm = 68.0;
    s->sense_gain = 1.0;
    s->excitation_V = 5.0;
    s->sense_adc_pin = 0.0;
    s->sensor_zero_mm = 20.0;
    s->sensor_V_at_zero = TSA_RIG_SPS_V_AT_0MM;
    s->sensor_V_per_mm = ((double)TSA_RIG_SPS_V_AT_RANGE - TSA_RIG_SPS_V_AT_0MM) / TSA_RIG_SPS_RANGE_MM;
    s->sensor_range_mm = TSA_RIG_SPS_RANGE_MM;
    s->sensor_resolution_mm = 0.14;
    s->noise_mm = 0.0;
    s->ads_input = TSA_RIG_TCS_ADS_INPUT;
    s->update_turns = 0.002;
}

static double strand_prestrain(const scp_tcs_params_t *s) {
    return s->load_g * 1e-3 * GRAVITY / (2.0 * s->strand_stiffness_N);
}

static double loaded_mm(const scp_tcs_params_t *s) { return s->strand_length_mm * (1.0 + strand_prestrain(s)); }

/* Helix angle of the stretched strands twisted by `turns`: l0 (sin a + eps0 tan a) = theta r. */
static double helix_angle(const scp_tcs_params_t *s, double turns) {
    double target = TWO_PI * (turns > 0 ? turns : 0.0) * s->strand_radius_mm / s->strand_length_mm;
    double eps0 = strand_prestrain(s), lo = 0.0, hi = 1.5;
    for (int i = 0; i < HELIX_ITERATIONS; i++) {
        double mid = 0.5 * (lo + hi);
        if (sin(mid) + eps0 * tan(mid) < target) lo = mid; else hi = mid;
    }
    return 0.5 * (lo + hi);
}

static double twist_mm_at(const scp_tcs_params_t *s, double turns) {
    return s->strand_length_mm * (1.0 - cos(helix_angle(s, turns)));
}

/* Onset, transition, full coiling at this load (the twisting curve's input = the play's output). */
static void scp_tcs_publish(plant_scp_tcs_t *p) {
    scp_tcs_params_t *s = &p->sp;
    double tan_on = tan(s->onset_helix_deg * DEG) * pow(s->load_g / s->onset_reference_load_g, s->onset_load_exponent);
    double a = atan(tan_on), eps0 = strand_prestrain(s);
    double on = s->strand_length_mm * (sin(a) + eps0 * tan(a)) / (TWO_PI * s->strand_radius_mm);
    double loaded = loaded_mm(s), twist_on = twist_mm_at(s, on);
    double coil_full = s->full_coil_strain * loaded - twist_on;
    double half = 0.5 * s->twist_play_turns;
    s->coil_onset_turns = on + half;          /* shaft turns on a first twist */
    s->transition_turns = on - s->coil_lag_turns - half; /* shaft turns where the last coil goes */
    s->full_coiling_turns = on + half + (coil_full > 0 ? coil_full / s->coil_mm_per_turn : 0.0);
    s->onset_strain_pct = 100.0 * twist_on / loaded;
    s->strand_strain_pct = 100.0 * p->strand_strain;
    s->travel_turns = p->travel_turns;
    s->creep_frac = s->creep_per_100_turns * p->travel_turns / 100.0;
    /* the read-only values of the built copy follow */
    p->built.coil_onset_turns = s->coil_onset_turns;
    p->built.transition_turns = s->transition_turns;
    p->built.full_coiling_turns = s->full_coiling_turns;
    p->built.onset_strain_pct = s->onset_strain_pct;
    p->built.strand_strain_pct = s->strand_strain_pct;
    p->built.travel_turns = s->travel_turns;
    p->built.creep_frac = s->creep_frac;
}

static double onset_input_turns(const scp_tcs_params_t *s) { return s->coil_onset_turns - 0.5 * s->twist_play_turns; }

static double coil_curve_mm(const scp_tcs_params_t *s, double input_turns) {
    double full = s->full_coil_strain * loaded_mm(s) - twist_mm_at(s, onset_input_turns(s));
    double c = s->coil_mm_per_turn * (input_turns - onset_input_turns(s));
    if (c < 0) c = 0;
    return c > full ? (full > 0 ? full : 0.0) : c;
}

static double quasi_static_ohm(const plant_scp_tcs_t *p) {
    const scp_tcs_params_t *s = &p->sp;
    double loaded = loaded_mm(s);
    double creep = 1.0 + s->creep_per_100_turns * p->travel_turns / 100.0;
    double contact = 1.0 - s->contact_twist * p->twist_mm / loaded - s->contact_coil * p->coil_mm / loaded;
    return s->R0_ohm * creep * (1.0 + s->gauge * p->strand_strain) * contact;
}

static double shaft_turns(const plant_scp_tcs_t *p) { return p->motor.theta_rad / TWO_PI; }

static void scp_tcs_evaluate_at(plant_scp_tcs_t *p, double turns) {
    const scp_tcs_params_t *s = &p->sp;
    double half = 0.5 * s->twist_play_turns;
    double y = p->twist_input;
    if (y < turns - half) y = turns - half;
    if (y > turns + half) y = turns + half;
    p->twist_input = y;
    double on = onset_input_turns(s);
    double straight = y < on ? y : on; /* past the onset the straight part stops twisting */
    double a = helix_angle(s, straight);
    p->twist_mm = s->strand_length_mm * (1.0 - cos(a));
    p->strand_strain = strand_prestrain(s) / cos(a);
    if (turns >= p->eval_turns) {
        double up = coil_curve_mm(s, y);
        if (up > p->coil_mm) p->coil_mm = up;
    } else {
        double down = coil_curve_mm(s, y + s->coil_lag_turns);
        if (down < p->coil_mm) p->coil_mm = down;
    }
    p->travel_turns += fabs(turns - p->eval_turns);
    p->eval_turns = turns;
    double r = quasi_static_ohm(p);
    p->transient += s->transient_gain * (r - p->r_qs);
    p->r_qs = r;
}

static void scp_tcs_motor_load(plant_scp_tcs_t *p) {
    p->motor.preload_N = p->sp.load_g * 1e-3 * GRAVITY;
    p->motor.stiffness_N_per_m = 0.0;
    p->motor.L0_m = loaded_mm(&p->sp) * 1e-3;
    p->motor.r0_m = p->sp.strand_radius_mm * 1e-3;
}

/* A fresh string at the shaft's turns (twisted there from untwisted, no transient, no creep). */
static void scp_tcs_restart(plant_scp_tcs_t *p) {
    p->travel_turns = 0.0;
    p->coil_mm = p->twist_mm = 0.0;
    p->twist_input = 0.0;
    p->eval_turns = 0.0;
    p->strand_strain = strand_prestrain(&p->sp);
    scp_tcs_publish(p);
    double turns = shaft_turns(p) > 0 ? shaft_turns(p) : 0.0;
    scp_tcs_evaluate_at(p, turns);
    p->travel_turns = 0.0;
    p->r_qs = quasi_static_ohm(p);
    p->transient = 0.0;
    plant_decimator_reset(&p->decimator, shaft_turns(p));
    p->noise_state = (uint64_t)p->sp.noise_seed * 0x9E3779B97F4A7C15ull + 23u;
    scp_tcs_publish(p);
}

void plant_scp_tcs_init(plant_scp_tcs_t *p) {
    memset(p, 0, sizeof *p);
    plant_motor_tsa_init(&p->motor);
    scp_tcs_defaults(&p->sp);
    p->built = p->sp;
    scp_tcs_motor_load(p);
    scp_tcs_restart(p);
}

void plant_scp_tcs_take_shaft(plant_scp_tcs_t *p, double theta_rad, double omega_rad_s) {
    p->motor.theta_rad = theta_rad;
    p->motor.omega_rad_s = omega_rad_s;
    scp_tcs_restart(p);
}

static int scp_tcs_params(void *self, plant_param_t *out, int max) {
    plant_scp_tcs_t *p = self;
    scp_tcs_params_t *s = &p->sp;
    int n = plant_motor_tsa_param_table(&p->motor, out, max);
    const plant_param_t table[] = {
        {"load_g", &s->load_g, 10, 5000, "hanging load (ch. 5.3.4: 200 g)"},
        {"strand_length_mm", &s->strand_length_mm, 10, 1000, "each SCP strand's unloaded length"},
        {"strand_radius_mm", &s->strand_radius_mm, 0.05, 5, "each strand's radius (the twist radius)"},
        {"strand_stiffness_N", &s->strand_stiffness_N, 0.1, 1e6, "axial stiffness EA of one strand, N per unit strain"},
        {"onset_helix_deg", &s->onset_helix_deg, 1, 80, "helix angle at the coiling onset at onset_reference_load_g"},
        {"onset_reference_load_g", &s->onset_reference_load_g, 10, 5000, "load of onset_helix_deg"},
        {"onset_load_exponent", &s->onset_load_exponent, 0, 2, "tan(onset angle) ~ load^this (Greenhill: 0.5)"},
        {"coil_mm_per_turn", &s->coil_mm_per_turn, 0.1, 100, "length the coils take up per turn"},
        {"full_coil_strain", &s->full_coil_strain, 0.05, 0.95, "strain when the string is fully coiled"},
        {"coil_lag_turns", &s->coil_lag_turns, 0, 50, "coils dissipate this many turns below where they formed"},
        {"twist_play_turns", &s->twist_play_turns, 0, 20, "friction play between the strands (twisting hysteresis)"},
        {"R0_ohm", &s->R0_ohm, 0.1, 1e6, "both strands in series, unstretched, untwisted, new"},
        {"gauge", &s->gauge, -50, 50, "relative resistance change per unit strand stretch"},
        {"contact_twist", &s->contact_twist, -10, 10, "relative resistance drop per unit twisting strain"},
        {"contact_coil", &s->contact_coil, -10, 10, "relative resistance drop per unit coiling strain"},
        {"creep_per_100_turns", &s->creep_per_100_turns, -1, 1, "relative resistance rise per 100 turns travelled"},
        {"transient_gain", &s->transient_gain, -5, 5, "transient overshoot per quasi-static resistance change"},
        {"transient_tau_s", &s->transient_tau_s, 1e-3, 1e4, "decay time constant of the transient"},
        {"noise_ohm", &s->noise_ohm, 0, 100, "Gaussian noise of the sensed resistance (standard deviation)"},
        {"noise_seed", &s->noise_seed, 0, 4294967295.0, "seed of the resistance and length noise"},
        {"sense_ohm", &s->sense_ohm, 0.01, 1e6, "divider's sense resistor (string on top, sense resistor to GND)"},
        {"sense_gain", &s->sense_gain, 0.1, 1000, "amplifier gain of the sense voltage"},
        {"excitation_V", &s->excitation_V, 0.1, 24, "divider's excitation voltage"},
        {"sense_adc_pin", &s->sense_adc_pin, 0, 15, "ATmega ADC pin of the sense voltage"},
        {"sensor_zero_mm", &s->sensor_zero_mm, 0, TSA_RIG_SPS_RANGE_MM, "sensor position of the untwisted string"},
        {"sensor_V_at_zero", &s->sensor_V_at_zero, 0, 5, "position sensor output at 0 mm"},
        {"sensor_V_per_mm", &s->sensor_V_per_mm, 0, 1, "position sensor gain"},
        {"sensor_range_mm", &s->sensor_range_mm, 1, 1000, "position sensor range (clamped outside)"},
        {"sensor_resolution_mm", &s->sensor_resolution_mm, 0, 10, "position sensor resolution (0: none)"},
        {"noise_mm", &s->noise_mm, 0, 10, "Gaussian position noise (standard deviation)"},
        {"ads_input", &s->ads_input, 0, 3, "ADS1115 input of the position sensor (0 = AIN0)"},
        {"update_turns", &s->update_turns, 1e-5, 0.1, "shaft motion between evaluations"},
        {"coil_onset_turns", &s->coil_onset_turns, -1e6, 1e6, "read-only: shaft turns of the coiling onset, first twist"},
        {"transition_turns", &s->transition_turns, -1e6, 1e6, "read-only: shaft turns where the last coil dissipates"},
        {"full_coiling_turns", &s->full_coiling_turns, -1e6, 1e6, "read-only: shaft turns of full coiling, first twist"},
        {"onset_strain_pct", &s->onset_strain_pct, -1e6, 1e6, "read-only: strain at the onset (the twisting phase's)"},
        {"strand_strain_pct", &s->strand_strain_pct, -1e6, 1e6, "read-only: strand stretch now"},
        {"travel_turns", &s->travel_turns, 0, 1e12, "read-only: turns travelled by this string"},
        {"creep_frac", &s->creep_frac, -1e6, 1e6, "read-only: relative resistance creep now"},
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0] && n < max; i++) out[n++] = table[i];
    return n;
}

static int scp_tcs_validate(void *self, char *err, size_t err_len) {
    plant_scp_tcs_t *p = self;
    scp_tcs_params_t *s = &p->sp;
    s->sense_adc_pin = floor(s->sense_adc_pin);
    s->ads_input = floor(s->ads_input);
    /* read-only */
    s->coil_onset_turns = p->built.coil_onset_turns;
    s->transition_turns = p->built.transition_turns;
    s->full_coiling_turns = p->built.full_coiling_turns;
    s->onset_strain_pct = p->built.onset_strain_pct;
    s->strand_strain_pct = p->built.strand_strain_pct;
    s->travel_turns = p->built.travel_turns;
    s->creep_frac = p->built.creep_frac;
    scp_tcs_motor_load(p);
    if (plant_motor_tsa_check(&p->motor, err, err_len)) return -1;
    if (memcmp(s, &p->built, sizeof *s) == 0) return 0;
    scp_tcs_params_t changed = *s, old = p->built;
    /* the sensing side (sense circuit, noise, length sensor) keeps the string */
    changed.noise_ohm = old.noise_ohm;
    changed.sense_ohm = old.sense_ohm;
    changed.sense_gain = old.sense_gain;
    changed.excitation_V = old.excitation_V;
    changed.sense_adc_pin = old.sense_adc_pin;
    changed.sensor_zero_mm = old.sensor_zero_mm;
    changed.noise_mm = old.noise_mm;
    changed.sensor_resolution_mm = old.sensor_resolution_mm;
    changed.update_turns = old.update_turns;
    p->built = *s;
    if (memcmp(&changed, &old, sizeof changed) != 0) scp_tcs_restart(p); /* another string */
    return 0;
}

static void scp_tcs_step(void *self, double volts, int bridge_mode, double dt_s) {
    plant_scp_tcs_t *p = self;
    plant_motor_tsa_step_load(&p->motor, volts, bridge_mode, dt_s, NAN);
    double in[2];
    int n = plant_decimator_feed(&p->decimator, shaft_turns(p), p->sp.update_turns, in);
    for (int i = 0; i < n; i++) scp_tcs_evaluate_at(p, in[i]);
    p->transient *= exp(-dt_s / p->sp.transient_tau_s);
    if (n) scp_tcs_publish(p);
}

static void scp_tcs_sync(void *self) {
    plant_scp_tcs_t *p = self;
    double in[2];
    int n = plant_decimator_feed(&p->decimator, shaft_turns(p), 0.0, in);
    for (int i = 0; i < n; i++) scp_tcs_evaluate_at(p, in[i]);
    if (n) scp_tcs_publish(p);
}

double plant_scp_tcs_resistance(const plant_scp_tcs_t *p) { return p->r_qs + p->transient; }

static double contraction_mm(const plant_scp_tcs_t *p) { return p->twist_mm + p->coil_mm; }

static double position_volts(const scp_tcs_params_t *s, double position_mm) {
    if (s->sensor_resolution_mm > 0) position_mm = s->sensor_resolution_mm * floor(position_mm / s->sensor_resolution_mm + 0.5);
    if (position_mm < 0) position_mm = 0;
    if (position_mm > s->sensor_range_mm) position_mm = s->sensor_range_mm;
    return s->sensor_V_at_zero + s->sensor_V_per_mm * position_mm;
}

static void scp_tcs_truth(const void *self, double out[PLANT_TRUTH_COUNT]) {
    const plant_scp_tcs_t *p = self;
    plant_motor_tsa_ops.truth(&p->motor, out);
    double c = contraction_mm(p), loaded = loaded_mm(&p->sp);
    out[PLANT_TRUTH_CONTRACTION_M] = c * 1e-3;
    out[PLANT_TRUTH_FORCE_N] = p->sp.load_g * 1e-3 * GRAVITY;
    out[PLANT_TRUTH_LENGTH_MM] = loaded - c;
    out[PLANT_TRUTH_COILS] = p->coil_mm / loaded; /* the coiling phase's strain share */
    out[PLANT_TRUTH_SENSOR_V] = position_volts(&p->sp, p->sp.sensor_zero_mm + c);
    out[PLANT_TRUTH_STRAIN_PCT] = 100.0 * c / loaded; /* contraction positive, of the loaded length */
    out[PLANT_TRUTH_RESISTANCE_OHM] = plant_scp_tcs_resistance(p);
}

static double scp_tcs_sensor_volts(void *self) {
    scp_tcs_sync(self);
    plant_scp_tcs_t *p = self;
    double pos = p->sp.sensor_zero_mm + contraction_mm(p);
    if (p->sp.noise_mm > 0) pos += p->sp.noise_mm * plant_noise_normal(&p->noise_state);
    return position_volts(&p->sp, pos);
}

static int scp_tcs_sensor_input(const void *self) {
    return PLANT_SENSOR_ADS + (int)((const plant_scp_tcs_t *)self)->sp.ads_input;
}

double plant_scp_tcs_sense_volts(plant_scp_tcs_t *p) {
    scp_tcs_sync(p);
    const scp_tcs_params_t *s = &p->sp;
    double r = plant_scp_tcs_resistance(p);
    if (s->noise_ohm > 0) r += s->noise_ohm * plant_noise_normal(&p->noise_state);
    double v = s->sense_gain * s->excitation_V * s->sense_ohm / (r + s->sense_ohm);
    return v < 0 ? 0.0 : (v > 5.0 ? 5.0 : v); /* the amplifier's rails: the ATmega's 0..5 V */
}

static void scp_tcs_set_stall(void *self, int on) { plant_motor_tsa_ops.set_stall(&((plant_scp_tcs_t *)self)->motor, on); }
static void scp_tcs_set_speed(void *self, double w) {
    plant_motor_tsa_ops.set_speed_override(&((plant_scp_tcs_t *)self)->motor, w);
}
static void scp_tcs_set_angle(void *self, double theta) {
    plant_scp_tcs_t *p = self;
    plant_motor_tsa_ops.set_angle(&p->motor, theta);
    scp_tcs_sync(p);
}
static double scp_tcs_angle(const void *self) { return ((const plant_scp_tcs_t *)self)->motor.theta_rad; }
static const plant_motor_tsa_t *scp_tcs_motor(const void *self) { return &((const plant_scp_tcs_t *)self)->motor; }

const plant_ops_t plant_scp_tcs_ops = {
    .kind = "scp_tcs",
    .params = scp_tcs_params,
    .validate = scp_tcs_validate,
    .step = scp_tcs_step,
    .shaft_angle_rad = scp_tcs_angle,
    .truth = scp_tcs_truth,
    .set_stall = scp_tcs_set_stall,
    .set_speed_override = scp_tcs_set_speed,
    .set_angle = scp_tcs_set_angle,
    .sensor_volts = scp_tcs_sensor_volts,
    .sensor_input = scp_tcs_sensor_input,
    .sync = scp_tcs_sync,
    .motor = scp_tcs_motor,
};
