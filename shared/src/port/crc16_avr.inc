/* tsa_crc16's buffer loop (crc16.c, where the C twin stands) as AVR assembly: 17 cycles a byte
 * (the C loop compiles to 23). index = crc_hi ^ byte; crc = (crc_lo << 8) ^ table[index]; the
 * aligned table puts the entry at hi8(table) * 256 + 2 * index: the same table steps as the C.
 * Included by crc16.c on the AVR only. */

TSA_ALWAYS_INLINE uint16_t crc16_avr(uint16_t crc, const uint8_t *data, size_t len)
{
    while (len > 0) {
        uint8_t n = len > 255u ? 255u : (uint8_t)len;
        len -= n;
        __asm__ volatile(
            "1: ld r30, %a[data]+\n\t"
            "eor r30, %B[crc]\n\t"
            "ldi r31, hi8(%[table])\n\t"
            "lsl r30\n\t"
            "adc r31, __zero_reg__\n\t"
            "lpm __tmp_reg__, Z+\n\t"
            "lpm %B[crc], Z\n\t"
            "eor %B[crc], %A[crc]\n\t"
            "mov %A[crc], __tmp_reg__\n\t"
            "dec %[n]\n\t"
            "brne 1b\n\t"
            : [crc] "+r"(crc), [data] "+x"(data), [n] "+r"(n)
            : [table] "i"(CRC_TABLE)
            : "r30", "r31");
    }
    return crc;
}
