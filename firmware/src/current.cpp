#include "current.h"

#include <util/atomic.h>

#include "motor.h"
#include "pins.h"
#include "tsa/messages.h"
#include "tsa/params.h"
#include "tsa/rig.h"

namespace {

// 5 V / 1024 per code / 16, in uV, x 1000 mA per A, x the PWM counts of full duty: divided by the
// CS gain in uV/A it is the mA per (code x 16) at full duty, K (i = dq * K / |duty|).
const uint32_t UV_Q4_X_MA_X_FULL_DUTY = (uint32_t)(5000000.0 / 1024.0 / 16.0 * 1000.0 * (PWM_TOP + 1u) + 0.5);
static_assert(UV_Q4_X_MA_X_FULL_DUTY / TSA_G2_CS_UV_PER_A_MIN <= 0xFFFFu, "K fits 16 bits at the lowest gain");
// The nominal offset as the ADC reads it on average: the AVR's conversion truncates (code =
// floor(V x 1024 / 5 V)), so a noisy line's mean code is half a code below V / LSB.
const uint16_t OFFSET_Q4_DEFAULT = (uint16_t)((TSA_RIG_G2_CS_OFFSET_UV * 1024.0 / 5000000.0 - 0.5) * 16.0 + 0.5);

uint16_t ma_q4_full_duty = (uint16_t)((UV_Q4_X_MA_X_FULL_DUTY + TSA_RIG_G2_CS_UV_PER_A / 2u) / TSA_RIG_G2_CS_UV_PER_A);
uint8_t g2;          // channels with a G2
uint8_t braked;      // channel's previous sample was taken at duty 0, awake
uint8_t settled;     // ... and the one before it: the CS line is at its offset
uint8_t have;        // channel has a current estimate
int16_t filtered_ma[TSA_NUM_CHANNELS];
uint16_t offset_q4[TSA_NUM_CHANNELS];

}  // namespace

namespace current {

void set_driver(uint8_t c, uint8_t driver)
{
    if (c >= TSA_NUM_CHANNELS) {
        return;
    }
    uint8_t bit = (uint8_t)(1u << c);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (driver == TSA_DRIVER_G2) {
            if (!(g2 & bit)) {
                offset_q4[c] = OFFSET_Q4_DEFAULT;
                have &= (uint8_t)~bit;
                braked &= (uint8_t)~bit;
                settled &= (uint8_t)~bit;
            }
            g2 |= bit;
        } else {
            g2 &= (uint8_t)~bit;
        }
    }
}

void set_gain(uint16_t uv_per_a)
{
    if (uv_per_a < TSA_G2_CS_UV_PER_A_MIN) {
        return;  // the validator's range: never reached
    }
    uint16_t k = (uint16_t)((UV_Q4_X_MA_X_FULL_DUTY + uv_per_a / 2u) / uv_per_a);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { ma_q4_full_duty = k; }
}

uint8_t g2_mask() { return g2; }

void on_sample(uint8_t c, uint16_t code, int16_t duty)
{
    uint8_t bit = (uint8_t)(1u << c);
    uint16_t q4 = (uint16_t)(code << 4);
    if (!(motor::g2_awake_mask() & bit)) {
        braked &= (uint8_t)~bit;  // asleep: the CS line says nothing about the offset
        settled &= (uint8_t)~bit;
        return;
    }
    if (duty == 0) {
        // braking: the CS line sits at its offset once the RC filter has settled (from the third
        // braking sample running: after a drive, or after a sleep in which the line fell)
        if (settled & bit) {
            offset_q4[c] = (uint16_t)(offset_q4[c] + (((int16_t)(q4 - offset_q4[c])) >> FW_CURRENT_OFFSET_SHIFT));
        }
        if (braked & bit) {
            settled |= bit;
        }
        braked |= bit;
        return;
    }
    braked &= (uint8_t)~bit;
    settled &= (uint8_t)~bit;
    uint16_t d = (uint16_t)(duty < 0 ? -duty : duty);
    if (d < FW_CURRENT_MIN_DUTY) {
        return;
    }
    if (d > PWM_TOP + 1u) {
        d = PWM_TOP + 1u;
    }
    int32_t ma = (int32_t)((int16_t)(q4 - offset_q4[c])) * (int32_t)ma_q4_full_duty / (int16_t)d;
    if (duty < 0) {
        ma = -ma;
    }
    if (ma > 30000) {
        ma = 30000;
    } else if (ma < -30000) {
        ma = -30000;
    }
    if (!(have & bit)) {
        filtered_ma[c] = (int16_t)ma;
        have |= bit;
    } else {
        filtered_ma[c] = (int16_t)(filtered_ma[c] + (((int16_t)ma - filtered_ma[c]) >> FW_CURRENT_FILTER_SHIFT));
    }
}

int16_t milliamps(uint8_t c)
{
    int16_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        v = ((g2 & have) >> c) & 1u ? filtered_ma[c] : (int16_t)TSA_TELEMETRY_NONE;
    }
    return v;
}

uint16_t offset_code_q4(uint8_t c)
{
    uint16_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = offset_q4[c]; }
    return v;
}

}  // namespace current
