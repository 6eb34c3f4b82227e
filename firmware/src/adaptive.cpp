// The adaptive space (adaptive.h).
#include "adaptive.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "commands.h"
#include "config.h"
#include "control.h"
#include "hostlink.h"
#include "hx711.h"
#include "models.h"
#include "pins.h"
#include "sensors.h"

extern "C" {
#include "tsa/adaptive.h"
#include "tsa/adaptive_device.h"
#include "tsa/coil.h"
}

#if TSA_FW_ADAPTIVE

namespace adaptive {

uint8_t bound_channel = TSA_NO_FIELD;

namespace {

const float TWO_PI_F = 6.28318531f;
const float ADS_VOLTS_PER_CODE = 6.144f / 32768.0f;

tsa_params_adaptive_t prm;
// The estimator, the MRAC state and their configuration live in memory the models lend (models::lend_tcs_memory, the
// TCS table's while no TCS model is committed): taken at the first start, given back when the
// channel leaves the adaptive space.
const uint16_t ADAPTIVE_STACK_BYTES = 520;
// The least-squares stage (tsa_est_update: ~49,000 cycles) runs every EST_DECIMATION-th tick on the
// mean voltage of those ticks, with the tick period times EST_DECIMATION (its Lambda(s) poles are
// 1 and 2 1/s); stage 1, which the controller needs, runs every tick (~5,000 cycles).
const uint8_t EST_DECIMATION = 4;
struct Work {
    tsa_est_t est;
    tsa_mrac_t mrac;
    tsa_est_params_t ep;            // configured at the start (tsa/adaptive_device.h)
    tsa_mrac_params_t mp;
    tsa_reference_params_t rp;
    tsa_est_t est_next;             // the updates' new states (tsa_*_update_ws: not on the stack)
    tsa_stage1_t fast;              // stage 1 at the tick (the controller's Fz/KL)
    float v_sum;                    // voltage summed over the ticks since the last LS update
    uint8_t est_count;
    tsa_mrac_t mrac_next;
    float xd[3];                    // desired length now and the two ticks before
    float volts;                    // applied over the last tick
    float theta_m;                  // reference model output
    int32_t prev_position;
    uint32_t cycles_sum;            // timer-1 counts of the running ticks since the last report
    uint16_t cycles_max, cycles_count;
    float err_sum, err_max;         // |X - Xd| over the same ticks
    uint8_t history;                // streamed samples in xd (0..3)
    // The running tick's own stack: the estimator and the MRAC (about 400 B deep with the float
    // library) run on it, so their depth does not add to the main stack the tick nests on.
    uint8_t stack[ADAPTIVE_STACK_BYTES];
};
Work *work;
// what models::lend_tcs_memory can lend: the TCS table (tsa_coil_lut_fixed_t; models.h)
static_assert(sizeof(Work) <= sizeof(tsa_coil_lut_fixed_t), "the adaptive state fits the TCS table's memory");
#define est (work->est)
#define mrac (work->mrac)

struct Channel {
    float L0_m, w_m, v_max, rad_per_count, duty_per_volt, dt_s;
    float mm_per_code, mm_at_zero;  // SPS-L225 through the ADS1115
    float length_m, force_N;
    uint32_t length_tick;           // tick of the last new length sample
    uint16_t ads_samples;
    uint16_t timeout_ticks;
    uint8_t state;                  // TSA_ADAPTIVE_*
    uint8_t check;
    uint8_t starting;               // a desired length arrived in IDLE: initialise in the next tick
    uint8_t last_check;             // start_check's last answer (the NAK of a refused stream row)
};
Channel ch;

// Filter states at rest for the samples now (the Lambda filters of a constant u: y = u/l1, x = u/(l1 l2)).
void filters_at_rest(const tsa_est_params_t &ep, float volts, float theta, float f1, float f2)
{
    const float u[4] = {volts, theta, f1, f2};
    for (uint8_t i = 0; i < 4; ++i) {
        est.filt[2 * i] = u[i] / ep.lambda1;
        est.filt[2 * i + 1] = u[i] / (ep.lambda1 * ep.lambda2);
    }
    est.prev_theta_rad = theta;
    est.prev_f1_m = f1;
    est.prev_f2_m = f2;
}

// The first tick with a desired length: estimator and MRAC from the state the channel is in.
__attribute__((noinline)) bool start_now(float theta)
{
    tsa_est_params_t &ep = work->ep;
    tsa_mrac_params_t &mp = work->mp;
    if (tsa_adaptive_est_config(ch.L0_m, ch.w_m, &ep) != TSA_OK ||
        tsa_est_init(&est, &ep, ch.dt_s * EST_DECIMATION) != TSA_OK ||
        tsa_stage1_init(&work->fast, &ep, ch.dt_s) != TSA_OK ||
        tsa_adaptive_mrac_config(&prm, ch.v_max, &mp) != TSA_OK ||
        tsa_adaptive_reference_config(&prm, ch.L0_m, ch.w_m, &work->rp) != TSA_OK) {
        return false;
    }
    // the initial estimates (a saved run's) and the MRAC from their matching parameters
    est.psi2[0] = prm.psi21;
    est.psi2[1] = prm.psi22;
    est.psi2[2] = prm.psi23;
    est.psi2[3] = prm.psi24;
    float star[6];
    if (tsa_adaptive_ideal_alpha(&prm, star) != TSA_OK) {
        return false;
    }
    for (uint8_t i = 0; i < 6; ++i) {
        float a = star[i];
        mp.alpha0[i] = a < mp.alpha_min[i] ? mp.alpha_min[i] : (a > mp.alpha_max[i] ? mp.alpha_max[i] : a);
    }
    if (tsa_mrac_init(&mrac, &mp, ch.dt_s) != TSA_OK) {
        return false;
    }
    for (uint8_t i = 0; i < 6; ++i) {
        mp.alpha0[i] = 0.0f;  // alpha0 is read by the init only; the tick's copy keeps the box
    }
    float fs = 0.0f, fz = 0.0f, f1 = 0.0f, f2 = 0.0f;
    if (tsa_stage1_update(&work->fast, &ep, theta, ch.length_m, &fs, &fz) != TSA_OK ||
        tsa_stage1_update(&est.stage1, &ep, theta, ch.length_m, &fs, &fz) != TSA_OK ||
        tsa_adaptive_regressors(&ep.geom, theta, ch.length_m, fz, &f1, &f2) != TSA_OK) {
        return false;
    }
    work->v_sum = 0.0f;
    work->est_count = 0;
    filters_at_rest(ep, work->volts, theta, f1, f2);
    // the model at rest at the angle now: z = theta_m = theta (d1 = d2), w2 = theta/lambda0, w1 = v/lambda0
    mrac.model[0] = theta;
    mrac.model[1] = theta;
    mrac.w2 = theta / prm.lambda0_per_s;
    mrac.w1 = (work->volts - mrac.alpha[4] * f1 - mrac.alpha[5] * f2) / prm.lambda0_per_s;
    work->theta_m = theta;
    return true;
}


// The running tick's steps (on the adaptive stack, drive_on_own_stack): stage 1 and f1, f2 every
// tick, the least squares every EST_DECIMATION-th; the reference; the controller.
__attribute__((noinline)) tsa_status_t estimate(float theta, float *fs, float *f1, float *f2)
{
    const tsa_est_params_t &ep = work->ep;
    float fz = 0.0f;
    tsa_status_t st = tsa_stage1_update(&work->fast, &ep, theta, ch.length_m, fs, &fz);
    if (st == TSA_OK) {
        st = tsa_adaptive_regressors(&ep.geom, theta, ch.length_m, fz, f1, f2);
    }
    work->v_sum += work->volts;
    if (st == TSA_OK && ++work->est_count >= EST_DECIMATION) {
        st = tsa_est_update_ws(&est, &work->est_next, &ep, work->v_sum / (float)EST_DECIMATION, theta, ch.length_m);
        work->v_sum = 0.0f;
        work->est_count = 0;
    }
    return st;
}

__attribute__((noinline)) tsa_status_t reference(float fs, float *r)
{
    tsa_reference_t ref;
    float xd_dot = 0.0f, xd_ddot = 0.0f;
    if (work->history >= 2u) {
        xd_dot = (work->xd[0] - work->xd[1]) / ch.dt_s;
    }
    if (work->history >= 3u) {
        xd_ddot = (work->xd[0] - 2.0f * work->xd[1] + work->xd[2]) / (ch.dt_s * ch.dt_s);
    }
    tsa_status_t st = tsa_reference(&work->rp, fs, work->xd[0], xd_dot, xd_ddot, &ref);
    *r = ref.r_rad;
    return st;
}

__attribute__((noinline)) tsa_status_t control_volts(float theta, float omega, float f1, float f2, float r,
                                                     float *v)
{
    const tsa_mrac_params_t &mp = work->mp;
    tsa_status_t st = TSA_OK;
    if (prm.controller == TSA_ADAPTIVE_MRAC) {
        tsa_mrac_input_t in = {theta, omega, f1, f2, r};
        tsa_mrac_output_t out;
        st = tsa_mrac_update_ws(&mrac, &work->mrac_next, &mp, &in, &out);
        *v = out.volts;
        work->theta_m = out.theta_m_rad;
    } else {
        float om_m = 0.0f;
        st = tsa_refmodel_output(&mp.model, mrac.model, r, &work->theta_m, &om_m);
        if (st == TSA_OK) {
            tsa_pcff_params_t pp = {prm.kp_v_per_rad, prm.controller == TSA_ADAPTIVE_PCFF ? prm.kff_v_s_per_rad : 0.0f,
                                    ch.v_max};
            st = tsa_pcff_volts(&pp, theta, work->theta_m, om_m, v);
        }
        if (st == TSA_OK) {
            st = tsa_refmodel_step(&mp.model, &mrac.model_zoh, mrac.model, r);
        }
    }
    return st;
}

__attribute__((noinline)) tsa_status_t drive(float theta, float omega, float *v)
{
    float fs = 0.0f, f1 = 0.0f, f2 = 0.0f, r = 0.0f;
    tsa_status_t st = estimate(theta, &fs, &f1, &f2);
    if (st == TSA_OK) {
        st = reference(fs, &r);
    }
    if (st == TSA_OK) {
        st = control_volts(theta, omega, f1, f2, r, v);
    }
    return st;
}

struct DriveCall {
    float theta, omega, v;
    tsa_status_t st;
    uint8_t start;  // start_now (the first tick) instead of drive
};
DriveCall call;

__attribute__((noinline)) void drive_call()
{
    if (call.start) {
        call.st = start_now(call.theta) ? TSA_OK : TSA_ERR_PARAM;
    } else {
        call.st = drive(call.theta, call.omega, &call.v);
    }
}

// drive() on Work::stack: SP moved there and back with interrupts off for the two writes; the
// caller's locals stay addressed through its frame pointer (Y) on the main stack. Interrupts
// that come meanwhile push onto the adaptive stack.
__attribute__((noinline)) tsa_status_t drive_on_own_stack(float theta, float omega, float *v, uint8_t start)
{
    call.theta = theta;
    call.omega = omega;
    call.start = start;
    uint16_t top = (uint16_t)(uintptr_t)&work->stack[ADAPTIVE_STACK_BYTES - 1];
    uint8_t sreg = SREG;
    cli();
    uint16_t saved = SP;
    SP = top;
    SREG = sreg;
    drive_call();
    cli();
    SP = saved;
    SREG = sreg;
    *v = call.v;
    return call.st;
}

inline void stop_locked(uint8_t check)
{
    ch.state = TSA_ADAPTIVE_STOPPED;
    ch.check = check;
    ch.starting = 0;
}

uint16_t timeout_ticks(uint16_t timeout_ms, uint16_t period_us)
{
    uint32_t t = ((uint32_t)timeout_ms * 1000UL + period_us - 1u) / period_us;
    return (uint16_t)(t > 0xFFFFu ? 0xFFFFu : (t < 1u ? 1u : t));
}

}  // namespace

void init()
{
    tsa_params_adaptive_default(&prm);
    memset(&ch, 0, sizeof(ch));
    bound_channel = TSA_NO_FIELD;
    ch.length_m = NAN;
    ch.force_N = NAN;
    hx711::init();
    hx711::set_pulses(prm.hx711_pulses);
}

const tsa_params_adaptive_t &params() { return prm; }

void apply(const tsa_params_adaptive_t &a)
{
    uint16_t timeout = timeout_ticks(a.sensor_timeout_ms, commands::params_global.tick_period_us);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        prm = a;
        ch.timeout_ticks = timeout;
        if (ch.state == TSA_ADAPTIVE_RUNNING) {
            ch.starting = 1;  // restart from the new values
        }
    }
    hx711::set_pulses(a.hx711_pulses);
}

bool space_allowed(uint8_t c, uint8_t space)
{
    if (space != TSA_SPACE_ADAPTIVE) {
        return true;
    }
    for (uint8_t k = 0; k < TSA_NUM_CHANNELS; ++k) {
        if (k != c && commands::params_channel[k].setpoint_space == TSA_SPACE_ADAPTIVE) {
            return false;
        }
    }
    return true;
}

void set_channel(uint8_t c, const tsa_params_channel_t &p, const tsa_params_global_t &g)
{
    // the conversions first, with interrupts on (float divisions: the encoder ISR must not wait)
    float span = g.sps_v_at_225mm - g.sps_v_at_0mm;
    float rad_per_count = TWO_PI_F / (float)p.counts_per_rev;
    float duty_per_volt = (float)(PWM_TOP + 1u) / g.supply_voltage_v;
    float mm_per_code = ADS_VOLTS_PER_CODE * (float)TSA_RIG_SPS_RANGE_MM / span;
    float mm_at_zero = -g.sps_v_at_0mm * (float)TSA_RIG_SPS_RANGE_MM / span;
    uint16_t timeout = timeout_ticks(prm.sensor_timeout_ms, g.tick_period_us);
    bool leave = false;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (p.setpoint_space != TSA_SPACE_ADAPTIVE) {
            if (bound_channel == c) {
                bound_channel = TSA_NO_FIELD;
                ch.state = TSA_ADAPTIVE_IDLE;
                ch.check = TSA_ADAPTIVE_CHECK_OK;
                ch.starting = 0;
                leave = work != nullptr;
                work = nullptr;
            }
        } else {
            if (bound_channel != c) {
                ch.state = TSA_ADAPTIVE_IDLE;
                ch.check = TSA_ADAPTIVE_CHECK_OK;
                ch.length_tick = 0;
                ch.ads_samples = 0;
                ch.length_m = NAN;
                ch.starting = 0;
            }
            bound_channel = c;
            ch.L0_m = p.tsa_L0_m;
            ch.w_m = p.tsa_r0_m;
            ch.v_max = p.max_effort_v < g.supply_voltage_v ? p.max_effort_v : g.supply_voltage_v;
            ch.rad_per_count = rad_per_count;
            ch.duty_per_volt = duty_per_volt;
            ch.dt_s = (float)g.tick_period_us * 1e-6f;
            ch.mm_per_code = mm_per_code;
            ch.mm_at_zero = mm_at_zero;
            ch.timeout_ticks = timeout;
            if (!(g.sensors_enabled & TSA_SENSOR_ADS1115)) {
                ch.length_tick = 0;
                ch.ads_samples = 0;
            }
            if (ch.state == TSA_ADAPTIVE_RUNNING) {
                ch.starting = 1;
            }
        }
    }
    if (leave) {
        models::return_tcs_memory();
    }
}

uint8_t last_check() { return ch.last_check; }

uint8_t start_check(uint8_t c, float x_m)
{
    uint8_t check = TSA_ADAPTIVE_CHECK_OK;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        // the tick count and both sample ticks at one instant (a tick between them would make a
        // fresh sample look 2^32 ticks old)
        hx711::Sample h;
        hx711::sample(&h);
        uint32_t now = control::tick_count();
        if (bound_channel != c) {
            check = TSA_ADAPTIVE_CHECK_CONFIG;
        } else if (ch.state == TSA_ADAPTIVE_STOPPED) {
            check = TSA_ADAPTIVE_CHECK_FAULTED;
        } else if (!isfinite(x_m) || !(x_m > 0.0f) || !(x_m < ch.L0_m)) {
            check = TSA_ADAPTIVE_CHECK_DOMAIN;
        } else if (work == nullptr && !models::lend_tcs_memory((uint8_t **)&work, sizeof(Work))) {
            check = TSA_ADAPTIVE_CHECK_MEMORY;
        } else if (!(commands::params_global.sensors_enabled & TSA_SENSOR_ADS1115) || ch.ads_samples == 0 ||
                   (uint32_t)(now - ch.length_tick) > ch.timeout_ticks || !isfinite(ch.length_m)) {
            check = TSA_ADAPTIVE_CHECK_NO_LENGTH;
        } else if (!h.valid || (uint32_t)(now - h.tick) > ch.timeout_ticks) {
            check = TSA_ADAPTIVE_CHECK_NO_FORCE;
        }
        ch.last_check = check;
    }
    return check;
}

void set_desired_locked(uint8_t c, float x_m, bool streamed)
{
    if (bound_channel != c || ch.state == TSA_ADAPTIVE_STOPPED || work == nullptr) {
        return;
    }
    if (ch.state == TSA_ADAPTIVE_IDLE) {
        ch.state = TSA_ADAPTIVE_RUNNING;
        ch.check = TSA_ADAPTIVE_CHECK_OK;
        ch.starting = 1;
        work->history = 0;
    }
    if (!streamed) {
        work->history = 0;  // a held value: no derivatives (4.26)
    }
    work->xd[2] = work->xd[1];
    work->xd[1] = work->xd[0];
    work->xd[0] = x_m;
    if (streamed && work->history < 3u) {
        work->history++;
    }
}

void forget_bound_locked()
{
    if (ch.state == TSA_ADAPTIVE_RUNNING) {
        ch.state = TSA_ADAPTIVE_IDLE;
        ch.starting = 0;
    }
}

bool clear_locked(uint8_t c)
{
    if (bound_channel == c && ch.state == TSA_ADAPTIVE_STOPPED) {
        ch.state = TSA_ADAPTIVE_IDLE;
        ch.check = TSA_ADAPTIVE_CHECK_OK;
        return true;
    }
    return false;
}

uint8_t tick_bound(int32_t position, int16_t last_duty, int16_t *duty, int32_t *target_counts)
{
    uint16_t t0 = TCNT1;  // timer-1 counts since the tick was due (CTC: it restarts every period)
    uint32_t now = control::tick_count();
    // sensors: a new length sample, the HX711's last
    sensors::Raw r;
    sensors::sample(&r);
    if (r.ads_valid && r.ads_samples != ch.ads_samples) {
        ch.ads_samples = r.ads_samples;
        ch.length_tick = now;
        ch.length_m = ((float)r.ads_code * ch.mm_per_code + ch.mm_at_zero) * 1e-3f;
    }
    hx711::Sample h;
    hx711::sample(&h);
    if (h.valid) {
        ch.force_N = ((float)h.code - prm.hx711_offset_counts) * prm.hx711_n_per_count;
    }
    float theta = (float)position * ch.rad_per_count;
    if (ch.state == TSA_ADAPTIVE_STOPPED) {
        return TICK_STOP;
    }
    if (ch.state != TSA_ADAPTIVE_RUNNING || work == nullptr) {
        return TICK_IDLE;
    }
    if ((uint32_t)(now - ch.length_tick) > ch.timeout_ticks) {
        stop_locked(TSA_ADAPTIVE_CHECK_LENGTH_LOST);
        return TICK_STOP;
    }
    if (!h.valid || (uint32_t)(now - h.tick) > ch.timeout_ticks) {
        stop_locked(TSA_ADAPTIVE_CHECK_FORCE_LOST);
        return TICK_STOP;
    }
    bool started = ch.starting != 0;
    if (ch.starting) {
        ch.starting = 0;
        work->volts = (float)last_duty / ch.duty_per_volt;  // what the position loop applied
        work->prev_position = position;
        work->cycles_sum = 0;
        work->cycles_max = 0;
        work->cycles_count = 0;
        work->err_sum = 0.0f;
        work->err_max = 0.0f;
        float unused = 0.0f;
        if (drive_on_own_stack(theta, 0.0f, &unused, 1) != TSA_OK) {
            stop_locked(TSA_ADAPTIVE_CHECK_CONFIG);
            return TICK_STOP;
        }
    }
    float omega = (float)(position - work->prev_position) * ch.rad_per_count / ch.dt_s;
    work->prev_position = position;
    float v = 0.0f;
    tsa_status_t st = drive_on_own_stack(theta, omega, &v, 0);
    if (st != TSA_OK) {
        stop_locked(TSA_ADAPTIVE_CHECK_DOMAIN);
        return TICK_STOP;
    }
    long d = lrintf(v * ch.duty_per_volt);
    *duty = (int16_t)(d > 32000L ? 32000L : (d < -32000L ? -32000L : d));
    work->volts = (float)*duty / ch.duty_per_volt;
    *target_counts = lrintf(work->theta_m / ch.rad_per_count);
    uint16_t t1 = TCNT1;
    // past the next compare match TCNT1 restarted: one period more (a tick longer than two periods
    // shows as overruns in DIAG)
    uint32_t spent = control::tick_is_late() ? (uint32_t)(OCR1A + 1u) + t1 - t0 : (uint32_t)(uint16_t)(t1 - t0);
    uint16_t cycles = (uint16_t)(spent > 0xFFFFu ? 0xFFFFu : spent);  // timer-1 counts (8 cycles)
    if (started) {
        return TICK_DRIVE;  // the first tick's cost is the start's (tsa_est_init, tsa_mrac_init): not counted
    }
    float err = fabsf(ch.length_m - work->xd[0]);
    work->err_sum += err;
    if (err > work->err_max) {
        work->err_max = err;
    }
    work->cycles_sum += cycles;
    work->cycles_count++;
    if (cycles > work->cycles_max) {
        work->cycles_max = cycles;
    }
    return TICK_DRIVE;
}

void report(tsa_msg_adaptive_t *out)
{
    memset(out, 0, sizeof(*out));
    hx711::Sample h;
    hx711::sample(&h);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (work != nullptr) {
            memcpy(out->psi2, est.psi2, sizeof(out->psi2));
            memcpy(out->alpha, mrac.alpha, sizeof(out->alpha));
            out->fz_over_kl = est.last_fz_over_kl;
            out->updates = est.updates;
            out->desired_m = work->xd[0];
            out->theta_m_rad = work->theta_m;
            out->volts = work->volts;
            out->cycles_sum = work->cycles_sum;
            out->cycles_count = work->cycles_count;
            out->cycles_max = work->cycles_max;
            out->err_mean_m = work->err_sum;  // divided by the count below, with interrupts on
            out->err_max_m = work->cycles_count != 0 ? work->err_max : NAN;
            work->cycles_sum = 0;
            work->cycles_count = 0;
            work->cycles_max = 0;
            work->err_sum = 0.0f;
            work->err_max = 0.0f;
        }
        out->length_m = ch.length_m;
        out->force_N = ch.force_N;
        out->channel = bound_channel;
        out->controller = prm.controller;
        out->state = ch.state;
        out->check = ch.check;
    }
    out->hx711_code = h.code;
    out->hx711_samples = h.samples;
    out->err_mean_m = out->cycles_count != 0 ? out->err_mean_m / (float)out->cycles_count : NAN;
}

}  // namespace adaptive

#else  // !TSA_FW_ADAPTIVE: the interface without the state

namespace adaptive {
void init() {}
const tsa_params_adaptive_t &params()
{
    static_assert(sizeof(tsa_params_adaptive_t) <= sizeof(hostlink::out), "a block fits the reply buffer");
    return *reinterpret_cast<const tsa_params_adaptive_t *>(&hostlink::out);  // never read: the block is refused
}
void apply(const tsa_params_adaptive_t &) {}
bool space_allowed(uint8_t, uint8_t space) { return space != TSA_SPACE_ADAPTIVE; }
void set_channel(uint8_t, const tsa_params_channel_t &, const tsa_params_global_t &) {}
uint8_t start_check(uint8_t, float) { return TSA_ADAPTIVE_CHECK_CONFIG; }
uint8_t last_check() { return TSA_ADAPTIVE_CHECK_CONFIG; }
void set_desired_locked(uint8_t, float, bool) {}
bool clear_locked(uint8_t) { return false; }
void report(tsa_msg_adaptive_t *out)
{
    memset(out, 0, sizeof(*out));
    out->channel = TSA_NO_FIELD;
}
}  // namespace adaptive

#endif

namespace commands {

void cmd_get_adaptive(const Payload &)
{
    adaptive::report(&hostlink::out.adaptive);
    hostlink::reply(TSA_MSG_ID_ADAPTIVE, &hostlink::out.adaptive, sizeof(hostlink::out.adaptive));
}

}  // namespace commands
