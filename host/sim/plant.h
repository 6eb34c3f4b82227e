/* Plant models wired to the simulated board's channels.
 *
 * A plant is an object with a small vtable: it owns its parameters (exposed by name so the
 * control channel and the command line can read and override every constant), advances its
 * state by one plant step under the bridge voltage, and reports the shaft angle that drives the
 * channel's quadrature encoder plus a few ground-truth values. New channel types (a hysteretic
 * finger read on ADC0, a TCS coiling actuator read over TWI) add a plant_ops_t of their own. */
#ifndef TSASIM_PLANT_H
#define TSASIM_PLANT_H

#include <stddef.h>
#include <stdint.h>

#include "plants/tcs_plant.h"
#include "tsa/preisach.h"

/* Ground-truth values every plant reports (ordered as in the truth record). */
enum {
    PLANT_TRUTH_TURNS = 0,      /* output shaft angle / (2 pi) */
    PLANT_TRUTH_OMEGA_RAD_S,    /* output shaft speed */
    PLANT_TRUTH_CONTRACTION_M,  /* TSA contraction L0 - L (0 for plants without a string) */
    PLANT_TRUTH_FORCE_N,        /* string load Fz */
    PLANT_TRUTH_ANGLE_DEG,      /* finger: true fingertip angle (NaN for other plants) */
    PLANT_TRUTH_LENGTH_MM,      /* TCS: true loaded string length (NaN for other plants) */
    PLANT_TRUTH_COILS,          /* TCS: coils formed, sum of coil_i / depth_i (NaN for others) */
    PLANT_TRUTH_SENSOR_V,       /* noise-free output of the plant's sensor (NaN: no sensor) */
    PLANT_TRUTH_BEND_DEG,       /* arm: true bending angle beta (NaN for other plants) */
    PLANT_TRUTH_DIRECTION_DEG,  /* arm: true bending direction alpha, [-30, 330) deg (NaN for others) */
    PLANT_TRUTH_TEMP_C,         /* SCP: actuator temperature (NaN for other plants) */
    PLANT_TRUTH_STRAIN_PCT,     /* SCP: strain, % of the rest length (NaN for other plants) */
    PLANT_TRUTH_RESISTANCE_OHM, /* SCP: actuator resistance (NaN for other plants) */
    PLANT_TRUTH_COUNT
};

/* State of an H-bridge (DRV8871) over one plant step. */
typedef enum {
    BRIDGE_DRIVE = 0, /* at least one input is switching or high (not both high all the time) */
    BRIDGE_COAST = 1, /* both inputs low: outputs high impedance, no motor current */
    BRIDGE_BRAKE = 2  /* both inputs high: low-side brake */
} bridge_mode_t;

typedef struct {
    const char *name;  /* identifier used on the control channel, e.g. "damping_Nms" */
    double *value;     /* storage inside the plant (integers/flags are stored as double too) */
    double min, max;   /* allowed range, inclusive */
    const char *doc;
} plant_param_t;

#define PLANT_MAX_PARAMS 80

typedef struct plant_motor_tsa plant_motor_tsa_t;

typedef struct plant_ops {
    const char *kind;
    /* Fills the parameter table of this instance; returns the number of entries. */
    int (*params)(void *self, plant_param_t *out, int max);
    /* Called after parameters changed; returns 0 or -1 with a reason. */
    int (*validate)(void *self, char *err, size_t err_len);
    /* Advances by dt_s under the bridge's mean voltage and mode (bridge_mode_t). */
    void (*step)(void *self, double volts, int bridge_mode, double dt_s);
    double (*shaft_angle_rad)(const void *self);
    void (*truth)(const void *self, double out[PLANT_TRUTH_COUNT]);
    /* Mechanical overrides used by tests and benchmarks. */
    void (*set_stall)(void *self, int stalled);
    /* Forces a constant shaft speed (rad/s) regardless of voltage; NaN returns to the dynamics. */
    void (*set_speed_override)(void *self, double omega_rad_s);
    /* Puts the shaft at a given angle at rest (e.g. a pre-twist). */
    void (*set_angle)(void *self, double theta_rad);
    /* Plants with an analog sensor (NULL otherwise): the sensor's output voltage when a
     * conversion samples it (sensor noise drawn here), and the input it is wired to:
     * 0..15 = ATmega ADC pin, PLANT_SENSOR_ADS + k = ADS1115 AINk, -1 = none. */
    double (*sensor_volts)(void *self);
    int (*sensor_input)(const void *self);
    /* Plants that evaluate their output only every so much shaft motion (NULL otherwise): bring
     * the output up to the current shaft angle; called before each truth sample. */
    void (*sync)(void *self);
    /* The plant's motor (NULL: none): the G2 driver's current sense reads its torque / Kt. */
    const plant_motor_tsa_t *(*motor)(const void *self);
} plant_ops_t;

#define PLANT_SENSOR_ADS 100

/* Finds a parameter by name; NULL if absent. */
const plant_param_t *plant_find_param(const plant_param_t *table, int n, const char *name);

/* ---- Motor + TSA plant: DC gearmotor (Pololu 20D 125:1) twisting a string, (2.35). ---- */
struct plant_motor_tsa {
    /* parameters (doubles so that one table type serves every plant) */
    double inertia_kgm2, damping_Nms, torque_per_volt_NmV;
    double L0_m, r0_m, preload_N, stiffness_N_per_m, variable_radius;
    double coast_damping_Nms;   /* damping used while the bridge coasts (both inputs low) */
    double theta_limit_fraction;/* hard stop at this fraction of the kinematic domain limit */
    /* state */
    double theta_rad, omega_rad_s;
    double last_volts;
    int stalled;
    double speed_override_rad_s; /* NaN when off */
    int at_hard_stop;
};

extern const plant_ops_t plant_motor_tsa_ops;
void plant_motor_tsa_init(plant_motor_tsa_t *p);
/* Shared by the plants that embed the motor + TSA dynamics (finger, TCS). */
int plant_motor_tsa_param_table(plant_motor_tsa_t *p, plant_param_t *out, int max);
int plant_motor_tsa_check(plant_motor_tsa_t *p, char *err, size_t err_len);
/* One plant step of (2.35); load_N is the string load Fz held over the step (NaN: the plant's own
 * Fz = preload + a C(theta)). Honours stall, speed override and the hard stop. */
void plant_motor_tsa_step_load(plant_motor_tsa_t *p, double volts, int bridge_mode, double dt_s, double load_N);

/* Decimation of a rate-independent plant's input (the shaft turns): evaluate the plant only when
 * the input moved by `threshold` since the last evaluation, when the shaft stopped, or at a
 * reversal, where the extremum itself (the previous step's input) is evaluated first, so that
 * the memory of a hysteretic plant holds every turning point exactly. */
typedef struct {
    double evaluated, previous;
    int direction; /* sign of the last motion, 0 before any */
} plant_decimator_t;

void plant_decimator_reset(plant_decimator_t *d, double input);
/* Returns how many inputs to evaluate now (0..2) in out[]: a reversal extremum, then `input`. */
int plant_decimator_feed(plant_decimator_t *d, double input, double threshold, double out[2]);

/* Seeded Gaussian noise source of the sensor models (xorshift64* + Box-Muller). */
double plant_noise_normal(uint64_t *state);

/* ---- Hysteretic finger: the TSA soft finger of ch. 3 (fingertip angle from motor turns). ----
 * The shaft moves by the motor + TSA dynamics above; the fingertip angle is the output of the
 * shared expanded Preisach operator (case 1) fed with the shaft turns, with its own smooth
 * ground-truth density; read by the rig's angle sensor on an ADC pin (tsa/rig.h). */
typedef struct {
    double levels, expanded_columns;      /* L, m of the ground-truth plane */
    double i_min_turns, i_max_turns;      /* physical input range (turns outside are clamped) */
    double loop_range_deg;                /* output range of the repeatable loops (i_min <-> i_max) */
    double lonely_stroke_deg;             /* extra output of the first rise (rho region) */
    double rest_angle_deg;                /* angle of the untouched finger at i_min */
    double loop_width_turns;              /* spread of the mu density off the diagonal */
    double stiffening;                    /* mu density grows by this factor from i_min to i_max */
    double lonely_center_turns, lonely_width_turns; /* rho density along alpha */
    double sensor_V_at_zero, sensor_V_per_deg, sensor_max_deg;
    double noise_deg, noise_seed, adc_pin, update_turns;
} finger_params_t;

typedef struct {
    plant_motor_tsa_t motor;
    finger_params_t fp, built;            /* built: the parameters the table was made from */
    tsa_preisach_params_t pp;
    tsa_preisach_table_t table;
    tsa_preisach_state_t state;
    double angle_deg;
    uint64_t noise_state;
    plant_decimator_t decimator;
} plant_finger_t;

extern const plant_ops_t plant_finger_ops;
void plant_finger_init(plant_finger_t *p);
/* Takes over the shaft state of another plant (the finger starts untouched at that angle). */
void plant_finger_take_shaft(plant_finger_t *p, double theta_rad, double omega_rad_s);

/* ---- TCS channel: the ground-truth coiling process of plants/tcs_plant.c on a motor. ----
 * The shaft moves by the motor + TSA dynamics with the load weight as the string tension; the
 * string's length follows tcs_plant_step(shaft turns); read by the rig's SPS-L225-HALS-like
 * position sensor on an ADS1115 input (tsa/rig.h). */
typedef struct {
    double load_g, seed, n_coils, mean_span_turns, span_spread, mean_depth_mm, depth_spread;
    double later_lag_fraction, lag_spread;
    double sensor_zero_mm;                /* sensor position of the untwisted string */
    double sensor_V_at_zero, sensor_V_per_mm, sensor_range_mm, sensor_resolution_mm;
    double noise_mm, noise_seed, ads_input, update_turns;
    /* per string, drawn from the seed when the string is made (settable to override) */
    double min_taut_load_g, break_margin_turns;
    double break_drop_mm;
    double broken;                        /* read-only: 1 once the string broke */
    /* the string: diameter (geometry scales with it, see plant_tcs.c) and one string's axial
     * stiffness EA (N per unit strain, the dissertation's "normalised to 1 m"; two strings) */
    double string_diameter_mm, string_stiffness_N;
    /* read-only ground truth of the built string at the present load */
    double coil_onset_turns, full_coiling_turns, break_turns, coils_available;
    /* creep (ch. 5.3.3, Fig. 5.6(d)): the string shortens by creep_max_mm (1 - exp(-travel /
     * creep_turns)) with the turns travelled; per string, drawn from the seed (settable) */
    double creep_max_mm, creep_turns;
    double creep_mm, travel_turns;        /* read-only: the creep and the travel now */
    /* wear-out: damage D grows by |d theta| (theta / full coiling)^wear_exponent / wear_turns (the
     * coiled string wears, the straight one hardly); the break margin shrinks to margin (1 - D) and
     * at D = 1 the string breaks. wear_turns per string, drawn from the seed (settable; 0: no wear) */
    double wear_turns, wear_exponent;
    double wear;                          /* read-only: the damage D now, 0..1 */
    /* 1: the motor's load is the weight's whole quasi-static demand m g |dC/dtheta| (virtual work,
     * coiling included) instead of the twisting part h(theta) m g alone; 0 (default): twisting only */
    double coil_torque;
} tcs_channel_params_t;

typedef struct {
    plant_motor_tsa_t motor;
    tcs_channel_params_t tp, built;
    tcs_plant_params_t geometry;
    tcs_plant_t tcs;
    double eval_turns;                    /* turns of the last coiling-process evaluation */
    double contraction_m, coils;
    double slope_m_per_rad;               /* dC/dtheta over the last evaluation step (coil_torque) */
    double travel_turns, creep_m;         /* turns travelled by this string, its creep now */
    double wear;                          /* its damage (tcs_channel_params_t.wear) */
    uint64_t noise_state;
    uint64_t evaluations;
    plant_decimator_t decimator;
} plant_tcs_t;

extern const plant_ops_t plant_tcs_ops;
void plant_tcs_init(plant_tcs_t *p);
void plant_tcs_take_shaft(plant_tcs_t *p, double theta_rad, double omega_rad_s);
/* A new load on the same string (its coils kept, scaled to the load's depths), as a load-only
 * parameter change does; 0, or -1 when the load is out of range (the plant unchanged). */
int plant_tcs_set_load(plant_tcs_t *p, double load_g);

/* ---- SCP actuator on a heater channel (plant_scp.c): Joule heating, first-order cooling, strain
 * with a Duhem hysteresis in temperature and a lonely stroke after a load switch, resistance
 * with temperature and strain; strain on the ADS1115 (SPS-L225-HALS), sense resistor on an ADC pin. */
typedef struct {
    double load_g, trained_load_g, sense_ohm, sense_gain, sense_adc_pin;
    double R0_ohm, tcr_per_K, gauge, ambient_C, thermal_resistance_K_per_W, thermal_tau_s;
    double reference_rise_K, theta_lo, theta_hi, duhem_k, duhem_c, thermal_stroke_pct;
    double compliance_pct_per_g, lonely_pct_per_g, lonely_lo, lonely_hi, rest_length_mm;
    double sensor_zero_mm, sensor_V_at_zero, sensor_V_per_mm, sensor_range_mm;
    double noise_mm, noise_seed, ads_input;
} scp_params_t;

typedef struct {
    scp_params_t sp, built;
    const double *supply_V;               /* the board's supply: the PWM's high level */
    double temp_C, h, theta_max, duty;
    uint64_t noise_state;
} plant_scp_t;

extern const plant_ops_t plant_scp_ops;
/* supply_V: the board's supply (read at every step). */
void plant_scp_init(plant_scp_t *p, const double *supply_V);
/* The sense resistor's amplified mean voltage now (for the ADC pin sense_adc_pin). */
double plant_scp_sense_volts(const plant_scp_t *p);

#endif
