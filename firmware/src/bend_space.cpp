#include "bend_space.h"

#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "control_internal.h"
#include "tsa/manipulator.h"

namespace bend {

namespace {
const float SAFE_BEND_RAD = (float)(M_PI / 3.0);
const float TWO_PI = (float)(2.0 * M_PI);
const float ALPHA_MIN = (float)(-M_PI / 6.0);  // the inverse's domain: [-pi/6, 11 pi/6)
const int32_t EXPONENT_BITS = 0x7F800000L;

inline int32_t bits_of(float v)
{
    int32_t b;
    memcpy(&b, &v, sizeof(b));
    return b;
}

// The prepared inverse of the string the plan was made for (channel 0's L0, r0 and radius model,
// the three twist directions); remade when a row finds them changed.
tsa_manip_inverse3_plan_t plan;
float plan_r0_m;
bool plan_ready;

bool plan_matches(const tsa_params_channel_t ch[TSA_NUM_CHANNELS])
{
    // the same bits (integer compares): a row costs no float compare for it
    return plan_ready && bits_of(plan.L0_m) == bits_of(ch[0].tsa_L0_m) && bits_of(plan_r0_m) == bits_of(ch[0].tsa_r0_m) &&
           plan.variable_radius == ch[0].tsa_variable_radius && plan.direction[0] == ch[0].tsa_direction &&
           plan.direction[1] == ch[1].tsa_direction && plan.direction[2] == ch[2].tsa_direction;
}

tsa_status_t make_plan(const tsa_params_channel_t ch[TSA_NUM_CHANNELS])
{
    // The three TSAs share channel 0's string (the model's identical TSAs); each its own twist direction.
    tsa_manip_params_t p;
    arm_params(ch, &p);
    const int8_t direction[3] = {ch[0].tsa_direction, ch[1].tsa_direction, ch[2].tsa_direction};
    plan_ready = false;
    tsa_status_t st = tsa_manip_inverse3_prepare(&p, direction, &plan);
    if (st == TSA_OK) {
        plan_r0_m = ch[0].tsa_r0_m;
        plan_ready = true;
    }
    return st;
}
}  // namespace

tsa_status_t mask_of(uint8_t mask, const tsa_params_channel_t ch[TSA_NUM_CHANNELS], uint8_t *bend_mask,
                     uint8_t *bad_channel)
{
    uint8_t in_space = 0;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if ((mask & (1u << c)) && ch[c].setpoint_space == TSA_SPACE_BEND) {
            in_space |= (uint8_t)(1u << c);
        }
    }
    *bend_mask = 0;
    if (in_space == 0) {
        return TSA_OK;
    }
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        bool arm = (FW_BEND_MASK & (1u << c)) != 0;
        bool ok = arm ? ((mask & (1u << c)) && ch[c].setpoint_space == TSA_SPACE_BEND)
                      : !(in_space & (1u << c));
        if (!ok) {
            *bad_channel = c;
            return TSA_ERR_STATE;
        }
    }
    *bend_mask = FW_BEND_MASK;
    return TSA_OK;
}

tsa_status_t to_turns(const tsa_params_channel_t ch[TSA_NUM_CHANNELS], float beta_rad, float alpha_rad,
                      float turns[3], bool *clamped)
{
    // Float bits (memcpy): the range tests of a row are integer compares (a float compare is a
    // library call on the AVR); a non-negative float's bits order as the float does.
    int32_t ob = bits_of(beta_rad), oa = bits_of(alpha_rad);
    if ((ob & EXPONENT_BITS) == EXPONENT_BITS || (oa & EXPONENT_BITS) == EXPONENT_BITS) {
        return TSA_ERR_NAN;  // NaN or infinity
    }
    *clamped = false;
    if (ob < 0) {
        *clamped = ob != INT32_MIN;  // -0 is 0
        beta_rad = 0.0f;
    } else if (ob > bits_of(SAFE_BEND_RAD)) {
        beta_rad = SAFE_BEND_RAD;
        *clamped = true;
    }
    bool in_range = oa < 0 ? (oa & INT32_MAX) <= bits_of(-ALPHA_MIN) : oa < bits_of(ALPHA_MIN + TWO_PI);
    if (!in_range) {
        alpha_rad -= TWO_PI * floorf((alpha_rad - ALPHA_MIN) / TWO_PI);
        if (alpha_rad < ALPHA_MIN || alpha_rad >= ALPHA_MIN + TWO_PI) {
            alpha_rad = ALPHA_MIN;  // rounding at the wrap
        }
    }
    if (!plan_matches(ch)) {
        tsa_status_t st = make_plan(ch);
        if (st != TSA_OK) {
            return st;
        }
    }
    return tsa_manip_inverse3_turns(&plan, beta_rad, alpha_rad, turns);
}

void flag_clamped()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < 3; ++c) {
            control::internal::state[c].faults |= TSA_FAULT_SP_CLAMPED;
        }
    }
}

}  // namespace bend
