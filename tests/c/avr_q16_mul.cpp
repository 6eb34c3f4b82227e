// q16_mul_round (firmware/include/q16_mul.h: AVR assembly) against its C form q16_mul_round_c on
// the ATmega2560 under simavr (bench/c/simavr_cycles.c), run by tests/test_fw_q16_mul.py.
// Inputs: edge cases of the domain (|err k| + 2^15 < 2^31), then seeded random gains and errors
// spread over the magnitudes the domain allows. GPIOR2 bytes: uint32 cases, uint32 mismatches,
// then (int32 err, uint16 k, int32 result) of every case for the host's own check. Cycles: id 2
// marks one q16_mul_round.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "q16_mul.h"

#define MARK(id) (GPIOR0 = (uint8_t)(id))

namespace {

uint32_t lcg = 2718281u;
uint32_t cases, mismatches;

uint32_t random_u32()
{
    lcg = lcg * 1664525UL + 1013904223UL;
    uint32_t hi = lcg >> 16;
    lcg = lcg * 1664525UL + 1013904223UL;
    return (hi << 16) | (lcg >> 16);
}

void put(const void *p, uint8_t n)
{
    const uint8_t *b = static_cast<const uint8_t *>(p);
    while (n--) {
        GPIOR2 = *b++;
    }
}

// The largest |err| in the domain for gain k.
int32_t bound(uint16_t k) { return k == 0 ? 0x7FFF7FFFL : (int32_t)((0x7FFFFFFFUL - 0x8000UL) / k); }

void check(int32_t err, uint16_t k)
{
    volatile int32_t e = err;  // not folded at compile time
    volatile uint16_t g = k;
    int32_t a_err = e;
    uint16_t a_k = g;
    MARK(2);
    int32_t got = q16_mul_round(a_err, a_k);
    MARK(0);
    if (got != q16_mul_round_c(err, k)) {
        mismatches++;
    }
    cases++;
    put(&err, 4);
    put(&k, 2);
    put(&got, 4);
}

}  // namespace

int main()
{
    MARK(1);  // the marker overhead
    MARK(0);
    static const uint16_t gains[] = {0, 1, 2, 255, 256, 471, 472, 4096, 32767};
    for (uint8_t i = 0; i < sizeof(gains) / sizeof(gains[0]); ++i) {
        uint16_t k = gains[i];
        int32_t b = bound(k);
        const int32_t errs[] = {0, 1, -1, 2, -2, 0x7FFF, -0x8000, 0x8000, -0x8001, b, -b, b - 1, -b + 1};
        for (uint8_t j = 0; j < sizeof(errs) / sizeof(errs[0]); ++j) {
            check(errs[j], k);
        }
    }
    for (uint16_t n = 0; n < 6000u; ++n) {
        uint16_t k = (uint16_t)(random_u32() & 0x7FFFu);
        if (n & 1u) {
            k = (uint16_t)(k >> (random_u32() % 15u));  // small gains too
        }
        uint32_t b = (uint32_t)bound(k);
        uint32_t mag = random_u32() >> (random_u32() % 31u);  // every magnitude
        int32_t err = (int32_t)(mag % (b + 1u));
        if (random_u32() & 1u) {
            err = -err;
        }
        check(err, k);
    }
    // the halves: products whose low 16 bits are exactly 0x8000 (the rounding's ties)
    for (uint16_t n = 0; n < 500u; ++n) {
        uint16_t k = (uint16_t)((random_u32() & 0x7FFEu) | 1u);
        // err k = 0x8000 (mod 2^16) has a solution for odd k: err = 0x8000 k^-1 (mod 2^16)
        uint16_t inv = k;
        for (uint8_t r = 0; r < 4; ++r) {
            inv = (uint16_t)(inv * (uint16_t)(2u - (uint16_t)(k * inv)));
        }
        uint32_t room = ((uint32_t)bound(k) - 0xFFFFu) >> 16;  // multiples of 2^16 left in the domain
        int32_t err = (int32_t)(uint16_t)(0x8000u * inv) + (int32_t)((random_u32() % (room + 1u)) << 16);
        check((random_u32() & 1u) ? err : -err, k);
    }
    put(&cases, 4);
    put(&mismatches, 4);
    cli();
    sleep_cpu();
    return 0;
}
