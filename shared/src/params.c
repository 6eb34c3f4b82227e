#include "tsa/params.h"

#include <math.h>
#include <string.h>

#include "port/progmem.h"
#include "tsa/frame.h"
#include "tsa/messages.h"
#include "tsa/rig.h"

/* Field names and units: text on the host only (port/progmem.h). */
#define TSA_NAME(text) TSA_HOST_TEXT(text)

_Static_assert(sizeof(tsa_params_global_t) == 44, "global block layout");
_Static_assert(sizeof(tsa_params_channel_t) == 48, "channel block layout");
_Static_assert(sizeof(tsa_params_channel_t) <= TSA_PARAM_MAX_BYTES, "channel block fits SET_PARAMS");
_Static_assert(offsetof(tsa_params_channel_t, lease_hold_ms) == 46, "channel block: lease_hold_ms aligned");
_Static_assert(sizeof(tsa_params_global_t) <= TSA_PARAM_MAX_BYTES, "global block fits SET_PARAMS");
_Static_assert(offsetof(tsa_params_channel_t, setpoint_space) == 40, "channel block: setpoint_space");
_Static_assert(sizeof(tsa_params_adaptive_t) == 56, "adaptive block layout");
_Static_assert(sizeof(tsa_params_adaptive_t) <= TSA_PARAM_MAX_BYTES, "adaptive block fits SET_PARAMS");
_Static_assert(sizeof(tsa_params_bend_t) == 24, "bend block layout");
_Static_assert(TSA_RIG_SPS_RANGE_MM == 225, "sps_v_at_225mm is the output at the sensor's full stroke");

#define FIELD(type_, member, ctype, lo, hi, unit)                                                    \
    {TSA_NAME(#member), TSA_NAME(unit), (float)(lo), (float)(hi),                                   \
     (uint8_t)offsetof(type_, member), ctype, {0, 0}}

static const tsa_param_field_t GLOBAL_FIELDS[] TSA_ROM = {
    FIELD(tsa_params_global_t, supply_voltage_v, TSA_PARAM_T_F32, 3.0f, 30.0f, "V"),
    FIELD(tsa_params_global_t, tick_period_us, TSA_PARAM_T_U16, 1000, 40000, "us"),
    FIELD(tsa_params_global_t, telemetry_decimation, TSA_PARAM_T_U16, 0, TSA_TELEMETRY_DECIMATION_MAX, "ticks"),
    FIELD(tsa_params_global_t, lease_timeout_ms, TSA_PARAM_T_U16, 0, 60000, "ms"),
    FIELD(tsa_params_global_t, baud_code, TSA_PARAM_T_U8, 0, 2, ""),
    FIELD(tsa_params_global_t, telemetry_current, TSA_PARAM_T_U8, 0, 1, ""),
    FIELD(tsa_params_global_t, adc0_offset_v, TSA_PARAM_T_F32, -10.0f, 10.0f, "V"),
    FIELD(tsa_params_global_t, adc0_units_per_v, TSA_PARAM_T_F32, -10000.0f, 10000.0f, "units/V"),
    FIELD(tsa_params_global_t, sps_v_at_0mm, TSA_PARAM_T_F32, 0.0f, 6.0f, "V"),
    FIELD(tsa_params_global_t, sps_v_at_225mm, TSA_PARAM_T_F32, 0.0f, 6.0f, "V"),
    FIELD(tsa_params_global_t, ads_data_rate, TSA_PARAM_T_U8, 0, 7, ""),
    FIELD(tsa_params_global_t, sensors_enabled, TSA_PARAM_T_U8, 0, 15, ""),
    FIELD(tsa_params_global_t, ads_read_interval_ms, TSA_PARAM_T_U16, 0, 10000, "ms"),
    FIELD(tsa_params_global_t, heater_tau_s, TSA_PARAM_T_F32, 0.1f, 10000.0f, "s"),
    FIELD(tsa_params_global_t, heater_cutoff_v, TSA_PARAM_T_F32, 0.0f, 30.0f, "V"),
    FIELD(tsa_params_global_t, heater_strain_timeout_ms, TSA_PARAM_T_U16, 1, 60000, "ms"),
    FIELD(tsa_params_global_t, g2_cs_uv_per_a, TSA_PARAM_T_U16, TSA_G2_CS_UV_PER_A_MIN, TSA_G2_CS_UV_PER_A_MAX, "uV/A"),
};

#define GL_SPS_V_225 9
#define SPS_MIN_SPAN_V 0.1 /* |sps_v_at_225mm - sps_v_at_0mm|: the sensor's span, volts */

#define CH_LIMIT_MAX 5
#define CH_STALL_EFFORT 6
#define CH_DIRECTION 13
#define CH_LEASE_HOLD_MS 17

static const tsa_param_field_t CHANNEL_FIELDS[] TSA_ROM = {
    FIELD(tsa_params_channel_t, kp_v_per_rev, TSA_PARAM_T_F32, 0.0f, 100.0f, "V/rev"),
    FIELD(tsa_params_channel_t, kff_v_per_rps, TSA_PARAM_T_F32, 0.0f, 100.0f, "V/(rev/s)"),
    FIELD(tsa_params_channel_t, deadband_rev, TSA_PARAM_T_F32, 0.0f, 10.0f, "rev"),
    FIELD(tsa_params_channel_t, max_effort_v, TSA_PARAM_T_F32, 0.0f, 30.0f, "V"),
    FIELD(tsa_params_channel_t, limit_min_rev, TSA_PARAM_T_F32, -10000.0f, 10000.0f, "rev"),
    FIELD(tsa_params_channel_t, limit_max_rev, TSA_PARAM_T_F32, -10000.0f, 10000.0f, "rev"),
    FIELD(tsa_params_channel_t, stall_effort_v, TSA_PARAM_T_F32, 0.0f, 30.0f, "V"),
    FIELD(tsa_params_channel_t, tsa_L0_m, TSA_PARAM_T_F32, 1e-3f, 10.0f, "m"),
    FIELD(tsa_params_channel_t, tsa_r0_m, TSA_PARAM_T_F32, 1e-6f, 0.1f, "m"),
    FIELD(tsa_params_channel_t, counts_per_rev, TSA_PARAM_T_U16, 4, 60000, "counts/rev"),
    FIELD(tsa_params_channel_t, stall_time_ms, TSA_PARAM_T_U16, 0, 60000, "ms"),
    FIELD(tsa_params_channel_t, setpoint_space, TSA_PARAM_T_U8, 0, TSA_SPACE_COUNT - 1, ""),
    FIELD(tsa_params_channel_t, enabled, TSA_PARAM_T_U8, 0, 1, ""),
    FIELD(tsa_params_channel_t, tsa_direction, TSA_PARAM_T_I8, -1, 1, ""),
    FIELD(tsa_params_channel_t, tsa_variable_radius, TSA_PARAM_T_U8, 0, 1, ""),
    FIELD(tsa_params_channel_t, lease_action, TSA_PARAM_T_U8, 0, TSA_LEASE_ACTION_COUNT - 1, ""),
    FIELD(tsa_params_channel_t, driver_kind, TSA_PARAM_T_U8, 0, TSA_DRIVER_KIND_COUNT - 1, ""),
    FIELD(tsa_params_channel_t, lease_hold_ms, TSA_PARAM_T_U16, 0, 60000, "ms"),
};

#define AD_HX711_PULSES 15

static const tsa_param_field_t ADAPTIVE_FIELDS[] TSA_ROM = {
    FIELD(tsa_params_adaptive_t, psi21, TSA_PARAM_T_F32, 1e-9f, 1e3f, "V s^2/rad"),
    FIELD(tsa_params_adaptive_t, psi22, TSA_PARAM_T_F32, 0.0f, 1e3f, "V s/rad"),
    FIELD(tsa_params_adaptive_t, psi23, TSA_PARAM_T_F32, 0.0f, 1e9f, "V/m"),
    FIELD(tsa_params_adaptive_t, psi24, TSA_PARAM_T_F32, 0.0f, 1e9f, "V/m"),
    FIELD(tsa_params_adaptive_t, model_pole_per_s, TSA_PARAM_T_F32, 0.1f, 1e4f, "1/s"),
    FIELD(tsa_params_adaptive_t, aug_pole_per_s, TSA_PARAM_T_F32, 0.1f, 1e4f, "1/s"),
    FIELD(tsa_params_adaptive_t, lambda0_per_s, TSA_PARAM_T_F32, 0.1f, 1e6f, "1/s"),
    FIELD(tsa_params_adaptive_t, gamma_a3, TSA_PARAM_T_F32, 0.0f, 1e3f, "1/(V s)"),
    FIELD(tsa_params_adaptive_t, bound_factor, TSA_PARAM_T_F32, 1.0f, 100.0f, ""),
    FIELD(tsa_params_adaptive_t, kp_v_per_rad, TSA_PARAM_T_F32, 0.0f, 1e3f, "V/rad"),
    FIELD(tsa_params_adaptive_t, kff_v_s_per_rad, TSA_PARAM_T_F32, 0.0f, 1e3f, "V s/rad"),
    FIELD(tsa_params_adaptive_t, hx711_n_per_count, TSA_PARAM_T_F32, -1.0f, 1.0f, "N/count"),
    FIELD(tsa_params_adaptive_t, hx711_offset_counts, TSA_PARAM_T_F32, -8388608.0f, 8388607.0f, "counts"),
    FIELD(tsa_params_adaptive_t, sensor_timeout_ms, TSA_PARAM_T_U16, 10, 5000, "ms"),
    FIELD(tsa_params_adaptive_t, controller, TSA_PARAM_T_U8, 0, TSA_ADAPTIVE_CONTROLLER_COUNT - 1, ""),
    FIELD(tsa_params_adaptive_t, hx711_pulses, TSA_PARAM_T_U8, TSA_HX711_PULSES_MIN, TSA_HX711_PULSES_MAX, "pulses"),
};

#define BD_LIMIT_DEG 2

static const tsa_param_field_t BEND_FIELDS[] TSA_ROM = {
    FIELD(tsa_params_bend_t, ki_per_s, TSA_PARAM_T_F32, 0.0f, 20.0f, "1/s"),
    FIELD(tsa_params_bend_t, kp, TSA_PARAM_T_F32, 0.0f, 2.0f, ""),
    FIELD(tsa_params_bend_t, limit_deg, TSA_PARAM_T_F32, 0.0f, 30.0f, "deg"),
    FIELD(tsa_params_bend_t, settle_rev, TSA_PARAM_T_F32, 0.0f, 20.0f, "rev"),
    FIELD(tsa_params_bend_t, stale_ms, TSA_PARAM_T_U16, 20, 2000, "ms"),
    FIELD(tsa_params_bend_t, settle_ms, TSA_PARAM_T_U16, 0, 10000, "ms"),
    FIELD(tsa_params_bend_t, enabled, TSA_PARAM_T_U8, 0, 1, ""),
};

#define COUNT_OF(a) (sizeof(a) / sizeof((a)[0]))
#define TSA_STR_(x) #x
#define TSA_STR(x) TSA_STR_(x)

/* The cross-field rules of tsa_params_validate (check_channel_rules and its global part), in the
 * order it applies them. */
static const tsa_param_rule_t RULES[] TSA_ROM = {
    {TSA_NAME("must be above limit_min_rev"), TSA_PARAM_BLOCK_CHANNEL, CH_LIMIT_MAX, {0, 0}},
    {TSA_NAME("must not exceed max_effort_v"), TSA_PARAM_BLOCK_CHANNEL, CH_STALL_EFFORT, {0, 0}},
    {TSA_NAME("must be -1 or +1"), TSA_PARAM_BLOCK_CHANNEL, CH_DIRECTION, {0, 0}},
    {TSA_NAME("must be above 0 when lease_action is " TSA_STR(TSA_LEASE_HOLD) " (hold): the channel holds that long on "
              "its own, then brakes (to brake at once, lease_action " TSA_STR(TSA_LEASE_BRAKE) ")"),
     TSA_PARAM_BLOCK_CHANNEL, CH_LEASE_HOLD_MS, {0, 0}},
    {TSA_NAME("must differ from sps_v_at_0mm by at least " TSA_STR(SPS_MIN_SPAN_V) " V"), TSA_PARAM_BLOCK_GLOBAL, GL_SPS_V_225, {0, 0}},
    {TSA_NAME("telemetry may take at most " TSA_STR(TSA_TELEMETRY_LINE_PERCENT) " % of the device->host line, "
              "so that replies still get through: raise telemetry_decimation or tick_period_us, or use a faster "
              "baud_code, or clear telemetry_current (the G2 currents' " TSA_STR(TSA_TELEMETRY_CURRENT_BYTES) "-byte tail); the device also checks the rate it runs at now"),
     TSA_PARAM_BLOCK_GLOBAL, TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION, {0, 0}},
    {TSA_NAME("must be 25 (channel A, gain 128) or 27 (channel A, gain 64): the load cell is on channel A"),
     TSA_PARAM_BLOCK_ADAPTIVE, AD_HX711_PULSES, {0, 0}},
    {TSA_NAME("must be above 0 when enabled is 1: a loop allowed no correction corrects nothing"),
     TSA_PARAM_BLOCK_BEND, BD_LIMIT_DEG, {0, 0}},
};

uint8_t tsa_params_rule_count(void) { return (uint8_t)COUNT_OF(RULES); }

tsa_status_t tsa_params_rule_get(uint8_t index, tsa_param_rule_t *out)
{
    if (out == NULL) {
        return TSA_ERR_NULL;
    }
    if (index >= COUNT_OF(RULES)) {
        return TSA_ERR_RANGE;
    }
    TSA_ROM_COPY(out, &RULES[index], sizeof(*out));
    return TSA_OK;
}

static const tsa_param_field_t *block_fields(uint8_t block, uint8_t *count, size_t *size)
{
    switch (block) {
    case TSA_PARAM_BLOCK_GLOBAL:
        *count = (uint8_t)COUNT_OF(GLOBAL_FIELDS);
        *size = sizeof(tsa_params_global_t);
        return GLOBAL_FIELDS;
    case TSA_PARAM_BLOCK_CHANNEL:
        *count = (uint8_t)COUNT_OF(CHANNEL_FIELDS);
        *size = sizeof(tsa_params_channel_t);
        return CHANNEL_FIELDS;
    case TSA_PARAM_BLOCK_ADAPTIVE:
        *count = (uint8_t)COUNT_OF(ADAPTIVE_FIELDS);
        *size = sizeof(tsa_params_adaptive_t);
        return ADAPTIVE_FIELDS;
    case TSA_PARAM_BLOCK_BEND:
        *count = (uint8_t)COUNT_OF(BEND_FIELDS);
        *size = sizeof(tsa_params_bend_t);
        return BEND_FIELDS;
    default:
        *count = 0;
        *size = 0;
        return NULL;
    }
}

tsa_status_t tsa_params_block_size(uint8_t block, size_t *size)
{
    uint8_t count;
    if (size == NULL) {
        return TSA_ERR_NULL;
    }
    return block_fields(block, &count, size) == NULL ? TSA_ERR_RANGE : TSA_OK;
}

tsa_status_t tsa_params_field_count(uint8_t block, uint8_t *count)
{
    size_t size;
    if (count == NULL) {
        return TSA_ERR_NULL;
    }
    return block_fields(block, count, &size) == NULL ? TSA_ERR_RANGE : TSA_OK;
}

tsa_status_t tsa_params_field_get(uint8_t block, uint8_t index, tsa_param_field_t *out)
{
    uint8_t count;
    size_t size;
    const tsa_param_field_t *fields;
    if (out == NULL) {
        return TSA_ERR_NULL;
    }
    fields = block_fields(block, &count, &size);
    if (fields == NULL || index >= count) {
        return TSA_ERR_RANGE;
    }
    TSA_ROM_COPY(out, &fields[index], sizeof(*out));
    return TSA_OK;
}

tsa_status_t tsa_params_global_default(tsa_params_global_t *p)
{
    if (p == NULL) {
        return TSA_ERR_NULL;
    }
    memset(p, 0, sizeof(*p));
    p->supply_voltage_v = 12.0f;
    p->tick_period_us = 8000;
    p->telemetry_decimation = 1;
    p->lease_timeout_ms = 1000;
    p->baud_code = TSA_BAUD_1000000;
    /* The rig's sensors (tsa/rig.h): ADC0 reads the finger angle in deg, the ADS1115 the SPS-L225-HALS. */
    p->adc0_offset_v = TSA_RIG_FINGER_V_AT_0DEG;
    p->adc0_units_per_v = TSA_RIG_FINGER_MAX_DEG / (TSA_RIG_FINGER_V_AT_MAX_DEG - TSA_RIG_FINGER_V_AT_0DEG);
    p->sps_v_at_0mm = TSA_RIG_SPS_V_AT_0MM;
    p->sps_v_at_225mm = TSA_RIG_SPS_V_AT_RANGE;
    p->ads_data_rate = TSA_ADS_DR_128SPS;
    p->sensors_enabled = TSA_SENSOR_ADC0 | TSA_SENSOR_ADS1115;
    /* Heater cut-off: a 30 s heating estimate tripping above 11.8 V held (the identification
     * input tops at 11.5 V); a strain reading missing for half a second. */
    p->heater_tau_s = 30.0f;
    p->heater_cutoff_v = 11.8f;
    p->heater_strain_timeout_ms = 500;
    p->g2_cs_uv_per_a = TSA_RIG_G2_CS_UV_PER_A;
    return TSA_OK;
}

tsa_status_t tsa_params_channel_default(tsa_params_channel_t *p)
{
    if (p == NULL) {
        return TSA_ERR_NULL;
    }
    memset(p, 0, sizeof(*p));
    p->kp_v_per_rev = 0.27f;
    p->kff_v_per_rps = 0.0f;
    p->deadband_rev = 0.0f;
    p->max_effort_v = 12.0f;
    p->limit_min_rev = -30.0f;
    p->limit_max_rev = 30.0f;
    p->stall_effort_v = 6.0f;
    p->tsa_L0_m = 0.1884f; /* Table 2.2 */
    p->tsa_r0_m = 6.5e-4f;
    p->counts_per_rev = 2500;
    p->stall_time_ms = 1000;
    p->setpoint_space = TSA_SPACE_TURNS;
    p->enabled = 1;
    p->tsa_direction = 1;
    p->tsa_variable_radius = 0;
    /* Hold, then brake: coasting drops a load (the string unwinds), braking only slows the fall;
     * holding keeps it where it is for the next command, but unattended for a bounded time. */
    p->lease_action = TSA_LEASE_HOLD;
    p->lease_hold_ms = 30000;
    return TSA_OK;
}

tsa_status_t tsa_params_adaptive_default(tsa_params_adaptive_t *p)
{
    if (p == NULL) {
        return TSA_ERR_NULL;
    }
    memset(p, 0, sizeof(*p));
    /* The simulated rig (host/sim/plant_compliant.c, the ch. 4.5 motor with back-EMF): psi2 of its
     * nominal values; poles for the 8 ms tick the device holds (docs/adaptive.md, "On the device"). */
    p->psi21 = 9.21f * 9.7e-8f / 14.6e-3f;
    p->psi22 = 9.21f * 7.6e-6f / 14.6e-3f + 14.6e-3f;
    p->psi23 = 9.21f * 9.98e3f / 14.6e-3f;
    p->psi24 = 9.21f * 9.98e3f * 9.98e3f / (14.6e-3f * 11.7e3f);
    p->model_pole_per_s = 60.0f;
    p->aug_pole_per_s = 300.0f;  /* about the motor's own pole (b + Kt^2/R)/J at 8 ms: not cancelled */
    p->lambda0_per_s = 60.0f;
    p->gamma_a3 = 5e-5f;
    p->bound_factor = 4.0f;
    p->kp_v_per_rad = 0.5f;
    p->kff_v_s_per_rad = 9.21f * 7.6e-6f / 14.6e-3f + 14.6e-3f;
    p->hx711_n_per_count = (float)(1.0 / TSA_RIG_HX711_COUNTS_PER_N); /* the rig's load cell */
    p->hx711_offset_counts = 0.0f;
    p->sensor_timeout_ms = 300;
    p->controller = TSA_ADAPTIVE_MRAC;
    p->hx711_pulses = TSA_HX711_PULSES_MIN; /* channel A, gain 128 */
    return TSA_OK;
}

tsa_status_t tsa_params_bend_default(tsa_params_bend_t *p)
{
    if (p == NULL) {
        return TSA_ERR_NULL;
    }
    memset(p, 0, sizeof(*p));
    /* Off. When on: a pure integral loop (the IMU's 3.5 deg noise passes a proportional term
     * straight to the motors) that trims the steady error once the motors arrived, at most 10 deg. */
    p->ki_per_s = 1.0f;
    p->kp = 0.0f;
    p->limit_deg = 10.0f;
    p->settle_rev = 0.5f;
    p->stale_ms = 500; /* the driver's own silence limit (TSA_IMU_FAULT_SILENT): a host filling the ring
                        * keeps the main loop busy converting rows and delays the reports by ~0.1 s */
    p->settle_ms = 1500; /* the plant's lightly damped bend rings ~2.6 s after a step (ch. 2.2) */
    p->enabled = 0;
    return TSA_OK;
}

/* Field value as a float; *finite = 0 for a NaN/inf float field. */
static float field_value(const uint8_t *bytes, const tsa_param_field_t *f, int *finite)
{
    *finite = 1;
    switch (f->type) {
    case TSA_PARAM_T_F32: {
        float v;
        memcpy(&v, bytes + f->offset, sizeof(v));
        *finite = isfinite(v) ? 1 : 0;
        return v;
    }
    case TSA_PARAM_T_U8:
        return (float)bytes[f->offset];
    case TSA_PARAM_T_I8:
        return (float)(int8_t)bytes[f->offset];
    case TSA_PARAM_T_U16: {
        uint16_t v;
        memcpy(&v, bytes + f->offset, sizeof(v));
        return (float)v;
    }
    case TSA_PARAM_T_U32: {
        uint32_t v;
        memcpy(&v, bytes + f->offset, sizeof(v));
        return (float)v;
    }
    default:
        *finite = 0;
        return 0.0f;
    }
}

static tsa_status_t check_channel_rules(const tsa_params_channel_t *c, uint8_t *bad_field)
{
    if (!(c->limit_min_rev < c->limit_max_rev)) {
        *bad_field = CH_LIMIT_MAX;
        return TSA_ERR_PARAM;
    }
    if (c->stall_effort_v > c->max_effort_v) {
        *bad_field = CH_STALL_EFFORT;
        return TSA_ERR_PARAM;
    }
    if (c->tsa_direction != 1 && c->tsa_direction != -1) {
        *bad_field = CH_DIRECTION;
        return TSA_ERR_PARAM;
    }
    if (c->lease_action == TSA_LEASE_HOLD && c->lease_hold_ms == 0) {
        *bad_field = CH_LEASE_HOLD_MS;
        return TSA_ERR_PARAM;
    }
    return TSA_OK;
}

tsa_status_t tsa_params_validate(uint8_t block, const void *data, size_t len, uint8_t *bad_field)
{
    uint8_t count;
    uint8_t i;
    size_t size;
    const tsa_param_field_t *fields;
    if (bad_field == NULL) {
        return TSA_ERR_NULL;
    }
    *bad_field = TSA_NO_FIELD;
    if (data == NULL) {
        return TSA_ERR_NULL;
    }
    fields = block_fields(block, &count, &size);
    if (fields == NULL) {
        return TSA_ERR_RANGE;
    }
    if (len != size) {
        return TSA_ERR_SIZE;
    }
    for (i = 0; i < count; ++i) {
        tsa_param_field_t f;
        int finite;
        float v;
        TSA_ROM_COPY(&f, &fields[i], sizeof(f));
        v = field_value((const uint8_t *)data, &f, &finite);
        if (!finite) {
            *bad_field = i;
            return TSA_ERR_NAN;
        }
        if (v < f.min || v > f.max) {
            *bad_field = i;
            return TSA_ERR_RANGE;
        }
    }
    if (block == TSA_PARAM_BLOCK_ADAPTIVE) {
        tsa_params_adaptive_t a;
        memcpy(&a, data, sizeof(a));
        if (a.hx711_pulses == 26) {
            *bad_field = AD_HX711_PULSES;
            return TSA_ERR_PARAM;
        }
        return TSA_OK;
    }
    if (block == TSA_PARAM_BLOCK_BEND) {
        tsa_params_bend_t b;
        memcpy(&b, data, sizeof(b));
        if (b.enabled && !(b.limit_deg > 0.0f)) {
            *bad_field = BD_LIMIT_DEG;
            return TSA_ERR_PARAM;
        }
        return TSA_OK;
    }
    if (block == TSA_PARAM_BLOCK_CHANNEL) {
        tsa_params_channel_t c;
        memcpy(&c, data, sizeof(c));
        return check_channel_rules(&c, bad_field);
    }
    {
        tsa_params_global_t g;
        float span;
        memcpy(&g, data, sizeof(g));
        span = g.sps_v_at_225mm - g.sps_v_at_0mm;
        if (span < (float)SPS_MIN_SPAN_V && span > -(float)SPS_MIN_SPAN_V) {
            *bad_field = GL_SPS_V_225;
            return TSA_ERR_PARAM;
        }
        if (tsa_params_telemetry_fits(g.tick_period_us, g.telemetry_decimation, g.baud_code, g.telemetry_current) != TSA_OK) {
            *bad_field = TSA_PARAM_GLOBAL_TELEMETRY_DECIMATION;
            return TSA_ERR_PARAM;
        }
    }
    return TSA_OK;
}

uint8_t tsa_params_telemetry_bytes(uint8_t telemetry_current)
{
    return (uint8_t)(sizeof(tsa_msg_telemetry_t) + (telemetry_current ? sizeof(tsa_msg_telemetry_current_t) : 0u));
}

tsa_status_t tsa_params_telemetry_fits(uint16_t tick_period_us, uint16_t decimation, uint8_t baud_code,
                                       uint8_t telemetry_current)
{
    /* In integers, so that exactly TSA_TELEMETRY_LINE_PERCENT passes: frame_bits / period_us <=
     * percent / 100 x baud / 1e6, i.e. period_us >= frame_bits x 1e5 / (percent x kbaud). */
    uint32_t kbaud = tsa_params_baud(baud_code) / 1000u;
    uint32_t frame_bits = (uint32_t)((tsa_params_telemetry_bytes(telemetry_current) + TSA_FRAME_OVERHEAD) * 10u);
    uint32_t per = (uint32_t)TSA_TELEMETRY_LINE_PERCENT * kbaud;
    uint32_t min_period_us;
    if (kbaud == 0 || tick_period_us == 0) {
        return TSA_ERR_RANGE;
    }
    if (decimation == 0) {
        return TSA_OK;
    }
    min_period_us = (frame_bits * 100000u + per - 1u) / per;
    return (uint32_t)tick_period_us * decimation >= min_period_us ? TSA_OK : TSA_ERR_PARAM;
}

tsa_status_t tsa_params_telemetry_line_percent(uint16_t tick_period_us, uint16_t decimation, uint8_t baud_code,
                                               uint8_t telemetry_current, float *percent)
{
    uint32_t baud = tsa_params_baud(baud_code);
    if (percent == NULL) {
        return TSA_ERR_NULL;
    }
    *percent = 0.0f;
    if (baud == 0 || tick_period_us == 0) {
        return TSA_ERR_RANGE;
    }
    if (decimation != 0) {
        /* bits a second over bits the line carries a second, in percent */
        float frame_bits = (float)((tsa_params_telemetry_bytes(telemetry_current) + TSA_FRAME_OVERHEAD) * 10u);
        *percent = 100.0f * frame_bits * 1e6f / ((float)tick_period_us * (float)decimation * (float)baud);
    }
    return TSA_OK;
}

uint32_t tsa_params_baud(uint8_t baud_code)
{
    /* Comparisons, not a switch: GCC turns the switch into a lookup table, which avr-gcc places
     * in RAM (.data). */
    if (baud_code == TSA_BAUD_1000000) {
        return 1000000UL;
    }
    if (baud_code == TSA_BAUD_500000) {
        return 500000UL;
    }
    return baud_code == TSA_BAUD_250000 ? 250000UL : 0;
}
