// Model setpoint spaces: TSA_SPACE_HYSTERETIC (Preisach model, exact inverse on each new setpoint
// by its integer core, memory state fed with the measured turns) and TSA_SPACE_TCS_CONTRACTION (TCS lookup table every
// tick), and the chunked model upload (MODEL_CHUNK / MODEL_COMMIT) into one shared staging area.
// RAM (docs/firmware.md): staging 1176 B (= one tsa_coil_lut_t, in the stream ring's memory), Preisach table at L <= 15
// 660 B (its 180-byte header and 120 4-byte Everett entries), Preisach state 500 B, TCS table
// 1276 B (its integer form, tsa_coil_lut_fixed_t, built at commit from the staged float table;
// models.cpp static_asserts these figures against sizeof / offsetof).
//
// Threads: the upload and set_desired run in the main loop; tick_* run in the control tick. The
// tick never sees a half-copied model: a commit marks the model "swapping" (the tick holds the
// channel's last target meanwhile), copies, and publishes it atomically.
#ifndef TSA_FW_MODELS_H
#define TSA_FW_MODELS_H

// Build switch (platformio.ini): 1 (default) builds both model spaces; 0 (env mega2560_core,
// within 60 % of RAM) builds none: the same interface with no buffers,
// MODEL_CHUNK / MODEL_COMMIT refused with TSA_ERR_STATE (field TSA_NO_FIELD: "model spaces not
// built into this firmware"), accepts() false, so a HYSTERETIC / TCS setpoint is refused exactly
// like "no model bound" in the full build, and telemetry / MODELS carry the "no model" values.
#ifndef TSA_FW_MODELS
#define TSA_FW_MODELS 1
#endif

#include <stdint.h>

#include "tsa/messages.h"
#include "tsa/status.h"

namespace models {

void init();

// Upload (main loop). chunk: TSA_ERR_SIZE when it does not fit the staging area; TSA_ERR_STATE
// with *check = TSA_MODEL_CHECK_STREAMING while stream rows are queued (the staging area is the
// stream ring's memory, held from the first chunk until the commit or discard_staging).
tsa_status_t chunk(uint16_t offset, uint8_t len, const uint8_t *data, uint8_t *check);
// A new session (PING): forget staged bytes not committed, give the ring its memory back.
void discard_staging();
// Validate the staged bytes as `kind` for `channel` and swap it in; on failure *check is the
// TSA_MODEL_CHECK_* naming the problem and the previous model stays active.
tsa_status_t commit(uint8_t kind, uint8_t channel, uint16_t size, uint8_t *check);

// The channel's setpoint space (main loop, after its parameters change): leaving a model space
// forgets the channel's desired value.
void set_space(uint8_t c, uint8_t space);
// Can channel c in `space` take a desired value now (a model is bound to it)?
bool accepts(uint8_t c, uint8_t space);
// Called by the control module inside its atomic section: the new desired value (finite),
// `hold_counts` is the channel's current hold target (kept until the model gives one).
void set_desired_locked(uint8_t c, float value, int32_t hold_counts);

// Streamed rows in a model space (main loop, on arrival): TSA_OK when `value` may be appended for
// channel c in `space`: TSA_ERR_NAN (not finite), TSA_ERR_STATE (no model bound to c for that
// space), TSA_ERR_RANGE (outside the model's declared range: Preisach [lowest, highest] output
// of any memory state; TCS the table's [first, last] contraction).
tsa_status_t stream_check(uint8_t c, uint8_t space, float value);
// In the tick, for a streamed row appended while channel c was in `space`: its desired value.
// The Preisach inverse runs only when the value differs from the last one. A row the channel
// can no longer serve (it left that space, or that model is now bound to another channel) is
// skipped: TSA_FAULT_MODEL in *faults, the channel holds its last turns target.
void stream_desired_locked(uint8_t c, uint8_t space, float value, int32_t hold_counts, uint16_t *faults);

// Control tick. Once per tick before the channels: feed the Preisach state with the bound
// channel's measured position when due (feed_due: telemetry sample tick; telemetry_off: no
// telemetry, feed every tick), in whatever space the channel is (the memory follows the input
// actually applied), and once right after a commit. A new desired value's inverse runs after
// the feed, in the same tick, from the state just fed.
void tick_feed(bool feed_due, bool telemetry_off, int32_t position_counts, float inv_cpr);
// Per channel: true and *target (counts) when the channel is model-driven; flags go to *faults.
#if TSA_FW_MODELS
// Bit c: the Preisach or the TCS model is bound to channel c (written in atomic blocks): the
// tick calls into models.cpp only for those channels.
extern uint8_t bound_mask;
bool tick_target_bound(uint8_t c, float cpr, int32_t *target, uint16_t *faults);
inline bool tick_target(uint8_t c, float cpr, int32_t *target, uint16_t *faults)
{
    return (bound_mask & (1u << c)) && tick_target_bound(c, cpr, target, faults);
}
void forget_bound_locked(uint8_t c);
// Forget the desired value (the channel holds its counts setpoint): clear faults, zero, stop,
// a streamed turns row (each row in the tick: a call only for a bound channel).
inline void forget_locked(uint8_t c)
{
    if (bound_mask & (1u << c)) {
        forget_bound_locked(c);
    }
}
#else
inline bool tick_target(uint8_t, float, int32_t *, uint16_t *) { return false; }
inline void forget_locked(uint8_t) {}
#endif
uint8_t hyst_channel();  // TSA_NO_FIELD when no Preisach model is active

struct Telemetry {
    float hyst_desired, hyst_predicted, hyst_input_turns, tcs_desired_m;
    uint8_t hyst_channel, tcs_channel;
};
void telemetry_sample(Telemetry *out);  // in the tick
void report(tsa_msg_models_t *out);      // main loop (atomic copy); sensor fields left to the caller

// The TCS table's memory lent to the adaptive space (adaptive.cpp; the core build has neither): with no TCS model committed and size within it, true and *bytes (4-aligned); a TCS
// commit is refused (TSA_ERR_STATE, TSA_MODEL_CHECK_CONTENT) until return_tcs_memory. Main loop.
bool lend_tcs_memory(uint8_t **bytes, uint16_t size);
void return_tcs_memory();

}  // namespace models

#endif
