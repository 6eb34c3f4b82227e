#include "bend_loop.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <util/atomic.h>

#include "bend_space.h"
#include "commands.h"
#include "control_internal.h"
#include "hostlink.h"
#include "tsa/manipulator.h"

namespace bend_loop {

int32_t offset_counts[3];

namespace {

const float CENTIDEG_TO_RAD = (float)(M_PI / 18000.0);
const float RAD_TO_CENTIDEG = (float)(18000.0 / M_PI);
const float DEG_TO_RAD = (float)(M_PI / 180.0);

// Flag bits beside the TSA_BEND_LOOP_* state bits (the fault bits are latched in `faults`).
const uint8_t ARMED = 0x80;  // a bending setpoint drives the arm since the last reset
// The desired bend moving more than this between two reports (0.01 deg) is a new target: 0.5 deg
// in 10 ms, so a ramp slower than 50 deg/s keeps its correction.
const int16_t NEW_TARGET_CENTIDEG = 50;
// Below this bend the arm is straight for the loop: the inverse is not continuous at the straight
// arm (which TSAs take the slack depends on the direction) and the direction is undefined, so a
// desired bend below it is left to the open loop and a corrected one is kept at least this long.
const float STRAIGHT_RAD = (float)(2.0 * M_PI / 180.0);
// A correction this close to limit_deg is at it: a vector scaled to the limit can come out a
// few float roundings short of it.
const float SATURATED_FRACTION = 0.9999f;

tsa_params_bend_t prm;
float integral[2];        // rad, bend-plane x, y
uint32_t last_tick;       // sample tick of the last report used (or of arming: the stale clock)
int16_t shown[4];         // correction x, y and error x, y, 0.01 deg (GET_BEND_LOOP)
uint16_t updates;
uint16_t settled_ticks;   // ticks the motors have been within settle_rev since the target changed (saturating)
uint8_t flags;            // TSA_BEND_LOOP_ACTIVE | INTEGRATING | SATURATED, ARMED
uint8_t faults;           // TSA_BEND_LOOP_FAULT_* latched

#if TSA_FW_IMU
int16_t last_desired[2];  // the desired bend-plane x, y of the last report, 0.01 deg: a step is a new target

int16_t centideg(float rad)
{
    float v = rad * RAD_TO_CENTIDEG;
    return (int16_t)lrintf(v > 32000.0f ? 32000.0f : (v < -32000.0f ? -32000.0f : v));
}

#endif

// The correction into the held targets, then zero (the arm stays where it is).
void fold()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < 3; ++c) {
            control::internal::state[c].hold += offset_counts[c];
            offset_counts[c] = 0;
        }
    }
    integral[0] = integral[1] = 0.0f;
    settled_ticks = 0;
    memset(shown, 0, sizeof(shown));
    flags = (uint8_t)(flags & ARMED);
}

#if TSA_FW_IMU

void latch(uint8_t fault)
{
    fold();
    control::flush_setpoints();  // streaming channels hold where they are
    faults |= fault;
    flags = 0;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < 3; ++c) {
            control::internal::state[c].faults |= TSA_FAULT_MODEL;
        }
    }
}

// The arm's three channels in the bend space, driving, no latched fault.
bool arm_runs()
{
    for (uint8_t c = 0; c < 3; ++c) {
        if (commands::params_channel[c].setpoint_space != TSA_SPACE_BEND) {
            return false;
        }
        const control::internal::ChannelState &s = control::internal::state[c];
        if ((s.faults & TSA_FAULTS_LATCHED) || s.drive != TSA_DRIVE_RUNNING) {
            return false;
        }
    }
    return true;
}

// The open-loop targets, whether every arm motor is within settle_rev of its corrected target,
// and the forward model's bend of the targets (channel 0's string, as to_turns). A function of
// its own (as offsets_for) so that its frame is gone before the inverse's: the stack margin.
__attribute__((noinline)) bool desired_bend(int32_t hold[3], bool *arrived, float *beta_d, float *alpha_d)
{
    const tsa_params_channel_t *ch = commands::params_channel;
    int32_t pos[3];
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < 3; ++c) {
            hold[c] = control::internal::state[c].hold;
            pos[c] = control::internal::state[c].position - offset_counts[c];
        }
    }
    tsa_manip_params_t p;
    bend::arm_params(ch, &p);
    float theta[3];
    *arrived = true;
    for (uint8_t c = 0; c < 3; ++c) {
        const control::ChannelGains &g = control::internal::gains[c];
        theta[c] = (float)hold[c] * g.inv_cpr * (float)(2.0 * M_PI);
        if (prm.settle_rev > 0.0f && fabsf((float)(pos[c] - hold[c]) * g.inv_cpr) > prm.settle_rev) {
            *arrived = false;
        }
    }
    float c_res;
    return tsa_manip_forward3(&p, theta, alpha_d, &c_res, beta_d) == TSA_OK;
}

// The counts to add to the held targets for the bend moving from (beta_d, alpha_d) to the
// bend-plane point (tx, ty): the inverse's change between the two, so that no correction leaves
// the targets exactly as the open loop set them (the inverse is not continuous at the straight
// arm: its round trip through the forward model is not the identity there); the corrected
// targets within the soft limits. *clamped: the corrected bend was beyond pi/3.
__attribute__((noinline)) bool offsets_for(const int32_t hold[3], float beta_d, float alpha_d, float tx, float ty,
                                           int32_t offset[3], bool *clamped)
{
    float base[3], turns[3];
    bool base_clamped = false;
    if (bend::to_turns(commands::params_channel, beta_d, alpha_d, base, &base_clamped) != TSA_OK ||
        bend::to_turns(commands::params_channel, sqrtf(tx * tx + ty * ty), atan2f(ty, tx), turns, clamped) != TSA_OK) {
        return false;
    }
    for (uint8_t c = 0; c < 3; ++c) {
        const control::ChannelGains &g = control::internal::gains[c];
        int32_t t = hold[c] + lrintf((turns[c] - base[c]) * g.cpr);
        t = t > g.limit_max_counts ? g.limit_max_counts : (t < g.limit_min_counts ? g.limit_min_counts : t);
        offset[c] = t - hold[c];
    }
    return true;
}

// One IMU report (its bend and direction, 0.01 deg, dt_ticks after the one before).
void update(int16_t bend, int16_t direction, uint32_t dt_ticks)
{
    int32_t hold[3];
    bool arrived = true;
    float alpha_d = 0.0f, beta_d = 0.0f;
    if (!desired_bend(hold, &arrived, &beta_d, &alpha_d)) {
        return;  // no model bend (a target outside the model): the correction stays
    }
    uint32_t period_us = commands::params_global.tick_period_us;
    float dx = beta_d * cosf(alpha_d), dy = beta_d * sinf(alpha_d);
    int16_t qx = centideg(dx), qy = centideg(dy);
    if (abs(qx - last_desired[0]) > NEW_TARGET_CENTIDEG || abs(qy - last_desired[1]) > NEW_TARGET_CENTIDEG ||
        beta_d < STRAIGHT_RAD) {
        settled_ticks = 0;  // a new target starts from the open loop
        integral[0] = integral[1] = 0.0f;
    }
    last_desired[0] = qx;
    last_desired[1] = qy;
    // Time counts while the motors are within settle_rev (the ringing after they arrive); a
    // motor pulled out of the band by the arm pauses it and the integration, it does not reset.
    if (arrived && settled_ticks < 0xFFFFu - dt_ticks) {
        settled_ticks = (uint16_t)(settled_ticks + dt_ticks);
    }
    bool straight = beta_d < STRAIGHT_RAD;
    bool settled = arrived && !straight && (uint32_t)settled_ticks * period_us >= (uint32_t)prm.settle_ms * 1000u;
    float beta_m = (float)bend * CENTIDEG_TO_RAD, alpha_m = (float)direction * CENTIDEG_TO_RAD;
    float ex = dx - beta_m * cosf(alpha_m), ey = dy - beta_m * sinf(alpha_m);
    float limit = prm.limit_deg * DEG_TO_RAD;
    float step = prm.ki_per_s * (float)dt_ticks * (float)period_us * 1e-6f;
    float ix = integral[0], iy = integral[1];
    bool saturated = false;
    if (settled) {
        ix += step * ex;
        iy += step * ey;
        float n = sqrtf(ix * ix + iy * iy);
        if (n > limit) {
            ix *= limit / n;
            iy *= limit / n;
            saturated = true;  // the integral pushes beyond the limit (its length after scaling may round below it)
        }
    }
    float kp = straight ? 0.0f : prm.kp;
    float ux = ix + kp * ex, uy = iy + kp * ey;
    float un = sqrtf(ux * ux + uy * uy);
    saturated = saturated || un >= limit * SATURATED_FRACTION;
    if (un > limit) {
        ux *= limit / un;
        uy *= limit / un;
    }
    int32_t offset[3] = {0, 0, 0};
    if (ux != 0.0f || uy != 0.0f) {
        bool clamped = false;
        float tx = dx + ux, ty = dy + uy, tn = sqrtf(tx * tx + ty * ty);
        if (tn < STRAIGHT_RAD) {
            tx = tn > 0.0f ? tx * (STRAIGHT_RAD / tn) : dx;
            ty = tn > 0.0f ? ty * (STRAIGHT_RAD / tn) : dy;
        }
        if (!offsets_for(hold, beta_d, alpha_d, tx, ty, offset, &clamped)) {
            return;
        }
        if (clamped) {
            saturated = true;  // beyond pi/3: this step's integration is not kept (no wind-up)
            ix = integral[0];
            iy = integral[1];
        }
    }
    integral[0] = ix;
    integral[1] = iy;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { memcpy(offset_counts, offset, sizeof(offset_counts)); }
    shown[0] = centideg(ux);
    shown[1] = centideg(uy);
    shown[2] = centideg(ex);
    shown[3] = centideg(ey);
    updates++;
    flags = (uint8_t)((flags & ARMED) | TSA_BEND_LOOP_ACTIVE | (settled ? TSA_BEND_LOOP_INTEGRATING : 0) |
                      (saturated ? TSA_BEND_LOOP_SATURATED : 0));
}
#endif

}  // namespace

void apply(const tsa_params_bend_t &p)
{
    fold();
    flags = 0;
    prm = p;
}

const tsa_params_bend_t &params() { return prm; }

void on_bend_command(bool stream)
{
    if (stream && control::internal::state[0].mode != TSA_SP_MODE_STREAM) {
        fold();  // a new stream starts from the open-loop targets
    }
    if (!(flags & ARMED)) {
        flags |= ARMED;
        last_tick = control::tick_count();  // the stale clock starts now
    }
}

uint8_t latched() { return faults; }

void reset()
{
    fold();
    flags = 0;
}

void clear_faults(uint8_t mask, uint8_t keep)
{
    if (mask & FW_BEND_MASK) {
        reset();
        if (keep == 0) {
            faults = 0;
        }
    }
}

void poll()
{
#if TSA_FW_IMU
    if (!prm.enabled || faults) {
        return;
    }
    if (!(flags & ARMED) || !arm_runs()) {
        if (flags) {
            reset();  // left the space, stopped, or not yet driven by a bending setpoint
        }
        return;
    }
    uint32_t now = control::tick_count();
    int16_t bend = 0, direction = 0;
    uint32_t sample_tick;
    bool fresh;
    {
        imu::Angles a;
        imu::angles(&a);
        if (!(a.state & TSA_IMU_ENABLED)) {
            latch(TSA_BEND_LOOP_FAULT_ABSENT);
            return;
        }
        sample_tick = a.sample_tick;
        fresh = a.valid && (int32_t)(sample_tick - last_tick) > 0 && imu::tip(a, &bend, &direction);
    }
    if (fresh) {
        uint32_t dt = sample_tick - last_tick;
        uint32_t stale_ticks = (uint32_t)prm.stale_ms * 1000u / commands::params_global.tick_period_us;
        update(bend, direction, dt > stale_ticks ? stale_ticks : dt);
        last_tick = sample_tick;
        return;
    }
    if ((uint32_t)(now - last_tick) * commands::params_global.tick_period_us > (uint32_t)prm.stale_ms * 1000u) {
        latch(TSA_BEND_LOOP_FAULT_STALE);
    }
#endif
}

void report(tsa_msg_bend_loop_t *out)
{
    memset(out, 0, sizeof(*out));
    out->correction_centideg[0] = shown[0];
    out->correction_centideg[1] = shown[1];
    out->error_centideg[0] = shown[2];
    out->error_centideg[1] = shown[3];
    out->updates = updates;
    out->state = (uint8_t)((flags & ~ARMED) | faults | (prm.enabled ? TSA_BEND_LOOP_ENABLED : 0));
}

}  // namespace bend_loop

namespace commands {

void cmd_get_bend_loop(const Payload &)
{
    bend_loop::report(&hostlink::out.bend_loop);
    hostlink::reply(TSA_MSG_ID_BEND_LOOP, &hostlink::out.bend_loop, sizeof(hostlink::out.bend_loop));
}

}  // namespace commands
