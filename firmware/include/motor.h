// DRV8871 H-bridges on timers 3/4/5, fast PWM mode 14 at 20 kHz.
// forward = IN1 PWM, IN2 low; reverse = IN1 low, IN2 PWM; coast = both low; brake = both high.
// A channel with a Pololu G2 (TSA_DRIVER_G2): PWM on the IN1 pin, DIR on the IN2 pin, SLP and FLT
// on PORTC (pins.h). drive and brake wake the driver (SLP high; PWM low brakes low), coast puts it
// to sleep (SLP low: outputs high impedance).
#ifndef TSA_FW_MOTOR_H
#define TSA_FW_MOTOR_H

#include <stdint.h>

namespace motor {
void init();
// duty in PWM counts, -(PWM_TOP+1)..(PWM_TOP+1); 0 coasts a DRV8871 and brakes an awake G2.
void drive(uint8_t channel, int16_t duty);
void coast(uint8_t channel);
void brake(uint8_t channel);
void coast_all();
// The driver on the channel's pins (TSA_DRIVER_*): a G2 takes PWM on IN1's pin, DIR on IN2's.
void set_driver(uint8_t channel, uint8_t driver);
// Tick: bit c set when channel c's G2 is awake (this tick and the one before) and its FLT line is low.
uint8_t g2_faults();
// Bit c set: channel c's G2 is awake (SLP high).
uint8_t g2_awake_mask();
}  // namespace motor

#endif
