#include "control.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "config.h"
#include "encoder.h"
#include "models.h"
#include "motor.h"
#include "pins.h"
#include "sensors.h"
#include "uart.h"
#include "wake.h"

extern "C" {
#include "tsa/frame.h"
}

namespace {

struct ChannelState {
    int32_t position;       // counts, widened from the encoder's 16-bit counter
    int32_t hold;           // hold setpoint, counts (already within the soft limits)
    int32_t setpoint;       // setpoint used in the last tick
    int32_t prev_setpoint;  // for the velocity feed-forward
    int32_t stall_ref;      // position when the stall timer last restarted
    int16_t last_raw;
    int16_t duty;           // applied effort, PWM counts (signed)
    int16_t applied;        // last value written to the bridge (skip identical writes)
    uint16_t stall_count;   // ticks of saturated effort without movement
    uint8_t faults;
    uint8_t mode;           // TSA_SP_MODE_*
    uint8_t recovering;     // cleared while beyond a limit: may drive back inside only
    uint8_t output;         // 0 drive, 1 coast, 2 brake (what `applied` means)
};

enum { OUT_DRIVE = 0, OUT_COAST = 1, OUT_BRAKE = 2 };

control::ChannelGains gains[TSA_NUM_CHANNELS];
ChannelState state[TSA_NUM_CHANNELS];

// The setpoint ring: 8-byte slots (tsa/messages.h, TSA_STREAM_NARROW_MAX_DELTA). A narrow row is
// one slot of four int16 changes of counts from the row before (kind byte STREAM_ROW_NARROW); a
// wide row is two slots holding four int32: counts, or the float bits of a desired value in a
// model space, as its kind byte says per channel (control::STREAM_COLUMN_*, 2 bits each, fixed
// on arrival; both slots carry it). At 1 kHz a turns stream is narrow: 255 ms of rows in 2 KiB.
const uint8_t STREAM_ROW_NARROW = 0xFF;  // kind 3 is no column kind: every channel's bits set
int16_t stream_slots[FW_STREAM_SLOTS][TSA_NUM_CHANNELS] __attribute__((aligned(4)));
uint8_t stream_kinds[FW_STREAM_SLOTS];
uint8_t stream_lent;  // the slots' memory is the model staging area (lend_stream_memory)
static_assert(sizeof(stream_slots) >= TSA_MODEL_STAGING_BYTES, "the stream ring's memory holds the model staging area");
static_assert(sizeof(stream_slots[0]) == 8 && TSA_STREAM_NARROW_MAX_DELTA == INT16_MAX, "narrow slot layout");
volatile uint8_t stream_head;  // main loop writes
volatile uint8_t stream_tail;  // tick reads
volatile uint8_t stream_rows_queued;  // rows (not slots) in the ring
// The counts of the last row appended (main loop) and of the last row played (tick), the base of
// a narrow row's changes: equal whenever the ring is empty (rows play once each, in order), and
// both 0 at boot. pushed_kinds: the last appended row's kind byte (a narrow row needs counts there).
int32_t pushed_counts[TSA_NUM_CHANNELS];
uint8_t pushed_kinds;
int32_t played_counts[TSA_NUM_CHANNELS];

volatile uint32_t ticks;
uint32_t underruns;
// The tick and free ring rows at which the command being handled took effect, read in the same
// atomic block as the change: a tick running between the change and the reply then lands on the
// right side, so (hold tick - first push tick - underruns) counts the rows played exactly.
uint32_t effect_tick;
uint16_t effect_free;
uint8_t effect_noted;
uint16_t period_us;
uint16_t period_counts;        // timer 1 counts per tick (OCR1A + 1)
uint32_t lease_timeout_us;     // 0 = off
uint32_t lease_elapsed_us;
uint8_t lease_armed;           // set by the first valid frame
uint16_t telemetry_decimation;
uint16_t telemetry_countdown;

// Telemetry: the tick builds the frame in the wire layout (counts, effort in mV by an integer
// multiply) and queues it in the TX ring itself (uart::write_unsolicited), so a main loop busy
// with stream commands for a few ticks does not make it skip frames, and no frame is kept in RAM.
// Last conversions of the sensor readings to the frame's compact fields (apply_global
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
const tsa_params_global_t *global_params;  // main's active global block (sensor transfer functions)

volatile uint8_t in_tick;
volatile uint8_t tick_late;  // the compare matched again while a tick ran: run it right after
volatile uint8_t main_sleeping;
uint32_t t_cycles_sum, t_count, t_overruns;
uint16_t t_cycles_max;
uint16_t t_sleep_tick_cycles;
uint8_t t_tick_in_sleep;
uint32_t sleep_cycles_total;

// An int32 that orders like the float (not NaN): sign-magnitude to two's complement; -0.0 and
// +0.0 both map to 0, so comparisons agree with the float ones exactly.
inline int32_t float_key(float f)
{
    int32_t b;
    memcpy(&b, &f, sizeof(b));
    return b < 0 ? (int32_t)((b ^ 0x7FFFFFFFL) + 1) : b;
}

inline uint8_t stream_used() { return (uint8_t)(stream_head - stream_tail); }  // slots

// Interrupts off. The first change of a command counts (set_setpoint: the hold before the models).
inline void note_effect_locked()
{
    if (!effect_noted) {
        effect_noted = 1;
        effect_tick = ticks;
        effect_free = (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used());
    }
}

inline void output(uint8_t c, uint8_t how, int16_t duty)
{
    ChannelState &s = state[c];
    if (s.output == how && s.applied == duty) {
        return;  // unchanged: skip the register writes
    }
    s.output = how;
    s.applied = duty;
    if (how == OUT_BRAKE) {
        motor::brake(c);
    } else if (how == OUT_COAST) {
        motor::coast(c);
    } else {
        motor::drive(c, duty);
    }
}

inline void stop(uint8_t c, uint8_t fault, uint8_t how)
{
    state[c].faults |= fault;
    state[c].duty = 0;
    state[c].stall_count = 0;
    output(c, how, 0);
}

void control_channel(uint8_t c, int16_t raw, const int32_t *row, uint8_t row_kinds)
{
    ChannelState &s = state[c];
    const control::ChannelGains &g = gains[c];
    s.position += (int16_t)(raw - s.last_raw);
    s.last_raw = raw;

    int32_t sp = s.hold;
    if (s.mode == TSA_SP_MODE_STREAM) {
        if (row != nullptr) {
            uint8_t kind = (uint8_t)((row_kinds >> (2u * c)) & 3u);
            if (kind == control::STREAM_COLUMN_COUNTS) {
                sp = row[c];
                s.hold = sp;  // an underrun holds the last streamed setpoint
                models::forget_locked(c);
            } else {
                float desired;
                memcpy(&desired, &row[c], sizeof(desired));
                models::stream_desired_locked(
                    c, kind == control::STREAM_COLUMN_HYSTERETIC ? TSA_SPACE_HYSTERETIC : TSA_SPACE_TCS_CONTRACTION,
                    desired, s.hold, &s.faults);
            }
        } else {
            s.faults |= TSA_FAULT_UNDERRUN;  // a model channel keeps its last desired value
        }
    }
    // Model spaces (hysteretic, TCS), held or streamed: the model gives the turns target (models.cpp).
    int32_t model_target;
    if (models::tick_target(c, g.cpr, &model_target, &s.faults)) {
        sp = model_target;
        s.hold = model_target;
    }
    // Incoming setpoints were clamped on arrival; limits changed since then are applied here.
    if (sp > g.limit_max_counts) {
        sp = g.limit_max_counts;
        s.faults |= TSA_FAULT_SP_CLAMPED;
    } else if (sp < g.limit_min_counts) {
        sp = g.limit_min_counts;
        s.faults |= TSA_FAULT_SP_CLAMPED;
    }
    int32_t sp_rate = sp - s.prev_setpoint;
    s.prev_setpoint = sp;
    s.setpoint = sp;

    if (!g.enabled || (s.faults & TSA_FAULT_STOPPING)) {
        stop(c, 0, (s.faults & (TSA_FAULT_LIMIT | TSA_FAULT_ESTOP)) ? OUT_BRAKE : OUT_COAST);
        return;
    }

    // P term in fixed point: duty = err * Kp (Q16), err pre-clamped so the product fits 32 bits.
    int32_t err = sp - s.position;
    int32_t d = 0;
    if (err > g.deadband_counts || err < -g.deadband_counts) {
        if (err > g.err_saturation) {
            err = g.err_saturation;
        } else if (err < -g.err_saturation) {
            err = -g.err_saturation;
        }
        d = (err * g.kp_q16 + 0x8000L) >> 16;
    }
    if (g.has_ff) {
        float ff = (float)sp_rate * g.kff_duty_per_count;
        d += lrintf(ff > 32000.0f ? 32000.0f : (ff < -32000.0f ? -32000.0f : ff));
    }
    int16_t duty = (int16_t)(d > g.umax_duty ? g.umax_duty : (d < -g.umax_duty ? -g.umax_duty : d));

    // Measured position beyond a soft limit: stop. After CLEAR_FAULTS out there, the channel
    // may only drive back towards the inside until it is within the limits again.
    bool above = s.position > g.limit_max_counts;
    bool below = s.position < g.limit_min_counts;
    if (above || below) {
        bool outward = (above && duty > 0) || (below && duty < 0);
        if (!s.recovering || outward) {
            stop(c, TSA_FAULT_LIMIT, OUT_BRAKE);
            return;
        }
    } else {
        s.recovering = 0;
    }

    // Stall: saturated effort without encoder movement for stall_ticks.
    if (g.stall_ticks != 0 && (duty >= g.stall_duty || duty <= -g.stall_duty)) {
        int32_t moved = s.position - s.stall_ref;
        if (moved >= FW_STALL_MOVE_COUNTS || moved <= -FW_STALL_MOVE_COUNTS) {
            s.stall_ref = s.position;
            s.stall_count = 0;
        } else if (++s.stall_count >= g.stall_ticks) {
            stop(c, TSA_FAULT_STALL, OUT_COAST);
            return;
        }
    } else {
        s.stall_ref = s.position;
        s.stall_count = 0;
    }

    s.duty = duty;
    output(c, duty == 0 ? OUT_COAST : OUT_DRIVE, duty);
}

uint32_t telemetry_dropped;

int16_t centi(float v);

// The telemetry frame of this tick, in the wire layout (the tick's own integers; effort in mV by
// an integer multiply; sensor fields converted only when their reading changed).
__attribute__((noinline)) void build_telemetry(tsa_msg_telemetry_t *out)  // out of the ISR: fewer spills
{
    tsa_msg_telemetry_t &t = *out;
    t.tick = ticks;
    const ChannelState *s = state;
    const control::ChannelGains *g = gains;
    int32_t *sp = t.setpoint_counts, *pos = t.measured_counts;
    int16_t *mv = t.effort_mv;
    uint8_t *faults = t.faults;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c, ++s, ++g) {
        *sp++ = s->setpoint;
        *pos++ = s->position;
        // |duty| <= 800, mv_per_duty_q16 <= 37.5 mV x 65536 (30 V): the product fits 32 bits;
        // >> 16 is a byte move (>> 12 was a 12-step loop)
        *mv++ = (int16_t)(((int32_t)s->duty * g->mv_per_duty_q16 + 0x8000L) >> 16);
        *faults++ = s->faults;
    }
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
    t.sensor_adc0_centi = m.adc0_centi;
    t.length_centi_mm = m.length_centi;
    models::Telemetry model;
    models::telemetry_sample(&model);
    t.hyst_desired_centi = centi(model.hyst_desired);
    t.hyst_predicted_centi = centi(model.hyst_predicted);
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

// Setpoint in turns -> counts, clamped to the soft limits (flagged on the channel).
int32_t to_counts(uint8_t c, float turns)
{
    const control::ChannelGains &g = gains[c];
    if (turns > g.limit_max) {
        turns = g.limit_max;
        state[c].faults |= TSA_FAULT_SP_CLAMPED;
    } else if (turns < g.limit_min) {
        turns = g.limit_min;
        state[c].faults |= TSA_FAULT_SP_CLAMPED;
    }
    return lrintf(turns * g.cpr);
}

// One control period: encoders, sensors, models, channels, lease, telemetry, timing.
inline void run_tick()
{
    int16_t raw[TSA_NUM_CHANNELS];
    encoder::snapshot(raw);
    ticks = ticks + 1u;
    uint8_t encoder_errors = encoder::take_error_flags();
    if (encoder_errors) {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (encoder_errors & (1u << c)) {
                state[c].faults |= TSA_FAULT_ENCODER;
            }
        }
    }

    sensors::tick();
    // Preisach state fed with the measured turns on telemetry ticks (before the channels, so a
    // new setpoint's inverse waits for the next tick instead of adding to this one).
    uint8_t hc = models::hyst_channel();
    if (hc < TSA_NUM_CHANNELS) {
        bool telemetry_tick = telemetry_decimation != 0 && telemetry_countdown == 1;
        int32_t pos = state[hc].position + (int16_t)(raw[hc] - state[hc].last_raw);
        models::tick_feed(telemetry_tick, telemetry_decimation == 0, pos, gains[hc].inv_cpr);
    }

    bool streaming = false;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if (state[c].mode == TSA_SP_MODE_STREAM) {
            streaming = true;
        }
    }
    const int32_t *row = nullptr;
    int32_t wide[TSA_NUM_CHANNELS];
    uint8_t row_kinds = 0;
    uint8_t tail = stream_tail;
    if (streaming) {
        if (stream_used() != 0) {
            row_kinds = stream_kinds[tail];
            if (row_kinds == STREAM_ROW_NARROW) {
                const int16_t *change = stream_slots[tail];
                for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
                    played_counts[c] += change[c];
                }
                row = played_counts;
                row_kinds = 0;  // every column counts
                tail = (uint8_t)(tail + 1u);
            } else {
                memcpy(wide, stream_slots[tail], 8);
                memcpy(wide + 2, stream_slots[(uint8_t)(tail + 1u)], 8);  // the ring may wrap between the halves
                memcpy(played_counts, wide, sizeof(wide));  // model columns too: a narrow row never follows them
                row = wide;
                tail = (uint8_t)(tail + 2u);
            }
        } else {
            underruns++;
        }
    }
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        control_channel(c, raw[c], row, row_kinds);
    }
    if (row != nullptr) {
        stream_tail = tail;
        stream_rows_queued = (uint8_t)(stream_rows_queued - 1u);
    }

    if (lease_armed && lease_timeout_us != 0) {
        lease_elapsed_us += period_us;
        if (lease_elapsed_us > lease_timeout_us) {
            for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
                stop(c, TSA_FAULT_LEASE, OUT_COAST);
            }
        }
    }

    if (telemetry_decimation != 0 && --telemetry_countdown == 0) {
        telemetry_countdown = telemetry_decimation;
        tsa_msg_telemetry_t frame;
        build_telemetry(&frame);
        // Never the room held for a command's reply (uart::claim_reply_room): on a saturated line
        // replies still go out and telemetry frames are dropped (counted, DIAG.telemetry_dropped).
        // Keeping a whole reply's room free at all times dropped frames behind any queued reply.
        if (!uart::write_unsolicited(TSA_MSG_ID_TELEMETRY, (const uint8_t *)&frame, sizeof(frame), 0)) {
            telemetry_dropped++;
        }
    }

    // TCNT1 restarted at the compare match: it counts the time since the tick was due.
    uint16_t counts = TCNT1;
    uint16_t cycles = (uint16_t)(counts * FW_TIMER1_CYCLES_PER_COUNT);
    t_cycles_sum += cycles;
    t_count++;
    if (cycles > t_cycles_max) {
        t_cycles_max = cycles;
    }
    wake_main();
    if (main_sleeping) {
        t_tick_in_sleep = 1;
        t_sleep_tick_cycles = (uint16_t)(t_sleep_tick_cycles + cycles);
    }
}

}  // namespace

// Timer 1 compare: the control tick. Interrupts are re-enabled at entry (ISR_NOBLOCK) so the
// encoder and UART ISRs preempt it; in_tick guards against re-entry. A compare match that comes
// while a tick still runs (a burst of received bytes stretched it) is not skipped: that tick
// runs as soon as the current one ends, so every period plays its row. Only a second match in
// the same tick is lost (counted: DIAG.tick_overruns).
ISR(TIMER1_COMPA_vect, ISR_NOBLOCK)
{
    if (in_tick) {
        if (tick_late) {
            t_overruns++;
        }
        tick_late = 1;
        return;
    }
    in_tick = 1;
    do {
        tick_late = 0;
        run_tick();
    } while (tick_late);
    in_tick = 0;
}

namespace control {

void apply_global(const tsa_params_global_t &g)
{
    uint16_t counts = (uint16_t)(g.tick_period_us * (F_CPU / 1000000UL / FW_TIMER1_CYCLES_PER_COUNT));
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        period_us = g.tick_period_us;
        period_counts = counts;
        OCR1A = (uint16_t)(counts - 1u);
        if (TCNT1 >= counts - 1u) {
            TCNT1 = 0;
        }
        lease_timeout_us = (uint32_t)g.lease_timeout_ms * 1000UL;
        telemetry_decimation = g.telemetry_decimation;
        telemetry_countdown = g.telemetry_decimation;
        global_params = &g;
    }
    sensor_memo.valid = 0;  // new transfer functions
    sensors::apply(g);
}

void apply_channel(uint8_t c, const tsa_params_channel_t &p, const tsa_params_global_t &g)
{
    if (c >= TSA_NUM_CHANNELS) {
        return;
    }
    ChannelGains k;
    float cpr = (float)p.counts_per_rev;
    float period_s = (float)g.tick_period_us * 1e-6f;
    float duty_per_volt = (float)(PWM_TOP + 1u) / g.supply_voltage_v;
    float umax = p.max_effort_v < g.supply_voltage_v ? p.max_effort_v : g.supply_voltage_v;
    k.kp_duty_per_count = p.kp_v_per_rev * duty_per_volt / cpr;
    k.kff_duty_per_count = p.kff_v_per_rps / period_s * duty_per_volt / cpr;
    k.umax_duty = (int16_t)floorf(umax * duty_per_volt);
    k.kp_q16 = lrintf(k.kp_duty_per_count * 65536.0f);
    // Beyond this error the P term saturates anyway; clamping there keeps err * kp_q16 < 2^31.
    k.err_saturation = k.kp_q16 > 0 ? (int32_t)((k.umax_duty + 2L) * 65536L / k.kp_q16 + 1L) : 0x7FFFFFFFL;
    if (k.kp_q16 == 0) {
        k.err_saturation = 0;
    }
    k.deadband_counts = (int32_t)floorf(p.deadband_rev * cpr);
    k.limit_min_counts = lrintf(p.limit_min_rev * cpr);
    k.limit_max_counts = lrintf(p.limit_max_rev * cpr);
    k.stall_duty = (int16_t)ceilf(p.stall_effort_v * duty_per_volt);
    k.stall_ticks = p.stall_time_ms == 0 ? 0
                                         : (uint16_t)(((uint32_t)p.stall_time_ms * 1000UL + g.tick_period_us - 1u) /
                                                      g.tick_period_us);
    if (p.stall_time_ms != 0 && k.stall_ticks == 0) {
        k.stall_ticks = 1;
    }
    k.enabled = p.enabled;
    k.has_ff = p.kff_v_per_rps > 0.0f ? 1 : 0;
    k.inv_cpr = 1.0f / cpr;
    k.cpr = cpr;
    k.limit_min = p.limit_min_rev;
    k.limit_max = p.limit_max_rev;
    k.limit_min_key = float_key(p.limit_min_rev);
    k.limit_max_key = float_key(p.limit_max_rev);
    k.mv_per_duty_q16 = lrintf(g.supply_voltage_v * 1000.0f / (float)(PWM_TOP + 1u) * 65536.0f);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        // A new counts-per-rev rescales the held setpoint so it stays the same in turns.
        if (gains[c].cpr > 0.0f && gains[c].cpr != cpr) {
            state[c].hold = lrintf((float)state[c].hold * gains[c].inv_cpr * cpr);
            state[c].prev_setpoint = state[c].hold;
        }
        gains[c] = k;
    }
}

void init(const tsa_params_global_t &g, const tsa_params_channel_t ch[TSA_NUM_CHANNELS])
{
    memset(state, 0, sizeof(state));
    memset(gains, 0, sizeof(gains));
    int16_t raw[TSA_NUM_CHANNELS];
    encoder::snapshot(raw);
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        state[c].last_raw = raw[c];
        state[c].output = OUT_COAST;
        apply_channel(c, ch[c], g);
    }
    // Timer 1: CTC on OCR1A (WGM12), prescaler 8, no output pins.
    TCCR1A = 0;
    TCCR1B = 0;
    TCNT1 = 0;
    apply_global(g);
}

void start()
{
    TIFR1 = _BV(OCF1A);
    TIMSK1 = _BV(OCIE1A);
    TCCR1B = _BV(WGM12) | _BV(CS11);
}

void set_hold(uint8_t mask, const float turns[TSA_NUM_CHANNELS])
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (mask & (1u << c)) {
                state[c].hold = to_counts(c, turns[c]);
                state[c].mode = TSA_SP_MODE_HOLD;
                models::forget_locked(c);
            }
        }
        note_effect_locked();
    }
}

void set_model_desired(uint8_t mask, const float value[TSA_NUM_CHANNELS])
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (mask & (1u << c)) {
                state[c].mode = TSA_SP_MODE_HOLD;
                models::set_desired_locked(c, value[c], state[c].hold);
            }
        }
        if (mask != 0) {
            note_effect_locked();
        }
    }
}

uint16_t stream_free() { return (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used()); }

void stream_state(uint16_t *free_slots, uint16_t *rows)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        *free_slots = (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used());
        *rows = stream_rows_queued;
    }
}

bool lend_stream_memory(uint8_t **bytes, uint16_t *size)
{
    // Only the main loop appends, and the tick is done with a row once it moved the tail past
    // it: an empty ring seen here stays empty, and no row is read any more.
    if (stream_used() != 0) {
        return false;
    }
    stream_lent = 1;
    *bytes = reinterpret_cast<uint8_t *>(stream_slots);
    *size = (uint16_t)sizeof(stream_slots);
    return true;
}

void return_stream_memory() { stream_lent = 0; }

void take_effect(uint32_t *tick, uint16_t *free_rows)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (effect_noted) {
            *tick = effect_tick;
            *free_rows = effect_free;
            effect_noted = 0;
        } else {
            *tick = ticks;
            *free_rows = (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used());
        }
    }
}

namespace {
// Append one row after *head if it fits in *free_slots: narrow (one slot of int16 changes from
// `base`) when `base` and the row hold counts in every column (base_counts, kinds == 0) and every
// change fits, else wide (two slots). The slots are free until published (the tick does not read
// them), so a narrow try writes straight into the head slot and a wide row overwrites it.
inline bool place_row(const int32_t *row, const int32_t *base, bool base_counts, uint8_t kinds, uint8_t *head,
                      uint8_t *free_slots)
{
    uint8_t h = *head;
    if (*free_slots == 0) {
        return false;
    }
    if (base_counts && kinds == 0) {
        int16_t *slot = stream_slots[h];
        const int32_t *v = row;
        const int32_t *b = base;
        uint8_t c = TSA_NUM_CHANNELS;
        do {
            int32_t change = *v++ - *b++;  // counts within the soft limits: no overflow
            if ((uint32_t)(change + TSA_STREAM_NARROW_MAX_DELTA + 1) > 2u * TSA_STREAM_NARROW_MAX_DELTA + 1u) {
                break;
            }
            *slot++ = (int16_t)change;
        } while (--c);
        if (c == 0) {
            stream_kinds[h] = STREAM_ROW_NARROW;
            *head = (uint8_t)(h + 1u);
            *free_slots = (uint8_t)(*free_slots - 1u);
            return true;
        }
    }
    if (*free_slots < 2u) {
        return false;
    }
    memcpy(stream_slots[h], row, 8);
    stream_kinds[h] = kinds;
    h = (uint8_t)(h + 1u);
    memcpy(stream_slots[h], row + 2, 8);  // the ring may wrap between the halves
    stream_kinds[h] = kinds;
    *head = (uint8_t)(h + 1u);
    *free_slots = (uint8_t)(*free_slots - 2u);
    return true;
}

// The rows are written: remember the last as the next narrow base, publish them, switch the
// channels in mask to STREAM and flag the clamped ones.
inline void publish_rows(uint8_t head, uint8_t rows, uint8_t mask, uint8_t clamped, const int32_t *last,
                         uint8_t kinds)
{
    memcpy(pushed_counts, last, sizeof(pushed_counts));  // the tick never reads these
    pushed_kinds = kinds;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        stream_head = head;
        stream_rows_queued = (uint8_t)(stream_rows_queued + rows);
        note_effect_locked();
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (mask & (1u << c)) {
                state[c].mode = TSA_SP_MODE_STREAM;
                if (clamped & (1u << c)) {
                    state[c].faults |= TSA_FAULT_SP_CLAMPED;
                }
            }
        }
    }
}

// What a column outside the mask holds: 0 turns, within the soft limits.
inline int32_t unmasked_counts(const control::ChannelGains *g)
{
    return g->limit_max_key < 0 ? g->limit_max_counts : (g->limit_min_key > 0 ? g->limit_min_counts : 0);
}
}  // namespace

tsa_status_t stream_push(uint8_t mask, uint8_t rows, const float values[][TSA_NUM_CHANNELS], uint8_t kinds,
                         uint8_t slow_mask, StreamValueFn slow, uint8_t *bad_channel)
{
    if (stream_lent) {
        *bad_channel = TSA_FIELD_MODEL_STAGED;  // an upload holds the ring's memory
        return TSA_ERR_STATE;
    }
    // One pass in row order: each row's values into `row`, then into the ring (place_row). Rows
    // that would not fit are still checked, so a bad value is reported before "no room", and
    // nothing is appended either way (the narrow base is committed with the head). Few locals,
    // one pointer per array: on the AVR a stack frame over 64 bytes costs a pointer adjustment
    // per access.
    uint8_t free_slots = (uint8_t)stream_free();
    uint8_t head = stream_head;
    bool room = true;
    uint8_t clamped = 0;
    int32_t frame_rows[2][TSA_NUM_CHANNELS];  // this row and the one before, alternating: no copy
    const int32_t *base = pushed_counts;      // the row before: the last appended, then this frame's
    bool base_counts = pushed_kinds == 0;
    const float *src = values[0];
    for (uint8_t r = 0; r < rows; ++r) {
        int32_t *row = frame_rows[r & 1u];
        int32_t *dst = row;
        const ChannelGains *g = gains;
        uint8_t column_kinds = kinds;
        for (uint8_t bit = 1; bit < (1u << TSA_NUM_CHANNELS);
             bit = (uint8_t)(bit << 1), ++g, ++src, ++dst, column_kinds = (uint8_t)(column_kinds >> 2)) {
            if (!(mask & bit)) {
                *dst = unmasked_counts(g);
                continue;
            }
            float t = *src;
            if (slow_mask & bit) {
                float turns = t;
                tsa_status_t st = slow((uint8_t)(g - gains), t, &turns);
                if (st != TSA_OK) {
                    *bad_channel = (uint8_t)(g - gains);
                    return st;
                }
                if (column_kinds & 3u) {
                    memcpy(dst, &t, sizeof(float));  // desired value in a model space, converted in the tick
                    continue;
                }
                t = turns;
            }
            uint32_t bits;
            memcpy(&bits, &t, sizeof(bits));
            if ((bits & 0x7F800000UL) == 0x7F800000UL) {  // NaN or infinity
                *bad_channel = (uint8_t)(g - gains);
                return TSA_ERR_NAN;
            }
            int32_t key = (int32_t)bits < 0 ? (int32_t)((bits ^ 0x7FFFFFFFUL) + 1u) : (int32_t)bits;  // float_key
            if (key > g->limit_max_key) {
                *dst = g->limit_max_counts;  // == lrintf(limit_max * cpr) (apply_channel)
                clamped |= bit;
            } else if (key < g->limit_min_key) {
                *dst = g->limit_min_counts;
                clamped |= bit;
            } else {
                *dst = lrintf(t * g->cpr);
            }
        }
        if (room) {
            room = place_row(row, base, base_counts, kinds, &head, &free_slots);
        }
        base = row;
        base_counts = kinds == 0;
    }
    if (!room) {
        return TSA_ERR_SIZE;
    }
    publish_rows(head, rows, mask, clamped, base, kinds);
    return TSA_OK;
}

tsa_status_t stream_push_counts(uint8_t mask, uint8_t rows, const int32_t first[TSA_NUM_CHANNELS],
                                const int16_t change[][TSA_NUM_CHANNELS])
{
    if (stream_lent) {
        return TSA_ERR_STATE;
    }
    uint8_t free_slots = (uint8_t)stream_free();
    uint8_t head = stream_head;
    uint8_t clamped = 0;
    int32_t frame_rows[2][TSA_NUM_CHANNELS];
    int32_t sent[TSA_NUM_CHANNELS];  // the host's row before clamping: the changes count from it
    memcpy(sent, first, sizeof(sent));
    const int32_t *base = pushed_counts;
    bool base_counts = pushed_kinds == 0;
    const int16_t *next = change[0];
    for (uint8_t r = 0; r < rows; ++r) {
        int32_t *row = frame_rows[r & 1u];
        int32_t *dst = row;
        const ChannelGains *g = gains;
        int32_t *v = sent;
        for (uint8_t bit = 1; bit < (1u << TSA_NUM_CHANNELS); bit = (uint8_t)(bit << 1), ++g, ++v, ++dst) {
            if (r != 0) {
                *v += *next++;
            }
            int32_t counts = *v;
            if (!(mask & bit)) {
                counts = unmasked_counts(g);
            } else if (counts > g->limit_max_counts) {
                counts = g->limit_max_counts;
                clamped |= bit;
            } else if (counts < g->limit_min_counts) {
                counts = g->limit_min_counts;
                clamped |= bit;
            }
            *dst = counts;
        }
        if (!place_row(row, base, base_counts, 0, &head, &free_slots)) {
            return TSA_ERR_SIZE;
        }
        base = row;
        base_counts = true;
    }
    publish_rows(head, rows, mask, clamped, base, 0);
    return TSA_OK;
}

void clear_faults(uint8_t mask)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (!(mask & (1u << c))) {
                continue;
            }
            // A channel coming back from a stop holds where it is, not where it was sent.
            if (state[c].faults & TSA_FAULT_STOPPING) {
                const ChannelGains &g = gains[c];
                int32_t pos = state[c].position;
                state[c].recovering = (pos > g.limit_max_counts || pos < g.limit_min_counts) ? 1 : 0;
                state[c].hold = pos;
                state[c].prev_setpoint = pos;
                state[c].mode = TSA_SP_MODE_HOLD;
                models::forget_locked(c);
            }
            state[c].faults = 0;
            state[c].stall_count = 0;
        }
        lease_elapsed_us = 0;
    }
}

void estop()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            stop(c, TSA_FAULT_ESTOP, OUT_BRAKE);
        }
    }
}

void zero_encoders(uint8_t mask)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (mask & (1u << c)) {
                state[c].position = 0;
                state[c].stall_ref = 0;
                state[c].hold = 0;
                state[c].prev_setpoint = 0;
                state[c].mode = TSA_SP_MODE_HOLD;
                models::forget_locked(c);
            }
        }
    }
}

void lease_renew()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        lease_elapsed_us = 0;
        lease_armed = 1;
    }
}

void set_telemetry_decimation(uint16_t decimation)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        telemetry_decimation = decimation;
        telemetry_countdown = decimation;
    }
}

void snapshot(Snapshot *out)
{
    int32_t pos[TSA_NUM_CHANNELS], sp[TSA_NUM_CHANNELS];
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        out->tick = ticks;
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            pos[c] = state[c].position;
            sp[c] = state[c].setpoint;
            out->faults[c] = state[c].faults;
            out->mode[c] = state[c].mode;
        }
        out->underruns = underruns;
        out->lease_ok = (lease_timeout_us == 0 || lease_elapsed_us <= lease_timeout_us) ? 1 : 0;
    }
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        out->measured[c] = (float)pos[c] * gains[c].inv_cpr;
        out->setpoint[c] = (float)sp[c] * gains[c].inv_cpr;
    }
}

uint32_t tick_count()
{
    uint32_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = ticks; }
    return v;
}

void take_timing(Timing *out, bool reset)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        out->cycles_sum = t_cycles_sum;
        out->count = t_count;
        out->cycles_max = t_cycles_max;
        out->period_cycles = (uint16_t)(period_counts * FW_TIMER1_CYCLES_PER_COUNT);
        out->overruns = t_overruns;
        out->sleep_cycles = sleep_cycles_total;
        out->telemetry_dropped = telemetry_dropped;
        if (reset) {
            t_cycles_sum = 0;
            t_cycles_max = 0;
            t_count = 0;
            sleep_cycles_total = 0;
        }
    }
}

uint32_t now_cycles()
{
    uint32_t t;
    uint16_t counts;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        t = ticks;
        counts = TCNT1;
        // A compare match whose ISR has not run yet: the counter already restarted.
        if ((TIFR1 & _BV(OCF1A)) && counts < period_counts / 2u) {
            t++;
        }
        t = t * period_counts + counts;
    }
    return t * FW_TIMER1_CYCLES_PER_COUNT;
}

void note_sleep(uint32_t cycles)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { sleep_cycles_total += cycles; }
}

bool tick_ran_while_sleeping(uint16_t *cycles)
{
    bool ran;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        ran = t_tick_in_sleep != 0;
        *cycles = t_sleep_tick_cycles;
        t_tick_in_sleep = 0;
        t_sleep_tick_cycles = 0;
    }
    return ran;
}

void set_sleeping(bool sleeping) { main_sleeping = sleeping ? 1 : 0; }

uint32_t counts_to_next_telemetry()
{
    uint16_t countdown, counts;
    bool tick_pending;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (telemetry_decimation == 0) {
            return UINT32_MAX;
        }
        countdown = telemetry_countdown;
        counts = TCNT1;  // 16-bit read through TEMP: interrupts off
        tick_pending = (TIFR1 & _BV(OCF1A)) != 0;
    }
    // countdown 1: the next tick sends a frame. A compare match not yet served is due now.
    uint16_t left_in_period = tick_pending ? 0 : (uint16_t)(period_counts - counts);
    return (uint32_t)(countdown - 1u) * period_counts + left_in_period;
}


}  // namespace control
