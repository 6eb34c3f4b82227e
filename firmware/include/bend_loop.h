// The bending space's outer loop on the IMU (dissertation ch. 2.2 suggests closing the loop on the
// IMU; parameter block TSA_PARAM_BLOCK_BEND, off by default; docs/manipulator.md "IMU loop").
// In the main loop, on each new BNO080 report while channels 0-2 are in TSA_SPACE_BEND and a
// bending setpoint or stream drives them: the desired bend is the forward model (2.30)-(2.33) of
// the three motors' open-loop targets (so soft-limit and pi/3 clamps are in it), the error is
// desired minus measured as the bend-plane vector beta (cos alpha, sin alpha) (alpha's wrap and
// the straight arm's undefined direction do not matter there), its integral (only while every
// arm motor is within settle_rev of its target, and once they have been so for settle_ms since
// the target last changed: neither the travel nor the arm's ringing after it is wound up; a step
// of the desired bend, i.e. a new target, zeroes it; a desired bend below 2 deg, the straight arm
// where the inverse is not continuous, is left to the open loop) plus kp times it is the
// correction, |correction| <= limit_deg; the corrected bend goes through bend::to_turns (beta <=
// pi/3) and the soft limits, and the tick adds the difference to the open-loop targets
// (offset_counts). A reset (new stream, flush, e-stop, CLEAR_FAULTS, a latched channel fault,
// leaving the space, new parameters) folds the correction into the held targets and zeroes it.
// The loop running with the IMU off, or without a report for stale_ms, latches
// TSA_BEND_LOOP_FAULT_*: the stream is flushed (the arm holds where it is), channels 0-2 get
// TSA_FAULT_MODEL, and bending setpoints are refused (NAK STATE, block TSA_NAK_BLOCK_BEND_LOOP)
// until a CLEAR_FAULTS of everything (keep 0) on any arm channel.
#ifndef TSA_FW_BEND_LOOP_H
#define TSA_FW_BEND_LOOP_H

#include <stdint.h>

#include "imu.h"
#include "tsa/messages.h"
#include "tsa/params.h"

namespace bend_loop {

// Counts the tick adds to channels 0-2's targets (0 while the loop does not run).
extern int32_t offset_counts[3];

void apply(const tsa_params_bend_t &p);  // SET_PARAMS / defaults: resets the correction
const tsa_params_bend_t &params();
// A bending SET_SETPOINT or STREAM_SETPOINTS was accepted (before its rows are appended).
void on_bend_command(bool stream);
uint8_t latched();  // TSA_BEND_LOOP_FAULT_* latched (0: none)
void reset();       // flush, e-stop: fold the correction into the held targets, zero it
void clear_faults(uint8_t mask, uint8_t keep);
void poll();  // main loop, after imu::poll
void report(tsa_msg_bend_loop_t *out);

}  // namespace bend_loop

#endif
