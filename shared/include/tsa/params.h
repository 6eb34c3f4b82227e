/* Parameter blocks (global and per channel) with ONE field descriptor table per block.
 *
 * The firmware validates every SET_PARAMS block with tsa_params_validate (error code plus the
 * index of the first bad field, which goes into the NAK) and the host reads the same table
 * through cffi (tsa_params_field_get) to name fields and ranges in its TOML checks.
 * On the AVR the table lives in flash (PROGMEM) and carries no names (name/unit are NULL) to
 * save memory; on the host they are filled.
 *
 * Checks, in order, field by field: NaN/inf -> TSA_ERR_NAN; outside [min, max] -> TSA_ERR_RANGE;
 * then the cross-field rules (one table with their texts: tsa_params_rule_get) -> TSA_ERR_PARAM
 * naming the later field of the pair. */
#ifndef TSA_PARAMS_H
#define TSA_PARAMS_H

#include <stddef.h>
#include <stdint.h>
#include "tsa/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TSA_PARAM_BLOCK_GLOBAL 0
#define TSA_PARAM_BLOCK_CHANNEL 1
#define TSA_PARAM_BLOCK_ADAPTIVE 2 /* one per board (channel 0): the adaptive space's controller */
#define TSA_PARAM_BLOCK_BEND 3     /* one per board (channel 0): the bending space's outer loop on the IMU */
#define TSA_PARAM_NUM_BLOCKS 4

/* Field types. */
#define TSA_PARAM_T_F32 0
#define TSA_PARAM_T_U8 1
#define TSA_PARAM_T_I8 2
#define TSA_PARAM_T_U16 3
#define TSA_PARAM_T_U32 4

/* Setpoint spaces (tsa_params_channel_t.setpoint_space). */
#define TSA_SPACE_TURNS 0        /* motor output turns */
#define TSA_SPACE_CONTRACTION 1  /* TSA contraction L0 - L, metres (tsa/tsa_kin.h inverse) */
#define TSA_SPACE_LENGTH 2       /* TSA length L, metres */
/* Model spaces (firmware/src/models.cpp; the model is uploaded with MODEL_CHUNK/MODEL_COMMIT): */
#define TSA_SPACE_HYSTERETIC 3   /* hysteretic output (Preisach model's output units, e.g. deg) */
#define TSA_SPACE_TCS_CONTRACTION 4 /* TCS contraction, metres (the uploaded lookup table) */
/* The arm's bending space, channels 0-2 together (firmware/include/bend_space.h): channel 0's
 * column is the bend beta_d, channel 1's its direction alpha_d, radians. */
#define TSA_SPACE_BEND 5
/* Open-loop effort, volts (firmware/src/control.cpp): the bridge driven at that voltage, clamped to
 * +-min(max_effort_v, supply_voltage_v) (SP_CLAMPED); soft limits, the lease and stall protection
 * still stop the channel; a stream running dry, a flush or the lease hold the position instead. */
#define TSA_SPACE_VOLTAGE 6
/* String length X (m) under the adaptive block's controller (MRAC, PC or PCFF of dissertation ch. 4,
 * firmware/src/adaptive.cpp): one channel of the board at a time. */
#define TSA_SPACE_ADAPTIVE 7
#define TSA_SPACE_COUNT 8

/* What a channel does when the host lease expires (tsa_params_channel_t.lease_action; the
 * channel also latches LEASE, and a streaming channel first holds where it is: the ring is
 * emptied). Default HOLD: a loaded TSA that coasts unwinds and drops its load. */
#define TSA_LEASE_HOLD 0   /* the position loop holds its target on its own for lease_hold_ms, then brakes */
#define TSA_LEASE_BRAKE 1  /* DRV8871 brake at once (both inputs high): the motor resists back-driving */
#define TSA_LEASE_COAST 2  /* output off at once (both inputs low): a load back-drives the motor freely */
#define TSA_LEASE_ACTION_COUNT 3

/* What a channel's output pins drive (tsa_params_channel_t.driver_kind; pin map: firmware/include/pins.h). */
#define TSA_DRIVER_DRV8871 0 /* a DRV8871 H-bridge turning a motor with an encoder: IN1/IN2 both PWM (forward,
                              * reverse, coast, brake; the position loop) */
#define TSA_DRIVER_G2 1      /* a Pololu G2 24v13 turning a motor with an encoder: PWM on the IN1 pin, DIR on the
                              * IN2 pin, current sense CS on ADC(4 + channel) */
#define TSA_DRIVER_HEATER 2  /* a MOSFET on IN1 heating an SCP actuator (firmware/include/heater.h): the channel's
                              * "turns" are the heater voltage in volts (counts = volts x counts_per_rev) */
#define TSA_DRIVER_KIND_COUNT 3

/* ADS1115 data rates (tsa_params_global_t.ads_data_rate = the ADS1115 DR code). */
#define TSA_ADS_DR_8SPS 0
#define TSA_ADS_DR_128SPS 4
#define TSA_ADS_DR_860SPS 7

/* tsa_params_global_t.sensors_enabled bits. */
#define TSA_SENSOR_ADC0 0x01     /* sample ADC0 (hysteretic output sensor) every tick */
#define TSA_SENSOR_ADS1115 0x02  /* read the ADS1115 (TCS length sensor) at its data rate */
#define TSA_SENSOR_IMU 0x04      /* drive the arm's BNO080 on TWI 0x4B (rotation vector every 10 ms) */
#define TSA_SENSOR_FSR 0x08      /* sample the arm's FSR-404 dividers on ADC1-ADC3, round robin with ADC0 */

/* UART baud codes (tsa_params_global_t.baud_code); exact at 16 MHz with U2X. Applied at boot. */
#define TSA_BAUD_1000000 0
#define TSA_BAUD_500000 1
#define TSA_BAUD_250000 2

typedef struct {
    float supply_voltage_v;        /* effort volts are scaled by this to PWM duty */
    uint16_t tick_period_us;       /* control period, 1000..40000 us (default 8000) */
    uint16_t telemetry_decimation; /* telemetry every N ticks, 0 = off */
    uint16_t lease_timeout_ms;     /* no valid frame for this long -> LEASE, each channel's lease_action; 0 = off */
    uint8_t baud_code;             /* TSA_BAUD_*, takes effect after a save and reset */
    uint8_t telemetry_current;     /* 1: TELEMETRY carries the G2 motor currents (tsa_msg_telemetry_current_t) */
    /* Sensors (firmware/src/sensors.cpp, docs/wiring.md). ADC0 (AVCC = 5 V reference):
     * output = (V - adc0_offset_v) * adc0_units_per_v, e.g. deg of the finger angle. */
    float adc0_offset_v;
    float adc0_units_per_v;
    /* SPS-L225-HALS on ADS1115 AIN0: position linear between these voltages at 0 and 225 mm. */
    float sps_v_at_0mm;
    float sps_v_at_225mm;
    uint8_t ads_data_rate;         /* ADS1115 DR code 0..7 = 8, 16, 32, 64, 128, 250, 475, 860 SPS */
    uint8_t sensors_enabled;       /* TSA_SENSOR_* bits */
    uint16_t ads_read_interval_ms; /* ADS1115 read interval; 0 = once per conversion (1 / data rate) */
    /* Heater channels' cut-off (firmware/include/heater.h): a first-order estimate of the heating,
     * time constant heater_tau_s, in the steady voltage it corresponds to, cuts the heater off
     * (LIMIT) beyond heater_cutoff_v; a heater on without a new strain reading (ADS1115) for
     * heater_strain_timeout_ms cuts it off (STALL). */
    float heater_tau_s;
    float heater_cutoff_v;
    uint16_t heater_strain_timeout_ms;
    /* Current-sense gain of the G2 drivers (driver_kind 1), microvolts per ampere of the CS line
     * (pololu.com/docs/0J72: about 20 mV/A; check the rig's board, a reseller gives 40 mV/A). */
    uint16_t g2_cs_uv_per_a;
} tsa_params_global_t;

typedef struct {
    float kp_v_per_rev;     /* proportional gain (dissertation: 0.27 V/rev) */
    float kff_v_per_rps;    /* velocity feed-forward on the setpoint rate */
    float deadband_rev;     /* |error| at or below this gives zero effort */
    float max_effort_v;     /* effort saturation (also limited by the supply voltage) */
    float limit_min_rev;    /* soft turn limits: setpoints clamped, measured beyond -> stop */
    float limit_max_rev;
    float stall_effort_v;   /* |effort| at or above this without encoder movement ... */
    float tsa_L0_m;         /* TSA untwisted length for the contraction/length spaces */
    float tsa_r0_m;         /* TSA string radius */
    uint16_t counts_per_rev; /* quadrature counts (4x) per output revolution */
    uint16_t stall_time_ms; /* ... for this long trips STALL; 0 = off */
    uint8_t setpoint_space; /* TSA_SPACE_* */
    uint8_t enabled;        /* 0: output always coasts */
    int8_t tsa_direction;   /* twist direction of the TSA inverse: +1 or -1 */
    uint8_t tsa_variable_radius; /* 0: r = r0; 1: r = r0 sqrt(L0/L) */
    uint8_t lease_action;   /* TSA_LEASE_*: what the channel does when the host lease expires */
    uint8_t driver_kind;    /* TSA_DRIVER_*: what the output pins drive */
    uint16_t lease_hold_ms; /* TSA_LEASE_HOLD: how long the channel holds on its own, then brakes */
} tsa_params_channel_t;

/* The adaptive space's controller (tsa_params_adaptive_t.controller). */
#define TSA_ADAPTIVE_MRAC 0  /* MRAC with adaptive feedback linearisation (docs/adaptive.md) */
#define TSA_ADAPTIVE_PC 1    /* v = -Kp (theta - theta_m) */
#define TSA_ADAPTIVE_PCFF 2  /* v = -Kp (theta - theta_m) + K_FF theta_m' */
#define TSA_ADAPTIVE_CONTROLLER_COUNT 3

/* The adaptive block (TSA_PARAM_BLOCK_ADAPTIVE, channel 0; host-side file section [adaptive], not
 * in the EEPROM image: the file is what a later run starts from). Units SI, theta in rad.
 * The channel in TSA_SPACE_ADAPTIVE takes L0 = tsa_L0_m, w = tsa_r0_m, |v| <= max_effort_v from
 * its own block. The MRAC's matching parameters alpha* come from the initial estimates psi2_*
 * (the nominal plant); Gamma_i = gamma_a3 (alpha*_i / alpha*_3)^2, alpha_i in [0, bound_factor alpha*_i]. */
typedef struct {
    float psi21;            /* initial estimate of R J / Kt, V s^2/rad */
    float psi22;            /* R b / Kt (b with the back-EMF's Kt^2/R in it), V s/rad */
    float psi23;            /* R KL / Kt, V/m */
    float psi24;            /* R KL^2 / (Kt Kw), V/m */
    float model_pole_per_s; /* reference model d1/(s + d2), d1 = d2 */
    float aug_pole_per_s;   /* its second pole p (relative degree 2), 1/s */
    float lambda0_per_s;    /* filters w1, w2 */
    float gamma_a3;         /* adaptation gain of a3 (the others scaled from it) */
    float bound_factor;     /* projection box */
    float kp_v_per_rad;     /* PC and PCFF gain */
    float kff_v_s_per_rad;  /* PCFF feed-forward on theta_m' */
    float hx711_n_per_count; /* load cell: force = (code - hx711_offset_counts) x this */
    float hx711_offset_counts;
    uint16_t sensor_timeout_ms; /* no new length or force sample this long: the channel brakes, fault latched */
    uint8_t controller;     /* TSA_ADAPTIVE_* */
    uint8_t hx711_pulses;   /* 25: channel A gain 128, 26: B gain 32, 27: A gain 64 */
} tsa_params_adaptive_t;

/* The bending space's outer loop on the IMU (TSA_PARAM_BLOCK_BEND, channel 0; host-side file
 * section [bend], not in the EEPROM image; firmware/include/bend_loop.h, docs/manipulator.md).
 * Off by default. On each new IMU report it integrates the bend error (desired minus measured,
 * as the bend-plane vector beta (cos alpha, sin alpha)) into a correction of the bending target,
 * |correction| <= limit_deg, and recomputes the three motor targets through the inverse model. */
typedef struct {
    float ki_per_s;   /* integral gain: correction rate per unit of bend error, 1/s */
    float kp;         /* proportional gain on the bend error (added to the integral, same limit) */
    float limit_deg;  /* largest correction (length of the bend-plane vector), deg */
    float settle_rev; /* the motors have arrived: each within this of its target (0: always) */
    uint16_t stale_ms; /* loop on and no IMU report this long: latched fault (CLEAR_FAULTS clears it) */
    uint16_t settle_ms; /* integrate once the motors have been arrived this long (the arm's ringing);
                         * leaving the band (a new target) zeroes the integral */
    uint8_t enabled;  /* 1: the loop runs while channels 0-2 are in TSA_SPACE_BEND */
    uint8_t reserved[3];
} tsa_params_bend_t;

/* One field of a block. */
typedef struct {
    const char *name;  /* C field name (NULL on the AVR) */
    const char *unit;  /* "V", "rev", ... or "" (NULL on the AVR) */
    float min;
    float max;
    uint8_t offset;
    uint8_t type;      /* TSA_PARAM_T_* */
    uint8_t reserved[2];
} tsa_param_field_t;

/* Byte size of a block (TSA_ERR_RANGE for an unknown block). */
tsa_status_t tsa_params_block_size(uint8_t block, size_t *size);
tsa_status_t tsa_params_field_count(uint8_t block, uint8_t *count);
/* Copy field `index` of `block` into *out (reads flash on the AVR). */
tsa_status_t tsa_params_field_get(uint8_t block, uint8_t index, tsa_param_field_t *out);

tsa_status_t tsa_params_global_default(tsa_params_global_t *p);
tsa_status_t tsa_params_channel_default(tsa_params_channel_t *p);
tsa_status_t tsa_params_adaptive_default(tsa_params_adaptive_t *p);
tsa_status_t tsa_params_bend_default(tsa_params_bend_t *p);

/* A cross-field rule: the field a TSA_ERR_PARAM names, and what it must satisfy. */
typedef struct {
    const char *text; /* "must be above limit_min_rev" (NULL on the AVR) */
    uint8_t block;    /* TSA_PARAM_BLOCK_* */
    uint8_t field;    /* index of the field named */
    uint8_t reserved[2];
} tsa_param_rule_t;

uint8_t tsa_params_rule_count(void);
/* Rule `index` into *out (reads flash on the AVR); TSA_ERR_RANGE beyond the last. */
tsa_status_t tsa_params_rule_get(uint8_t index, tsa_param_rule_t *out);

/* Validate a block image of `len` bytes. TSA_ERR_SIZE if len is not the block's size;
 * on any field error *bad_field is its index, else TSA_NO_FIELD (0xFF). */
tsa_status_t tsa_params_validate(uint8_t block, const void *data, size_t len, uint8_t *bad_field);

/* The baud rate of a baud code (0 for an unknown code). */
uint32_t tsa_params_baud(uint8_t baud_code);

/* Range of g2_cs_uv_per_a: 5..65 mV/A (the G2 family's 10, 20 and 40 mV/A boards inside). */
#define TSA_G2_CS_UV_PER_A_MIN 5000
#define TSA_G2_CS_UV_PER_A_MAX 65000

/* Telemetry may take at most this share of the device->host line, so command replies always get
 * the rest: with a line full of telemetry the device could never answer again (1 kHz telemetry at
 * 250 kbaud needs 260 %; saved, such a block would lock the host out after every reset). */
#define TSA_TELEMETRY_LINE_PERCENT 80
/* Index of telemetry_decimation in the global block (the field a line-share refusal names), and
 * the largest decimation its descriptor allows (SET_TELEMETRY's limit too). */
#define TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION 2
/* Index of setpoint_space in the channel block: a second channel in TSA_SPACE_ADAPTIVE is refused
 * by the device (TSA_ERR_STATE naming it: one adaptive channel per board). */
#define TSA_PARAM_CHANNEL_SETPOINT_SPACE 11
#define TSA_TELEMETRY_DECIMATION_MAX 10000
/* The range of the adaptive block's hx711_pulses descriptor (the HX711 driver keeps to it too). */
#define TSA_HX711_PULSES_MIN 25
#define TSA_HX711_PULSES_MAX 27
/* Payload bytes of a TELEMETRY frame: tsa_msg_telemetry_t, and with telemetry_current set its
 * tail tsa_msg_telemetry_current_t. */
uint8_t tsa_params_telemetry_bytes(uint8_t telemetry_current);
/* *percent: the share of the line at baud_code (8N1, 10 bits a byte) that a telemetry frame (with
 * the current tail when telemetry_current is set) every tick_period_us x decimation takes; 0 for
 * decimation 0 (off). TSA_ERR_RANGE for an unknown baud code or a zero tick period. */
tsa_status_t tsa_params_telemetry_line_percent(uint16_t tick_period_us, uint16_t decimation, uint8_t baud_code,
                                               uint8_t telemetry_current, float *percent);
/* TSA_OK when that share is at most TSA_TELEMETRY_LINE_PERCENT (exactly, in integers), TSA_ERR_PARAM
 * when above, TSA_ERR_RANGE for an unknown baud code or a zero tick period. */
tsa_status_t tsa_params_telemetry_fits(uint16_t tick_period_us, uint16_t decimation, uint8_t baud_code,
                                       uint8_t telemetry_current);

#ifdef __cplusplus
}
#endif

#endif /* TSA_PARAMS_H */
