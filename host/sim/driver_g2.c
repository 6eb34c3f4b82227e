#include "driver_g2.h"

#include <math.h>
#include <string.h>

void driver_g2_init(driver_g2_t *g, int channel) {
    memset(g, 0, sizeof *g);
    g->driver = DRIVER_DRV8871;
    /* a 20D-class 12 V gearmotor at the output: 0.765 N m stall (plant_motor_tsa.c) at 1.6 A */
    g->kt_Nm_per_A = 0.765 / 1.6;
    g->cs_V_per_A = 0.020;
    g->cs_offset_V = 0.050;
    g->cs_noise_V = 0.003;
    g->cs_tau_s = 1e-3;
    g->line_V = g->cs_offset_V;
    g->noise_state = (uint64_t)(channel + 1) * 0x9E3779B97F4A7C15ull + 29u;
}

int driver_g2_param_table(driver_g2_t *g, plant_param_t *out, int max) {
    const plant_param_t table[] = {
        {"driver", &g->driver, 0, 1, "motor driver on the pins: 0 = DRV8871 (IN1/IN2), 1 = Pololu G2 (PWM/DIR, CS on ADC4+c)"},
        {"kt_Nm_per_A", &g->kt_Nm_per_A, 1e-4, 100, "G2: motor torque constant at the output shaft (current = torque / Kt)"},
        {"cs_V_per_A", &g->cs_V_per_A, 1e-4, 1, "G2: current-sense gain (24v13: about 0.020 V/A)"},
        {"cs_offset_V", &g->cs_offset_V, 0, 1, "G2: current-sense output at zero current (about 0.050 V)"},
        {"cs_noise_V", &g->cs_noise_V, 0, 1, "G2: Gaussian noise on the CS line at each ADC sample (standard deviation)"},
        {"cs_tau_s", &g->cs_tau_s, 1e-6, 1, "G2: time constant of the RC filter on the CS line"},
        {"flt", &g->flt, 0, 1, "G2: 1 asserts a driver fault: FLT (PC(4+c)) low, the outputs off (coast) until 0"},
    };
    int n = (int)(sizeof table / sizeof table[0]);
    if (n > max) n = max;
    memcpy(out, table, (size_t)n * sizeof table[0]);
    return n;
}

void driver_g2_bridge(driver_g2_t *g, double duty_pwm, double duty_dir, int awake, double supply_V, double *volts, int *mode) {
    g->awake = awake;
    g->dir = duty_dir >= 0.5 ? -1.0 : 1.0;
    if (!awake || g->flt != 0.0) {
        g->pwm_duty = 0.0;  /* outputs high impedance: nothing driven, nothing sensed */
        *volts = 0.0;
        *mode = BRIDGE_COAST;
        return;
    }
    g->pwm_duty = duty_pwm;
    *volts = g->dir * duty_pwm * supply_V;
    *mode = duty_pwm > 0.0 ? BRIDGE_DRIVE : BRIDGE_BRAKE;
}

int driver_g2_flt_level(const driver_g2_t *g) { return g->driver == DRIVER_G2 && g->flt != 0.0 ? 0 : 1; }

void driver_g2_step(driver_g2_t *g, double current_A, double dt_s) {
    g->current_A = current_A;
    double sensed = isnan(current_A) ? 0.0 : fmax(0.0, current_A * g->dir);
    double target = g->awake ? g->cs_offset_V + g->cs_V_per_A * sensed * g->pwm_duty : 0.0;
    g->line_V += (target - g->line_V) * -expm1(-dt_s / g->cs_tau_s);
}

double driver_g2_cs_volts(driver_g2_t *g, uint64_t cycle, uint64_t pwm_period_cycles, double cycles_per_s) {
    double d = g->pwm_duty, v = g->line_V;
    double sensed = isnan(g->current_A) ? 0.0 : fmax(0.0, g->current_A * g->dir);
    if (d > 0.0 && d < 1.0 && pwm_period_cycles > 0) {
        double period_s = (double)pwm_period_cycles / cycles_per_s;
        double pp = g->cs_V_per_A * sensed * d * (1.0 - d) * period_s / g->cs_tau_s;
        double phase = (double)(cycle % pwm_period_cycles) / (double)pwm_period_cycles;
        v += phase < d ? -0.5 * pp + pp * phase / d : 0.5 * pp - pp * (phase - d) / (1.0 - d);
    }
    if (g->cs_noise_V > 0) v += g->cs_noise_V * plant_noise_normal(&g->noise_state);
    return v;
}

double driver_motor_current_A(const plant_motor_tsa_t *m, double volts, int bridge_mode, double kt_Nm_per_A) {
    if (bridge_mode == BRIDGE_COAST) return 0.0;
    return (m->torque_per_volt_NmV * volts - m->damping_Nms * m->omega_rad_s) / kt_Nm_per_A;
}
