// The bending setpoint space of the arm (dissertation ch. 2, TSAs 1-3 on channels 0-2): a setpoint
// or stream row gives the bend beta_d (rad) in channel 0's column and its direction alpha_d (rad)
// in channel 1's (channel 2's column is not read); the device turns it into the three motors'
// turns with the shared prepared inverse (tsa_manip_inverse3_turns: (2.36)-(2.40) with polynomial
// sines, equal to tsa_manip_inverse3 within docs/manipulator.md's bound), in the main loop when the
// command arrives (~5,000 cycles a row; the plan is made once per string parameters), so the tick
// plays plain turns rows and costs what a turns stream costs. beta_d outside [0, pi/3] (the safe range) is clamped and flagged
// (TSA_FAULT_SP_CLAMPED on channels 0-2); the turns are then clamped to each channel's soft
// limits as any turns setpoint. alpha_d is taken modulo 2 pi.
#ifndef TSA_FW_BEND_SPACE_H
#define TSA_FW_BEND_SPACE_H

#include <stdint.h>

#include "tsa/manipulator.h"
#include "tsa/params.h"
#include "tsa/messages.h"
#include "tsa/status.h"

namespace bend {

#define FW_BEND_MASK 0x07u  // the arm's channels

// The channels of mask in TSA_SPACE_BEND: 0, or FW_BEND_MASK when exactly the arm's three are in
// it and all three are in mask; anything else: TSA_ERR_STATE (*bad_channel: the first offender).
tsa_status_t mask_of(uint8_t mask, const tsa_params_channel_t ch[TSA_NUM_CHANNELS], uint8_t *bend_mask,
                     uint8_t *bad_channel);
// (beta_d, alpha_d) -> turns of channels 0..2 (*clamped: beta_d was outside [0, pi/3]). ~5,000
// cycles. Main loop only: the prepared plan is this module's state, remade here when channel 0's
// string or a twist direction changed (a caller in the tick could remake it under a main-loop row).
tsa_status_t to_turns(const tsa_params_channel_t ch[TSA_NUM_CHANNELS], float beta_rad, float alpha_rad,
                      float turns[3], bool *clamped);
// The model's parameters of the arm: Table 2.2's X0, delta, R and channel 0's string (the three
// TSAs are the model's identical ones), as the inverse and the IMU loop's forward model use them.
inline void arm_params(const tsa_params_channel_t ch[TSA_NUM_CHANNELS], tsa_manip_params_t *p)
{
    p->tsa.L0_m = ch[0].tsa_L0_m;
    p->tsa.r0_m = ch[0].tsa_r0_m;
    p->tsa.variable_radius = ch[0].tsa_variable_radius;
    p->X0_m = TSA_ROBOT_X0_M;
    p->delta_m = TSA_ROBOT_DELTA_M;
    p->R_m = TSA_ROBOT_ARM_R_M;
}
// Sets TSA_FAULT_SP_CLAMPED on the arm's channels (between ticks).
void flag_clamped();

}  // namespace bend

#endif
