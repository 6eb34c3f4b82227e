// The setpoint ring: STREAM_SETPOINTS / STREAM_COUNTS rows appended by the main loop (checked,
// clamped to the soft limits, narrow or wide: control_internal.h), played one a tick by the
// control tick (stream_take_row); its memory doubles as the model staging area.
#include <avr/io.h>
#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "control_internal.h"
#include "tsa/order_key.h"

using namespace control::internal;

namespace control {
namespace internal {
int16_t stream_slots[FW_STREAM_SLOTS][TSA_NUM_CHANNELS] __attribute__((aligned(4)));
uint8_t stream_narrow[FW_STREAM_SLOTS / 8u];
uint8_t stream_kind_nibbles[FW_STREAM_SLOTS / 2u];
volatile uint8_t stream_head;
volatile uint8_t stream_tail;
volatile uint8_t stream_rows_queued;
int32_t played_counts[TSA_NUM_CHANNELS];
uint8_t stream_space[TSA_NUM_CHANNELS];
uint8_t stream_stale_head[TSA_NUM_CHANNELS];
uint8_t stream_stale;
static_assert(sizeof(stream_slots) >= TSA_MODEL_STAGING_BYTES, "the stream ring's memory holds the model staging area");
static_assert(sizeof(stream_slots[0]) == 8 && TSA_STREAM_NARROW_MAX_DELTA == INT16_MAX, "narrow slot layout");
}  // namespace internal
}  // namespace control

namespace {
uint8_t stream_lent;  // the slots' memory is the model staging area (lend_stream_memory)
// The counts of the last row appended, the base of a narrow row's changes: equal to the tick's
// played_counts whenever the ring is empty (rows play once each, in order), and both 0 at boot.
// pushed_kinds: the last appended row's kind byte (a narrow row needs counts there).
int32_t pushed_counts[TSA_NUM_CHANNELS];
uint8_t pushed_kinds;
}  // namespace

namespace control {

uint16_t stream_free() { return (uint16_t)(FW_STREAM_SLOTS - 1u - stream_used()); }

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

namespace internal {
void stream_flush_locked()
{
    stream_tail = stream_head;
    stream_rows_queued = 0;
    stream_stale = 0;
    memcpy(played_counts, pushed_counts, sizeof(played_counts));  // the base of the next narrow row
}
}  // namespace internal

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
            set_slot_narrow(h, true);
            *head = (uint8_t)(h + 1u);
            *free_slots = (uint8_t)(*free_slots - 1u);
            return true;
        }
    }
    if (*free_slots < 2u) {
        return false;
    }
    memcpy(stream_slots[h], row, 8);
    set_slot_narrow(h, false);
    set_slot_nibble(h, kinds);
    h = (uint8_t)(h + 1u);
    memcpy(stream_slots[h], row + 2, 8);  // the ring may wrap between the halves
    set_slot_nibble(h, (uint8_t)(kinds >> 4));
    *head = (uint8_t)(h + 1u);
    *free_slots = (uint8_t)(*free_slots - 2u);
    return true;
}

// The rows are written: remember the last as the next narrow base, publish them, switch the
// channels in mask to STREAM and flag the clamped ones.
inline void publish_rows(uint8_t head, uint8_t rows, uint8_t mask, uint8_t clamped, const int32_t *last,
                         uint8_t kinds)
{
    pushed_kinds = kinds;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        // With the head: a flush by the tick (the lease) takes the base of the rows it drops.
        memcpy(pushed_counts, last, sizeof(pushed_counts));
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            // A model column: the space it is served in; rows queued in another space go stale.
            if (((kinds >> (2u * c)) & 3u) == STREAM_COLUMN_MODEL && stream_space[c] != gains[c].space) {
                if (stream_used() != 0) {
                    stream_stale = (uint8_t)(stream_stale | (1u << c));
                    stream_stale_head[c] = stream_head;
                }
                stream_space[c] = gains[c].space;
            }
        }
        stream_head = head;
        stream_rows_queued = (uint8_t)(stream_rows_queued + rows);
        note_effect_locked();
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            // A channel with a latched fault stays out of stream mode until CLEAR_FAULTS.
            if ((mask & (1u << c)) && !(state[c].faults & TSA_FAULTS_LATCHED)) {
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
                if ((column_kinds & 3u) == STREAM_COLUMN_VOLTS) {
                    bool over = false;  // open-loop effort: PWM counts, clamped to the supply here
                    *dst = volts_to_duty((uint8_t)(g - gains), t, &over);
                    if (over) {
                        clamped |= bit;
                    }
                    continue;
                }
                if ((column_kinds & 3u) == STREAM_COLUMN_MODEL) {
                    memcpy(dst, &t, sizeof(float));  // desired value in a model space, served in the tick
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
            int32_t key = tsa_order_key(t);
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

}  // namespace control
