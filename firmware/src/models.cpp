#include "models.h"

#if TSA_FW_MODELS

#include <math.h>
#include <stddef.h>
#include <string.h>
#include <util/atomic.h>

#include "control.h"

extern "C" {
#include "tsa/coil.h"
#include "tsa/params.h"
#include "tsa/preisach.h"
}

namespace {

// The parts of a tsa_preisach_table_t used at L levels: the header (node inputs included), then
// L (L + 1) / 2 4-byte Everett entries (shared/src/preisach_*.c touch no element beyond;
// docs/hysteresis.md s. 7).
const uint16_t PREISACH_TABLE_HEADER = offsetof(tsa_preisach_table_t, everett);
const uint16_t PREISACH_PARAMS_HEADER = offsetof(tsa_preisach_params_t, density);
const uint16_t PREISACH_MAX_CELLS = TSA_MODEL_PREISACH_MAX_LEVELS * (TSA_MODEL_PREISACH_MAX_LEVELS + 1) / 2;
const uint16_t PREISACH_TABLE_BYTES = PREISACH_TABLE_HEADER + 4u * PREISACH_MAX_CELLS;
// Commit of a Preisach model: its params at the start of the staging area, the new table built
// behind them (4-aligned), then copied over the active one.
const uint16_t STAGED_TABLE_OFFSET = 512u;

static_assert(TSA_MODEL_STAGING_BYTES == sizeof(tsa_coil_lut_t), "staging holds one TCS table");
static_assert(PREISACH_PARAMS_HEADER + 4u * PREISACH_MAX_CELLS <= STAGED_TABLE_OFFSET, "staged params");
static_assert(STAGED_TABLE_OFFSET + PREISACH_TABLE_BYTES <= TSA_MODEL_STAGING_BYTES, "staged table");
static_assert(TSA_MODEL_PREISACH_MAX_LEVELS <= TSA_PREISACH_MAX_LEVELS, "device L within the operator's");
static_assert(2 * TSA_PREISACH_SUBDIVIDE_MAX_LEVELS <= TSA_MODEL_PREISACH_MAX_LEVELS, "a subdivided grid fits the table");
static_assert(PREISACH_PARAMS_HEADER == 16, "wire layout of the staged Preisach header");
// The RAM figures of models.h's header comment.
static_assert(PREISACH_TABLE_BYTES == 660 && PREISACH_TABLE_HEADER == 180, "models.h: Preisach table 660 B");
static_assert(sizeof(tsa_preisach_state_t) == 500, "models.h: Preisach state 500 B");
static_assert(sizeof(tsa_coil_lut_t) == 1176, "models.h: staged TCS table 1176 B");
static_assert(sizeof(tsa_coil_lut_fixed_t) == 1276, "models.h: active TCS table (integer) 1276 B");

enum : uint8_t { MODEL_NONE = 0, MODEL_READY = 1, MODEL_SWAPPING = 2 };

// The staging area is the stream ring's memory, borrowed from the first chunk to the commit
// (control::lend_stream_memory): nullptr while not held.
uint8_t *staging;
uint16_t staged_end;  // bytes staged contiguously from offset 0 since the last commit

void release_staging()
{
    staged_end = 0;
    if (staging != nullptr) {
        staging = nullptr;
        control::return_stream_memory();
    }
}

uint8_t hyst_table_bytes[PREISACH_TABLE_BYTES] __attribute__((aligned(4)));
tsa_preisach_state_t hyst_state;
tsa_coil_lut_fixed_t tcs_fixed __attribute__((aligned(4)));  // the tick's integer form of the committed table
uint8_t tcs_lent;                // its memory is the adaptive space's (lend_tcs_memory)

inline tsa_preisach_table_t *hyst_table() { return reinterpret_cast<tsa_preisach_table_t *>(hyst_table_bytes); }

struct Hyst {
    volatile uint8_t status;  // MODEL_*
    uint8_t channel;
    uint8_t has_desired;
    uint8_t new_desired;      // run the inverse at the next tick
    uint8_t pending_feed;     // feed at the next tick whether due or not (after a commit)
    uint8_t fed_valid;
    int32_t fed_counts;
    int32_t target_counts;
    uint32_t feeds;
    float desired, predicted, input_turns;
    float out_lo, out_hi;     // declared range: the lowest and highest output of any memory state
    // Plane positions to encoder counts in Q8 (i_lo cpr 256, l cpr 256) for the cpr whose float
    // bits are scale_cpr_bits: integer targets from the inverse's integer core (docs/hysteresis.md).
    uint32_t scale_cpr_bits;
    uint8_t scale_valid;      // 0: recompute at the next inverse (new model)
    uint8_t scale_fits;       // the Q8 values fit tsa_preisach_position_scaled (else float input)
    int32_t origin_q8, edge_q8;
};
struct Tcs {
    volatile uint8_t status;
    uint8_t channel;
    uint8_t has_desired;
    uint8_t hint;
    uint8_t units_valid;    // units is desired_m's conversion (its bits in desired_bits)
    int32_t target_counts;
    float desired_m;
    uint32_t desired_bits;
    uint32_t units;
};
Hyst hyst;
Tcs tcs;
uint8_t space[TSA_NUM_CHANNELS];

}  // namespace

namespace models {

uint8_t bound_mask;

namespace {
// The channels the two models are bound to: hyst.channel and tcs.channel, as a mask for the tick.
void bind_locked(uint8_t hyst_channel, uint8_t tcs_channel)
{
    hyst.channel = hyst_channel;
    tcs.channel = tcs_channel;
    uint8_t mask = 0;
    if (hyst_channel < TSA_NUM_CHANNELS) {
        mask |= (uint8_t)(1u << hyst_channel);
    }
    if (tcs_channel < TSA_NUM_CHANNELS) {
        mask |= (uint8_t)(1u << tcs_channel);
    }
    bound_mask = mask;
}
}  // namespace

void init()
{
    memset(&hyst, 0, sizeof(hyst));
    memset(&tcs, 0, sizeof(tcs));
    bind_locked(TSA_NO_FIELD, TSA_NO_FIELD);
    release_staging();
}

tsa_status_t chunk(uint16_t offset, uint8_t len, const uint8_t *data, uint8_t *check)
{
    *check = TSA_NO_FIELD;
    if (len == 0 || len > TSA_MODEL_CHUNK_MAX_BYTES || (uint32_t)offset + len > TSA_MODEL_STAGING_BYTES) {
        return TSA_ERR_SIZE;
    }
    if (staging == nullptr) {
        uint16_t size = 0;
        if (!control::lend_stream_memory(&staging, &size)) {
            staging = nullptr;
            *check = TSA_MODEL_CHECK_STREAMING;  // rows still queued: the memory is the ring's
            return TSA_ERR_STATE;
        }
        if (size < TSA_MODEL_STAGING_BYTES) {  // config.h sizes the ring for it (static_assert in setpoint_ring.cpp)
            release_staging();
            return TSA_ERR_STATE;
        }
    }
    memcpy(staging + offset, data, len);
    if (offset <= staged_end && offset + len > staged_end) {
        staged_end = (uint16_t)(offset + len);
    }
    return TSA_OK;
}

static tsa_status_t commit_preisach(uint8_t channel, uint16_t size, uint8_t *check)
{
    uint8_t levels = staging[0];
    uint16_t cells = (uint16_t)(levels * (levels + 1u) / 2u);
    if (levels == 0 || levels > TSA_MODEL_PREISACH_MAX_LEVELS || size != PREISACH_PARAMS_HEADER + 4u * cells) {
        *check = TSA_MODEL_CHECK_SIZE;
        return TSA_ERR_SIZE;
    }
    const tsa_preisach_params_t *params = reinterpret_cast<const tsa_preisach_params_t *>(staging);
    tsa_preisach_table_t *fresh = reinterpret_cast<tsa_preisach_table_t *>(staging + STAGED_TABLE_OFFSET);
    tsa_status_t st = tsa_preisach_table_init(fresh, params);  // validates sizes, NaN/inf, signs
    if (st != TSA_OK) {
        *check = TSA_MODEL_CHECK_CONTENT;
        return st;
    }
    // A first model stays "none" while copied: "swapping" would let telemetry report the
    // zero-initialised predicted output as a model value (an intermittent 2.0 deg mismatch in
    // tests/test_fw_models.py when a telemetry tick fell into the copy).
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { if (hyst.status != MODEL_NONE) hyst.status = MODEL_SWAPPING; }
    // the table's grid may subdivide a coarse plane (L <= 7: at most 14 grid levels, within the 15 held)
    memcpy(hyst_table_bytes, fresh, PREISACH_TABLE_HEADER + 4u * (fresh->levels * (fresh->levels + 1u) / 2u));
    tsa_preisach_state_init(&hyst_state, hyst_table());
    float out = 0.0f;
    tsa_preisach_output(hyst_table(), &hyst_state, &out);
    // The initial state (every rho and mu relay down) and the top (every relay up at i_max) are
    // the output's extremes over all states (rho, mu share one sign: preisach.h, cases 1 and 2).
    float total = 0.0f;  // F(i_max, i_lo): the output at i_max is bias + F
    tsa_preisach_everett(hyst_table(), hyst_table()->i_max, hyst_table()->i_lo, &total);
    float top = hyst_table()->bias + total;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        // A new model gives the old desired output a new meaning: the channel holds until told.
        bind_locked(channel, tcs.channel);
        hyst.has_desired = 0;
        hyst.new_desired = 0;
        hyst.pending_feed = 1;  // the fresh state takes the measured input at the next tick
        hyst.scale_valid = 0;   // new i_lo and l: new counts scale
        hyst.fed_valid = 0;
        hyst.feeds = 0;
        hyst.out_lo = out < top ? out : top;
        hyst.out_hi = out < top ? top : out;
        hyst.predicted = out;
        hyst.input_turns = hyst_state.extrema[0];
        hyst.status = MODEL_READY;
    }
    return TSA_OK;
}

static tsa_status_t commit_tcs(uint8_t channel, uint16_t size, uint8_t *check)
{
    if (tcs_lent) {
        *check = TSA_MODEL_CHECK_CONTENT;
        return TSA_ERR_STATE;  // the adaptive space holds the table's memory
    }
    if (size != sizeof(tsa_coil_lut_t)) {
        *check = TSA_MODEL_CHECK_SIZE;
        return TSA_ERR_SIZE;
    }
    tsa_status_t st = tsa_coil_lut_check(reinterpret_cast<const tsa_coil_lut_t *>(staging));
    if (st != TSA_OK) {
        *check = TSA_MODEL_CHECK_CONTENT;
        return st;
    }
    // The integer form is built in place: the tick holds while swapping. tsa_coil_lut_fixed_init
    // validates before it writes, so a table it refuses leaves the old one, still active.
    uint8_t before = tcs.status;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { tcs.status = MODEL_SWAPPING; }
    st = tsa_coil_lut_fixed_init(&tcs_fixed, reinterpret_cast<const tsa_coil_lut_t *>(staging));
    if (st != TSA_OK) {
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { tcs.status = before; }
        *check = TSA_MODEL_CHECK_CONTENT;
        return st;
    }
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        bind_locked(hyst.channel, channel);
        tcs.has_desired = 0;
        tcs.hint = 0;
        tcs.units_valid = 0;
        tcs.status = MODEL_READY;
    }
    return TSA_OK;
}

void discard_staging() { release_staging(); }

tsa_status_t commit(uint8_t kind, uint8_t channel, uint16_t size, uint8_t *check)
{
    *check = TSA_NO_FIELD;
    tsa_status_t st;
    if (kind != TSA_MODEL_KIND_PREISACH && kind != TSA_MODEL_KIND_TCS_LUT) {
        *check = TSA_MODEL_CHECK_KIND;
        st = TSA_ERR_RANGE;
    } else if (channel >= TSA_NUM_CHANNELS) {
        *check = TSA_MODEL_CHECK_CHANNEL;
        st = TSA_ERR_RANGE;
    } else if (size > TSA_MODEL_STAGING_BYTES || size == 0) {
        *check = TSA_MODEL_CHECK_SIZE;
        st = TSA_ERR_SIZE;
    } else if (staging == nullptr || staged_end < size) {
        *check = TSA_MODEL_CHECK_STAGED;
        st = TSA_ERR_STATE;
    } else if (kind == TSA_MODEL_KIND_PREISACH) {
        st = commit_preisach(channel, size, check);
    } else {
        st = commit_tcs(channel, size, check);
    }
    release_staging();  // every commit consumes the staging area (a Preisach commit builds in it)
    return st;
}

bool lend_tcs_memory(uint8_t **bytes, uint16_t size)
{
    if (tcs.status != MODEL_NONE || size > sizeof(tcs_fixed)) {
        return false;
    }
    tcs_lent = 1;
    *bytes = reinterpret_cast<uint8_t *>(&tcs_fixed);
    return true;
}

void return_tcs_memory() { tcs_lent = 0; }

void set_space(uint8_t c, uint8_t sp)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        space[c] = sp;
        if (sp != TSA_SPACE_HYSTERETIC && hyst.channel == c) {
            hyst.has_desired = 0;
        }
        if (sp != TSA_SPACE_TCS_CONTRACTION && tcs.channel == c) {
            tcs.has_desired = 0;
        }
    }
}

bool accepts(uint8_t c, uint8_t sp)
{
    if (sp == TSA_SPACE_HYSTERETIC) {
        return hyst.status != MODEL_NONE && hyst.channel == c;
    }
    if (sp == TSA_SPACE_TCS_CONTRACTION) {
        return tcs.status != MODEL_NONE && tcs.channel == c;
    }
    return false;
}

void set_desired_locked(uint8_t c, float value, int32_t hold_counts)
{
    if (space[c] == TSA_SPACE_HYSTERETIC && hyst.channel == c) {
        if (!hyst.has_desired) {
            hyst.target_counts = hold_counts;
        }
        hyst.desired = value;
        hyst.has_desired = 1;
        hyst.new_desired = 1;
    } else if (space[c] == TSA_SPACE_TCS_CONTRACTION && tcs.channel == c) {
        if (!tcs.has_desired) {
            tcs.target_counts = hold_counts;
        }
        tcs.desired_m = value;
        tcs.has_desired = 1;
    }
}

tsa_status_t stream_check(uint8_t c, uint8_t sp, float value)
{
    if (!isfinite(value)) {
        return TSA_ERR_NAN;
    }
    if (!accepts(c, sp)) {
        return TSA_ERR_STATE;
    }
    if (sp == TSA_SPACE_HYSTERETIC) {
        return value < hyst.out_lo || value > hyst.out_hi ? TSA_ERR_RANGE : TSA_OK;
    }
    // The conversion's own range test, on the table the tick will use (main loop: no commit between).
    uint32_t units = 0;
    tsa_status_t st = tsa_coil_lut_fixed_units(&tcs_fixed, value, &units);
    return st == TSA_OK ? TSA_OK : TSA_ERR_RANGE;
}

static inline uint32_t float_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof(b));
    return b;
}

void stream_desired_locked(uint8_t c, uint8_t sp, float value, int32_t hold_counts, uint16_t *faults)
{
    if (space[c] != sp || !accepts(c, sp)) {
        *faults |= TSA_FAULT_MODEL;  // appended in a space the channel has left: not served
        return;
    }
    if (sp == TSA_SPACE_HYSTERETIC) {
        if (!hyst.has_desired) {
            hyst.target_counts = hold_counts;
            hyst.new_desired = 1;
        } else if (float_bits(value) != float_bits(hyst.desired)) {  // integer compare: cheap on the AVR
            hyst.new_desired = 1;
        }
        hyst.desired = value;
        hyst.has_desired = 1;
    } else {
        if (!tcs.has_desired) {
            tcs.target_counts = hold_counts;
        }
        tcs.desired_m = value;
        tcs.has_desired = 1;
    }
}

void forget_bound_locked(uint8_t c)
{
    if (hyst.channel == c) {
        hyst.has_desired = 0;
        hyst.new_desired = 0;
    }
    if (tcs.channel == c) {
        tcs.has_desired = 0;
    }
}

void tick_feed(bool feed_due, bool telemetry_off, int32_t position_counts, float inv_cpr)
{
    if (hyst.status != MODEL_READY) {
        return;
    }
    if (!(feed_due || telemetry_off || hyst.pending_feed)) {
        return;
    }
    hyst.pending_feed = 0;
    if (hyst.fed_valid && position_counts == hyst.fed_counts) {
        return;  // quantised to the encoder: an unchanged count is no new input
    }
    const tsa_preisach_table_t *t = hyst_table();
    float input = (float)position_counts * inv_cpr;
    if (input < t->i_min) {
        input = t->i_min;
    } else if (input > t->i_max) {
        input = t->i_max;
    }
    if (tsa_preisach_update(&hyst_state, t, input) == TSA_OK) {
        tsa_preisach_output(t, &hyst_state, &hyst.predicted);
        hyst.input_turns = input;
        hyst.fed_counts = position_counts;
        hyst.fed_valid = 1;
        hyst.feeds++;
    }
}

static inline uint32_t cpr_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof(b));
    return b;
}

// The Q8 counts scale of plane positions for this cpr (float arithmetic only when the model or
// the cpr changed); false when it does not fit the integer conversion.
static bool hyst_scale(const tsa_preisach_table_t *t, float cpr)
{
    uint32_t bits = cpr_bits(cpr);
    if (!hyst.scale_valid || bits != hyst.scale_cpr_bits) {
        float origin = t->i_lo * cpr * 256.0f, edge = t->edge * cpr * 256.0f;
        // tsa_preisach_position_scaled: |origin| <= 2^30, |edge| < 2^25
        hyst.scale_fits = fabsf(origin) <= 1.0e9f && fabsf(edge) <= 3.3e7f;
        hyst.origin_q8 = hyst.scale_fits ? lrintf(origin) : 0;
        hyst.edge_q8 = hyst.scale_fits ? lrintf(edge) : 0;
        hyst.scale_cpr_bits = bits;
        hyst.scale_valid = 1;
    }
    return hyst.scale_fits;
}

// The exact inverse in the tick: the desired output to the table's counts (float, once per new
// value), the integer core (tsa_preisach_inverse_counts: no float arithmetic), and the resulting
// plane position to encoder counts by integers (Q8, rounded); the float input only when the
// counts scale does not fit the integer conversion.
static tsa_status_t hyst_inverse_counts(float cpr, int32_t *counts)
{
    const tsa_preisach_table_t *t = hyst_table();
    int32_t desired = 0;
    tsa_status_t st = tsa_preisach_counts_of(t, hyst.desired, &desired);
    if (st != TSA_OK) {
        return st;
    }
    tsa_preisach_position_t pos;
    st = tsa_preisach_inverse_counts(t, &hyst_state, desired, &pos);
    if (st != TSA_OK && st != TSA_ERR_UNREACHABLE) {
        return st;
    }
    int32_t q8 = 0;
    if (hyst_scale(t, cpr) && tsa_preisach_position_scaled(&pos, hyst.origin_q8, hyst.edge_q8, &q8) == TSA_OK) {
        *counts = (q8 >= 0) ? (q8 + 128) / 256 : -((-q8 + 128) / 256);  // to nearest, halves away from 0
    } else {
        float input = 0.0f;
        tsa_preisach_input_of(t, &pos, &input);
        *counts = lrintf(input * cpr);
    }
    return st;
}

bool tick_target_bound(uint8_t c, float cpr, int32_t *target, uint16_t *faults)
{
    if (c == hyst.channel && space[c] == TSA_SPACE_HYSTERETIC) {
        if (!hyst.has_desired) {
            return false;
        }
        if (hyst.status == MODEL_READY && hyst.new_desired) {
            hyst.new_desired = 0;
            int32_t counts = 0;
            tsa_status_t st = hyst_inverse_counts(cpr, &counts);
            if (st == TSA_OK || st == TSA_ERR_UNREACHABLE) {
                hyst.target_counts = counts;  // i_min or i_max when unreachable
            }
            if (st != TSA_OK) {
                *faults |= TSA_FAULT_MODEL;
            }
        }
        *target = hyst.target_counts;
        return true;
    }
    if (c == tcs.channel && space[c] == TSA_SPACE_TCS_CONTRACTION) {
        if (!tcs.has_desired) {
            return false;
        }
        if (tcs.status == MODEL_READY) {
            // Integer lookup (docs/tcs.md); the conversion only when the desired value's bits
            // changed (a streamed experiment brings a new one each tick: both in one call).
            int32_t turns_q16 = 0;
            uint8_t hint = tcs.hint;
            uint32_t bits = float_bits(tcs.desired_m);
            tsa_status_t st;
            if (tcs.units_valid && bits == tcs.desired_bits) {
                st = tsa_coil_lut_fixed_turns(&tcs_fixed, tcs.units, &hint, &turns_q16);
            } else {
                uint32_t units = 0;
                st = tsa_coil_lut_fixed_turns_at(&tcs_fixed, tcs.desired_m, &hint, &turns_q16, &units);
                tcs.units_valid = st == TSA_OK;
                tcs.desired_bits = bits;
                tcs.units = units;
            }
            if (st == TSA_OK) {
                tcs.hint = hint;
                tcs.target_counts = lrintf((float)turns_q16 * (cpr * (1.0f / (float)TSA_COIL_FIXED_TURNS_ONE)));
            } else {
                *faults |= TSA_FAULT_MODEL;  // outside the table: hold the last target
            }
        }
        *target = tcs.target_counts;
        return true;
    }
    return false;
}

uint8_t hyst_channel() { return hyst.status == MODEL_NONE ? (uint8_t)TSA_NO_FIELD : hyst.channel; }

void telemetry_sample(Telemetry *out)
{
    bool h = hyst.status != MODEL_NONE;
    bool t = tcs.status != MODEL_NONE;
    out->hyst_channel = h ? hyst.channel : (uint8_t)TSA_NO_FIELD;
    out->tcs_channel = t ? tcs.channel : (uint8_t)TSA_NO_FIELD;
    out->hyst_desired = h && hyst.has_desired ? hyst.desired : NAN;
    out->hyst_predicted = h ? hyst.predicted : NAN;
    out->hyst_input_turns = h ? hyst.input_turns : NAN;
    out->tcs_desired_m = t && tcs.has_desired ? tcs.desired_m : NAN;
}

void report(tsa_msg_models_t *out)
{
    Telemetry t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        telemetry_sample(&t);
        out->hyst_feeds = hyst.feeds;
        out->hyst_levels = hyst.status != MODEL_NONE ? hyst_table()->model_levels : 0;
        out->tcs_points = tcs.status != MODEL_NONE ? tcs_fixed.n_points : 0;
    }
    out->hyst_desired = t.hyst_desired;
    out->hyst_predicted = t.hyst_predicted;
    out->hyst_input_turns = t.hyst_input_turns;
    out->tcs_desired_m = t.tcs_desired_m;
    out->hyst_channel = t.hyst_channel;
    out->tcs_channel = t.tcs_channel;
}

}  // namespace models

#else  // !TSA_FW_MODELS: core build, no model storage (header: what the host sees)

#include <math.h>

namespace models {

void init() {}

tsa_status_t chunk(uint16_t, uint8_t, const uint8_t *, uint8_t *check)
{
    *check = TSA_NO_FIELD;  // model spaces not built into this firmware
    return TSA_ERR_STATE;
}

void discard_staging() {}

tsa_status_t commit(uint8_t, uint8_t, uint16_t, uint8_t *check)
{
    *check = TSA_NO_FIELD;  // not one of TSA_MODEL_CHECK_*: nothing about the model is wrong
    return TSA_ERR_STATE;
}

bool lend_tcs_memory(uint8_t **, uint16_t) { return false; }  // no TCS table (nor adaptive space) here
void return_tcs_memory() {}
void set_space(uint8_t, uint8_t) {}
bool accepts(uint8_t, uint8_t) { return false; }
void set_desired_locked(uint8_t, float, int32_t) {}
tsa_status_t stream_check(uint8_t, uint8_t, float) { return TSA_ERR_STATE; }
void stream_desired_locked(uint8_t, uint8_t, float, int32_t, uint16_t *faults) { *faults |= TSA_FAULT_MODEL; }
void tick_feed(bool, bool, int32_t, float) {}
uint8_t hyst_channel() { return TSA_NO_FIELD; }

void telemetry_sample(Telemetry *out)
{
    out->hyst_channel = TSA_NO_FIELD;
    out->tcs_channel = TSA_NO_FIELD;
    out->hyst_desired = NAN;
    out->hyst_predicted = NAN;
    out->hyst_input_turns = NAN;
    out->tcs_desired_m = NAN;
}

void report(tsa_msg_models_t *out)
{
    Telemetry t;
    telemetry_sample(&t);
    out->hyst_feeds = 0;
    out->hyst_levels = 0;
    out->tcs_points = 0;
    out->hyst_desired = t.hyst_desired;
    out->hyst_predicted = t.hyst_predicted;
    out->hyst_input_turns = t.hyst_input_turns;
    out->tcs_desired_m = t.tcs_desired_m;
    out->hyst_channel = t.hyst_channel;
    out->tcs_channel = t.tcs_channel;
}

}  // namespace models

#endif  // TSA_FW_MODELS
