/* TCS channel plant: the ground-truth coiling process (plants/tcs_plant.c, the twin of
 * tsactl.simboard.tcs_plant) driven by the shaft turns of a motor.
 *
 * Shaft: the motor + TSA dynamics of plant_motor_tsa.c with the string's constants (210 mm,
 * r0 = 0.64 mm) and a constant tension = the load's weight (preload = m g, stiffness 0): the load
 * torque is h(theta) m g through the TSA Jacobian (2.12). Coiling is not in that torque by
 * default (a documented simplification: at 1.1 kg it stays below 1.5 % of the stall torque);
 * with coil_torque = 1 the load torque is m g dC/dtheta of the coiling process's contraction
 * (virtual work, coiling included), carried as the tension m g (dC/dtheta) / h(theta) through
 * the same Jacobian, dC/dtheta from the last evaluation step.
 * Length: contraction = tcs_plant_step(turns), quasi-static and rate independent; evaluated
 * whenever the shaft has moved by update_turns since the last evaluation, or has stopped.
 * Per string (drawn from the seed, settable): the minimum taut load (below it untwisting leaves
 * slack; a load change stands for the operator's hands and releases the slack) and the break
 * margin past full coiling (a broken string's load lies on the stop: no tension, no coils).
 * String: diameter d and one string's axial stiffness EA (two strings). The defaults are the
 * 1.3 mm UHMWPE string the process is calibrated on; another diameter scales it by s = 1.3 mm / d
 * (the coiling starts at a twist angle x radius that does not depend on d): radius x 1/s, coil
 * onset and transition point x s turns, coils available x s (rounded), depth per coil x 1/s,
 * span per coil unchanged; so the turns of every phase scale with s and the coiling contraction
 * stays the same share of the length.
 * Sensor: SPS-L225-HALS-like linear position sensor, position = sensor_zero_mm + contraction,
 * quantised to sensor_resolution_mm, with the rig's transfer (tsa/rig.h: 0.5-4.5 V over 0-225 mm). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant.h"
#include "tsa/rig.h"

#define TWO_PI 6.283185307179586
#define GRAVITY 9.80665
#define REFERENCE_DIAMETER_MM 1.3   /* the string the defaults describe (ch. 6: 1.3 mm UHMWPE) */

static void tcs_defaults(tcs_channel_params_t *t) {
    t->load_g = 800.0;
    t->seed = 1.0;
    t->n_coils = 14.0;
    /* the spreads of tsactl.simboard.tcs_plant: spans 0.744 turns +- 12 %, depths 8.2 mm +- 10 % */
    t->mean_span_turns = 0.744;
    t->span_spread = 0.12;
    t->mean_depth_mm = 8.2;
    t->depth_spread = 0.10;
    t->later_lag_fraction = 0.08;
    t->lag_spread = 0.2;
    t->sensor_zero_mm = 20.0;
    /* the rig's SPS-L225-HALS and its ADS1115 input (tsa/rig.h) */
    t->sensor_V_at_zero = TSA_RIG_SPS_V_AT_0MM;
    t->sensor_V_per_mm = ((double)TSA_RIG_SPS_V_AT_RANGE - TSA_RIG_SPS_V_AT_0MM) / TSA_RIG_SPS_RANGE_MM;
    t->sensor_range_mm = TSA_RIG_SPS_RANGE_MM;
    t->sensor_resolution_mm = 0.14;
    t->noise_mm = 0.0;
    t->noise_seed = 1.0;
    t->ads_input = TSA_RIG_TCS_ADS_INPUT;
    t->update_turns = 0.002;
    t->break_drop_mm = 15.0;
    t->broken = 0.0;
    t->string_diameter_mm = REFERENCE_DIAMETER_MM;
    t->string_stiffness_N = 2000.0; /* the calibrated pair's 4000 N (tcs_plant_defaults) */
    t->wear_exponent = 4.0;
    /* min_taut_load_g and break_margin_turns: drawn with the geometry (tcs_draw_string) */
}

/* The drawn ranges of tsactl.simboard.tcs_plant: minimum taut load 110..200 g (ch. 5.2.1: the search from
 * 100 g in 100 g steps stopped at 200 g for the 1.3 mm string), break 0.2..0.8 turns past full coiling. */
static uint64_t splitmix64(uint64_t *state) {
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Creep of a string (its own stream): 1.5..4.5 mm at saturation, over 1e4..3e4 turns of travel
 * (the dissertation's 1030 five-turn-step cycles to ~38 turns are ~8e4 turns; its strain settled
 * after about the first 2 hours of the run). */
static void tcs_draw_creep(tcs_channel_params_t *t) {
    uint64_t st = (uint64_t)t->seed ^ 0xC2B2AE3D27D4EB4Full;
    t->creep_max_mm = 1.5 + 3.0 * (double)(splitmix64(&st) >> 11) * (1.0 / 9007199254740992.0);
    t->creep_turns = 1e4 + 2e4 * (double)(splitmix64(&st) >> 11) * (1.0 / 9007199254740992.0);
}

/* Wear-out of a string (its own stream): 1.2e4..2.4e4 weighted turns to failure, about 1,800-3,700
 * of the lifetime experiment's cycles (0 -> 35 -> 0 turns, weight (theta / 42.5)^4: 6.5 a cycle);
 * the dissertation's string lasted at least its 1030 cycles. */
static void tcs_draw_wear(tcs_channel_params_t *t) {
    uint64_t st = (uint64_t)t->seed ^ 0x165667B19E3779F9ull;
    t->wear_turns = 1.2e4 + 1.2e4 * (double)(splitmix64(&st) >> 11) * (1.0 / 9007199254740992.0);
}

static void tcs_draw_string(tcs_channel_params_t *t) {
    tcs_plant_params_t g;
    tcs_plant_defaults(&g);
    tcs_plant_draw_string(&g, (uint64_t)t->seed, 0.110, 0.200, 0.2, 0.8);
    t->min_taut_load_g = g.min_taut_load_kg * 1e3;
    t->break_margin_turns = g.break_margin_turns;
    tcs_draw_creep(t);
    tcs_draw_wear(t);
}

/* Geometry of the current parameters (drawn from the seed; depth scaled by the load). */
static int tcs_make_geometry(const tcs_channel_params_t *t, tcs_plant_params_t *g) {
    tcs_plant_defaults(g);
    double s = REFERENCE_DIAMETER_MM / t->string_diameter_mm; /* turns scale of every phase */
    g->load_kg = t->load_g * 1e-3;
    g->string_radius_m /= s;
    g->axial_stiffness_N = 2.0 * t->string_stiffness_N;
    g->coil_onset_turns *= s;
    g->transition_turns_at_reference *= s;
    double coils = floor(t->n_coils * s + 0.5);
    g->n_coils = (uint32_t)(coils < 1 ? 1 : (coils > TCS_PLANT_MAX_COILS ? TCS_PLANT_MAX_COILS : coils));
    tcs_plant_draw_geometry(g, (uint64_t)t->seed, t->mean_span_turns, t->span_spread, t->mean_depth_mm * 1e-3 / s,
                            t->depth_spread, t->later_lag_fraction, t->lag_spread);
    g->min_taut_load_kg = t->min_taut_load_g * 1e-3;
    g->break_margin_turns = t->break_margin_turns;
    g->break_drop_m = t->break_drop_mm * 1e-3;
    tcs_plant_t probe;
    return tcs_plant_init(&probe, g);
}

/* The built string's ground truth at the present load, published as read-only parameters. */
static void tcs_publish_truth(plant_tcs_t *p) {
    double full = p->tcs.onset_turns;
    for (uint32_t i = 0; i < p->tcs.p.n_coils; i++) full += p->tcs.p.span_turns[i];
    p->tp.coil_onset_turns = p->built.coil_onset_turns = p->tcs.onset_turns;
    p->tp.full_coiling_turns = p->built.full_coiling_turns = full;
    if (p->wear > 0) p->tcs.break_turns = full + p->tp.break_margin_turns * (1.0 - p->wear);
    p->tp.break_turns = p->built.break_turns = p->tcs.break_turns;
    p->tp.coils_available = p->built.coils_available = (double)p->tcs.p.n_coils;
    p->motor.r0_m = p->tcs.p.string_radius_m;
}

static double shaft_turns(const plant_tcs_t *p) {
    double turns = p->motor.theta_rad / TWO_PI;
    return turns > 0 ? turns : 0.0; /* untwisting past zero twists the other way: not modelled */
}

static void tcs_motor_load(plant_tcs_t *p);

/* The wear of a move from the last evaluation to `turns`: the damage, the shrinking break margin,
 * the break at D = 1 (before the coiling process steps, so it sees the broken string). */
static void tcs_wear(plant_tcs_t *p, double turns) {
    const tcs_channel_params_t *t = &p->tp;
    if (!(t->wear_turns > 0) || p->tcs.broken || !(t->full_coiling_turns > 0)) return;
    double mid = 0.5 * (turns + p->eval_turns) / t->full_coiling_turns;
    p->wear += fabs(turns - p->eval_turns) * pow(mid > 0 ? mid : 0.0, t->wear_exponent) / t->wear_turns;
    if (p->wear > 1.0) p->wear = 1.0;
    p->tp.wear = p->built.wear = p->wear;
    p->tcs.break_turns = t->full_coiling_turns + t->break_margin_turns * (1.0 - p->wear);
    p->tp.break_turns = p->built.break_turns = p->tcs.break_turns;
    if (p->wear >= 1.0) p->tcs.broken = 1; /* worn through: the load falls onto its stop */
}

static void tcs_evaluate_at(plant_tcs_t *p, double turns) {
    int was_broken = p->tcs.broken;
    double contraction_before = p->contraction_m, turns_before = p->eval_turns;
    tcs_wear(p, turns);
    p->travel_turns += fabs(turns - p->eval_turns);
    p->creep_m = p->tp.creep_max_mm * 1e-3 * -expm1(-p->travel_turns / p->tp.creep_turns);
    p->tp.creep_mm = p->built.creep_mm = p->creep_m * 1e3;
    p->tp.travel_turns = p->built.travel_turns = p->travel_turns;
    p->contraction_m = tcs_plant_step(&p->tcs, turns);
    if (!p->tcs.broken) p->contraction_m += p->creep_m; /* the string itself is shorter */
    if (p->tcs.broken != was_broken) {
        p->tp.broken = p->built.broken = 1.0;
        tcs_motor_load(p); /* the load lies on its stop: no string tension */
    }
    double dtheta = (turns - turns_before) * TWO_PI;
    if (fabs(dtheta) > 1e-9) p->slope_m_per_rad = (p->contraction_m - contraction_before) / dtheta;
    if (p->tp.coil_torque != 0.0) tcs_motor_load(p);
    p->eval_turns = turns;
    p->evaluations++;
    double coils = 0.0;
    for (uint32_t i = 0; i < p->tcs.p.n_coils; i++)
        if (p->tcs.p.depth_m[i] > 0) coils += p->tcs.coil_m[i] / p->tcs.p.depth_m[i];
    p->coils = p->tcs.broken ? 0.0 : coils;
}

/* Exact evaluation at the shaft's turns (after a jump or a new string). */
static void tcs_evaluate(plant_tcs_t *p) {
    tcs_evaluate_at(p, shaft_turns(p));
    plant_decimator_reset(&p->decimator, shaft_turns(p));
}

/* The motor's load: the weight as a constant string tension on the 210 mm string (none once broken). */
static void tcs_motor_load(plant_tcs_t *p) {
    double weight_N = p->tcs.broken ? 0.0 : p->tp.load_g * 1e-3 * GRAVITY, tension_N = weight_N;
    if (p->tp.coil_torque != 0.0 && weight_N > 0.0) {
        /* m g dC/dtheta as a tension through the motor model's Jacobian h = r^2 theta / sqrt(L0^2 - r^2 theta^2);
         * never below the weight (the twisting part), at most 50 times it (a coil's snap) */
        double r = p->motor.r0_m, th = p->motor.theta_rad, x = r * th, L0 = p->motor.L0_m;
        if (fabs(x) < L0) {
            double h = fabs(r * r * th / sqrt(L0 * L0 - x * x)), ratio = h > 1e-9 ? p->slope_m_per_rad / h : 1.0;
            tension_N = weight_N * fmin(fmax(ratio, 1.0), 50.0);
        }
    }
    p->motor.preload_N = tension_N;
    p->motor.stiffness_N_per_m = 0.0;
}

void plant_tcs_init(plant_tcs_t *p) {
    memset(p, 0, sizeof *p);
    plant_motor_tsa_init(&p->motor);
    tcs_defaults(&p->tp);
    tcs_draw_string(&p->tp);
    p->motor.L0_m = 0.210;
    p->motor.r0_m = 6.4e-4;
    tcs_motor_load(p);
    (void)tcs_make_geometry(&p->tp, &p->geometry); /* the defaults are valid (tested) */
    (void)tcs_plant_init(&p->tcs, &p->geometry);
    p->built = p->tp;
    tcs_publish_truth(p);
    p->noise_state = (uint64_t)p->tp.noise_seed * 0x9E3779B97F4A7C15ull + 11u;
    tcs_evaluate(p);
}

void plant_tcs_take_shaft(plant_tcs_t *p, double theta_rad, double omega_rad_s) {
    p->motor.theta_rad = theta_rad;
    p->motor.omega_rad_s = omega_rad_s;
    tcs_plant_reset(&p->tcs);
    p->travel_turns = 0.0;
    p->wear = p->tp.wear = p->built.wear = 0.0;
    p->eval_turns = theta_rad > 0 ? theta_rad / TWO_PI : 0.0;
    p->tp.broken = p->built.broken = 0.0;
    tcs_motor_load(p);
    tcs_evaluate(p); /* a fresh string twisted to the shaft's turns */
}

static int tcs_params(void *self, plant_param_t *out, int max) {
    plant_tcs_t *p = self;
    tcs_channel_params_t *t = &p->tp;
    int n = plant_motor_tsa_param_table(&p->motor, out, max);
    const plant_param_t table[] = {
        {"load_g", &t->load_g, 50, 5000, "hanging load (sets the tension preload_N = m g)"},
        {"seed", &t->seed, 0, 4294967295.0, "seed of the per-coil geometry (no two strings alike)"},
        {"n_coils", &t->n_coils, 1, TCS_PLANT_MAX_COILS, "coils the 1.3 mm string can form (x 1.3 / string_diameter_mm)"},
        {"mean_span_turns", &t->mean_span_turns, 0.01, 10, "mean turns a coil takes to form"},
        {"span_spread", &t->span_spread, 0, 0.5, "relative spread of the coil spans"},
        {"mean_depth_mm", &t->mean_depth_mm, 0.1, 100, "mean shortening per coil at 800 g, 1.3 mm (x string_diameter_mm / 1.3)"},
        {"depth_spread", &t->depth_spread, 0, 0.5, "relative spread of the coil depths"},
        {"later_lag_fraction", &t->later_lag_fraction, 0, 1, "dissipation lag of coils 2.. / coil 1"},
        {"lag_spread", &t->lag_spread, 0, 0.5, "relative spread of the later lags"},
        {"sensor_zero_mm", &t->sensor_zero_mm, 0, TSA_RIG_SPS_RANGE_MM, "sensor position of the untwisted string"},
        {"sensor_V_at_zero", &t->sensor_V_at_zero, 0, 5, "position sensor output at 0 mm"},
        {"sensor_V_per_mm", &t->sensor_V_per_mm, 0, 1, "position sensor gain"},
        {"sensor_range_mm", &t->sensor_range_mm, 1, 1000, "position sensor range (clamped outside)"},
        {"sensor_resolution_mm", &t->sensor_resolution_mm, 0, 10, "position sensor resolution (0: none)"},
        {"noise_mm", &t->noise_mm, 0, 10, "Gaussian position noise (standard deviation)"},
        {"noise_seed", &t->noise_seed, 0, 4294967295.0, "seed of the sensor noise"},
        {"ads_input", &t->ads_input, 0, 3, "ADS1115 input of the position sensor (0 = AIN0)"},
        {"update_turns", &t->update_turns, 1e-5, 0.1, "shaft motion between coiling evaluations"},
        {"min_taut_load_g", &t->min_taut_load_g, 0, 5000,
         "the string's minimum taut load: below it untwisting leaves slack (drawn from the seed, 110..200 g)"},
        {"break_margin_turns", &t->break_margin_turns, 0, 1e6,
         "the string breaks this far past full coiling (drawn from the seed, 0.2..0.8 turns)"},
        {"break_drop_mm", &t->break_drop_mm, 0, 1000, "a broken string's load falls this far onto the stop"},
        {"broken", &t->broken, 0, 1, "read-only: 1 once the string broke (a new seed makes a new string)"},
        {"string_diameter_mm", &t->string_diameter_mm, 0.3, 3.0,
         "string diameter (1.3: the calibrated string; others scale the turns of every phase by 1.3 / d)"},
        {"string_stiffness_N", &t->string_stiffness_N, 10, 1e6,
         "axial stiffness EA of one of the two strings, N per unit strain (dissertation: 1013 N, 1.3 mm)"},
        {"coil_onset_turns", &t->coil_onset_turns, 0, 1e6, "read-only: turns at which the first coil starts, this load"},
        {"full_coiling_turns", &t->full_coiling_turns, 0, 1e6, "read-only: turns at which the last coil has formed"},
        {"break_turns", &t->break_turns, 0, 1e6, "read-only: twisted past this the string breaks"},
        {"coils_available", &t->coils_available, 0, TCS_PLANT_MAX_COILS, "read-only: coils the built string forms"},
        {"creep_max_mm", &t->creep_max_mm, 0, 100, "creep at saturation (drawn from the seed, 1.5..4.5 mm)"},
        {"creep_turns", &t->creep_turns, 1, 1e9, "turns of travel per creep time constant (drawn, 1e4..3e4)"},
        {"creep_mm", &t->creep_mm, 0, 100, "read-only: the string's creep now"},
        {"travel_turns", &t->travel_turns, 0, 1e12, "read-only: turns travelled by this string"},
        {"wear_turns", &t->wear_turns, 0, 1e12,
         "weighted turns of travel to failure (drawn from the seed, 1.2e4..2.4e4; 0: no wear)"},
        {"wear_exponent", &t->wear_exponent, 0, 20, "wear weight (theta / full coiling)^this per turn travelled"},
        {"wear", &t->wear, 0, 1, "read-only: the string's damage, 0..1 (1: worn through, broken)"},
        {"coil_torque", &t->coil_torque, 0, 1,
         "1: the motor's load torque is m g dC/dtheta, coiling included (virtual work); 0: the twisting part alone"},
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0] && n < max; i++) out[n++] = table[i];
    return n;
}

static int tcs_validate(void *self, char *err, size_t err_len) {
    plant_tcs_t *p = self;
    tcs_channel_params_t *t = &p->tp;
    t->seed = floor(t->seed);
    t->n_coils = floor(t->n_coils);
    t->ads_input = floor(t->ads_input);
    t->broken = p->built.broken; /* read-only */
    t->coil_onset_turns = p->built.coil_onset_turns;
    t->full_coiling_turns = p->built.full_coiling_turns;
    t->break_turns = p->built.break_turns;
    t->coils_available = p->built.coils_available;
    t->creep_mm = p->built.creep_mm;
    t->travel_turns = p->built.travel_turns;
    t->wear = p->built.wear;
    if (t->seed != p->built.seed) {
        /* a new string: its own minimum taut load and break point, unless set in the same request */
        tcs_channel_params_t drawn = *t;
        tcs_draw_string(&drawn);
        if (t->min_taut_load_g == p->built.min_taut_load_g) t->min_taut_load_g = drawn.min_taut_load_g;
        if (t->break_margin_turns == p->built.break_margin_turns) t->break_margin_turns = drawn.break_margin_turns;
        if (t->creep_max_mm == p->built.creep_max_mm) t->creep_max_mm = drawn.creep_max_mm;
        if (t->creep_turns == p->built.creep_turns) t->creep_turns = drawn.creep_turns;
        if (t->wear_turns == p->built.wear_turns) t->wear_turns = drawn.wear_turns;
    }
    tcs_motor_load(p);
    if (plant_motor_tsa_check(&p->motor, err, err_len)) return -1;
    if (memcmp(t, &p->built, sizeof *t) == 0) return 0;
    tcs_plant_params_t g;
    if (tcs_make_geometry(t, &g)) {
        snprintf(err, err_len, "TCS parameters rejected by tcs_plant_init (load 50..5000 g, spans and depths > 0)");
        *t = p->built;
        tcs_motor_load(p);
        return -1;
    }
    tcs_channel_params_t changed = *t, old = p->built;
    changed.load_g = old.load_g;
    changed.coil_torque = old.coil_torque; /* the load's torque model: the same string */
    if (memcmp(&changed, &old, sizeof changed) == 0) {
        /* Only the load changed (allowed mid-run): same string, same coils, each coil's length
         * scaled with its load-dependent depth; onset and transition follow the new load. Changing
         * the weight stands for the operator's hands: any slack is pulled out (tcs_plant_release_slack). */
        tcs_plant_t keep = p->tcs;
        (void)tcs_plant_init(&p->tcs, &g);
        p->tcs.turns = keep.turns;
        p->tcs.peak_coils = keep.peak_coils;
        p->tcs.broken = keep.broken;
        for (uint32_t i = 0; i < g.n_coils; i++)
            p->tcs.coil_m[i] = keep.p.depth_m[i] > 0 ? keep.coil_m[i] * g.depth_m[i] / keep.p.depth_m[i] : 0.0;
    } else {
        /* A different string: it starts untwisted and is twisted to the shaft's turns. */
        (void)tcs_plant_init(&p->tcs, &g);
        p->travel_turns = 0.0;
        p->wear = t->wear = 0.0;
        p->eval_turns = shaft_turns(p);
        t->broken = 0.0;
        p->noise_state = (uint64_t)t->noise_seed * 0x9E3779B97F4A7C15ull + 11u;
    }
    p->geometry = g;
    p->built = *t;
    tcs_publish_truth(p);
    tcs_motor_load(p);
    tcs_evaluate(p);
    return 0;
}

int plant_tcs_set_load(plant_tcs_t *p, double load_g) {
    tcs_channel_params_t t = p->built;
    t.load_g = load_g;
    tcs_plant_params_t g;
    if (tcs_make_geometry(&t, &g)) return -1;
    /* the load-only change of tcs_validate: same string and coils, each coil's length scaled
     * with its load-dependent depth, onset and transition at the new load */
    tcs_plant_t keep = p->tcs;
    (void)tcs_plant_init(&p->tcs, &g);
    p->tcs.turns = keep.turns;
    p->tcs.peak_coils = keep.peak_coils;
    p->tcs.broken = keep.broken;
    for (uint32_t i = 0; i < g.n_coils; i++)
        p->tcs.coil_m[i] = keep.p.depth_m[i] > 0 ? keep.coil_m[i] * g.depth_m[i] / keep.p.depth_m[i] : 0.0;
    p->geometry = g;
    p->tp.load_g = p->built.load_g = load_g;
    tcs_publish_truth(p);
    tcs_motor_load(p);
    tcs_evaluate(p);
    return 0;
}

static void tcs_step(void *self, double volts, int bridge_mode, double dt_s) {
    plant_tcs_t *p = self;
    plant_motor_tsa_ops.step(&p->motor, volts, bridge_mode, dt_s);
    double in[2];
    int n = plant_decimator_feed(&p->decimator, shaft_turns(p), p->tp.update_turns, in);
    for (int i = 0; i < n; i++) tcs_evaluate_at(p, in[i]);
}

static double tcs_angle(const void *self) { return ((const plant_tcs_t *)self)->motor.theta_rad; }

static double loaded_length_m(const plant_tcs_t *p) {
    return p->geometry.string_length_m * (1.0 + p->geometry.load_kg * GRAVITY / p->geometry.axial_stiffness_N);
}

static double tcs_sensor_V_of(const tcs_channel_params_t *t, double position_mm) {
    if (t->sensor_resolution_mm > 0) position_mm = t->sensor_resolution_mm * floor(position_mm / t->sensor_resolution_mm + 0.5);
    if (position_mm < 0) position_mm = 0;
    if (position_mm > t->sensor_range_mm) position_mm = t->sensor_range_mm;
    return t->sensor_V_at_zero + t->sensor_V_per_mm * position_mm;
}

static void tcs_truth(const void *self, double out[PLANT_TRUTH_COUNT]) {
    const plant_tcs_t *p = self;
    plant_motor_tsa_ops.truth(&p->motor, out);
    out[PLANT_TRUTH_CONTRACTION_M] = p->contraction_m;
    out[PLANT_TRUTH_FORCE_N] = p->tcs.broken ? 0.0 : p->tp.load_g * 1e-3 * GRAVITY;
    out[PLANT_TRUTH_LENGTH_MM] = (loaded_length_m(p) - p->contraction_m) * 1e3;
    out[PLANT_TRUTH_COILS] = p->coils;
    out[PLANT_TRUTH_SENSOR_V] = tcs_sensor_V_of(&p->tp, p->tp.sensor_zero_mm + p->contraction_m * 1e3);
}

static void tcs_sync(void *self);

static double tcs_sensor_volts(void *self) {
    tcs_sync(self);
    plant_tcs_t *p = self;
    double pos = p->tp.sensor_zero_mm + p->contraction_m * 1e3;
    if (p->tp.noise_mm > 0) pos += p->tp.noise_mm * plant_noise_normal(&p->noise_state);
    return tcs_sensor_V_of(&p->tp, pos);
}

static int tcs_sensor_input(const void *self) {
    return PLANT_SENSOR_ADS + (int)((const plant_tcs_t *)self)->tp.ads_input;
}

static void tcs_set_stall(void *self, int on) { plant_motor_tsa_ops.set_stall(&((plant_tcs_t *)self)->motor, on); }
static void tcs_set_speed(void *self, double w) {
    plant_motor_tsa_ops.set_speed_override(&((plant_tcs_t *)self)->motor, w);
}
static void tcs_set_angle(void *self, double theta) {
    plant_tcs_t *p = self;
    plant_motor_tsa_ops.set_angle(&p->motor, theta);
    tcs_evaluate(p);
}

/* Brings the output up to the shaft (a truth sample or a sensor reading is exact). */
static void tcs_sync(void *self) {
    plant_tcs_t *p = self;
    double in[2];
    /* a threshold of 0 evaluates any pending motion, a pending reversal first */
    int n = plant_decimator_feed(&p->decimator, shaft_turns(p), 0.0, in);
    for (int i = 0; i < n; i++) tcs_evaluate_at(p, in[i]);
}

static const plant_motor_tsa_t *plant_motor_of(const void *self) { return &((const plant_tcs_t *)self)->motor; }

const plant_ops_t plant_tcs_ops = {
    .kind = "tcs",
    .params = tcs_params,
    .validate = tcs_validate,
    .step = tcs_step,
    .shaft_angle_rad = tcs_angle,
    .truth = tcs_truth,
    .set_stall = tcs_set_stall,
    .set_speed_override = tcs_set_speed,
    .set_angle = tcs_set_angle,
    .sensor_volts = tcs_sensor_volts,
    .sensor_input = tcs_sensor_input,
    .sync = tcs_sync,
    .motor = plant_motor_of,
};
