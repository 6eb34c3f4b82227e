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
/* The soft arm's sensors (ch. 2): its BNO080 IMU (SparkFun breakout) on TWI, and an FSR-404
 * divider under each string k (0..2) on ADC(TSA_RIG_FSR_ADC_FIRST + k): the FSR from 5 V to the
 * pin, TSA_RIG_FSR_RM_OHM to ground. */
#define TSA_RIG_IMU_ADDRESS 0x4B      /* 7-bit TWI address: the breakout's default (SA0 high; 0x4A low) */
#define TSA_RIG_FSR_ADC_FIRST 1       /* ADC1..ADC3 = PF1..PF3 / A1..A3 */
#define TSA_RIG_FSR_POINTS 4          /* points of TSA_RIG_FSR_CURVE_N / _OHM */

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
/* The FSR-404 divider's resistor to ground, and the FSR 400 series' typical force-resistance
 * curve (Interlink FSR 400 Series Data Sheet and Integration Guide, as the Adafruit FSR guide
 * tabulates it): straight in log-log between the points and continued past the last; below the
 * first (the ~0.2 N actuation force) the part is open. Written without the f suffix so the
 * simulator's double plants take the values as written. */
#define TSA_RIG_FSR_RM_OHM 3300.0
#define TSA_RIG_FSR_CURVE_N {0.2, 1.0, 10.0, 100.0}
#define TSA_RIG_FSR_CURVE_OHM {30e3, 6e3, 1e3, 250.0}
/* The load cell of the compliant rig (ch. 4) through its HX711 at gain 128. */
#define TSA_RIG_HX711_COUNTS_PER_N 20000.0
/* The heat-driven SCP actuator (ch. 3.5.2): a sense resistor in series, its voltage amplified
 * onto ADC0 (the adc0_* input of a heater channel). */
#define TSA_RIG_SCP_SENSE_OHM 0.5
#define TSA_RIG_SCP_SENSE_GAIN 10.0
/* The robotic bicep (ch. 5.4): the elbow cam's actuator length L(phi) = L0 - L1 phi + L2 phi^2
 * (mm, phi in rad from the forearm hanging) through the dissertation's three (length, angle)
 * pairs, and the joint potentiometer on ADC0: 0.5 V at 0 deg, 4 V over 180 deg. */
#define TSA_RIG_BICEP_CAM_L0_MM 235.376
#define TSA_RIG_BICEP_CAM_L1_MM_PER_RAD 91.4599
#define TSA_RIG_BICEP_CAM_L2_MM_PER_RAD2 10.2308
#define TSA_RIG_BICEP_POT_V_AT_0DEG 0.5
#define TSA_RIG_BICEP_POT_V_AT_180DEG 4.5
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
    float fsr_rm_ohm;
    float fsr_curve_n[4];   /* [TSA_RIG_FSR_POINTS] */
    float fsr_curve_ohm[4]; /* [TSA_RIG_FSR_POINTS] */
    float hx711_counts_per_n;
    float scp_sense_ohm;
    float scp_sense_gain;
    float bicep_cam_l0_mm;
    float bicep_cam_l1_mm_per_rad;
    float bicep_cam_l2_mm_per_rad2;
    float bicep_pot_v_at_0deg;
    float bicep_pot_v_at_180deg;
} tsa_rig_t;

/* Fills *out (TSA_ERR_NULL for NULL). */
tsa_status_t tsa_rig_get(tsa_rig_t *out);

#ifdef __cplusplus
}
#endif

#endif /* TSA_RIG_H */
