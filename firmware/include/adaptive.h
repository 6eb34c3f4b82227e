// The adaptive setpoint space (TSA_SPACE_ADAPTIVE, dissertation ch. 4 on the device): ONE channel
// of the board at a time takes desired string lengths X (m) and is driven by the adaptive block's
// controller (MRAC, PC or PCFF of shared/src/tsa_mrac.c), with the two-stage estimator
// (tsa_estimator.c) running under all three. Sensors: the encoder (theta), the SPS-L225 through the
// ADS1115 (X), the HX711 load cell (Fz; required to start and watched while running).
// RAM: the block, the sensor and geometry state (~140 B static); the estimator, the MRAC, their
// update workspaces, their configuration and a stack of their own (~1,220 B) in the TCS table's
// memory, lent while no TCS model is committed (models::lend_tcs_memory). Period: the float work
// is ~56,000 cycles a tick on average (bench/adaptive.py): the mode holds an 8 ms tick.
// Threads: apply/set_space/start_check/report in the main loop; *_locked with interrupts off;
// tick in the control tick.
#ifndef TSA_FW_ADAPTIVE_H
#define TSA_FW_ADAPTIVE_H

#include <stdint.h>

#include "models.h"

// Build switch: 1 in the full build; the core build (TSA_FW_MODELS=0, within 60 % of RAM) leaves
// the adaptive space out: the same interface, the block and the space refused (TSA_ERR_STATE).
#ifndef TSA_FW_ADAPTIVE
#define TSA_FW_ADAPTIVE TSA_FW_MODELS
#endif

extern "C" {
#include "tsa/messages.h"
#include "tsa/params.h"
}

namespace adaptive {

void init();
const tsa_params_adaptive_t &params();
// A validated block (SET_PARAMS / LOAD_DEFAULTS): a running channel restarts from its new values.
void apply(const tsa_params_adaptive_t &a);
// Channel c's block or space changed (main loop). false: another channel already is in the
// adaptive space (the space is refused, nothing changed).
bool space_allowed(uint8_t c, uint8_t space);
void set_channel(uint8_t c, const tsa_params_channel_t &p, const tsa_params_global_t &g);
// May channel c take the desired length x_m now (main loop)? TSA_ADAPTIVE_CHECK_*.
uint8_t start_check(uint8_t c, float x_m);
uint8_t last_check();  // start_check's last answer
// The desired length (interrupts off): a held value (SET_SETPOINT) or a streamed row.
void set_desired_locked(uint8_t c, float x_m, bool streamed);
// CLEAR_FAULTS on channel c with nothing kept: a latched stop is cleared; true if there was one.
bool clear_locked(uint8_t c);

enum : uint8_t { TICK_IDLE = 0, TICK_DRIVE = 1, TICK_STOP = 2 };
// Control tick for every channel: TICK_IDLE (not adaptive, or no desired length: the position loop
// runs), TICK_DRIVE (*duty and the model's *target_counts), TICK_STOP (latched: brake). The tick
// calls into adaptive.cpp only for the channel in the adaptive space (bound_channel, TSA_NO_FIELD:
// none; written in atomic blocks).
#if TSA_FW_ADAPTIVE
extern uint8_t bound_channel;
uint8_t tick_bound(int32_t position, int16_t last_duty, int16_t *duty, int32_t *target_counts);
inline uint8_t tick(uint8_t c, int32_t position, int16_t last_duty, int16_t *duty, int32_t *target_counts)
{
    return c == bound_channel ? tick_bound(position, last_duty, duty, target_counts) : (uint8_t)TICK_IDLE;
}
void forget_bound_locked();
inline bool none_bound() { return bound_channel == TSA_NO_FIELD; }
// A turns setpoint, zero, a stop: the channel leaves the adaptive controller (a latched stop stays).
inline void forget_locked(uint8_t c)
{
    if (c == bound_channel) {
        forget_bound_locked();
    }
}
#else
inline uint8_t tick(uint8_t, int32_t, int16_t, int16_t *, int32_t *) { return TICK_IDLE; }
inline void forget_locked(uint8_t) {}
inline bool none_bound() { return true; }
#endif

void report(tsa_msg_adaptive_t *out);  // main loop; resets the cycle counters

}  // namespace adaptive

#endif
