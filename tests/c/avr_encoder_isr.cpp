// The firmware's encoder ISR (firmware/src/encoder.cpp: PCINT0, hand-written assembly) against its
// C reference (encoder::reference_step, encoder.h) on the ATmega2560 under simavr
// (bench/c/simavr_cycles.c), run by tests/test_fw_encoder_isr.py.
//
// PORTB is driven as an output, so PINB reads what the program writes; the pin-change interrupt
// is left disabled and the ISR is entered with CALL (it ends in RETI). Sequence: every
// (old, new) pair of port values (a step to old, then to new: 131,072 entries), then a seeded
// walk of single Gray-code steps and occasional jumps on random channels. After every entry
// the ISR's counters (encoder::snapshot, encoder::errors, encoder::take_error_flags) are compared
// with the reference's.
//
// Cycles (GPIOR0 marks, CALL to RETI): id 2 entries where one channel steps, id 3 where one
// channel's both lines change, id 4 where no line changes, id 5 where all four channels step.
// GPIOR2 bytes: uint32 entries, uint32 mismatches, uint32 the first mismatching entry
// (0xFFFFFFFF: none), then the ISR's final int16 counts[4] and uint32 errors[4].
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "encoder.h"

#define MARK(id) (GPIOR0 = (uint8_t)(id))

namespace {

encoder::Counters ref;
uint32_t entries, mismatches, first_mismatch = 0xFFFFFFFFUL;
uint32_t lcg = 12345u;

void put(const void *p, uint8_t n)
{
    const uint8_t *b = static_cast<const uint8_t *>(p);
    while (n--) {
        GPIOR2 = *b++;
    }
}

uint8_t random_byte()
{
    lcg = lcg * 1664525UL + 1013904223UL;
    return (uint8_t)(lcg >> 24);
}

// What kind of entry a change from `old` to `now` is (the mark id).
uint8_t mark_of(uint8_t old, uint8_t now)
{
    uint8_t diff = (uint8_t)(old ^ now);
    if (diff == 0) {
        return 4;
    }
    uint8_t single = 0, both = 0;
    for (uint8_t c = 0; c < 4; ++c) {
        uint8_t d = (uint8_t)((diff >> (2 * c)) & 3u);
        single = (uint8_t)(single + (d == 1 || d == 2));
        both = (uint8_t)(both + (d == 3));
    }
    if (single == 1 && both == 0) {
        return 2;
    }
    if (single == 0 && both == 1) {
        return 3;
    }
    return single == 4 ? 5 : 0;
}

void entry(uint8_t pins)
{
    uint8_t mark = mark_of(ref.prev_pins, pins);
    PORTB = pins;
    __asm__ __volatile__("nop");  // the pin synchroniser: PINB shows the value one cycle later
    if (mark) {
        MARK(mark);
    }
    __asm__ __volatile__("call __vector_9" ::: "memory");
    if (mark) {
        MARK(0);
    }
    cli();  // RETI set I: keep interrupts off as in the rest of the program
    encoder::reference_step(ref, pins);
    int16_t counts[TSA_NUM_CHANNELS];
    encoder::snapshot(counts);
    uint8_t flags = encoder::take_error_flags();
    bool same = flags == ref.error_flags;
    ref.error_flags = 0;
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        same = same && counts[c] == ref.counts[c] && encoder::errors(c) == ref.errors[c];
    }
    if (!same) {
        if (mismatches == 0) {
            first_mismatch = entries;
        }
        mismatches++;
    }
    entries++;
}

}  // namespace

int main()
{
    MARK(1);  // the marker overhead
    MARK(0);
    DDRB = 0xFF;
    PORTB = 0;
    __asm__ __volatile__("nop");
    encoder::init();  // the lines as inputs with pull-ups, the ISR's last port value read, PCINT0 on
    ref = encoder::Counters();
    ref.prev_pins = PINB;  // what init read
    PCICR = 0;             // entries come from CALL only
    DDRB = 0xFF;
    PORTB = 0;
    for (uint16_t old = 0; old < 256; ++old) {
        for (uint16_t now = 0; now < 256; ++now) {
            entry((uint8_t)old);
            entry((uint8_t)now);
        }
    }
    // A walk: mostly single Gray-code steps (up or down) of one random channel, one in 16 a jump
    // of both lines, one in 16 all four channels at once.
    static const uint8_t up[4] = {1, 3, 0, 2};    // state A | (B << 1) -> the next one counting up
    static const uint8_t down[4] = {2, 0, 3, 1};  // and down
    uint8_t pins = ref.prev_pins;
    for (uint16_t k = 0; k < 20000u; ++k) {
        uint8_t r = random_byte();
        uint8_t channels = (r & 0x0F) == 0 ? 0x0F : (uint8_t)(1u << ((r >> 4) & 3u));
        for (uint8_t c = 0; c < 4; ++c) {
            if (!(channels & (1u << c))) {
                continue;
            }
            uint8_t s = (uint8_t)((pins >> (2 * c)) & 3u);
            uint8_t n = (r & 0x0F) == 1 ? (uint8_t)(s ^ 3u) : ((r & 0x40) ? up[s] : down[s]);
            pins = (uint8_t)((pins & ~(3u << (2 * c))) | (n << (2 * c)));
        }
        entry(pins);
    }
    put(&entries, 4);
    put(&mismatches, 4);
    put(&first_mismatch, 4);
    int16_t counts[TSA_NUM_CHANNELS];
    encoder::snapshot(counts);
    put(counts, sizeof(counts));
    for (uint8_t c = 0; c < TSA_NUM_CHANNELS; ++c) {
        uint32_t e = encoder::errors(c);
        put(&e, 4);
    }
    cli();
    sleep_cpu();
    return 0;
}
