// HX711 driver (hx711.h).
#include "hx711.h"

#include <avr/io.h>
#include <util/atomic.h>

#include "control.h"
#include "pins.h"

namespace hx711 {

namespace {
uint8_t pulses_per_read = TSA_HX711_PULSES_MIN;
Sample last;  // written in the main loop inside ATOMIC, read by the tick

// One PD_SCK pulse; the bit DOUT shows while the clock is high (the chip shifts on the rising edge).
inline uint8_t pulse()
{
    uint8_t bit;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        PIN_HX711_PORT |= _BV(PIN_HX711_SCK);
        __asm__ __volatile__("nop\n\tnop\n\tnop\n\tnop");  // >= 0.2 us high before sampling (t3)
        bit = (PIN_HX711_PIN >> PIN_HX711_DOUT) & 1u;
        PIN_HX711_PORT &= (uint8_t)~_BV(PIN_HX711_SCK);
    }
    return bit;
}
}  // namespace

void init()
{
    PIN_HX711_PORT &= (uint8_t)~(_BV(PIN_HX711_SCK) | _BV(PIN_HX711_DOUT));  // SCK low, DOUT no pull-up
    PIN_HX711_DDR |= _BV(PIN_HX711_SCK);
    PIN_HX711_DDR &= (uint8_t)~_BV(PIN_HX711_DOUT);
}

void set_pulses(uint8_t pulses)
{
    pulses_per_read = (pulses >= TSA_HX711_PULSES_MIN && pulses <= TSA_HX711_PULSES_MAX) ? pulses : TSA_HX711_PULSES_MIN;
}

bool poll()
{
    if (PIN_HX711_PIN & _BV(PIN_HX711_DOUT)) {
        return false;  // not ready (or absent: DOUT high)
    }
    uint32_t value = 0;
    for (uint8_t i = 0; i < 24; ++i) {
        value = (value << 1) | pulse();
    }
    for (uint8_t i = 24; i < pulses_per_read; ++i) {
        (void)pulse();
    }
    int32_t code = (int32_t)(value << 8) >> 8;  // sign-extend the 24-bit two's complement
    uint32_t now = control::tick_count();
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        last.code = code;
        last.tick = now;
        last.samples = (uint16_t)(last.samples + 1u);
        last.valid = 1;
    }
    return true;
}

void sample(Sample *out)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { *out = last; }
}

}  // namespace hx711
