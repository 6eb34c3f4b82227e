/* tsa_crc32's buffer loop (crc32.c, where the C twin stands) as AVR assembly. Every frame byte
 * passes here (telemetry at 1 kHz: ~60,000 a second): 25 cycles a byte. index = crc_0 ^ byte;
 * crc = (crc >> 8) ^ table[index], one plane (flash page) a byte: the same table steps as the C.
 * Works on the inverted crc, as the C loop does. Included by crc32.c on the AVR only. */

TSA_ALWAYS_INLINE uint32_t crc32_avr(uint32_t crc, const uint8_t *data, size_t len)
{
    while (len > 0) {
        uint8_t n = len > 255u ? 255u : (uint8_t)len;
        len -= n;
        __asm__ volatile(
            "1: ld r30, %a[data]+\n\t"
            "eor r30, %A[crc]\n\t"
            "ldi r31, hi8(%[table])\n\t"
            "lpm %A[crc], Z\n\t"
            "eor %A[crc], %B[crc]\n\t"
            "inc r31\n\t"
            "lpm %B[crc], Z\n\t"
            "eor %B[crc], %C[crc]\n\t"
            "inc r31\n\t"
            "lpm %C[crc], Z\n\t"
            "eor %C[crc], %D[crc]\n\t"
            "inc r31\n\t"
            "lpm %D[crc], Z\n\t"
            "dec %[n]\n\t"
            "brne 1b\n\t"
            : [crc] "+r"(crc), [data] "+x"(data), [n] "+r"(n)
            : [table] "i"(CRC32_PLANES)
            : "r30", "r31");
    }
    return crc;
}
