/* CRC-32 (IEEE 802.3, as zlib and Ethernet): reflected poly 0xEDB88320, init and final xor
 * 0xFFFFFFFF. Check value: CRC of the ASCII bytes "123456789" is 0xCBF43926. Equal to Python's
 * zlib.crc32, including chaining: tsa_crc32(tsa_crc32(0, a), b) == tsa_crc32(0, a + b).
 * The link frames carry it (tsa/frame.h): under 1 % byte faults a 16-bit check let about one
 * damaged frame in 100,000 through as a valid command. Byte-wise from a 1 KB table kept in flash
 * on the AVR (no RAM). */
#ifndef TSA_CRC32_H
#define TSA_CRC32_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* CRC of a buffer continuing from `crc`, the CRC of the bytes before it (0 for none).
 * NULL with len 0 is fine. */
uint32_t tsa_crc32(uint32_t crc, const uint8_t *data, size_t len);

#ifdef __cplusplus
}
#endif

#endif /* TSA_CRC32_H */
