/* Compliant SCP TCS of dissertation ch. 5.3.4 (Fig. 5.7): two conductive supercoiled-polymer
 * strings twisted by the motor under a hanging load, read by the length sensor and, through a
 * sense-resistor divider on an ATmega ADC pin, by their own electrical resistance.
 *
 * Twisting phase: each strand carries T = (m g / 2) / cos(alpha) along its helix (alpha the helix
 * angle) and stretches by T / EA (a compliant strand); theta r = l sin(alpha), l = l0 (1 + T / EA),
 * so the length is L = l cos(alpha) = l0 (cos(alpha) + eps0), eps0 = m g / (2 EA), and the strain
 * is (1 - cos(alpha)) / (1 + eps0). Friction between the strands: a play of twist_play_turns on the
 * turns the twisting curve sees (twisting-phase hysteresis).
 * Coiling phase: from the onset, where the helix angle reaches a critical angle that grows with the
 * load as tan(alpha_on) ~ sqrt(m) (Greenhill: coils form when the strand's torque reaches 2 sqrt(B T)),
 * coils take up coil_mm_per_turn of length per turn up to full_coil_strain; on untwisting the coils
 * stay until the formation curve shifted by coil_lag_turns passes them (the last one dissipates
 * coil_lag_turns below the onset: the transition point).
 * Resistance of the two strands in series: R = R0 (1 + creep) (1 + gauge eps_strand)
 * (1 - contact_twist s_twist - contact_coil s_coil) + transient, s_* the strain shares of the two
 * phases (contacts between strands and between coils shorten the current path), creep growing with
 * the turns travelled (the silver coating rubbed off), a transient that jumps by transient_gain x
 * each quasi-static change and decays with transient_tau_s; the sensed value adds Gaussian noise.
 * Sensors: the length on the SPS-L225-HALS (ADS1115 input, 0.14 mm steps, as the TCS plant) and
 * the divider excitation_V -> string -> ADC node -> sense_ohm -> GND, x sense_gain, on an ADC pin. */
#ifndef TSASIM_PLANT_SCP_TCS_H
#define TSASIM_PLANT_SCP_TCS_H

#include "plant.h"

typedef struct {
    double load_g, strand_length_mm, strand_radius_mm, strand_stiffness_N;
    double onset_helix_deg, onset_reference_load_g, onset_load_exponent;
    double coil_mm_per_turn, full_coil_strain, coil_lag_turns, twist_play_turns;
    double R0_ohm, gauge, contact_twist, contact_coil, creep_per_100_turns, transient_gain, transient_tau_s;
    double noise_ohm, noise_seed;
    double sense_ohm, sense_gain, excitation_V, sense_adc_pin;
    double sensor_zero_mm, sensor_V_at_zero, sensor_V_per_mm, sensor_range_mm, sensor_resolution_mm;
    double noise_mm, ads_input, update_turns;
    /* read-only ground truth of the built string at this load */
    double coil_onset_turns, transition_turns, full_coiling_turns, onset_strain_pct, strand_strain_pct;
    double travel_turns, creep_frac;
} scp_tcs_params_t;

typedef struct {
    plant_motor_tsa_t motor;
    scp_tcs_params_t sp, built;
    double eval_turns;           /* turns of the last evaluation */
    double twist_input;          /* the twisting curve's input after the strands' play */
    double coil_mm;              /* coiling contraction */
    double twist_mm;             /* twisting contraction */
    double strand_strain;        /* strand stretch now */
    double r_qs, transient;      /* quasi-static resistance and the decaying transient */
    double travel_turns;
    uint64_t noise_state;
    plant_decimator_t decimator;
} plant_scp_tcs_t;

extern const plant_ops_t plant_scp_tcs_ops;
void plant_scp_tcs_init(plant_scp_tcs_t *p);
void plant_scp_tcs_take_shaft(plant_scp_tcs_t *p, double theta_rad, double omega_rad_s);
/* The divider's voltage at the ADC pin now (noise drawn here), for the pin sense_adc_pin. */
double plant_scp_tcs_sense_volts(plant_scp_tcs_t *p);
/* The true resistance now (no noise). */
double plant_scp_tcs_resistance(const plant_scp_tcs_t *p);

#endif
