// The control law and the control tick (timer 1 ISR): encoders, sensors, models, channels,
// lease, telemetry, timing; parameters, faults and snapshots for the main loop.
#include "control.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "adaptive.h"
#include "bend_loop.h"
#include "config.h"
#include "control_internal.h"
#include "current.h"
#include "encoder.h"
#include "heater.h"
#include "models.h"
#include "motor.h"
#include "pins.h"
#include "q16_mul.h"
#include "sensors.h"
#include "tsa/order_key.h"
#include "twi_bus.h"
#include "wake.h"

using namespace control::internal;

namespace control {
namespace internal {
ChannelGains gains[TSA_NUM_CHANNELS];
ChannelState state[TSA_NUM_CHANNELS];
volatile uint32_t ticks;
uint32_t effect_tick;
uint16_t effect_free;
uint8_t effect_noted;
}  // namespace internal
}  // namespace control

namespace {

uint32_t underruns;
uint16_t period_us;
uint16_t period_counts;        // timer 1 counts per tick (OCR1A + 1)
uint8_t count_shift = 3;       // log2 of timer 1's prescaler: 3 (clk/8), 6 (clk/64) beyond FW_TIMER1_FAST_MAX_US
uint8_t timer_clock = _BV(CS11);  // its clock-select bits
uint32_t lease_timeout_us;     // 0 = off
uint32_t lease_elapsed_us;
uint8_t lease_armed;           // set by the first valid frame
uint16_t telemetry_decimation;
uint16_t telemetry_countdown;

volatile uint8_t in_tick;
volatile uint8_t tick_late;  // the compare matched again while a tick ran: run it right after
volatile uint8_t main_sleeping;
uint32_t t_cycles_sum, t_count, t_overruns;
uint32_t t_cycles_max;
uint32_t t_sleep_tick_cycles;
uint8_t t_tick_in_sleep;
uint32_t sleep_cycles_total;
volatile uint8_t loop_gap;  // ticks since the main loop's last pass (saturating)
uint8_t loop_gap_max;
uint8_t loop_starved_ticks = 2;  // FW_LOOP_STARVED_US in ticks: telemetry yields beyond it

inline void output(uint8_t c, uint8_t how, int16_t duty)
{
    ChannelState &s = state[c];
    if (how == OUT_BRAKE && heater::is_heater(c)) {
        how = OUT_COAST;  // both inputs high would switch a heater fully on
    }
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

inline void stop(uint8_t c, uint16_t fault, uint8_t how)
{
    state[c].faults |= fault;
    state[c].duty = 0;
    state[c].stall_count = 0;
    state[c].drive = how == OUT_BRAKE ? TSA_DRIVE_BRAKED : TSA_DRIVE_COASTING;
    output(c, how, 0);
}

// What stops a channel now, if anything: brake wins over coast (a loaded actuator is held
// better). Brake: LIMIT, ESTOP, DRIVER, the lease's brake (or its hold ended); coast: STALL, the lease's
// coast, a disabled channel. OUT_DRIVE: the position loop runs (a lease-holding channel too).
inline uint8_t stop_output(const ChannelState &s, const control::ChannelGains &g)
{
    if ((s.faults & (TSA_FAULT_LIMIT | TSA_FAULT_ESTOP | TSA_FAULT_DRIVER)) || s.lease_output == OUT_BRAKE) {
        return OUT_BRAKE;
    }
    if ((s.faults & TSA_FAULT_STALL) || s.lease_output == OUT_COAST || !g.enabled) {
        return OUT_COAST;
    }
    return OUT_DRIVE;
}

// Interrupts off (or in the tick). The channel holds where it is (within the soft limits),
// leaving stream mode; a model channel forgets its desired value.
void hold_here_locked(uint8_t c)
{
    ChannelState &s = state[c];
    const control::ChannelGains &g = gains[c];
    int32_t here = s.position;
    s.hold = here > g.limit_max_counts ? g.limit_max_counts : (here < g.limit_min_counts ? g.limit_min_counts : here);
    s.prev_setpoint = s.hold;
    s.mode = TSA_SP_MODE_HOLD;
    s.open_loop = 0;
    models::forget_locked(c);
    adaptive::forget_locked(c);
}

// Interrupts off. Rows queued while no channel streams any more would play first in the next
// stream: a stopped or abandoned run's rest. Dropped.
void drop_unplayable_rows_locked()
{
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if (state[c].mode == TSA_SP_MODE_STREAM) {
            return;
        }
    }
    stream_flush_locked();
}

// Interrupts off (or in the tick). Streaming channels hold where they are, the ring is emptied.
void flush_locked()
{
    stream_flush_locked();
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        if (state[c].mode == TSA_SP_MODE_STREAM) {
            hold_here_locked(c);
        }
    }
}

// The tick in which the host lease expires: the rows of a host that is gone never play, and each
// channel not already in LEASE latches it and takes its lease_action.
void lease_expired()
{
    flush_locked();
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        ChannelState &s = state[c];
        const control::ChannelGains &g = gains[c];
        if (s.faults & TSA_FAULT_LEASE) {
            continue;  // expired before and not cleared: its hold is not restarted
        }
        s.faults |= TSA_FAULT_LEASE;
        if (g.lease_action == TSA_LEASE_HOLD && g.lease_hold_ticks != 0) {
            s.lease_hold_left = g.lease_hold_ticks;
            s.lease_output = OUT_DRIVE;
            if (stop_output(s, g) == OUT_DRIVE) {
                s.drive = TSA_DRIVE_HOLDING;
            }
        } else {
            s.lease_hold_left = 0;
            s.lease_output = g.lease_action == TSA_LEASE_COAST ? OUT_COAST : OUT_BRAKE;
            stop(c, 0, stop_output(s, g));  // at once, in this tick
        }
    }
}

// One channel's period. Inlined once per channel with c a constant (run_tick): state[c] and
// gains[c] become fixed addresses, which frees the pointer registers the loop's copy spilled
// around (~150 cycles a channel; ~5 KB of flash).
__attribute__((always_inline)) inline void control_channel(uint8_t c, int16_t raw, const int32_t *row,
                                                           uint8_t row_kinds)
{
    ChannelState &s = state[c];
    const control::ChannelGains &g = gains[c];
    s.position += (int16_t)(raw - s.last_raw);
    s.last_raw = raw;

    // A latched fault takes the channel out of the host's control: streamed rows pass it by.
    int32_t sp = s.hold;
    if (s.mode == TSA_SP_MODE_STREAM && !(s.faults & TSA_FAULTS_LATCHED)) {
        if (row != nullptr) {
            uint8_t kind = (uint8_t)((row_kinds >> (2u * c)) & 3u);
            if (kind == control::STREAM_COLUMN_COUNTS) {
                sp = row[c];
                s.hold = sp;  // an underrun holds the last streamed setpoint
                s.open_loop = 0;
                models::forget_locked(c);
                adaptive::forget_locked(c);
            } else if (kind == control::STREAM_COLUMN_VOLTS) {
                s.volts_duty = (int16_t)row[c];  // converted and clamped on arrival
                s.open_loop = 1;
                models::forget_locked(c);
                adaptive::forget_locked(c);
            } else {
                // A model value: served in the space the channel streamed it in, if still in it.
                float desired;
                memcpy(&desired, &row[c], sizeof(desired));
                uint8_t sp_of_row = stream_space[c];
                if ((stream_stale & (1u << c)) || sp_of_row != g.space) {
                    s.faults |= TSA_FAULT_MODEL;  // appended in a space the channel has left: not served
                } else if (sp_of_row == TSA_SPACE_ADAPTIVE) {
                    adaptive::set_desired_locked(c, desired, true);
                } else {
                    models::stream_desired_locked(c, sp_of_row, desired, s.hold, &s.faults);
                }
            }
        } else {
            s.faults |= TSA_FAULT_UNDERRUN;  // a model channel keeps its last desired value
            if (s.open_loop) {
                hold_here_locked(c);  // an open-loop channel holds where it is, not the last volts
                sp = s.hold;
            }
        }
    }
    if (s.open_loop) {
        sp = s.position;  // the position loop is off; a hold from here on holds here
        s.hold = sp;
    }
    // Model spaces (hysteretic, TCS), held or streamed: the model gives the turns target (models.cpp).
    int32_t model_target;
    if (models::tick_target(c, g.cpr, &model_target, &s.faults)) {
        sp = model_target;
        s.hold = model_target;
    }
    if (c < 3) {
        sp += bend_loop::offset_counts[c];  // the bending space's IMU loop (bend_loop.h): 0 when off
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
    if (heater::is_heater(c)) {
        heater::tick_channel(c, sp);
        return;
    }

    if ((s.faults & TSA_FAULTS_LATCHED) || s.lease_output != OUT_DRIVE || !g.enabled) {
        s.open_loop = 0;  // stopped, or holding on its own: at the position (s.hold) it had
        // Holding on its own after the lease expired: for lease_hold_ticks, then the brake.
        if (s.lease_hold_left != 0 && --s.lease_hold_left == 0) {
            s.lease_output = OUT_BRAKE;
        }
        uint8_t stopped = stop_output(s, g);
        if (stopped != OUT_DRIVE) {
            stop(c, 0, stopped);
            return;
        }
        s.drive = TSA_DRIVE_HOLDING;  // LEASE latched, nothing stops it: the loop runs on its own
    } else {
        s.drive = TSA_DRIVE_RUNNING;
    }

    // The adaptive space: its controller's voltage instead of the P term; a latched stop brakes.
    int16_t adaptive_duty = 0;
    int32_t adaptive_target = 0;
    uint8_t adaptive_how = adaptive::tick(c, s.position, s.duty, &adaptive_duty, &adaptive_target);
    if (adaptive_how == adaptive::TICK_STOP) {
        stop(c, TSA_FAULT_MODEL, OUT_BRAKE);
        return;
    }
    // P term in fixed point: duty = err * Kp (Q16), err pre-clamped so the product fits 32 bits.
    int32_t err = sp - s.position;
    int32_t d = 0;
    if (s.open_loop) {
        d = s.volts_duty;
    } else if (adaptive_how == adaptive::TICK_DRIVE) {
        d = adaptive_duty;
        s.setpoint = adaptive_target;
        s.hold = adaptive_target;  // leaving the controller, the position loop holds the model's angle
        err = 0;
    } else if (err > g.deadband_counts || err < -g.deadband_counts) {
        if (err >= g.err_saturation || err <= -g.err_saturation) {
            // At or beyond it the P term saturates (err_saturation x Kp >= umax + 2 counts,
            // apply_channel): without feed-forward the duty is +-umax whatever the product.
            if (!g.has_ff) {
                d = g.kp_q16 == 0 ? 0 : (err > 0 ? (int32_t)g.umax_duty + 2 : -(int32_t)g.umax_duty - 2);
                goto p_done;
            }
            err = err > 0 ? g.err_saturation : -g.err_saturation;
        }
        // 32 x 16 bits when Kp fits 16 (below 0.5 duty per count, any practical gain): inline
        // hardware multiplies (q16_mul.h) instead of the 32 x 32 library call, the same product.
        if ((uint32_t)g.kp_q16 < 32768UL) {
            d = q16_mul_round(err, (uint16_t)g.kp_q16);
        } else {
            d = (err * g.kp_q16 + 0x8000L) >> 16;
        }
    }
p_done:
    if (g.has_ff && !s.open_loop && adaptive_how != adaptive::TICK_DRIVE) {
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
    output(c, OUT_DRIVE, duty);  // duty 0: a DRV8871 coasts, a G2 brakes low (awake)
}

// Setpoint in turns -> counts, clamped to the soft limits (flagged on the channel).
int32_t to_counts(uint8_t c, float turns)
{
    const control::ChannelGains &g = gains[c];
    int32_t key = tsa_order_key(turns);
    if (key > g.limit_max_key) {
        state[c].faults |= TSA_FAULT_SP_CLAMPED;
        return g.limit_max_counts;  // == lrintf(limit_max_rev * cpr) (apply_channel)
    }
    if (key < g.limit_min_key) {
        state[c].faults |= TSA_FAULT_SP_CLAMPED;
        return g.limit_min_counts;
    }
    return lrintf(turns * g.cpr);
}

// Cycles of tick-interrupt work done while the main loop sleeps: idle() takes them out of its
// sleep time (note_sleep).
inline void count_in_sleep(uint32_t cycles)
{
    if (main_sleeping) {
        t_tick_in_sleep = 1;
        t_sleep_tick_cycles += cycles;
    }
}

// Cycles in 32 bits: a tick of an 8 ms period can take more than 65,535 cycles.
inline uint32_t counts_to_cycles(uint16_t counts)
{
    return count_shift == 3u ? (uint32_t)counts << 3 : (uint32_t)counts << 6;  // constant shifts
}

// One control period: encoders, sensors, models, channels, lease, timing. True: this tick's
// telemetry frame is due (send_telemetry, right after).
inline bool run_tick(bool catching_up)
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
    // A G2's FLT line low: DRIVER latches and the channel brakes (stop_output)
    uint8_t driver_faults = motor::g2_faults();
    if (driver_faults) {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (driver_faults & (1u << c)) {
                state[c].faults |= TSA_FAULT_DRIVER;
            }
        }
    }

    sensors::tick();
    heater::tick_begin();
    // Preisach state fed with the measured turns on telemetry ticks (before the channels, so a
    // new setpoint's inverse waits for the next tick instead of adding to this one).
    uint8_t hc = models::hyst_channel();
    if (hc < TSA_NUM_CHANNELS) {
        bool telemetry_tick = telemetry_decimation != 0 && telemetry_countdown == 1;
        int32_t pos = state[hc].position;  // a heater's: the voltage applied
        if (!heater::is_heater(hc)) {
            pos += (int16_t)(raw[hc] - state[hc].last_raw);
        }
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
    uint8_t tail = 0;
    if (streaming) {
        row = stream_take_row(wide, &row_kinds, &tail);
        if (row == nullptr) {
            underruns++;
        }
    }
    static_assert(TSA_NUM_CHANNELS == 4, "one control_channel per channel below");
    control_channel(0, raw[0], row, row_kinds);
    control_channel(1, raw[1], row, row_kinds);
    control_channel(2, raw[2], row, row_kinds);
    control_channel(3, raw[3], row, row_kinds);
    if (row != nullptr) {
        stream_row_played(tail);
    }

    // The lease: counted up to its expiry only (then it stays expired until a valid frame).
    if (lease_armed && lease_timeout_us != 0 && lease_elapsed_us <= lease_timeout_us) {
        lease_elapsed_us += period_us;
        if (lease_elapsed_us > lease_timeout_us) {
            lease_expired();
        }
    }

    bool telemetry_due = false;
    if (telemetry_decimation != 0 && --telemetry_countdown == 0) {
        telemetry_countdown = telemetry_decimation;
        // A tick run late, right after the one before (the CPU fell behind: a burst of
        // interrupts), sends no frame: the ticks catch up instead of losing periods.
        if (loop_gap < loop_starved_ticks && !catching_up) {
            telemetry_due = true;
        } else {
            telemetry_dropped++;  // the main loop (and the watchdog) first
        }
    }

    // TCNT1 restarted at the compare match: it counts the time since the tick was due.
    uint16_t counts = TCNT1;
    uint32_t cycles = counts_to_cycles(counts);
    t_cycles_sum += cycles;
    t_count++;
    if (cycles > t_cycles_max) {
        t_cycles_max = cycles;
    }
    uint8_t gap = (uint8_t)(loop_gap + 1u);
    if (gap != 0) {
        loop_gap = gap;
        if (gap > loop_gap_max) {
            loop_gap_max = gap;
        }
    }
    wake_main();
    count_in_sleep(cycles);
    return telemetry_due;
}

}  // namespace

// Timer 1 compare: the control tick. Interrupts are re-enabled at entry (ISR_NOBLOCK) so the
// encoder and UART ISRs preempt it (the TWI's wait: twi::hold_events); in_tick guards against
// re-entry. A compare match that comes
// while a tick still runs (a burst of received bytes stretched it) is not skipped: that tick
// runs as soon as the current one ends, so every period plays its row. Only a second match in
// the same tick is lost (counted: DIAG.tick_overruns).
//
// The telemetry frame is built and queued after the tick's timing (its CRC and copy take ~3,000
// cycles, the tick's control work ~3,500 at 1 kHz): the tick's figure is the control work's, and
// the frame's work never delays it. The state the frame reads stays the tick's (the next tick
// waits for in_tick); a compare match during the frame runs that tick right after it, and its
// timing counts from its compare match, so any delay the frame causes shows in that tick's figure.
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
    bool catching_up = false;
    do {
        tick_late = 0;
        // The bus's events wait for the control work's end (twi_bus.h), but for the adaptive
        // space's: its tick takes most of the period and needs the ADS1115's reads on time.
        bool hold_bus = adaptive::none_bound();
        if (hold_bus) {
            twi::hold_events();
        }
        bool telemetry_due = run_tick(catching_up);
        if (hold_bus) {
            twi::release_events();
        }
        if (telemetry_due) {
            uint16_t start = TCNT1;
            send_telemetry();
            uint16_t end = TCNT1;  // the counter restarts at a compare match
            uint16_t counts = end >= start ? (uint16_t)(end - start) : (uint16_t)(end + period_counts - start);
            count_in_sleep(counts_to_cycles(counts));
        }
        catching_up = true;
    } while (tick_late);
    in_tick = 0;
}

namespace control {

void apply_global(const tsa_params_global_t &g)
{
    static_assert(F_CPU == 16000000UL, "timer 1 counts: 2 per us at clk/8, 1/4 at clk/64");
    uint8_t shift = g.tick_period_us <= FW_TIMER1_FAST_MAX_US ? 3u : 6u;
    uint16_t counts = (uint16_t)(((uint32_t)g.tick_period_us * (F_CPU / 1000000UL)) >> shift);
    uint16_t starved = (uint16_t)(FW_LOOP_STARVED_US / g.tick_period_us);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        loop_starved_ticks = (uint8_t)(starved < 2u ? 2u : starved);
        period_us = g.tick_period_us;
        period_counts = counts;
        if (shift != count_shift) {
            count_shift = shift;
            timer_clock = shift == 3u ? _BV(CS11) : (uint8_t)(_BV(CS11) | _BV(CS10));
            if (TCCR1B & (_BV(CS12) | _BV(CS11) | _BV(CS10))) {
                TCCR1B = (uint8_t)(_BV(WGM12) | timer_clock);  // running: the new clock from here
            }
            TCNT1 = 0;
        }
        OCR1A = (uint16_t)(counts - 1u);
        if (TCNT1 >= counts - 1u) {
            TCNT1 = 0;
        }
        lease_timeout_us = (uint32_t)g.lease_timeout_ms * 1000UL;
        telemetry_decimation = g.telemetry_decimation;
        telemetry_countdown = g.telemetry_decimation;
        telemetry_params_locked(&g);
    }
    current::set_gain(g.g2_cs_uv_per_a);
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
    float kp_duty_per_count = p.kp_v_per_rev * duty_per_volt / cpr;
    k.kff_duty_per_count = p.kff_v_per_rps / period_s * duty_per_volt / cpr;
    k.umax_duty = (int16_t)floorf(umax * duty_per_volt);
    k.kp_q16 = lrintf(kp_duty_per_count * 65536.0f);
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
    k.limit_min_key = tsa_order_key(p.limit_min_rev);
    k.limit_max_key = tsa_order_key(p.limit_max_rev);
    k.mv_per_duty_q16 = lrintf(g.supply_voltage_v * 1000.0f / (float)(PWM_TOP + 1u) * 65536.0f);
    k.lease_action = p.lease_action;
    k.space = p.setpoint_space;
    uint32_t hold_ticks = ((uint32_t)p.lease_hold_ms * 1000UL + g.tick_period_us - 1u) / g.tick_period_us;
    k.lease_hold_ticks = (uint16_t)(hold_ticks > 0xFFFFu ? 0xFFFFu : hold_ticks);
    bool is_heater = p.driver_kind == TSA_DRIVER_HEATER;
    if (is_heater) {
        heater::derive(&k, g, umax, cpr);
    }
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        // A new counts-per-rev rescales the held setpoint so it stays the same in turns.
        if (gains[c].cpr > 0.0f && gains[c].cpr != cpr) {
            state[c].hold = lrintf((float)state[c].hold * gains[c].inv_cpr * cpr);
            state[c].prev_setpoint = state[c].hold;
        }
        gains[c] = k;
        if (p.setpoint_space != TSA_SPACE_VOLTAGE && state[c].open_loop) {
            hold_here_locked(c);  // out of the voltage space: hold where it is
        }
        heater::set_heater_locked(c, is_heater);
        if (current::g2_mask() & (1u << c) ? p.driver_kind != TSA_DRIVER_G2 : p.driver_kind == TSA_DRIVER_G2) {
            motor::set_driver(c, p.driver_kind);
            current::set_driver(c, p.driver_kind);
            state[c].output = 0xFF;  // the pins changed meaning: the next output is written
        }
    }
    sensors::adc_reconfigure();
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
    // Timer 1: CTC on OCR1A (WGM12), prescaler 8 (64 for periods beyond 32.768 ms), no output pins.
    TCCR1A = 0;
    TCCR1B = 0;
    TCNT1 = 0;
    apply_global(g);
}

void start()
{
    TIFR1 = _BV(OCF1A);
    TIMSK1 = _BV(OCIE1A);
    TCCR1B = (uint8_t)(_BV(WGM12) | timer_clock);
}

uint8_t latched_channel(uint8_t mask)
{
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        // the tick only sets bits and this loop's own clear_faults clears them: a torn 16-bit
        // read gives an older or a newer set, either a state the channel was in
        if ((mask & (1u << c)) && (state[c].faults & TSA_FAULTS_LATCHED)) {
            return c;
        }
    }
    return TSA_NO_FIELD;
}

void set_hold(uint8_t mask, const float turns[TSA_NUM_CHANNELS])
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        bool left_stream = false;
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if ((mask & (1u << c)) && !(state[c].faults & TSA_FAULTS_LATCHED)) {
                left_stream |= state[c].mode == TSA_SP_MODE_STREAM;
                state[c].hold = to_counts(c, turns[c]);
                state[c].mode = TSA_SP_MODE_HOLD;
                state[c].open_loop = 0;
                models::forget_locked(c);
                adaptive::forget_locked(c);
            }
        }
        if (left_stream) {
            drop_unplayable_rows_locked();  // a hold ends a stream: its rest never plays
        }
        note_effect_locked();
    }
}

void set_model_desired(uint8_t mask, const float value[TSA_NUM_CHANNELS])
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        bool left_stream = false;
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if ((mask & (1u << c)) && !(state[c].faults & TSA_FAULTS_LATCHED)) {
                left_stream |= state[c].mode == TSA_SP_MODE_STREAM;
                state[c].mode = TSA_SP_MODE_HOLD;
                state[c].open_loop = 0;
                models::set_desired_locked(c, value[c], state[c].hold);
            }
        }
        if (left_stream) {
            drop_unplayable_rows_locked();
        }
        if (mask != 0) {
            note_effect_locked();
        }
    }
}

int16_t volts_to_duty(uint8_t c, float volts, bool *clamped)
{
    const ChannelGains &g = gains[c];
    // mv_per_duty_q16: millivolts per PWM count in Q16 (apply_channel)
    float duty = g.mv_per_duty_q16 > 0 ? volts * (1000.0f * 65536.0f) / (float)g.mv_per_duty_q16 : 0.0f;
    if (duty > (float)g.umax_duty) {
        *clamped = true;
        return g.umax_duty;
    }
    if (duty < -(float)g.umax_duty) {
        *clamped = true;
        return (int16_t)-g.umax_duty;
    }
    return (int16_t)lrintf(duty);
}

void set_open_loop(uint8_t mask, const int16_t duty[TSA_NUM_CHANNELS], uint8_t clamped_mask)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        bool left_stream = false;
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            ChannelState &s = state[c];
            if ((mask & (1u << c)) && !(s.faults & TSA_FAULTS_LATCHED)) {
                left_stream |= s.mode == TSA_SP_MODE_STREAM;
                s.mode = TSA_SP_MODE_HOLD;
                s.hold = s.position;
                s.prev_setpoint = s.position;
                s.volts_duty = duty[c];
                s.open_loop = 1;
                models::forget_locked(c);
                if (clamped_mask & (1u << c)) {
                    s.faults |= TSA_FAULT_SP_CLAMPED;
                }
            }
        }
        if (left_stream) {
            drop_unplayable_rows_locked();
        }
        if (mask != 0) {
            note_effect_locked();
        }
    }
}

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

void clear_faults(uint8_t mask, uint8_t keep)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        bool resumed = false;
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            ChannelState &s = state[c];
            if (mask & (1u << c)) {
                uint16_t before = s.faults;
                bool stopped = stop_output(s, gains[c]) != OUT_DRIVE && (before & TSA_FAULTS_LATCHED);
                // a driver fault goes with an explicit clear of everything (keep 0) only
                s.faults = (uint16_t)((before & keep) | (keep != 0 ? (before & TSA_FAULT_DRIVER) : 0u));
                // A latched adaptive stop goes with an explicit clear of everything (keep 0) only.
                if (keep == 0 && adaptive::clear_locked(c)) {
                    hold_here_locked(c);  // back under the host, holding here
                    resumed = true;
                }
                if (!(s.faults & TSA_FAULT_LEASE)) {
                    s.lease_hold_left = 0;
                    s.lease_output = OUT_DRIVE;
                }
                // A channel coming back from a stop holds where it is, not where it was sent; one
                // that held on its own after the lease expired keeps holding its target.
                if (stopped && !(s.faults & TSA_FAULTS_LATCHED)) {
                    const ChannelGains &g = gains[c];
                    int32_t pos = s.position;
                    s.recovering = (pos > g.limit_max_counts || pos < g.limit_min_counts) ? 1 : 0;
                    s.hold = pos;
                    s.prev_setpoint = pos;
                    s.mode = TSA_SP_MODE_HOLD;
                    s.open_loop = 0;
                    models::forget_locked(c);
                    adaptive::forget_locked(c);
                    resumed = true;
                }
                s.stall_count = 0;
            }
        }
        lease_elapsed_us = 0;
        if (resumed) {
            drop_unplayable_rows_locked();  // a stopped run's rest
        }
    }
}

void estop()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        flush_locked();
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            stop(c, TSA_FAULT_ESTOP, OUT_BRAKE);
        }
    }
}

void flush_setpoints()
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        flush_locked();
        note_effect_locked();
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
                adaptive::forget_locked(c);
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
            out->drive[c] = state[c].drive;
        }
        out->underruns = underruns;
        out->stream_free = (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used());
        out->stream_rows = stream_rows_queued;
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
        out->period_cycles = (uint32_t)period_counts << count_shift;
        out->overruns = t_overruns;
        out->sleep_cycles = sleep_cycles_total;
        out->telemetry_dropped = telemetry_dropped;
        out->loop_gap_max = loop_gap_max;
        if (reset) {
            loop_gap_max = 0;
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
    return t << count_shift;
}

void note_sleep(uint32_t cycles)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { sleep_cycles_total += cycles; }
}

bool tick_ran_while_sleeping(uint32_t *cycles)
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

void note_loop_pass() { loop_gap = 0; }  // one byte: atomic

bool tick_is_late() { return tick_late != 0 || (TIFR1 & _BV(OCF1A)) != 0; }

bool pass_spanned_a_tick() { return loop_gap >= 2u; }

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
    // in clk/8 counts whatever the prescaler (hostlink's bytes per count)
    return ((uint32_t)(countdown - 1u) * period_counts + left_in_period) << (count_shift - 3u);
}


}  // namespace control

