// Quadrature decoding of the four encoders on PORTB in one PCINT0 ISR (4x). The ISR is hand-written
// assembly (encoder.cpp); reference_step below is the same decode in C, and
// tests/test_fw_encoder_isr.py checks on the ATmega2560 that the two agree on every transition.
#ifndef TSA_FW_ENCODER_H
#define TSA_FW_ENCODER_H

#include <stdint.h>

#include "tsa/messages.h"

namespace encoder {
void init();
// Snapshot of the 16-bit wrapping counters (the control tick widens them to 32 bits).
void snapshot(int16_t out[TSA_NUM_CHANNELS]);
uint32_t errors(uint8_t channel);
// Bit c: channel c saw an impossible transition (both lines changed: counts lost) since the last call.
uint8_t take_error_flags();

// What the ISR keeps, for the C reference of its decode.
struct Counters {
    int16_t counts[TSA_NUM_CHANNELS];  // wrap freely; the tick takes differences
    uint32_t errors[TSA_NUM_CHANNELS];
    uint8_t error_flags;  // bit c: channel c saw an impossible transition
    uint8_t prev_pins;    // the encoder port at the last entry
};

// One ISR entry in C: the port reads `pins`. Channel c's state is A | (B << 1), A = bit 2c of the
// port (pins.h); counting up is 0 -> 1 -> 3 -> 2 -> 0 (A leads B). Both lines changed since the
// last entry: a count is lost (an error, the counter unchanged).
inline void reference_step(Counters &s, uint8_t pins)
{
    // index (old_state << 2) | new_state; 2 marks a transition of both lines
    static const int8_t step[16] = {0, 1, -1, 2, -1, 0, 2, 1, 1, 2, 0, -1, 2, -1, 1, 0};
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        uint8_t old_state = (uint8_t)((s.prev_pins >> (2u * c)) & 3u);
        uint8_t new_state = (uint8_t)((pins >> (2u * c)) & 3u);
        int8_t d = step[(old_state << 2) | new_state];
        if (d == 2) {
            s.errors[c]++;
            s.error_flags = (uint8_t)(s.error_flags | (1u << c));
        } else {
            s.counts[c] = (int16_t)(s.counts[c] + d);
        }
    }
    s.prev_pins = pins;
}
}  // namespace encoder

#endif
