/* Heat-driven supercoiled polymer (SCP) actuator on a heater channel (driver_kind heater: the
 * channel's IN1 switches a MOSFET, the bridge's mean voltage is duty x supply).
 *
 * Electro-thermal: the heater dissipates P = duty Vs^2 R / (R + Rs)^2 (PWM at the board's supply Vs through
 * the actuator R and the sense resistor Rs in series); first-order cooling to ambient,
 * C dT/dt = P - (T - T_amb) / R_th, time constant tau = R_th C.
 * Thermo-mechanical (Case 2 of ch. 3: strain falls as the voltage rises, the lonely stroke above
 * the repeatable loops), on theta = (T - T_amb) / reference_rise_K:
 *  - an anhysteretic contraction curve f(theta) (a smoothstep between theta_lo and theta_hi);
 *  - hysteresis by a Duhem (Coleman-Hodgdon) operator, not a Preisach operator:
 *      dh = duhem_k |dtheta| (f(theta) - h) + duhem_c f'(theta) dtheta,
 *    so h lags f on heating and on cooling, with minor loops that neither close exactly nor are
 *    congruent (the Preisach model identified from it can only approximate it);
 *  - the lonely stroke: after the load is switched down from trained_load_g, residual stress
 *    holds lonely_pct_per_g x (trained - load) % of extra strain, released for good by the
 *    hottest temperature reached since (a smoothstep of theta_max between lonely_lo and lonely_hi);
 *  - strain % = compliance x load + residual - thermal_stroke x h (elongation over rest_length_mm).
 * Resistance: R = R0 (1 + tcr (T - T_amb)) (1 + gauge strain): heating and stretching both change it.
 * Sensors: the free end on the rig's SPS-L225-HALS (ADS1115 input, position = sensor_zero_mm +
 * elongation), and the sense resistor's voltage, amplified by sense_gain and RC-filtered to its
 * mean over the PWM period, on an ATmega ADC pin (firmware/include/heater.h, docs/wiring.md). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant.h"
#include "tsa/rig.h"

#define GRAVITY 9.80665

static double smoothstep(double x, double lo, double hi) {
    if (!(hi > lo)) return x >= hi ? 1.0 : 0.0;
    double u = (x - lo) / (hi - lo);
    if (u <= 0) return 0.0;
    if (u >= 1) return 1.0;
    return u * u * (3.0 - 2.0 * u);
}

static double smoothstep_slope(double x, double lo, double hi) {
    if (!(hi > lo)) return 0.0;
    double u = (x - lo) / (hi - lo);
    if (u <= 0 || u >= 1) return 0.0;
    return 6.0 * u * (1.0 - u) / (hi - lo);
}

static void scp_defaults(scp_params_t *s) {
    s->load_g = 200.0;
    s->trained_load_g = 400.0;
    s->sense_ohm = TSA_RIG_SCP_SENSE_OHM;
    s->sense_gain = TSA_RIG_SCP_SENSE_GAIN;
    s->sense_adc_pin = 0.0;
    s->R0_ohm = 24.0;
    s->tcr_per_K = 5e-4;
    s->gauge = 1.0;
    s->ambient_C = 25.0;
    s->thermal_resistance_K_per_W = 22.0;
    s->thermal_tau_s = 1.5;
    s->reference_rise_K = 120.0;
    s->theta_lo = 0.05;
    s->theta_hi = 1.05;
    s->duhem_k = 5.0;
    s->duhem_c = 0.35;
    s->thermal_stroke_pct = 8.0;
    s->compliance_pct_per_g = 0.05;
    s->lonely_pct_per_g = 0.01;
    s->lonely_lo = 0.15;
    s->lonely_hi = 0.85;
    s->rest_length_mm = 150.0;
    s->sensor_zero_mm = 30.0;
    s->sensor_V_at_zero = TSA_RIG_SPS_V_AT_0MM;
    s->sensor_V_per_mm = ((double)TSA_RIG_SPS_V_AT_RANGE - TSA_RIG_SPS_V_AT_0MM) / TSA_RIG_SPS_RANGE_MM;
    s->sensor_range_mm = TSA_RIG_SPS_RANGE_MM;
    s->noise_mm = 0.0;
    s->noise_seed = 1.0;
    s->ads_input = TSA_RIG_TCS_ADS_INPUT;
}

static double scp_theta(const plant_scp_t *p) { return (p->temp_C - p->sp.ambient_C) / p->sp.reference_rise_K; }

static double scp_lonely_pct(const plant_scp_t *p) {
    const scp_params_t *s = &p->sp;
    double excess = s->trained_load_g > s->load_g ? s->trained_load_g - s->load_g : 0.0;
    return s->lonely_pct_per_g * excess * (1.0 - smoothstep(p->theta_max, s->lonely_lo, s->lonely_hi));
}

static double scp_strain_pct(const plant_scp_t *p) {
    const scp_params_t *s = &p->sp;
    return s->compliance_pct_per_g * s->load_g + scp_lonely_pct(p) - s->thermal_stroke_pct * p->h;
}

static double scp_resistance(const plant_scp_t *p, double strain_pct) {
    const scp_params_t *s = &p->sp;
    return s->R0_ohm * (1.0 + s->tcr_per_K * (p->temp_C - s->ambient_C)) * (1.0 + s->gauge * strain_pct * 0.01);
}

static double scp_position_mm(const plant_scp_t *p) {
    return p->sp.sensor_zero_mm + p->sp.rest_length_mm * scp_strain_pct(p) * 0.01;
}

static void scp_reset_state(plant_scp_t *p) {
    p->temp_C = p->sp.ambient_C;
    p->h = 0.0;
    p->theta_max = 0.0;
    p->duty = 0.0;
    p->noise_state = (uint64_t)p->sp.noise_seed * 0x9E3779B97F4A7C15ull + 1u;
}

void plant_scp_init(plant_scp_t *p, const double *supply_V) {
    memset(p, 0, sizeof *p);
    p->supply_V = supply_V;
    scp_defaults(&p->sp);
    p->built = p->sp;
    scp_reset_state(p);
}

static int scp_params(void *self, plant_param_t *out, int max) {
    plant_scp_t *p = self;
    scp_params_t *s = &p->sp;
    const plant_param_t table[] = {
        {"load_g", &s->load_g, 0, 5000, "hanging load; switching it below trained_load_g arms the lonely stroke anew"},
        {"trained_load_g", &s->trained_load_g, 0, 5000, "load the actuator was trained under (ch. 3.5.2: 400 g)"},
        {"sense_ohm", &s->sense_ohm, 0.01, 100, "sense resistor in series with the actuator"},
        {"sense_gain", &s->sense_gain, 0.1, 1000, "amplifier gain of the sense voltage"},
        {"sense_adc_pin", &s->sense_adc_pin, 0, 15, "ATmega ADC pin of the sense voltage"},
        {"R0_ohm", &s->R0_ohm, 0.1, 1000, "actuator resistance at ambient and zero strain"},
        {"tcr_per_K", &s->tcr_per_K, -0.01, 0.01, "temperature coefficient of the resistance"},
        {"gauge", &s->gauge, -50, 50, "relative resistance change per unit strain"},
        {"ambient_C", &s->ambient_C, -20, 60, "ambient temperature"},
        {"thermal_resistance_K_per_W", &s->thermal_resistance_K_per_W, 0.1, 1000, "steady temperature rise per watt"},
        {"thermal_tau_s", &s->thermal_tau_s, 1e-3, 1000, "cooling time constant"},
        {"reference_rise_K", &s->reference_rise_K, 1, 1000, "temperature rise that theta = 1 stands for"},
        {"theta_lo", &s->theta_lo, -1, 10, "anhysteretic contraction starts here (theta)"},
        {"theta_hi", &s->theta_hi, -1, 10, "anhysteretic contraction complete here (theta)"},
        {"duhem_k", &s->duhem_k, 0, 1000, "Duhem rate of approach to the anhysteretic curve (per unit theta)"},
        {"duhem_c", &s->duhem_c, 0, 1, "Duhem share of the anhysteretic slope followed at once"},
        {"thermal_stroke_pct", &s->thermal_stroke_pct, 0, 100, "strain lost at full contraction (h = 1)"},
        {"compliance_pct_per_g", &s->compliance_pct_per_g, 0, 1, "elastic strain per gram of load"},
        {"lonely_pct_per_g", &s->lonely_pct_per_g, 0, 1, "residual strain per gram of the load switched off"},
        {"lonely_lo", &s->lonely_lo, -1, 10, "hottest theta reached: the release starts here"},
        {"lonely_hi", &s->lonely_hi, -1, 10, "hottest theta reached: the release is complete here"},
        {"rest_length_mm", &s->rest_length_mm, 1, 1000, "length at zero strain"},
        {"sensor_zero_mm", &s->sensor_zero_mm, 0, TSA_RIG_SPS_RANGE_MM, "sensor position at zero strain"},
        {"sensor_V_at_zero", &s->sensor_V_at_zero, 0, 5, "position sensor output at 0 mm"},
        {"sensor_V_per_mm", &s->sensor_V_per_mm, 0, 1, "position sensor gain"},
        {"sensor_range_mm", &s->sensor_range_mm, 1, 1000, "position sensor range (clamped outside)"},
        {"noise_mm", &s->noise_mm, 0, 10, "Gaussian position noise (standard deviation)"},
        {"noise_seed", &s->noise_seed, 0, 4294967295.0, "seed of the sensor noise"},
        {"ads_input", &s->ads_input, 0, 3, "ADS1115 input of the position sensor (0 = AIN0)"},
        {"temp_C", &p->temp_C, -50, 1000, "state: actuator temperature"},
        {"h", &p->h, -1, 2, "state: Duhem hysteresis variable"},
        {"theta_max", &p->theta_max, -1, 100, "state: hottest theta since the last load switch"},
    };
    int n = 0;
    for (size_t i = 0; i < sizeof table / sizeof table[0] && n < max; i++) out[n++] = table[i];
    return n;
}

static int scp_validate(void *self, char *err, size_t err_len) {
    plant_scp_t *p = self;
    scp_params_t *s = &p->sp;
    if (!(s->theta_hi > s->theta_lo) || !(s->lonely_hi > s->lonely_lo)) {
        snprintf(err, err_len, "scp: need theta_lo < theta_hi and lonely_lo < lonely_hi");
        return -1;
    }
    if (s->load_g < p->built.load_g) p->theta_max = 0.0; /* a lighter load: residual stress again */
    if (s->noise_seed != p->built.noise_seed) p->noise_state = (uint64_t)s->noise_seed * 0x9E3779B97F4A7C15ull + 1u;
    p->built = *s;
    return 0;
}

static double scp_supply(const plant_scp_t *p) { return p->supply_V ? *p->supply_V : 12.0; }

static void scp_step(void *self, double volts, int bridge_mode, double dt_s) {
    plant_scp_t *p = self;
    const scp_params_t *s = &p->sp;
    double supply = scp_supply(p);
    double duty = bridge_mode == BRIDGE_DRIVE && volts > 0 && supply > 0 ? volts / supply : 0.0;
    if (duty > 1) duty = 1;
    p->duty = duty;
    double strain = scp_strain_pct(p);
    double r = scp_resistance(p, strain);
    double i_on = supply / (r + s->sense_ohm);
    double power = duty * i_on * i_on * r;
    double theta0 = scp_theta(p);
    /* exact step of the linear cooling with the power held over the step */
    double t_inf = s->ambient_C + power * s->thermal_resistance_K_per_W;
    p->temp_C = t_inf + (p->temp_C - t_inf) * exp(-dt_s / s->thermal_tau_s);
    double theta1 = scp_theta(p), dtheta = theta1 - theta0;
    double mid = 0.5 * (theta0 + theta1);
    double f = smoothstep(mid, s->theta_lo, s->theta_hi);
    double g = s->duhem_c * smoothstep_slope(mid, s->theta_lo, s->theta_hi);
    p->h += s->duhem_k * fabs(dtheta) * (f - p->h) + g * dtheta;
    if (theta1 > p->theta_max) p->theta_max = theta1;
}

static double scp_shaft(const void *self) {
    (void)self;
    return 0.0; /* no shaft: the encoder stays still */
}

static void scp_truth(const void *self, double out[PLANT_TRUTH_COUNT]) {
    const plant_scp_t *p = self;
    for (int j = 0; j < PLANT_TRUTH_COUNT; j++) out[j] = NAN;
    double strain = scp_strain_pct(p), pos = scp_position_mm(p);
    out[PLANT_TRUTH_TURNS] = 0.0;
    out[PLANT_TRUTH_OMEGA_RAD_S] = 0.0;
    out[PLANT_TRUTH_FORCE_N] = p->sp.load_g * 1e-3 * GRAVITY;
    out[PLANT_TRUTH_LENGTH_MM] = p->sp.rest_length_mm * (1.0 + strain * 0.01);
    out[PLANT_TRUTH_SENSOR_V] = p->sp.sensor_V_at_zero + p->sp.sensor_V_per_mm * pos;
    out[PLANT_TRUTH_TEMP_C] = p->temp_C;
    out[PLANT_TRUTH_STRAIN_PCT] = strain;
    out[PLANT_TRUTH_RESISTANCE_OHM] = scp_resistance(p, strain);
}

static void scp_noop_int(void *self, int v) { (void)self; (void)v; }
static void scp_noop_double(void *self, double v) { (void)self; (void)v; }

static double scp_sensor_volts(void *self) {
    plant_scp_t *p = self;
    double pos = scp_position_mm(p);
    if (p->sp.noise_mm > 0) pos += p->sp.noise_mm * plant_noise_normal(&p->noise_state);
    if (pos < 0) pos = 0;
    if (pos > p->sp.sensor_range_mm) pos = p->sp.sensor_range_mm;
    return p->sp.sensor_V_at_zero + p->sp.sensor_V_per_mm * pos;
}

static int scp_sensor_input(const void *self) {
    return PLANT_SENSOR_ADS + (int)((const plant_scp_t *)self)->sp.ads_input;
}

double plant_scp_sense_volts(const plant_scp_t *p) {
    const scp_params_t *s = &p->sp;
    double r = scp_resistance(p, scp_strain_pct(p));
    return s->sense_gain * p->duty * scp_supply(p) * s->sense_ohm / (r + s->sense_ohm);
}

const plant_ops_t plant_scp_ops = {
    .kind = "scp",
    .params = scp_params,
    .validate = scp_validate,
    .step = scp_step,
    .shaft_angle_rad = scp_shaft,
    .truth = scp_truth,
    .set_stall = scp_noop_int,
    .set_speed_override = scp_noop_double,
    .set_angle = scp_noop_double,
    .sensor_volts = scp_sensor_volts,
    .sensor_input = scp_sensor_input,
    .sync = NULL,
};
