// The P term's product, (err k + 2^15) >> 16 for a signed 32-bit error and a Q16 gain below 2^15
// (control.cpp). One implementation in two forms that give the same bits: portable C and, on the
// AVR, seven 8 x 8-bit hardware multiplies in assembly (the compiler calls __mulsi3, ~60 cycles
// with the call). tests/test_fw_q16_mul.py compares the two on the ATmega2560 value by value.
//
// Domain (the C form's, where it has no overflow): err k + 2^15 fits in 32 signed bits, so the
// result fits in 16; the tick's clamp to err_saturation keeps |err k| below 2^26. The low 32 bits
// of the product are then the same for a signed and an unsigned err, and the result is bytes 2..3
// of (err k + 2^15), sign-extended.
#ifndef TSA_FW_Q16_MUL_H
#define TSA_FW_Q16_MUL_H

#include <stdint.h>

inline __attribute__((always_inline)) int32_t q16_mul_round_c(int32_t err, uint16_t k)
{
    return (err * (int32_t)k + 0x8000L) >> 16;  // >> of a negative value: arithmetic (GCC)
}

inline __attribute__((always_inline)) int32_t q16_mul_round(int32_t err, uint16_t k)
{
#if defined(__AVR__) && defined(__GNUC__)
    int16_t x;
    uint8_t t;
    __asm__(
        "mul %A[e], %A[k]\n\t"  // byte 1 = hi(e0 k0) (byte 0 never carries)
        "mov %[t], r1\n\t"
        "mul %B[e], %B[k]\n\t"  // bytes 2, 3
        "movw %A[x], r0\n\t"
        "mul %A[e], %B[k]\n\t"  // bytes 1, 2
        "add %[t], r0\n\t"
        "adc %A[x], r1\n\t"
        "clr r0\n\t"
        "adc %B[x], r0\n\t"
        "mul %B[e], %A[k]\n\t"  // bytes 1, 2
        "add %[t], r0\n\t"
        "adc %A[x], r1\n\t"
        "clr r0\n\t"
        "adc %B[x], r0\n\t"
        "mul %C[e], %A[k]\n\t"  // bytes 2, 3
        "add %A[x], r0\n\t"
        "adc %B[x], r1\n\t"
        "mul %C[e], %B[k]\n\t"  // byte 3 (its byte 4 is beyond the result)
        "add %B[x], r0\n\t"
        "mul %D[e], %A[k]\n\t"  // byte 3
        "add %B[x], r0\n\t"
        "clr r1\n\t"
        "lsl %[t]\n\t"  // + 2^15: a carry into byte 2 when bit 15 is set
        "adc %A[x], r1\n\t"
        "adc %B[x], r1\n\t"
        : [x] "=&r"(x), [t] "=&r"(t)
        : [e] "r"(err), [k] "r"(k)
        : "r0", "r1");
    return x;
#else
    return q16_mul_round_c(err, k);
#endif
}

#endif
