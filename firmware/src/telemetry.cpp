// The telemetry frame of each decimation period, built in the wire layout (counts, effort in mV by
// an integer multiply) and queued in the TX ring (uart::write_unsolicited) by the tick interrupt
// right after the tick's work and timing (control.cpp), so a main loop busy with stream commands
// for a few ticks does not make it skip frames, and no frame is kept in RAM.
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "control_internal.h"
#include "current.h"
#include "imu.h"
#include "models.h"
#include "sensors.h"
#include "uart.h"

using namespace control::internal;

namespace control {
namespace internal {
uint32_t telemetry_dropped;
}  // namespace internal
}  // namespace control

namespace {

// Last conversions of the sensor readings to the frame's compact fields (telemetry_params_locked
// invalidates them): a reading that did not change since the previous frame is not converted
// again.
struct SensorMemo {
    uint8_t valid;          // the keys below describe the conversions held
    uint8_t ads_valid_key;  // Raw.ads_valid of the held length
    uint16_t adc0_key;      // Raw.adc0_code, bit 15 set when Raw.adc0_valid
    uint16_t ads_key;       // Raw.ads_code
    int16_t adc0_centi;
    uint16_t length_centi;
};
SensorMemo sensor_memo;
const tsa_params_global_t *global_params;  // the active global block (sensor transfer functions)
uint16_t ms_per_tick_q8;                   // tick period in ms x 256 (the IMU report's age)

int16_t centi(float v);

// The telemetry frame of this tick, in the wire layout (the tick's own integers; effort in mV by
// an integer multiply; sensor fields converted only when their reading changed).
__attribute__((noinline)) void build_telemetry(tsa_msg_telemetry_t *out)  // its own frame: fewer spills
{
    tsa_msg_telemetry_t &t = *out;
    t.tick = ticks;
    const ChannelState *s = state;
    const control::ChannelGains *g = gains;
    int32_t *sp = t.setpoint_counts, *pos = t.measured_counts;
    int16_t *mv = t.effort_mv;
    uint8_t *faults = t.faults;
    uint8_t drive = 0;
    static_assert(TSA_DRIVE_BITS * TSA_NUM_CHANNELS == 8, "the drive states fill one byte");
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c, ++s, ++g) {
        *sp++ = s->setpoint;
        *pos++ = s->position;
        // |duty| <= 800, mv_per_duty_q16 <= 37.5 mV x 65536 (30 V): the product fits 32 bits,
        // and >> 16 is a byte move
        *mv++ = (int16_t)(((int32_t)s->duty * g->mv_per_duty_q16 + 0x8000L) >> 16);
        *faults++ = (uint8_t)s->faults;  // bits 0-7 (STATUS carries DRIVER)
        // constant shifts (a shift by 2c is a loop here): channel c ends in bits 2c+1..2c
        drive = (uint8_t)((drive >> TSA_DRIVE_BITS) | (s->drive << (8 - TSA_DRIVE_BITS)));
    }
    t.drive = drive;
    sensors::Raw r;
    sensors::sample(&r);
    SensorMemo &m = sensor_memo;
    uint16_t adc0_key = (uint16_t)(r.adc0_code | (r.adc0_valid ? 0x8000u : 0u));
    if (!m.valid || m.adc0_key != adc0_key) {
        m.adc0_key = adc0_key;
        m.adc0_centi = centi(sensors::adc0_value(r, *global_params));
    }
    uint8_t ads_valid = r.ads_valid ? 1 : 0;
    if (!m.valid || m.ads_key != (uint16_t)r.ads_code || m.ads_valid_key != ads_valid) {
        m.ads_key = (uint16_t)r.ads_code;
        m.ads_valid_key = ads_valid;
        float mm = sensors::length_mm(r, *global_params);
        m.length_centi = isnan(mm) ? (uint16_t)TSA_TELEMETRY_NONE_U
                                   : (uint16_t)lrintf(mm <= 0.0f ? 0.0f : (mm >= 655.34f ? 65534.0f : mm * 100.0f));
    }
    m.valid = 1;
    // FSR codes packed 10 bits each, least significant byte first (messages.h): bits 0-9, 10-19,
    // 20-29; bit 31: not all three sampled yet, or off. Byte by byte (a 32-bit shift by 10 or 20
    // is a loop here).
    uint16_t f0 = r.fsr_code[0] & 0x3FFu, f1 = r.fsr_code[1] & 0x3FFu, f2 = r.fsr_code[2] & 0x3FFu;
    t.fsr_codes[0] = (uint8_t)f0;
    t.fsr_codes[1] = (uint8_t)((f0 >> 8) | (f1 << 2));
    t.fsr_codes[2] = (uint8_t)((f1 >> 6) | (f2 << 4));
    t.fsr_codes[3] = (uint8_t)((f2 >> 4) | (r.fsr_valid != 0x07u ? 0x80u : 0u));
    t.sensor_adc0_centi = m.adc0_centi;
    t.length_centi_mm = m.length_centi;
    models::Telemetry model;
    models::telemetry_sample(&model);
    t.hyst_desired_centi = centi(model.hyst_desired);
    t.hyst_predicted_centi = centi(model.hyst_predicted);
    imu::Angles a;
    imu::angles(&a);
    if (a.valid) {
        t.imu_roll_centideg = a.roll;
        t.imu_pitch_centideg = a.pitch;
        t.imu_yaw_centideg = a.yaw;
        uint32_t age_ticks = ticks - a.sample_tick;
        uint32_t age_ms = age_ticks >= 255u ? 255u : (age_ticks * ms_per_tick_q8) >> 8;  // tick >= 1 ms
        t.imu_age_ms = (uint8_t)(age_ms >= 255u ? 255u : age_ms);
    } else {
        t.imu_roll_centideg = t.imu_pitch_centideg = t.imu_yaw_centideg = (int16_t)TSA_TELEMETRY_NONE;
        t.imu_age_ms = 255u;
    }
}

// Telemetry's compact form: hundredths, saturated to the int16 range, NaN -> TSA_TELEMETRY_NONE.
int16_t centi(float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof(bits));
    if ((bits & 0x7FFFFFFFUL) > 0x7F800000UL) {  // NaN (isnan is a library call here)
        return (int16_t)TSA_TELEMETRY_NONE;
    }
    v *= 100.0f;
    return (int16_t)lrintf(v > 32767.0f ? 32767.0f : (v < -32767.0f ? -32767.0f : v));
}


}  // namespace

namespace control {
namespace internal {

void telemetry_params_locked(const tsa_params_global_t *g)
{
    global_params = g;
    ms_per_tick_q8 = (uint16_t)(((uint32_t)g->tick_period_us * 256u + 500u) / 1000u);
    sensor_memo.valid = 0;  // new transfer functions
}

__attribute__((noinline)) void send_telemetry()
{
    // The frame and, with telemetry_current, its current tail right after it (messages.h).
    struct {
        tsa_msg_telemetry_t base;
        tsa_msg_telemetry_current_t current;
    } frame;
    static_assert(offsetof(decltype(frame), current) == sizeof(tsa_msg_telemetry_t), "the tail follows the frame");
    build_telemetry(&frame.base);
    uint8_t len = (uint8_t)sizeof(frame.base);
    if (global_params->telemetry_current) {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            frame.current.current_ma[c] = current::milliamps(c);
        }
        len = (uint8_t)sizeof(frame);
    }
    // Never the room held for a command's reply (uart::claim_reply_room): on a saturated line
    // replies still go out and telemetry frames are dropped (counted, DIAG.telemetry_dropped).
    if (!uart::write_unsolicited(TSA_MSG_ID_TELEMETRY, (const uint8_t *)&frame, len, 0)) {
        telemetry_dropped++;
    }
}

}  // namespace internal
}  // namespace control
