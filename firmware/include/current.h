// Motor current of the channels with a Pololu G2 driver (TSA_DRIVER_G2): the CS line on
// ADC(4 + c), sampled in the ADC round-robin of sensors.cpp. The G2 senses current only while it
// drives (PWM high; it brakes low while PWM is low), so an RC-filtered CS line averages to
// offset + k |I| D at duty D: the estimate is (V - offset) / (k D), signed by the DIR line, taken
// when D >= FW_CURRENT_MIN_DUTY and filtered by a first-order IIR (1/8 per sample). The offset is
// tracked while the channel brakes, awake (duty 0 from the third sample running: the line has
// settled, also after a sleep in which it fell).
#ifndef TSA_FW_CURRENT_H
#define TSA_FW_CURRENT_H

#include <stdint.h>

#define FW_CURRENT_MIN_DUTY 40u   // 5 % of PWM_TOP + 1: below it (V - offset) / D is mostly noise
#define FW_CURRENT_FILTER_SHIFT 3 // IIR weight 1/8 per sample (about 15 samples averaged)
#define FW_CURRENT_OFFSET_SHIFT 3 // offset tracking weight 1/8 per braking sample

namespace current {

// Driver kind of channel c (TSA_DRIVER_*), from apply_channel.
void set_driver(uint8_t c, uint8_t driver);
// CS gain of the G2 drivers, uV/A (global g2_cs_uv_per_a), from apply_global.
void set_gain(uint16_t uv_per_a);
// Bit c set: channel c has a G2 (its CS line is in the ADC round-robin).
uint8_t g2_mask();
// A CS conversion of channel c (tick context), with the duty the bridge held while it settled.
void on_sample(uint8_t c, uint16_t code, int16_t duty);
// Filtered current of channel c in mA; TSA_TELEMETRY_NONE for a DRV8871 channel or before the
// first usable sample.
int16_t milliamps(uint8_t c);
// Zero-current level of channel c's CS line, ADC codes x 16.
uint16_t offset_code_q4(uint8_t c);

}  // namespace current

#endif
