/* A Pololu G2 24v13 motor driver on a simulated channel (firmware/include/pins.h: PWM on the IN1
 * pin, DIR on the IN2 pin, CS on ADC(4 + c)). Bridge: PWM high drives the motor at the supply in
 * the DIR direction, PWM low brakes low (mean voltage D x supply, sign from DIR). Current sense
 * (pololu.com/docs/0J72/4.b): about 20 mV/A plus about 50 mV while the bridge drives, the offset
 * alone while it brakes; one direction only (the sense element carries the current the bridge
 * drives). The CS line here carries the lab's first-order RC filter (tau, default 1 ms): its mean
 * follows offset + k max(0, I dir) D, with the triangular ripple of that filter at the PWM
 * frequency (peak to peak k I D (1 - D) T / tau), and Gaussian noise at each ADC sample.
 * The motor current is the plant motor's torque over Kt: I = (Km^ V - nu omega) / Kt, the torque
 * that accelerates the shaft and holds its load (nu is back-EMF damping in the motor model).
 * SLP (PC(c), pulled high on the G2 when not driven): low puts the driver to sleep, its outputs
 * high impedance (the bridge coasts) and, in this model, its CS line at 0 V. FLT (PC(4 + c), open
 * drain): the harness asserts it with the parameter `flt` = 1 (a fault the G2 reports: short
 * circuit, under-voltage, over-temperature); while it is asserted the driver's outputs are off
 * (coast) and the line reads low. */
#ifndef TSASIM_DRIVER_G2_H
#define TSASIM_DRIVER_G2_H

#include <stdint.h>

#include "plant.h"

#define DRIVER_DRV8871 0
#define DRIVER_G2 1

typedef struct {
    double driver;          /* DRIVER_*: which bridge reads the channel's pins */
    double kt_Nm_per_A;     /* output-shaft torque per ampere */
    double cs_V_per_A, cs_offset_V, cs_noise_V, cs_tau_s;
    double flt;             /* 1: the harness asserts a driver fault (FLT low, outputs off) */
    /* state */
    int awake;              /* SLP high at the last bridge reading */
    double current_A;       /* true (mean) motor current, signed */
    double line_V;          /* the RC-filtered CS line's mean */
    double pwm_duty, dir;   /* last bridge reading */
    uint64_t noise_state;
} driver_g2_t;

void driver_g2_init(driver_g2_t *g, int channel);
/* Fills the parameter table ("driver", "kt_Nm_per_A", "cs_*", "flt"); returns the count. */
int driver_g2_param_table(driver_g2_t *g, plant_param_t *out, int max);
/* The bridge from the two pin duties (pwm = IN1 pin, dir = IN2 pin level) and the SLP line (awake:
 * high); asleep or with a fault asserted it coasts. */
void driver_g2_bridge(driver_g2_t *g, double duty_pwm, double duty_dir, int awake, double supply_V, double *volts, int *mode);
/* The FLT line's level: 0 while a fault is asserted (an open-drain output), else 1 (the pull-up). */
int driver_g2_flt_level(const driver_g2_t *g);
/* Advances the CS line over dt with the motor current `current_A` (NaN: the plant has no motor). */
void driver_g2_step(driver_g2_t *g, double current_A, double dt_s);
/* The CS voltage an ADC conversion samples at `cycle` (ripple phase from the 20 kHz PWM period of
 * pwm_period_cycles at cycles_per_s), noise drawn here. */
double driver_g2_cs_volts(driver_g2_t *g, uint64_t cycle, uint64_t pwm_period_cycles, double cycles_per_s);
/* The motor current of a plant motor: (Km^ V - nu omega) / Kt (0 while coasting). */
double driver_motor_current_A(const plant_motor_tsa_t *m, double volts, int bridge_mode, double kt_Nm_per_A);

#endif
