#include "encoder.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "pins.h"

namespace {
volatile int16_t counts[TSA_NUM_CHANNELS];  // wrap freely; the tick takes differences
volatile uint32_t error_counts[TSA_NUM_CHANNELS];
volatile uint8_t prev_pins;
volatile uint8_t error_flags;  // bit c: channel c saw an impossible transition since the last take
}  // namespace

// Channel c's two lines on the encoder port (pins.h: B next above A).
#define TSA_ENC_LINES(c) (uint8_t)(3u << PIN_ENC_A(c))
static_assert(PIN_ENC_A(0) == 0 && PIN_ENC_A(1) == 2 && PIN_ENC_A(2) == 4 && PIN_ENC_A(3) == 6 &&
                  PIN_ENC_B(0) == 1 && PIN_ENC_B(1) == 3 && PIN_ENC_B(2) == 5 && PIN_ENC_B(3) == 7,
              "the ISR's masks: channel c's A line is bit 2c of the port, its B line bit 2c + 1");
static_assert(TSA_NUM_CHANNELS == 4, "one decode per channel below");

// Channel c of the ISR below (encoder::reference_step in C). r24: the lines still to decode
// (changed since the last entry), r25: old ^ (now >> 1), whose bit 2c, old A ^ new B, is 1 when a
// single-line change counts down. mask: the channel's lines; its counter at counts + 2c, its
// error counter at error_counts + 4c. Labels 1c: both lines changed (out of line, after the
// reti; beyond a branch's reach), 2c: the channel's lines unchanged, 3c: the channel decoded.
#define TSA_ENC_CHANNEL_ASM(c, mask)                                                               \
    "mov r26, r24\n\t"                                                                             \
    "andi r26, " #mask "\n\t"                                                                      \
    "breq 2" #c "f\n\t"  /* unchanged */                                                           \
    "cpi r26, " #mask "\n\t"                                                                       \
    "brne 5" #c "f\n\t"                                                                            \
    "rjmp 1" #c "f\n"  /* both lines: counts lost */                                               \
    "5" #c ":\n\t"                                                                                 \
    "lds r26, %[counts]+2*" #c "\n\t"                                                              \
    "lds r27, %[counts]+2*" #c "+1\n\t"                                                            \
    "adiw r26, 1\n\t"                                                                              \
    "sbrc r25, 2*" #c "\n\t"                                                                       \
    "sbiw r26, 2\n\t"  /* down: -1 */                                                              \
    "sts %[counts]+2*" #c "+1, r27\n\t"                                                            \
    "sts %[counts]+2*" #c ", r26\n"                                                                \
    "3" #c ":\n\t"

// After channel c (not the last): leave when no other line changed.
#define TSA_ENC_MORE_ASM(c, mask)                                                                  \
    "andi r24, lo8(~" #mask ")\n\t"                                                                \
    "breq 9f\n"                                                                                    \
    "2" #c ":\n\t"

// Both lines of channel c changed: error_counts[c]++ (32 bits), error_flags |= flag, back to 3c.
#define TSA_ENC_LOST_ASM(c, flag)                                                                  \
    "1" #c ":\n\t"                                                                                 \
    "lds r26, %[errors]+4*" #c "\n\t"                                                              \
    "lds r27, %[errors]+4*" #c "+1\n\t"                                                            \
    "adiw r26, 1\n\t"                                                                              \
    "sts %[errors]+4*" #c "+1, r27\n\t"                                                            \
    "sts %[errors]+4*" #c ", r26\n\t"                                                              \
    "brne 4" #c "f\n\t"  /* no carry into the upper half */                                        \
    "lds r26, %[errors]+4*" #c "+2\n\t"                                                            \
    "lds r27, %[errors]+4*" #c "+3\n\t"                                                            \
    "adiw r26, 1\n\t"                                                                              \
    "sts %[errors]+4*" #c "+3, r27\n\t"                                                            \
    "sts %[errors]+4*" #c "+2, r26\n"                                                              \
    "4" #c ":\n\t"                                                                                 \
    "lds r26, %[flags]\n\t"                                                                        \
    "ori r26, " #flag "\n\t"                                                                       \
    "sts %[flags], r26\n\t"                                                                        \
    "rjmp 3" #c "b\n\t"

// One interrupt per encoder edge (~21,000 a second over four moving channels, up to 240,000 at
// the lossless limit), many of them nested in the control tick, so the ISR is hand-written: it
// saves SREG and r24-r27 only (the compiler's saves 15 registers) and decodes all four channels
// from two XORs of the port with its last value: 69 cycles CALL to RETI for one edge, the
// compiler's 131 (tests/test_fw_encoder_isr.py: equal to encoder::reference_step on every
// transition).
ISR(PCINT0_vect, ISR_NAKED)
{
    asm volatile(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r26\n\t"
        "push r27\n\t"
        "lds r26, %[prev]\n\t"  // old
        "in r25, %[pin]\n\t"    // now
        "sts %[prev], r25\n\t"
        "mov r24, r26\n\t"
        "eor r24, r25\n\t"  // the lines that changed
        "lsr r25\n\t"
        "eor r25, r26\n\t"  // bit 2c: old A ^ new B
        TSA_ENC_CHANNEL_ASM(0, 0x03) TSA_ENC_MORE_ASM(0, 0x03)
        TSA_ENC_CHANNEL_ASM(1, 0x0C) TSA_ENC_MORE_ASM(1, 0x0C)
        TSA_ENC_CHANNEL_ASM(2, 0x30) TSA_ENC_MORE_ASM(2, 0x30)
        TSA_ENC_CHANNEL_ASM(3, 0xC0)
        "23:\n"
        "9:\n\t"
        "pop r27\n\t"
        "pop r26\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n\t"
        TSA_ENC_LOST_ASM(0, 0x01)
        TSA_ENC_LOST_ASM(1, 0x02)
        TSA_ENC_LOST_ASM(2, 0x04)
        TSA_ENC_LOST_ASM(3, 0x08)
        :
        : [prev] "i"(&prev_pins), [pin] "n"(_SFR_IO_ADDR(PIN_ENC_PIN)), [counts] "i"(counts),
          [errors] "i"(error_counts), [flags] "i"(&error_flags));
}

namespace encoder {

void init()
{
    const uint8_t lines = (uint8_t)(TSA_ENC_LINES(0) | TSA_ENC_LINES(1) | TSA_ENC_LINES(2) | TSA_ENC_LINES(3));
    PIN_ENC_DDR = (uint8_t)(PIN_ENC_DDR & ~lines);  // inputs
    PIN_ENC_PORT = (uint8_t)(PIN_ENC_PORT | lines); // pull-ups (open-collector Hall outputs)
    prev_pins = PIN_ENC_PIN;
    PCMSK0 = lines;
    PCIFR = _BV(PCIF0);
    PCICR |= _BV(PCIE0);
}

void snapshot(int16_t out[TSA_NUM_CHANNELS])
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
            out[c] = counts[c];
        }
    }
}

uint8_t take_error_flags()
{
    uint8_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        v = error_flags;
        error_flags = 0;
    }
    return v;
}

uint32_t errors(uint8_t channel)
{
    uint32_t v = 0;
    if (channel < TSA_NUM_CHANNELS) {
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = error_counts[channel]; }
    }
    return v;
}

}  // namespace encoder
