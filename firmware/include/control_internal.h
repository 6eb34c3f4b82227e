// State the control module's three files share (other modules use control.h only):
//   control.cpp        the control law, the tick ISR, parameters, faults, timing;
//   setpoint_ring.cpp  the setpoint ring the main loop appends to and the tick plays;
//   telemetry.cpp      the telemetry frame the tick builds and queues.
// The tick reads all of it; the main loop changes it only inside ATOMIC blocks (control.h).
#ifndef TSA_FW_CONTROL_INTERNAL_H
#define TSA_FW_CONTROL_INTERNAL_H

#include <stdint.h>
#include <string.h>

#include "config.h"
#include "control.h"

namespace control {
namespace internal {

// ---- channel state (control.cpp) ----

// What a channel's bridge does (ChannelState.output, .lease_output).
enum : uint8_t { OUT_DRIVE = 0, OUT_COAST = 1, OUT_BRAKE = 2 };

struct ChannelState {
    int32_t position;       // counts, widened from the encoder's 16-bit counter
    int32_t hold;           // hold setpoint, counts (already within the soft limits)
    int32_t setpoint;       // setpoint used in the last tick
    int32_t prev_setpoint;  // for the velocity feed-forward
    union {
        int32_t stall_ref;  // position when the stall timer last restarted
        float heat;         // heater channels: the heating estimate, a share of full power (heater.h)
    };
    int16_t last_raw;
    int16_t duty;           // applied effort, PWM counts (signed)
    int16_t applied;        // last value written to the bridge (skip identical writes)
    uint16_t stall_count;   // ticks of saturated effort without movement
    uint16_t faults;        // TSA_FAULT_* (16 bits: DRIVER is bit 8)
    uint8_t mode;           // TSA_SP_MODE_*
    uint8_t recovering;     // cleared while beyond a limit: may drive back inside only
    uint8_t output;         // OUT_*: what `applied` means
    uint8_t lease_output;   // what the expired lease does: OUT_DRIVE (no lease stop, or holding), OUT_BRAKE, OUT_COAST
    uint16_t lease_hold_left;  // ticks the channel still holds on its own after the lease expired
    uint8_t drive;          // TSA_DRIVE_*, for STATUS and telemetry
    uint8_t open_loop;      // the voltage space: the bridge takes volts_duty, the position loop is off
    int16_t volts_duty;     // open-loop effort, PWM counts (within +-umax_duty)
};

extern ChannelGains gains[TSA_NUM_CHANNELS];
extern ChannelState state[TSA_NUM_CHANNELS];
extern volatile uint32_t ticks;

// The tick and free ring slots at which the command being handled took effect, read in the same
// atomic block as the change: a tick running between the change and the reply then lands on the
// right side, so (hold tick - first push tick - underruns) counts the rows played exactly.
extern uint32_t effect_tick;
extern uint16_t effect_free;
extern uint8_t effect_noted;

// ---- the setpoint ring (setpoint_ring.cpp) ----

// 8-byte slots (tsa/messages.h, TSA_STREAM_NARROW_MAX_DELTA). A narrow row is one slot of four
// int16 changes of counts from the row before (its bit set in stream_narrow); a wide row is two
// slots holding four int32: counts, or the float bits of a desired value in a model space, as its
// kind byte says per channel (control::STREAM_COLUMN_*, 2 bits each, fixed on arrival), kept as
// two nibbles: the low one at the row's first slot, the high one at its second
// (stream_kind_nibbles, two slots a byte). At 1 kHz a turns stream is narrow: 255 ms of rows in 2 KiB.
extern int16_t stream_slots[FW_STREAM_SLOTS][TSA_NUM_CHANNELS];
extern uint8_t stream_narrow[FW_STREAM_SLOTS / 8u];
extern uint8_t stream_kind_nibbles[FW_STREAM_SLOTS / 2u];

inline bool slot_is_narrow(uint8_t slot) { return (stream_narrow[slot >> 3] >> (slot & 7u)) & 1u; }
inline void set_slot_narrow(uint8_t slot, bool narrow)
{
    uint8_t bit = (uint8_t)(1u << (slot & 7u));
    stream_narrow[slot >> 3] = narrow ? (uint8_t)(stream_narrow[slot >> 3] | bit) : (uint8_t)(stream_narrow[slot >> 3] & ~bit);
}
inline uint8_t slot_nibble(uint8_t slot)
{
    uint8_t b = stream_kind_nibbles[slot >> 1];
    return (slot & 1u) ? (uint8_t)(b >> 4) : (uint8_t)(b & 0x0Fu);
}
inline void set_slot_nibble(uint8_t slot, uint8_t nibble)
{
    uint8_t &b = stream_kind_nibbles[slot >> 1];
    b = (slot & 1u) ? (uint8_t)((b & 0x0Fu) | (uint8_t)(nibble << 4)) : (uint8_t)((b & 0xF0u) | (nibble & 0x0Fu));
}
// Model columns (STREAM_COLUMN_MODEL) per channel: stream_space[c], the space of c's model columns
// (its ChannelGains.space at its last push with one); a push in another space while rows are
// queued sets c's bit in stream_stale and stream_stale_head[c] = the head before it: model columns
// of c in the rows before that slot were pushed in an earlier space and are skipped (flag MODEL).
// The bit clears when the tail reaches that slot, and with a flush.
extern uint8_t stream_space[TSA_NUM_CHANNELS];
extern uint8_t stream_stale_head[TSA_NUM_CHANNELS];
extern uint8_t stream_stale;
extern volatile uint8_t stream_head;         // main loop writes
extern volatile uint8_t stream_tail;         // tick reads
extern volatile uint8_t stream_rows_queued;  // rows (not slots) in the ring
// The counts of the last row played (tick), the base of the next narrow row's changes.
extern int32_t played_counts[TSA_NUM_CHANNELS];

inline uint8_t stream_used() { return (uint8_t)(stream_head - stream_tail); }  // slots

// Tick: the next row, nullptr when the ring is empty: per channel its counts (or a model value's
// float bits, as *row_kinds says; 0: all counts), in played_counts or in `wide`. *next_tail is the
// tail past it, for stream_row_played once the channels have taken the row.
inline const int32_t *stream_take_row(int32_t wide[TSA_NUM_CHANNELS], uint8_t *row_kinds, uint8_t *next_tail)
{
    uint8_t tail = stream_tail;
    if (stream_used() == 0) {
        return nullptr;
    }
    if (stream_stale) {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            if (stream_stale_head[c] == tail) {
                stream_stale = (uint8_t)(stream_stale & ~(1u << c));  // the rows of its earlier space have played
            }
        }
    }
    if (slot_is_narrow(tail)) {
        const int16_t *change = stream_slots[tail];
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            played_counts[c] += change[c];
        }
        *row_kinds = 0;  // every column counts
        *next_tail = (uint8_t)(tail + 1u);
        return played_counts;
    }
    memcpy(wide, stream_slots[tail], 8);
    memcpy(wide + 2, stream_slots[(uint8_t)(tail + 1u)], 8);  // the ring may wrap between the halves
    memcpy(played_counts, wide, 4 * TSA_NUM_CHANNELS);  // model columns too: a narrow row never follows them
    *row_kinds = (uint8_t)(slot_nibble(tail) | (uint8_t)(slot_nibble((uint8_t)(tail + 1u)) << 4));
    *next_tail = (uint8_t)(tail + 2u);
    return wide;
}

inline void stream_row_played(uint8_t next_tail)
{
    stream_tail = next_tail;
    stream_rows_queued = (uint8_t)(stream_rows_queued - 1u);
}

// Interrupts off (or in the tick). Drop every queued row: the tick's narrow base becomes the last
// row appended, as if all had played, so rows appended later decode from the right base.
void stream_flush_locked();

// Interrupts off. The first change of a command counts (set_setpoint: the hold before the models).
inline void note_effect_locked()
{
    if (!effect_noted) {
        effect_noted = 1;
        effect_tick = ticks;
        effect_free = (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used());
    }
}

// ---- the telemetry frame (telemetry.cpp) ----

// Tick interrupt, after the tick's work: build this tick's telemetry frame and queue it in the TX
// ring (counted in telemetry_dropped when the line has no room).
void send_telemetry();
// The active global block (sensor transfer functions); called with interrupts off.
void telemetry_params_locked(const tsa_params_global_t *g);
extern uint32_t telemetry_dropped;

}  // namespace internal
}  // namespace control

#endif
