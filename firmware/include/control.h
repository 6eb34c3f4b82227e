// Control tick (timer 1 CTC): P position loop per channel, setpoint ring, safety, telemetry
// (control.cpp, setpoint_ring.cpp, telemetry.cpp; control_internal.h).
// The tick ISR runs with interrupts re-enabled (ISR_NOBLOCK) so the encoder and UART ISRs are
// never delayed by it; all state it reads is changed by the main loop only inside ATOMIC
// blocks, i.e. between ticks. The tick works in encoder counts and PWM counts (integers): the
// P gain is a Q16 multiply, and only the velocity feed-forward (when kff > 0) multiplies a float;
// setpoints are converted from turns to counts (and clamped to the soft limits) in the main loop
// when they arrive.
#ifndef TSA_FW_CONTROL_H
#define TSA_FW_CONTROL_H

#include <stdint.h>

#include "tsa/messages.h"
#include "tsa/params.h"
#include "tsa/status.h"

namespace control {

struct ChannelGains {        // derived from tsa_params_channel_t by apply_channel()
    // A heater channel (driver_kind TSA_DRIVER_HEATER, heater.h) runs no position loop: it keeps
    // its derived values in the fields the P term would use (heater_*).
    union {
        int32_t kp_q16;           // Kp in PWM counts per encoder count of error, Q16 fixed point
        int32_t heater_root_q24;  // heater channels: sqrt(PWM counts) per setpoint count, Q24 (heater.h)
    };
    union {
        float kff_duty_per_count;    // feed-forward: PWM counts per (encoder count per tick)
        float heater_heat_per_tick;  // heater channels: T / heater_tau_s (heater.h)
    };
    union {
        int32_t err_saturation;     // |error| beyond which the P term saturates anyway
        int32_t heater_max_counts;  // heater channels: min(max_effort_v, supply) in setpoint counts
    };
    union {
        int32_t deadband_counts;
        float heater_cutoff_counts;  // heater channels: the heating estimate's cut-off, PWM counts
    };
    int32_t limit_min_counts, limit_max_counts;
    int16_t umax_duty;        // min(max_effort, supply) in PWM counts
    int16_t stall_duty;       // |duty| at or above this counts as saturated
    uint16_t stall_ticks;     // 0 = off; heater channels: the strain reading's timeout, ticks
    uint8_t enabled;
    uint8_t has_ff;
    float inv_cpr;            // for reporting: turns per count
    float cpr;
    int32_t limit_min_key, limit_max_key;  // the soft limits in turns as integers ordered like the floats (tsa/order_key.h)
    int32_t mv_per_duty_q16;  // for reporting the effort: millivolts per PWM count, Q16
    uint16_t lease_hold_ticks;  // lease_hold_ms in ticks (TSA_LEASE_HOLD)
    uint8_t lease_action;     // TSA_LEASE_*
    uint8_t space;            // setpoint_space (TSA_SPACE_*): the space a model column is served in
};

void init(const tsa_params_global_t &g, const tsa_params_channel_t ch[TSA_NUM_CHANNELS]);
void start();
// Apply blocks between ticks (called from the main loop; takes care of atomicity).
void apply_global(const tsa_params_global_t &g);
void apply_channel(uint8_t c, const tsa_params_channel_t &p, const tsa_params_global_t &g);

// Channels in mask hold `turns`; a channel with a latched fault (TSA_FAULTS_LATCHED) is left alone
// until CLEAR_FAULTS (latched_channel: the first such channel in mask, or TSA_NO_FIELD).
void set_hold(uint8_t mask, const float turns[TSA_NUM_CHANNELS]);
uint8_t latched_channel(uint8_t mask);
// Channels in mask (model spaces, accepted by models::accepts) take a desired value and HOLD.
void set_model_desired(uint8_t mask, const float value[TSA_NUM_CHANNELS]);
// What a stream row's column holds (2 bits per channel c at bit 2c of `kinds`): turns (stored as
// counts, clamped to the soft limits), or a desired value in a model space (stored as is and
// served by that model in the tick; a channel no longer in that space skips it, flag MODEL).
// STREAM_COLUMN_MODEL: a float desired value kept as is, served by the channel's model-like space
// (hysteretic, TCS, adaptive). Which of them is not in the 2 bits: stream_push records per channel
// the space it streamed in (ChannelGains.space at push time), and the tick serves the value only
// while the channel is still in that space; rows queued before a channel's next push in another
// space are skipped too (control_internal.h, stream_space). Skipped: flag MODEL.
enum : uint8_t { STREAM_COLUMN_COUNTS = 0, STREAM_COLUMN_MODEL = 1, STREAM_COLUMN_VOLTS = 3 };
// Volts (the voltage space) -> open-loop effort in PWM counts for channel c, clamped to
// +-min(max_effort, supply) (*clamped set then). Main loop: rows and held values are converted on arrival.
int16_t volts_to_duty(uint8_t c, float volts, bool *clamped);
// Channels in mask drive open loop at duty[c] (PWM counts, from volts_to_duty) and HOLD.
void set_open_loop(uint8_t mask, const int16_t duty[TSA_NUM_CHANNELS], uint8_t clamped_mask);
// Checks a value of a column in slow_mask: a model-space value (kept as is), or a value in a TSA
// space converted to turns in *out.
typedef tsa_status_t (*StreamValueFn)(uint8_t c, float value, float *out);
// Append rows to the stream ring (one pass, in row order). Columns in mask: turns (NaN/Inf
// rejected, clamped to the soft limits, converted to counts), or, for channels in slow_mask,
// checked (and for a counts column converted to turns) by `slow` first. The first bad value: its
// status, *bad_channel = its channel, nothing appended; all good but more rows than free slots:
// TSA_ERR_SIZE, nothing appended.
tsa_status_t stream_push(uint8_t mask, uint8_t rows, const float values[][TSA_NUM_CHANNELS], uint8_t kinds,
                         uint8_t slow_mask, StreamValueFn slow, uint8_t *bad_channel);
// STREAM_COUNTS: `rows` rows of counts (the first, then changes from the row before), clamped to
// the soft limits, columns outside mask hold 0 turns; TSA_ERR_SIZE when they do not fit (nothing
// appended), TSA_ERR_STATE while the model staging area holds the ring's memory.
tsa_status_t stream_push_counts(uint8_t mask, uint8_t rows, const int32_t first[TSA_NUM_CHANNELS],
                                const int16_t change[][TSA_NUM_CHANNELS]);
uint16_t stream_free();  // free 8-byte slots (a row takes 1 or 2: tsa/messages.h)
// The ring's memory is also the model staging area (models.cpp): an upload and a stream never run
// at once, and sharing them gives the ring 1 KiB more (255 ms of turns rows at 1 kHz) of cover for
// a host that stalls. lend_stream_memory: with the ring empty, true and *bytes = the ring's 2 KiB
// (4-aligned, FW_STREAM_SLOTS x 8); stream_push then refuses (TSA_ERR_STATE) until
// return_stream_memory. With rows queued: false.
bool lend_stream_memory(uint8_t **bytes, uint16_t *size);
void return_stream_memory();
// For the reply of the command being handled: the tick and free ring rows at which its setpoint
// change (set_hold, set_model_desired, stream_push) took effect, or now if it changed none.
void take_effect(uint32_t *tick, uint16_t *free_rows);
// Faults of the channels in mask, except the bits in keep. A channel left without a latched fault
// is back under the host's control: a stopped one holds where it is, one holding on its own after
// the lease expired keeps its target. Restarts the lease; empties the ring if no channel streams.
void clear_faults(uint8_t mask, uint8_t keep);
// Every channel brakes and latches ESTOP; the ring is emptied (nothing queued plays after the clear).
void estop();
// FLUSH_SETPOINTS: the ring emptied, every streaming channel holds where it is.
void flush_setpoints();
void zero_encoders(uint8_t mask);
void lease_renew();
void set_telemetry_decimation(uint16_t decimation);

struct Snapshot {
    uint32_t tick;
    float measured[TSA_NUM_CHANNELS];
    float setpoint[TSA_NUM_CHANNELS];
    uint16_t faults[TSA_NUM_CHANNELS];
    uint8_t mode[TSA_NUM_CHANNELS];
    uint8_t drive[TSA_NUM_CHANNELS];
    uint32_t underruns;
    uint16_t stream_free;  // ring slots free and rows queued at `tick` (the host counts from it)
    uint8_t stream_rows;
    uint8_t lease_ok;
};
void snapshot(Snapshot *out);
uint32_t tick_count();

// Telemetry: every decimation period the tick queues a tsa_msg_telemetry_t frame in the UART's
// TX ring itself (never taking the room of a reply; skipped frames counted in telemetry_dropped).

struct Timing {
    uint32_t cycles_sum, count;  // since the last take_timing(reset=true)
    uint32_t cycles_max, period_cycles;
    uint32_t overruns;           // ticks lost: two periods ended during one tick (a single late one runs right after)
    uint32_t sleep_cycles;       // main loop asleep (minus tick ISR time) since the last reset
    uint32_t telemetry_dropped;  // since boot
    uint8_t loop_gap_max;        // most ticks between two main-loop passes since the last reset
};
void take_timing(Timing *out, bool reset);
// CPU cycles since boot, from the tick counter and timer 1 (8-cycle resolution).
uint32_t now_cycles();
void note_sleep(uint32_t cycles);  // main loop: cycles spent asleep (minus tick ISR time)
bool tick_ran_while_sleeping(uint32_t *cycles);
void set_sleeping(bool sleeping);  // main loop: about to sleep / woke up
// Main loop: a pass begins (it feeds the watchdog). The tick counts the ticks between passes
// (Timing.loop_gap_max): the watchdog's view of the main loop, at the tick's resolution.
void note_loop_pass();
// In the tick: the next period's compare match came while this tick runs (it runs right after).
bool tick_is_late();
// A whole tick period has passed since this main-loop pass began.
bool pass_spanned_a_tick();
// Timer 1 counts (FW_TIMER1_CYCLES_PER_COUNT cycles each) until the tick that queues the next
// telemetry frame; 0 when it is due now, UINT32_MAX when telemetry is off. The main loop starts a
// command only when that frame will still find room after the reply (hostlink.cpp, service_link).
uint32_t counts_to_next_telemetry();

}  // namespace control

#endif
