/* The rig: which channel drives which plant, how its sensors turn a quantity into volts, and the
 * limits of its actuators. The one description of these facts, read by the firmware (the
 * ADS1115's address and gain, the defaults of the sensor parameters in params.c), the simulator
 * (its plants' sensor transfers and inputs) and the host through cffi (tsactl.native.rig: the
 * channel of each plant for the experiments, the simulator's rig layout and the tests).
 *
 * Channels are 0-based here as everywhere in code; people see them 1-based (index 3 = channel 4).
 * What the device must know at run time is a parameter (tsa/params.h): the sensor transfers are
 * the defaults of those parameters, the TCS maximum turns is the TCS channel's limit_max_rev in
 * params/default.toml (tests/test_rig.py checks that the file and these values agree). */
#ifndef TSA_RIG_H
#define TSA_RIG_H

#include "tsa/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Channel roles (docs/wiring.md): the three TSAs of the soft arm (ch. 2) on channels 0..2, the
 * gripper motor twisting the TCS (ch. 5-7) on channel 3; the TSA soft finger of the hysteresis
 * experiments (ch. 3) takes channel 0. */
#define TSA_RIG_ARM_FIRST_CHANNEL 0
#define TSA_RIG_ARM_CHANNELS 3
#define TSA_RIG_FINGER_CHANNEL 0
#define TSA_RIG_TCS_CHANNEL 3

/* Sensor wiring: the finger's angle sensor on an ATmega2560 ADC pin (AVCC = 5 V reference), the
 * SPS-L225-HALS length sensor of the TCS load on an ADS1115 input (single-ended) on TWI. */
#define TSA_RIG_FINGER_ADC_PIN 0      /* ADC0 = PF0 / A0 */
#define TSA_RIG_ADS1115_ADDRESS 0x48  /* 7-bit TWI address: ADDR pin to GND */
#define TSA_RIG_TCS_ADS_INPUT 0       /* AIN0 */
#define TSA_RIG_ADS1115_PGA 0         /* PGA code 000: +-6.144 V full scale, the 0.5-4.5 V output fits */
#define TSA_RIG_SPS_RANGE_MM 225      /* the SPS-L225-HALS stroke */
/* Pololu G2 24v13 current sense (pololu.com/docs/0J72/4.b): CS = about 20 mV/A plus an offset of
 * about 50 mV, only while the bridge drives (not while it brakes: PWM low). Read on ADC(4 + c)
 * against AVCC = 5 V: 4.88 mV = 244 mA per code at full duty. */
#define TSA_RIG_G2_CS_ADC_FIRST 4     /* channel c's CS line on ADC(4 + c) = PF(4 + c) / A(4 + c) */
#define TSA_RIG_G2_CS_UV_PER_A 20000  /* microvolts per ampere: the default of g2_cs_uv_per_a */
#define TSA_RIG_G2_CS_OFFSET_UV 50000 /* nominal zero-current output (the firmware tracks it) */

/* cffi-skip-begin */
/* Float constants (the host reads them through tsa_rig_get). Both transfers are linear between
 * their end points; the SPS-L225-HALS figures (ratiometric 0.5-4.5 V at a 5 V supply) are an
 * assumption to calibrate on the rig (docs/simulator.md, "Sensors"). */
#define TSA_RIG_ADS1115_FSR_V 6.144f      /* full scale of TSA_RIG_ADS1115_PGA (datasheet) */
#define TSA_RIG_FINGER_V_AT_0DEG 0.5f     /* finger angle sensor at 0 deg ... */
#define TSA_RIG_FINGER_V_AT_MAX_DEG 4.5f  /* ... and at TSA_RIG_FINGER_MAX_DEG */
#define TSA_RIG_FINGER_MAX_DEG 90.0f
#define TSA_RIG_SPS_V_AT_0MM 0.5f         /* SPS-L225-HALS at 0 mm ... */
#define TSA_RIG_SPS_V_AT_RANGE 4.5f       /* ... and at TSA_RIG_SPS_RANGE_MM */
/* TCS maximum turns: about 80 % of the 1.3 mm, 210 mm string coiled (ch. 5.2.1); near full
 * coiling the string breaks (docs/parameters.md, "TCS maximum turns"). */
#define TSA_RIG_TCS_MAX_TURNS 40.0f
/* cffi-skip-end */

/* The float constants above, for the host. */
typedef struct {
    float ads1115_fsr_v;
    float finger_v_at_0deg;
    float finger_v_at_max_deg;
    float finger_max_deg;
    float sps_v_at_0mm;
    float sps_v_at_range;
    float tcs_max_turns;
} tsa_rig_t;

/* Fills *out (TSA_ERR_NULL for NULL). */
tsa_status_t tsa_rig_get(tsa_rig_t *out);

#ifdef __cplusplus
}
#endif

#endif /* TSA_RIG_H */
