/* The robotic bicep plant (plant_bicep.h). */
#include "plant_bicep.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "tsa/rig.h"

#define GRAVITY 9.80665
#define DEG (M_PI / 180.0)
#define FRICTION_OMEGA_RAD_S 0.01 /* Coulomb friction smoothed as tanh(omega / this) */

double plant_bicep_length_m(const bicep_params_t *b, double phi) {
    return (b->cam_L0_mm - b->cam_L1_mm_per_rad * phi + b->cam_L2_mm_per_rad2 * phi * phi) * 1e-3;
}

double plant_bicep_moment_arm_m(const bicep_params_t *b, double phi) {
    return (b->cam_L1_mm_per_rad - 2.0 * b->cam_L2_mm_per_rad2 * phi) * 1e-3;
}

static double gravity_torque(const bicep_params_t *b, double phi) {
    double arm_kgm = b->payload_g * 1e-3 * b->forearm_length_m + b->forearm_mass_g * 1e-3 * 0.5 * b->forearm_length_m;
    return arm_kgm * GRAVITY * sin(phi);
}

static double inertia(const bicep_params_t *b) {
    double l = b->forearm_length_m;
    return b->payload_g * 1e-3 * l * l + b->forearm_mass_g * 1e-3 * l * l / 3.0;
}

static void bicep_defaults(bicep_params_t *b) {
    memset(b, 0, sizeof *b);
    b->payload_g = 700.0;            /* ch. 5.4: the free end loaded with 700 g */
    b->forearm_mass_g = 150.0;       /* two metal rods: chosen */
    b->forearm_length_m = 0.30;      /* chosen */
    b->joint_damping_Nms = 1.0;
    b->joint_friction_Nm = 0.03;
    b->connection_stiffness_N_per_m = 2e4;
    b->cam_L0_mm = TSA_RIG_BICEP_CAM_L0_MM;
    b->cam_L1_mm_per_rad = TSA_RIG_BICEP_CAM_L1_MM_PER_RAD;
    b->cam_L2_mm_per_rad2 = TSA_RIG_BICEP_CAM_L2_MM_PER_RAD2;
    b->rest_angle_deg = 13.1;
    b->stop_min_deg = 0.0;
    b->stop_max_deg = 170.0;
    b->pot_V_at_0deg = TSA_RIG_BICEP_POT_V_AT_0DEG; /* the joint potentiometer (tsa/rig.h) */
    b->pot_V_per_deg = (TSA_RIG_BICEP_POT_V_AT_180DEG - TSA_RIG_BICEP_POT_V_AT_0DEG) / 180.0;
    b->pot_noise_deg = 0.0;
    b->pot_noise_seed = 1.0;
    b->pot_adc_pin = 0.0;
    b->coil_load_g = 2900.0;         /* ch. 5.3.3: the 1.3 mm string's characterisation load */
}

static double tension_at(const plant_bicep_t *p, double phi) {
    double free_m = p->rest_length_m - p->tcs.contraction_m;
    double stretch = plant_bicep_length_m(&p->bp, phi) - free_m;
    return stretch > 0 ? p->bp.connection_stiffness_N_per_m * stretch : 0.0;
}

/* The rest pose: the untwisted actuator holds the arm at rest_angle_deg (its free length is the
 * geometric length there less the stretch that carries the arm). */
static void settle_at_rest(plant_bicep_t *p) {
    double phi = p->bp.rest_angle_deg * DEG;
    double t0 = gravity_torque(&p->bp, phi) / plant_bicep_moment_arm_m(&p->bp, phi);
    p->rest_length_m = plant_bicep_length_m(&p->bp, phi) - t0 / p->bp.connection_stiffness_N_per_m +
                       p->tcs.contraction_m;
    p->phi_rad = phi;
    p->omega_rad_s = 0.0;
    p->tcs.motor.preload_N = t0;
}

static void publish(plant_bicep_t *p) {
    p->bp.angle_deg = p->phi_rad / DEG;
    p->bp.tension_N = tension_at(p, p->phi_rad);
    p->bp.actuator_length_mm = plant_bicep_length_m(&p->bp, p->phi_rad) * 1e3;
}

/* The coiling process at the reference load (the TCS plant's own load model, kept constant). */
static void set_coil_load(plant_bicep_t *p) {
    if (p->tcs.tp.load_g != p->bp.coil_load_g) (void)plant_tcs_set_load(&p->tcs, p->bp.coil_load_g);
}

void plant_bicep_init(plant_bicep_t *p) {
    memset(p, 0, sizeof *p);
    plant_tcs_init(&p->tcs);
    bicep_defaults(&p->bp);
    set_coil_load(p);
    p->noise_state = (uint64_t)p->bp.pot_noise_seed * 0x9E3779B97F4A7C15ull + 17u;
    settle_at_rest(p);
    publish(p);
}

void plant_bicep_take_shaft(plant_bicep_t *p, double theta_rad, double omega_rad_s) {
    plant_tcs_take_shaft(&p->tcs, theta_rad, omega_rad_s);
    set_coil_load(p);
    settle_at_rest(p);
    publish(p);
}

static int bicep_params(void *self, plant_param_t *out, int max) {
    plant_bicep_t *p = self;
    bicep_params_t *b = &p->bp;
    int n = plant_tcs_ops.params(&p->tcs, out, max);
    const plant_param_t table[] = {
        {"payload_g", &b->payload_g, 0, 5000, "bicep: mass at the forearm's free end (ch. 5.4: 700 g)"},
        {"forearm_mass_g", &b->forearm_mass_g, 0, 5000, "bicep: the forearm's own mass, at its middle"},
        {"forearm_length_m", &b->forearm_length_m, 0.05, 1.0, "bicep: joint to the payload"},
        {"joint_damping_Nms", &b->joint_damping_Nms, 0, 100, "bicep: viscous damping of the elbow"},
        {"joint_friction_Nm", &b->joint_friction_Nm, 0, 100, "bicep: Coulomb friction of the elbow"},
        {"connection_stiffness_N_per_m", &b->connection_stiffness_N_per_m, 100, 1e7,
         "bicep: stiffness between the actuator and the forearm (strings, mounts)"},
        {"cam_L0_mm", &b->cam_L0_mm, 1, 2000, "bicep: L(phi) = L0 - L1 phi + L2 phi^2, actuator length hanging"},
        {"cam_L1_mm_per_rad", &b->cam_L1_mm_per_rad, 0, 1000, "bicep: moment arm hanging (mm)"},
        {"cam_L2_mm_per_rad2", &b->cam_L2_mm_per_rad2, -1000, 1000, "bicep: half the moment arm's fall per rad"},
        {"rest_angle_deg", &b->rest_angle_deg, 0, 90, "bicep: angle the untwisted actuator holds (ch. 5.4: 13.1)"},
        {"stop_min_deg", &b->stop_min_deg, -10, 90, "bicep: lower joint stop"},
        {"stop_max_deg", &b->stop_max_deg, 90, 180, "bicep: upper joint stop"},
        {"pot_V_at_0deg", &b->pot_V_at_0deg, 0, 5, "bicep: joint potentiometer output at 0 deg"},
        {"pot_V_per_deg", &b->pot_V_per_deg, -1, 1, "bicep: joint potentiometer gain"},
        {"pot_noise_deg", &b->pot_noise_deg, 0, 10, "bicep: Gaussian noise of the potentiometer (standard deviation)"},
        {"pot_noise_seed", &b->pot_noise_seed, 0, 4294967295.0, "bicep: seed of the potentiometer noise"},
        {"pot_adc_pin", &b->pot_adc_pin, 0, 15, "bicep: ATmega ADC pin of the potentiometer"},
        {"coil_load_g", &b->coil_load_g, 50, 5000,
         "bicep: the load the coiling process is computed at (constant; the tension reaches the motor and the arm)"},
        {"angle_deg", &b->angle_deg, -1e3, 1e3, "read-only: the true bending angle from hanging"},
        {"tension_N", &b->tension_N, 0, 1e6, "read-only: the string's tension"},
        {"actuator_length_mm", &b->actuator_length_mm, 0, 1e4, "read-only: the actuator's length L(phi)"},
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0] && n < max; i++) out[n++] = table[i];
    return n;
}

static int bicep_validate(void *self, char *err, size_t err_len) {
    plant_bicep_t *p = self;
    bicep_params_t *b = &p->bp;
    b->pot_adc_pin = floor(b->pot_adc_pin);
    double rest = b->rest_angle_deg;
    /* the read-only values */
    double keep_angle = p->phi_rad / DEG;
    b->angle_deg = keep_angle;
    p->tcs.tp.load_g = p->tcs.built.load_g; /* the coiling load is coil_load_g */
    if (plant_tcs_ops.validate(&p->tcs, err, err_len)) return -1;
    set_coil_load(p);
    for (double phi = 0.0; phi <= b->stop_max_deg * DEG; phi += 0.01) {
        if (plant_bicep_moment_arm_m(b, phi) <= 0) {
            snprintf(err, err_len, "bicep: the cam's moment arm L1 - 2 L2 phi must stay above 0 up to stop_max_deg");
            return -1;
        }
    }
    (void)rest;
    publish(p);
    return 0;
}

static void bicep_step(void *self, double volts, int bridge_mode, double dt_s) {
    plant_bicep_t *p = self;
    double t = tension_at(p, p->phi_rad);
    p->tcs.motor.preload_N = p->tcs.tcs.broken ? 0.0 : t; /* the string's tension loads the motor */
    plant_tcs_ops.step(&p->tcs, volts, bridge_mode, dt_s);
    const bicep_params_t *b = &p->bp;
    t = tension_at(p, p->phi_rad);
    double tau = t * plant_bicep_moment_arm_m(b, p->phi_rad) - gravity_torque(b, p->phi_rad) -
                 b->joint_damping_Nms * p->omega_rad_s - b->joint_friction_Nm * tanh(p->omega_rad_s / FRICTION_OMEGA_RAD_S);
    p->omega_rad_s += tau / inertia(b) * dt_s;
    p->phi_rad += p->omega_rad_s * dt_s;
    if (p->phi_rad < b->stop_min_deg * DEG) {
        p->phi_rad = b->stop_min_deg * DEG;
        if (p->omega_rad_s < 0) p->omega_rad_s = 0;
    } else if (p->phi_rad > b->stop_max_deg * DEG) {
        p->phi_rad = b->stop_max_deg * DEG;
        if (p->omega_rad_s > 0) p->omega_rad_s = 0;
    }
    publish(p);
}

static double bicep_angle(const void *self) { return ((const plant_bicep_t *)self)->tcs.motor.theta_rad; }

static double pot_volts(const bicep_params_t *b, double angle_deg) { return b->pot_V_at_0deg + b->pot_V_per_deg * angle_deg; }

static void bicep_truth(const void *self, double out[PLANT_TRUTH_COUNT]) {
    const plant_bicep_t *p = self;
    plant_tcs_ops.truth(&p->tcs, out);
    out[PLANT_TRUTH_FORCE_N] = tension_at(p, p->phi_rad);
    out[PLANT_TRUTH_ANGLE_DEG] = p->phi_rad / DEG;
    out[PLANT_TRUTH_LENGTH_MM] = plant_bicep_length_m(&p->bp, p->phi_rad) * 1e3;
    out[PLANT_TRUTH_SENSOR_V] = pot_volts(&p->bp, p->phi_rad / DEG);
}

static double bicep_sensor_volts(void *self) {
    plant_bicep_t *p = self;
    double deg = p->phi_rad / DEG;
    if (p->bp.pot_noise_deg > 0) deg += p->bp.pot_noise_deg * plant_noise_normal(&p->noise_state);
    return pot_volts(&p->bp, deg);
}

static int bicep_sensor_input(const void *self) { return (int)((const plant_bicep_t *)self)->bp.pot_adc_pin; }

static void bicep_set_stall(void *self, int on) { plant_tcs_ops.set_stall(&((plant_bicep_t *)self)->tcs, on); }
static void bicep_set_speed(void *self, double w) { plant_tcs_ops.set_speed_override(&((plant_bicep_t *)self)->tcs, w); }
static void bicep_set_angle(void *self, double theta) { plant_tcs_ops.set_angle(&((plant_bicep_t *)self)->tcs, theta); }
static void bicep_sync(void *self) { plant_tcs_ops.sync(&((plant_bicep_t *)self)->tcs); }
static const plant_motor_tsa_t *bicep_motor(const void *self) { return &((const plant_bicep_t *)self)->tcs.motor; }

const plant_ops_t plant_bicep_ops = {
    .kind = "bicep",
    .params = bicep_params,
    .validate = bicep_validate,
    .step = bicep_step,
    .shaft_angle_rad = bicep_angle,
    .truth = bicep_truth,
    .set_stall = bicep_set_stall,
    .set_speed_override = bicep_set_speed,
    .set_angle = bicep_set_angle,
    .sensor_volts = bicep_sensor_volts,
    .sensor_input = bicep_sensor_input,
    .sync = bicep_sync,
    .motor = bicep_motor,
};
